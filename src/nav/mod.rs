//! Navigation core: ZUPT-aided strapdown inertial navigation for a foot-mounted IMU.
//!
//! This module is pure: no I/O, no threads, no clocks, no UI. Samples go in through
//! [`Pipeline::push`], events come out, and [`Pipeline::snapshot`] gives the latest state.
//!
//! # Frames and conventions
//! - Body frame `_b`: the sensor's own right-handed axes (after the configured sensor
//!   compensation). Angular rate in rad/s, specific force in m/s^2 (gravity included:
//!   a sensor at rest with z up reads `[0, 0, +g]`).
//! - Navigation frame `_n`: x-y horizontal, z up, origin at the start point, heading 0
//!   along the initial forward direction (the horizontal projection of the configured
//!   forward axis of the sensor at the initial alignment). Heading is counter-clockwise
//!   positive about z (x towards y), in radians.
//! - Attitude: the unit quaternion `q_nb` rotating body vectors into the navigation frame.
//!   No Euler angles are propagated: the boot pitches past 90 degrees during the swing.
//! - Error state (15): position, velocity, attitude (small rotation in the navigation
//!   frame, `C_true = exp([dtheta x]) C_est`), gyro bias, accelerometer bias, with the
//!   biases defined as `b_true = b_est + db`.

mod compensation;
mod config;
mod detector;
pub mod drift;
mod eskf;
pub mod floors;
pub mod geo;
pub mod gnss;
pub mod heading;
mod navigator;
mod pipeline;
pub mod strapdown;
#[cfg(test)]
mod testing;
mod types;
pub mod uncertainty;
pub mod validate;

pub use compensation::{Compensation, SensorCompensation};
pub use config::{
    DetectorKind, FilterConfig, ForwardAxis, ImuNoise, NavConfig, SegmentConfig, ShoeConfig,
    StepConfig,
};
pub use detector::{SegmentDetector, ShoeDetector};
pub use eskf::{Cov15, ErrorStateFilter};
pub use floors::{FloorConfig, FloorTracker};
pub use gnss::{FixMode, Georef, GnssConfig, GnssFix, GnssStatus};
pub use heading::{HeadingAidStatus, HeadingConfig, HeadingMode};
pub use navigator::Navigator;
pub use pipeline::{CheckIn, CheckedIn, Pipeline};
pub use types::{
    DriftStatus, Footfall, ImuSample, InputCounters, MotionClass, NavEvent, NavSnapshot,
    STANDARD_GRAVITY, Unreliable,
};
pub use uncertainty::{Uncertainty, UncertaintyConfig};
