//! Navigation settings. Every field has a default; unknown keys are rejected so that a
//! typo in a config file is an error, not a silently ignored setting.

use serde::{Deserialize, Serialize};

use std::ops::RangeInclusive;

use super::compensation::SensorCompensation;
use super::types::STANDARD_GRAVITY;

/// Which stance detector drives the zero-velocity updates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum DetectorKind {
    /// Windowed generalised likelihood ratio test on gyro and accelerometer (SHOE):
    /// every stance sample gets a zero-velocity update.
    Shoe,
    /// The seed paper's method: in each segment the sample of least |omega| under a
    /// threshold is the footfall instant, confirmed by the accelerometers.
    Segment,
}

/// The sensor axis that points forward (toes) on the boot; heading 0 is its horizontal
/// projection at the initial alignment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
pub enum ForwardAxis {
    #[serde(rename = "x")]
    X,
    #[serde(rename = "-x")]
    NegX,
    #[serde(rename = "y")]
    Y,
    #[serde(rename = "-y")]
    NegY,
    #[serde(rename = "z")]
    Z,
    #[serde(rename = "-z")]
    NegZ,
}

impl ForwardAxis {
    pub fn unit(self) -> nalgebra::Vector3<f64> {
        use nalgebra::Vector3;
        match self {
            ForwardAxis::X => Vector3::x(),
            ForwardAxis::NegX => -Vector3::x(),
            ForwardAxis::Y => Vector3::y(),
            ForwardAxis::NegY => -Vector3::y(),
            ForwardAxis::Z => Vector3::z(),
            ForwardAxis::NegZ => -Vector3::z(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct ShoeConfig {
    /// Window of the test statistic, s (centred on the sample, so it is also the lag
    /// of the pipeline's output: half of it).
    pub window_s: f64,
    /// Angular-rate scale of the statistic, rad/s: the RMS rate that counts as moving.
    pub gyro_tol_rps: f64,
    /// Specific-force scale, m/s^2: RMS deviation from a gravity-only reading that
    /// counts as moving.
    pub accel_tol_mps2: f64,
    /// Threshold on the normalised statistic (stance when below).
    pub threshold: f64,
    /// A valley is a run of samples under this between two swings (after a violent
    /// swing, under a twentieth of its peak, up to three times this).
    pub valley_threshold: f64,
    /// A valley that never goes under `threshold` is still a stance when its least
    /// statistic is under this (and the samples within `rescue_factor` of that least
    /// value get zero-velocity updates): fast walking and stiff soles keep the foot
    /// moving a little through the whole stance.
    pub rescue_threshold: f64,
    pub rescue_factor: f64,
    /// A valley is decided at the latest after this long (bounds the delay; a stance
    /// with no sample at rest waits up to 1 s), s. A valley this long that has not
    /// reached the threshold is a foot moving slowly, not a stance: no rescue.
    pub max_valley_s: f64,
    /// A rescued valley is a mid-swing lull, not a stance, when it begins sooner than
    /// this fraction of the typical swing (the median of the last few) after the
    /// previous stance ended.
    pub min_swing_fraction: f64,
    /// The typical swing before any was measured, s.
    pub prior_swing_s: f64,
    /// A rescued valley followed this soon by a deeper one is the foot slowing before
    /// heel strike, not a stance; rescued stances are decided this much later, s.
    pub lull_merge_s: f64,
    /// The plain threshold tightens (to as little as 0.3 of itself) to this many times
    /// the least statistic of the walker's recent stances, when all of them were far
    /// quieter than the threshold.
    pub depth_factor: f64,
}

impl Default for ShoeConfig {
    fn default() -> Self {
        Self {
            window_s: 0.04,
            gyro_tol_rps: 0.6,
            accel_tol_mps2: 1.5,
            threshold: 1.0,
            valley_threshold: 10.0,
            rescue_threshold: 5.0,
            rescue_factor: 1.5,
            max_valley_s: 0.5,
            min_swing_fraction: 0.5,
            prior_swing_s: 0.4,
            lull_merge_s: 0.25,
            depth_factor: 5.0,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct SegmentConfig {
    /// Segment length, s (the paper: 0.5 s).
    pub segment_s: f64,
    /// The least |omega| of a segment must be under this to mark a footfall, rad/s.
    pub gyro_threshold_rps: f64,
    /// Confirm each candidate with the accelerometers (rejects mid-air minima).
    pub accel_confirm: bool,
    /// Allowed deviation of |f| from gravity at the candidate, m/s^2.
    pub accel_tol_mps2: f64,
}

impl Default for SegmentConfig {
    fn default() -> Self {
        Self {
            segment_s: 0.5,
            gyro_threshold_rps: 0.6,
            accel_confirm: true,
            accel_tol_mps2: 1.0,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct StepConfig {
    /// A stance phase must last this long before it counts as a footfall, s.
    pub min_stance_s: f64,
    /// A footfall closer than this (3-D) to the previous one is the same stance, m.
    pub min_stride_m: f64,
    /// Strides averaged for the speed and cadence figures.
    pub speed_strides: usize,
}

impl Default for StepConfig {
    fn default() -> Self {
        Self {
            min_stance_s: 0.04,
            min_stride_m: 0.15,
            speed_strides: 4,
        }
    }
}

/// Sensor noise and bias stability: the filter's process model. Datasheet units.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImuNoise {
    /// A named IMU ("nimu", "siimu01") whose datasheet numbers fill the keys of this
    /// section that the file does not set (resolved when the config file is read);
    /// "" for none.
    pub profile: String,
    /// Gyro angle random walk, deg/sqrt(h).
    pub gyro_arw_deg_per_sqrt_h: f64,
    /// Accelerometer velocity random walk, (m/s)/sqrt(h).
    pub accel_vrw_mps_per_sqrt_h: f64,
    /// Gyro bias instability, deg/h.
    pub gyro_bias_instability_deg_per_h: f64,
    /// Accelerometer bias instability, mg.
    pub accel_bias_instability_mg: f64,
    /// Correlation time of the bias instability, s (the bias is a random walk reaching
    /// the instability in this time). A MEMS gyro's bias instability is flicker noise:
    /// its bias changes by about the instability over any span of minutes, so a walk of
    /// 5-10 minutes between standstills matches a random walk reaching it in ~600 s.
    /// (100 s made the filter forget what the walk had taught it about the bias; on
    /// simulated 10-minute walks the return error fell from 4.9 % to 3.1 %.)
    pub bias_tau_s: f64,
    /// 1-sigma of the gyro bias after the initial alignment beyond the noise of the
    /// standstill average (which is added), deg/s.
    pub initial_gyro_bias_deg_s: f64,
    /// 1-sigma of the accelerometer bias at the start, mg.
    pub initial_accel_bias_mg: f64,
    /// 1-sigma of the gyro bias when navigation starts without a standstill (the
    /// sensor's turn-on bias, unmeasured), deg/s. A start standstill whose rate ramps
    /// on an axis (the foot still settling or turning) weighs that axis's mean
    /// against a zero bias of this spread.
    pub moving_start_gyro_bias_deg_s: f64,
}

impl Default for ImuNoise {
    fn default() -> Self {
        Self {
            profile: String::new(),
            gyro_arw_deg_per_sqrt_h: 2.0,
            accel_vrw_mps_per_sqrt_h: 2.0,
            gyro_bias_instability_deg_per_h: 10.0,
            accel_bias_instability_mg: 2.0,
            bias_tau_s: 600.0,
            initial_gyro_bias_deg_s: 0.02,
            initial_accel_bias_mg: 10.0,
            moving_start_gyro_bias_deg_s: 0.5,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct FilterConfig {
    /// 1-sigma of the zero-velocity pseudo-measurement, m/s.
    pub zupt_sigma_mps: f64,
    /// 1-sigma of the zero angular-rate pseudo-measurement while standing still, deg/s.
    pub zaru_sigma_deg_s: f64,
    /// While standing still, hold the heading at its value when the standstill began.
    pub heading_hold: bool,
    /// 1-sigma of roll and pitch right after alignment, deg.
    pub initial_tilt_deg: f64,
    /// The same when navigation starts on a stance without a standstill, deg.
    pub moving_start_tilt_deg: f64,
    /// A stance sample gets no zero-velocity update while the solution's speed is over
    /// this plus `zupt_gate_mps_per_rad` per radian the foot turned since the last
    /// update, m/s (a foot dragged along the floor passes the stance test).
    pub zupt_gate_speed_mps: f64,
    pub zupt_gate_mps_per_rad: f64,
    /// The gate lapses this long after the last update, s (a drag is brief; a
    /// velocity gone wrong must not lock the updates out).
    pub zupt_gate_max_s: f64,
    /// At the start of each standstill the gyro bias uncertainty is widened by this
    /// much per square root of the minutes since the last bias update (1-sigma,
    /// deg/s), so the standstill re-estimates a bias that has wandered.
    pub bias_wander_deg_s_per_sqrt_min: f64,
}

impl Default for FilterConfig {
    fn default() -> Self {
        Self {
            zupt_sigma_mps: 0.01,
            zaru_sigma_deg_s: 0.5,
            heading_hold: true,
            initial_tilt_deg: 0.5,
            moving_start_tilt_deg: 3.0,
            bias_wander_deg_s_per_sqrt_min: 0.1,
            zupt_gate_speed_mps: 0.3,
            zupt_gate_mps_per_rad: 0.3,
            zupt_gate_max_s: 0.6,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct NavConfig {
    /// Local gravity, m/s^2.
    pub gravity_mps2: f64,
    pub detector: DetectorKind,
    pub forward_axis: ForwardAxis,
    /// Initial alignment: stationary time to average, s (alignment also happens when
    /// motion starts after at least `align_min_s`).
    pub align_s: f64,
    pub align_min_s: f64,
    /// No motion for this long is a standstill: the gyro bias is re-estimated, s. (The
    /// standstill the walk aligns on is one from the alignment on.)
    pub min_standstill_s: f64,
    /// RMS angular rate under which the stance counts as standing still, rad/s.
    pub standstill_gyro_rps: f64,
    /// A time step longer than this many nominal periods is a gap (counted, bridged).
    pub gap_factor: f64,
    /// Gaps longer than this are not integrated through (the state is held), s.
    pub max_bridge_s: f64,
    pub shoe: ShoeConfig,
    pub segment: SegmentConfig,
    pub step: StepConfig,
    pub imu: ImuNoise,
    pub filter: FilterConfig,
    pub compensation: SensorCompensation,
    /// Heading aids (HDE, magnetometer): `[nav.heading]`.
    pub heading: super::heading::HeadingConfig,
    /// GNSS fixes: which are good enough, and how they are used.
    pub gnss: super::gnss::GnssConfig,
    /// Storeys: their height, and the floor the walk starts on.
    pub floors: super::floors::FloorConfig,
    /// The errors the filter does not model (the honest uncertainty).
    pub uncertainty: super::uncertainty::UncertaintyConfig,
}

impl Default for NavConfig {
    fn default() -> Self {
        Self {
            gravity_mps2: STANDARD_GRAVITY,
            detector: DetectorKind::Shoe,
            forward_axis: ForwardAxis::X,
            align_s: 1.0,
            align_min_s: 0.2,
            min_standstill_s: 2.0,
            standstill_gyro_rps: 0.05,
            gap_factor: 1.8,
            max_bridge_s: 0.25,
            shoe: ShoeConfig::default(),
            segment: SegmentConfig::default(),
            step: StepConfig::default(),
            imu: ImuNoise::default(),
            filter: FilterConfig::default(),
            compensation: SensorCompensation::default(),
            heading: super::heading::HeadingConfig::default(),
            gnss: super::gnss::GnssConfig::default(),
            floors: super::floors::FloorConfig::default(),
            uncertainty: super::uncertainty::UncertaintyConfig::default(),
        }
    }
}

use super::validate::{Invalid, check_count, check_range};

impl NavConfig {
    /// Checks every number against the range it may take (each has a ceiling: a huge
    /// window or time would size a buffer); the first offending key and why.
    pub fn validate(&self) -> Result<(), Invalid> {
        let numbers: [(&str, f64, RangeInclusive<f64>); 40] = [
            ("gravity_mps2", self.gravity_mps2, 9.0..=10.5),
            ("align_s", self.align_s, 0.05..=60.0),
            ("align_min_s", self.align_min_s, 0.01..=60.0),
            ("min_standstill_s", self.min_standstill_s, 0.1..=600.0),
            ("standstill_gyro_rps", self.standstill_gyro_rps, 1e-4..=1.0),
            ("gap_factor", self.gap_factor, 1.01..=100.0),
            ("max_bridge_s", self.max_bridge_s, 1e-3..=10.0),
            ("shoe.window_s", self.shoe.window_s, 0.005..=2.0),
            ("shoe.gyro_tol_rps", self.shoe.gyro_tol_rps, 1e-3..=100.0),
            (
                "shoe.accel_tol_mps2",
                self.shoe.accel_tol_mps2,
                1e-3..=100.0,
            ),
            ("shoe.threshold", self.shoe.threshold, 1e-6..=1e6),
            (
                "shoe.valley_threshold",
                self.shoe.valley_threshold,
                1e-6..=1e6,
            ),
            (
                "shoe.rescue_threshold",
                self.shoe.rescue_threshold,
                1e-6..=1e6,
            ),
            ("shoe.rescue_factor", self.shoe.rescue_factor, 1e-3..=1e3),
            ("shoe.max_valley_s", self.shoe.max_valley_s, 0.01..=10.0),
            (
                "shoe.min_swing_fraction",
                self.shoe.min_swing_fraction,
                1e-3..=10.0,
            ),
            ("shoe.prior_swing_s", self.shoe.prior_swing_s, 0.01..=10.0),
            ("shoe.lull_merge_s", self.shoe.lull_merge_s, 1e-3..=10.0),
            ("shoe.depth_factor", self.shoe.depth_factor, 0.01..=1e3),
            ("segment.segment_s", self.segment.segment_s, 0.05..=10.0),
            (
                "segment.gyro_threshold_rps",
                self.segment.gyro_threshold_rps,
                1e-3..=100.0,
            ),
            (
                "segment.accel_tol_mps2",
                self.segment.accel_tol_mps2,
                1e-3..=100.0,
            ),
            ("step.min_stance_s", self.step.min_stance_s, 0.0..=10.0),
            ("step.min_stride_m", self.step.min_stride_m, 0.0..=10.0),
            (
                "imu.gyro_arw_deg_per_sqrt_h",
                self.imu.gyro_arw_deg_per_sqrt_h,
                1e-6..=1e4,
            ),
            (
                "imu.accel_vrw_mps_per_sqrt_h",
                self.imu.accel_vrw_mps_per_sqrt_h,
                1e-6..=1e4,
            ),
            (
                "imu.gyro_bias_instability_deg_per_h",
                self.imu.gyro_bias_instability_deg_per_h,
                0.0..=1e6,
            ),
            (
                "imu.accel_bias_instability_mg",
                self.imu.accel_bias_instability_mg,
                0.0..=1e4,
            ),
            ("imu.bias_tau_s", self.imu.bias_tau_s, 1.0..=1e7),
            (
                "imu.initial_gyro_bias_deg_s",
                self.imu.initial_gyro_bias_deg_s,
                1e-6..=100.0,
            ),
            (
                "imu.initial_accel_bias_mg",
                self.imu.initial_accel_bias_mg,
                1e-6..=1e4,
            ),
            (
                "imu.moving_start_gyro_bias_deg_s",
                self.imu.moving_start_gyro_bias_deg_s,
                1e-6..=100.0,
            ),
            (
                "filter.zupt_sigma_mps",
                self.filter.zupt_sigma_mps,
                1e-6..=10.0,
            ),
            (
                "filter.zaru_sigma_deg_s",
                self.filter.zaru_sigma_deg_s,
                1e-6..=100.0,
            ),
            (
                "filter.initial_tilt_deg",
                self.filter.initial_tilt_deg,
                1e-6..=90.0,
            ),
            (
                "filter.moving_start_tilt_deg",
                self.filter.moving_start_tilt_deg,
                1e-6..=90.0,
            ),
            (
                "filter.zupt_gate_speed_mps",
                self.filter.zupt_gate_speed_mps,
                1e-6..=100.0,
            ),
            (
                "filter.zupt_gate_mps_per_rad",
                self.filter.zupt_gate_mps_per_rad,
                0.0..=100.0,
            ),
            (
                "filter.zupt_gate_max_s",
                self.filter.zupt_gate_max_s,
                0.01..=10.0,
            ),
            (
                "filter.bias_wander_deg_s_per_sqrt_min",
                self.filter.bias_wander_deg_s_per_sqrt_min,
                0.0..=100.0,
            ),
        ];
        for (k, v, range) in numbers {
            check_range(k, v, range).map_err(|e| e.within("nav"))?;
        }
        check_count("nav.step.speed_strides", self.step.speed_strides, 1..=1000)?;
        self.heading
            .validate()
            .map_err(|e| e.within("nav.heading"))?;
        self.compensation
            .validate()
            .map_err(|e| e.within("nav.compensation"))?;
        self.gnss.validate().map_err(|e| e.within("nav.gnss"))?;
        self.floors.validate().map_err(|e| e.within("nav.floors"))?;
        self.uncertainty
            .validate()
            .map_err(|e| e.within("nav.uncertainty"))?;
        Ok(())
    }
}
