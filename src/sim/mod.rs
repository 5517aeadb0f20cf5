//! Synthetic walks with exactly known motion.

pub mod gait;

pub use gait::{GaitSample, PlanarGait};
