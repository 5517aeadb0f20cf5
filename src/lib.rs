//! pdr: personal dead reckoning from a boot-mounted IMU.
//!
//! - [`nav`]: the pure navigation core (samples in, state and events out).
//! - [`imu`]: sample sources around it: recording import via a manifest, the
//!   project's recording format, the serial protocol decoders, the session recorder.
//! - [`live`]: a live session: the thread that owns the serial port and runs the
//!   pipeline.
//! - [`sim`]: the walk simulator and the seed paper's experiments.
//! - [`eval`]: the accuracy yardstick, `pdr eval`.
//! - [`config`]: the application config file.

pub mod calib;
pub mod config;
pub mod eval;
pub mod imu;
pub mod live;
pub mod nav;
pub mod sim;
pub mod tui;
pub mod walk;
