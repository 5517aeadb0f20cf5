//! Data that crosses the navigation core's boundary.

use nalgebra::{UnitQuaternion, Vector3};
use serde::Serialize;

/// 1 g in m/s^2 (the conventional standard gravity).
pub const STANDARD_GRAVITY: f64 = 9.80665;

/// One IMU sample in SI units, sensor axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuSample {
    /// Sample time in seconds on the recording's (or link's) own clock.
    pub t_s: f64,
    /// Angular rate, rad/s, body frame.
    pub gyro_rps: Vector3<f64>,
    /// Specific force, m/s^2, body frame (gravity included).
    pub accel_mps2: Vector3<f64>,
    /// Magnetic field in microtesla, body frame, where the IMU has a magnetometer.
    pub mag_ut: Option<Vector3<f64>>,
    /// Sensor temperature in degC, where known (drives the scale-factor polynomials).
    pub temp_c: Option<f64>,
}

impl ImuSample {
    pub fn new(t_s: f64, gyro_rps: Vector3<f64>, accel_mps2: Vector3<f64>) -> Self {
        Self {
            t_s,
            gyro_rps,
            accel_mps2,
            mag_ut: None,
            temp_c: None,
        }
    }

    pub(crate) fn is_finite(&self) -> bool {
        self.t_s.is_finite()
            && self.gyro_rps.iter().all(|v| v.is_finite())
            && self.accel_mps2.iter().all(|v| v.is_finite())
            && self.temp_c.is_none_or(f64::is_finite)
    }
}

/// How the walker moved over a stride (or is moving now).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, PartialOrd, Ord)]
#[serde(rename_all = "lowercase")]
pub enum MotionClass {
    /// Standing still (the gyro bias is being re-estimated).
    #[default]
    Still,
    /// Walking, at any pace.
    Walk,
    /// Running: quick strides (under 0.8 s) of a runner's length (1.5 m/s or more).
    Run,
    /// Short, slow steps (under 0.5 m a stride).
    Shuffle,
    /// Crawling or kneeling: the foot slid or was dragged while the stance test held.
    Crawl,
}

impl MotionClass {
    pub fn name(self) -> &'static str {
        match self {
            MotionClass::Still => "still",
            MotionClass::Walk => "walk",
            MotionClass::Run => "run",
            MotionClass::Shuffle => "shuffle",
            MotionClass::Crawl => "crawl",
        }
    }
}

impl std::fmt::Display for MotionClass {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Why the track cannot be trusted right now.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Unreliable {
    /// No stance for this long while moving: velocity errors are not being removed.
    NoFootfall { for_s: f64 },
    /// A stride faster than a foot can move.
    ImplausibleSpeed { mps: f64 },
    /// The gyro or accelerometer clipped for this many samples in a row during the
    /// last stride: its rotation or displacement is unknown.
    Clipping { samples: u32 },
}

impl std::fmt::Display for Unreliable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Unreliable::NoFootfall { for_s } => write!(f, "no footfall for {for_s:.0} s"),
            Unreliable::ImplausibleSpeed { mps } => write!(f, "implausible speed {mps:.0} m/s"),
            Unreliable::Clipping { samples } => {
                write!(f, "sensor clipping ({samples} samples in a row)")
            }
        }
    }
}

/// A footfall of the instrumented foot: the start of a stance phase after a real swing.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Footfall {
    /// Step number, 1-based.
    pub step: u64,
    /// Time of the stance instant (the sample of least angular rate in the stance so far).
    pub t_s: f64,
    /// Position of the foot at rest, navigation frame, m.
    #[serde(serialize_with = "ser_vec3")]
    pub position_n: Vector3<f64>,
    /// Displacement since the previous footfall (or the start), navigation frame, m.
    #[serde(serialize_with = "ser_vec3")]
    pub stride_n: Vector3<f64>,
    /// Horizontal stride length, m.
    pub stride_length_m: f64,
    /// Time since the previous footfall, s (0 for the first).
    pub stride_time_s: f64,
    /// How the walker moved over this stride.
    pub motion: MotionClass,
    /// The storey the foot is on (see [`crate::nav::floors`]).
    pub floor: i32,
    /// How sure the position is, honestly (local frame: relative to the start).
    pub uncertainty: super::Uncertainty,
}

fn ser_vec3<S: serde::Serializer>(v: &Vector3<f64>, s: S) -> Result<S::Ok, S::Error> {
    use serde::ser::SerializeTuple;
    let mut t = s.serialize_tuple(3)?;
    for x in v.iter() {
        t.serialize_element(x)?;
    }
    t.end()
}

/// Discrete things that happened, in time order.
#[derive(Debug, Clone, PartialEq)]
pub enum NavEvent {
    /// Initial alignment done: navigation starts at `t_s`.
    Aligned {
        t_s: f64,
        roll_rad: f64,
        pitch_rad: f64,
        gyro_bias_rps: Vector3<f64>,
        /// Aligned on a stance because the walker set off without standing still: the
        /// gyro bias is unmeasured until the first standstill.
        moving: bool,
    },
    Footfall(Footfall),
    /// No motion for at least the configured standstill time.
    StandstillStart {
        t_s: f64,
    },
    /// Motion again; the gyro bias was re-estimated during the standstill.
    StandstillEnd {
        t_s: f64,
        duration_s: f64,
        gyro_bias_rps: Vector3<f64>,
    },
    /// The time step exceeded the gap threshold; the gap was bridged.
    Gap {
        t_s: f64,
        dt_s: f64,
    },
    /// A lift ride, found when the walker stepped out: it moved them `dz_m` (up
    /// positive), to `floor`.
    Lift {
        t_s: f64,
        dz_m: f64,
        floor: i32,
    },
    /// GNSS fixes placed the local frame on the earth.
    Georeferenced {
        t_s: f64,
        georef: super::gnss::Georef,
    },
    /// A fix regained far from the dead-reckoned position moved the position by
    /// `shift_m` (a visible correction, never a silent jump).
    GnssCorrection {
        t_s: f64,
        shift_m: f64,
    },
}

/// Counters of what the input stream looked like.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct InputCounters {
    /// Samples handed to the pipeline.
    pub received: u64,
    /// Samples used for navigation.
    pub accepted: u64,
    /// Samples dropped because their time did not advance (duplicates, out of order).
    pub duplicates: u64,
    /// Samples dropped for a NaN or infinite value.
    pub non_finite: u64,
    /// Time steps longer than the gap threshold (bridged).
    pub gaps: u64,
    /// Total time inside those gaps, s.
    pub gap_time_s: f64,
    /// Samples before navigation started (standing still to align, or moving before a
    /// standstill or a stance to align on).
    pub before_alignment: u64,
    /// Samples whose magnetometer reading was not a number (used without it).
    pub mag_missing: u64,
    /// Samples with a gyro or accelerometer axis stuck at a large value (clipped).
    pub clipped: u64,
    /// Stance samples refused a zero-velocity update because the foot was sliding.
    pub gated_stance: u64,
}

/// How far to trust the position: the filter's own uncertainty and the bias state.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct DriftStatus {
    /// 1-sigma heading uncertainty, rad.
    pub heading_sigma_rad: f64,
    /// 1-sigma horizontal position uncertainty (DRMS), m.
    pub position_sigma_m: f64,
    /// 1-sigma vertical position uncertainty, m.
    pub vertical_sigma_m: f64,
    /// Horizontal position covariance [xx, xy, yy], m^2 (for drawing the ellipse).
    pub position_cov_xy: [f64; 3],
    /// Current gyro bias estimate, rad/s, body frame.
    pub gyro_bias_rps: [f64; 3],
    /// Current accelerometer bias estimate, m/s^2, body frame.
    pub accel_bias_mps2: [f64; 3],
    /// Seconds since the gyro bias was last re-estimated in a standstill (or since the
    /// initial alignment when there was none yet).
    pub since_bias_update_s: f64,
    /// What the heading aids (HDE, magnetometer) are doing.
    pub heading_aids: HeadingAidStatus,
    /// Set when the track cannot be trusted (the screen says so in red).
    pub unreliable: Option<Unreliable>,
    /// How sure the position is, honestly: the filter's own figures above plus what
    /// the filter does not model (see [`crate::nav::uncertainty`]); local frame.
    pub uncertainty: super::Uncertainty,
}

/// The latest navigation state, cheap to copy to a UI.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavSnapshot {
    /// Time of the last processed sample.
    pub t_s: f64,
    pub aligned: bool,
    /// Time navigation started (alignment), s.
    pub start_t_s: f64,
    pub position_n: Vector3<f64>,
    pub velocity_n: Vector3<f64>,
    pub attitude_nb: UnitQuaternion<f64>,
    /// Heading of the forward axis, rad, counter-clockwise from the navigation x axis.
    pub heading_rad: f64,
    pub roll_rad: f64,
    pub pitch_rad: f64,
    pub steps: u64,
    /// Odometer: sum of horizontal displacements between consecutive footfalls, m.
    pub distance_m: f64,
    /// The same in 3-D, m.
    pub distance_3d_m: f64,
    /// Horizontal length of the last stride, m.
    pub stride_length_m: f64,
    /// Footfalls of the instrumented foot per minute (strides per minute).
    pub cadence_spm: f64,
    /// Walking speed over the last strides, m/s.
    pub speed_mps: f64,
    /// The foot is in a stance phase (zero-velocity updates are being applied).
    pub stance: bool,
    /// The walker is standing still (gyro bias being re-estimated).
    pub standstill: bool,
    /// Navigation started on a stance, without a standstill, and no standstill has
    /// measured the gyro bias since: standing still for a few seconds would help.
    pub moving_start: bool,
    /// How the walker is moving (the last stride's class; still while standing).
    pub motion: MotionClass,
    pub drift: DriftStatus,
    pub counters: InputCounters,
    /// What GNSS is doing, and the geo-reference once fitted.
    pub gnss: super::gnss::GnssStatus,
    /// The storey the walker is on, the storey height in use (m) and whether the
    /// stairs measured it, and the lift rides found.
    pub floor: i32,
    pub storey_m: f64,
    pub storey_learned: bool,
    pub lifts: u32,
}

impl Default for NavSnapshot {
    fn default() -> Self {
        Self {
            t_s: 0.0,
            aligned: false,
            start_t_s: 0.0,
            position_n: Vector3::zeros(),
            velocity_n: Vector3::zeros(),
            attitude_nb: UnitQuaternion::identity(),
            heading_rad: 0.0,
            roll_rad: 0.0,
            pitch_rad: 0.0,
            steps: 0,
            distance_m: 0.0,
            distance_3d_m: 0.0,
            stride_length_m: 0.0,
            cadence_spm: 0.0,
            speed_mps: 0.0,
            stance: false,
            standstill: false,
            moving_start: false,
            motion: MotionClass::Still,
            drift: DriftStatus::default(),
            counters: InputCounters::default(),
            gnss: super::gnss::GnssStatus::default(),
            floor: 0,
            storey_m: 3.0,
            storey_learned: false,
            lifts: 0,
        }
    }
}

/// What the aids did, for the drift status.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct HeadingAidStatus {
    pub hde_on: bool,
    pub hde_updates: u64,
    /// Time of the last HDE update, s.
    pub hde_last_t_s: Option<f64>,
    /// The learned (or configured) reference direction, deg.
    pub hde_reference_deg: Option<f64>,
    pub mag_on: bool,
    pub mag_updates: u64,
    /// Readings rejected (the sum of the two reasons below).
    pub mag_rejected: u64,
    /// Rejected: the field's strength differed from the start's by more than
    /// `mag_magnitude_tol`.
    pub mag_rejected_magnitude: u64,
    /// Rejected: its dip differed by more than `mag_dip_tol_deg`.
    pub mag_rejected_dip: u64,
    /// Readings not used because no reference field was learned at the start.
    pub mag_no_reference: u64,
}
