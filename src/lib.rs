//! pdr: personal dead reckoning from a boot-mounted IMU.
//!
//! - [`nav`]: the pure navigation core (samples in, state and events out).
//! - [`imu`]: sample sources around it: recording import via a manifest.
//! - [`eval`]: the accuracy yardstick, `pdr eval`.
//! - [`config`]: the application config file.

pub mod config;
pub mod eval;
pub mod imu;
pub mod nav;
pub mod sim;
