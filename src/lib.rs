//! pdr: personal dead reckoning from a boot-mounted IMU.
//!
//! - [`nav`]: the pure navigation core (samples in, state and events out).
//! - [`imu`]: sample sources around it: recording import via a manifest, the
//!   project's recording format, the serial protocol decoders, the session recorder.
//! - [`session`]: live and replay sessions: a source on its own thread through the
//!   navigation loop (`live` is the same module under its older name).
//! - [`sim`]: the walk simulator and the seed paper's experiments.
//! - [`eval`]: the accuracy yardstick, `pdr eval`.
//! - [`uplink`]: the team uplink over MQTT (off by default) and the command post.
//! - [`config`]: the application config file.

pub mod alarm;
pub mod calib;
pub mod config;
pub mod error;
pub mod eval;
pub mod files;
pub mod imu;
pub mod nav;
pub mod session;
pub mod sim;
pub mod tui;
pub mod uplink;
pub mod walk;
pub mod way;

pub use session as live;
