//! Synthetic walks with exactly known motion.

pub mod gait;
pub mod noise;

pub use gait::{GaitSample, PlanarGait};
pub use noise::Xorshift64;
