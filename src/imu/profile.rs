//! Named IMUs by their datasheet numbers (the seed paper's Table 1: MemSense nIMU,
//! Silicon Sensing SiIMU01, plus an ideal sensor): the simulator makes their errors,
//! and `[nav.imu] profile` tells the filter their noise.
//!
//! The profile numbers are those of a unit after its factory (or `pdr`) calibration:
//! the scale-factor, misalignment and g-sensitivity values are the residuals left.

use serde::{Deserialize, Serialize};

use crate::nav::NavConfig;

/// One triad's error model. Angular quantities of the gyro triad are in deg and
/// deg/s; the accelerometer triad's in m/s and mg (see the field docs).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct GyroModel {
    pub arw_deg_per_sqrt_h: f64,
    pub bias_instability_deg_per_h: f64,
    /// 1-sigma turn-on bias per axis, deg/s.
    pub turn_on_bias_deg_s: f64,
    /// 1-sigma constant scale-factor error per axis, ppm.
    pub scale_factor_ppm: f64,
    /// Scale-factor temperature polynomial, ppm per degC, degC^2, degC^3 about 25 degC.
    pub scale_temp_ppm: [f64; 3],
    /// 1-sigma misalignment per off-diagonal element, deg.
    pub misalignment_deg: f64,
    /// 1-sigma g-sensitivity per element, deg/s per g.
    pub g_sensitivity_deg_s_per_g: f64,
    pub range_deg_s: f64,
    /// Output word length (quantisation step = 2 x range / 2^bits); 0 = none.
    pub bits: u32,
    /// Low-pass bandwidth, Hz; 0 = none.
    pub bandwidth_hz: f64,
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct AccelModel {
    pub vrw_mps_per_sqrt_h: f64,
    pub bias_instability_mg: f64,
    pub turn_on_bias_mg: f64,
    pub scale_factor_ppm: f64,
    pub scale_temp_ppm: [f64; 3],
    pub misalignment_deg: f64,
    pub range_g: f64,
    pub bits: u32,
    pub bandwidth_hz: f64,
}

/// A magnetometer (where the IMU has one): the earth's field plus hard iron and noise.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct MagModel {
    pub enabled: bool,
    pub field_ut: f64,
    pub dip_deg: f64,
    /// Heading of magnetic north in the walk's frame, deg counter-clockwise from x.
    pub north_deg: f64,
    pub noise_ut: f64,
    /// 1-sigma hard-iron offset per axis, uT.
    pub hard_iron_ut: f64,
    /// Local disturbances (steel in a building): an extra field inside a circle.
    pub disturbances: Vec<MagDisturbance>,
}

/// An extra field (walk frame, uT) within `radius_m` of (`x_m`, `y_m`).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct MagDisturbance {
    pub x_m: f64,
    pub y_m: f64,
    pub radius_m: f64,
    pub field_ut: [f64; 3],
}

/// Sensor temperature over the walk: from `start_c` towards `end_c` (self-heating).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct ThermalModel {
    pub start_c: f64,
    pub end_c: f64,
    pub time_constant_s: f64,
    /// The unit reports its temperature (a `temp_c` column in the recording).
    pub reported: bool,
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensorProfile {
    pub name: String,
    pub gyro: GyroModel,
    pub accel: AccelModel,
    pub mag: MagModel,
    pub temperature: ThermalModel,
}

impl Default for GyroModel {
    fn default() -> Self {
        Self {
            arw_deg_per_sqrt_h: 0.0,
            bias_instability_deg_per_h: 0.0,
            turn_on_bias_deg_s: 0.0,
            scale_factor_ppm: 0.0,
            scale_temp_ppm: [0.0; 3],
            misalignment_deg: 0.0,
            g_sensitivity_deg_s_per_g: 0.0,
            range_deg_s: 0.0,
            bits: 0,
            bandwidth_hz: 0.0,
        }
    }
}

impl Default for AccelModel {
    fn default() -> Self {
        Self {
            vrw_mps_per_sqrt_h: 0.0,
            bias_instability_mg: 0.0,
            turn_on_bias_mg: 0.0,
            scale_factor_ppm: 0.0,
            scale_temp_ppm: [0.0; 3],
            misalignment_deg: 0.0,
            range_g: 0.0,
            bits: 0,
            bandwidth_hz: 0.0,
        }
    }
}

impl Default for MagModel {
    fn default() -> Self {
        Self {
            enabled: false,
            field_ut: 50.0,
            dip_deg: 60.0,
            north_deg: 90.0,
            noise_ut: 0.0,
            hard_iron_ut: 0.0,
            disturbances: Vec::new(),
        }
    }
}

impl Default for ThermalModel {
    fn default() -> Self {
        Self {
            start_c: 25.0,
            end_c: 25.0,
            time_constant_s: 600.0,
            reported: true,
        }
    }
}

impl Default for SensorProfile {
    fn default() -> Self {
        Self::ideal()
    }
}

/// The profile names `profile = "..."` accepts.
pub const PROFILE_NAMES: [&str; 3] = ["ideal", "nimu", "siimu01"];

impl SensorProfile {
    /// No errors at all (unlimited range, no quantisation, no filtering).
    pub fn ideal() -> Self {
        Self {
            name: "ideal".into(),
            gyro: GyroModel::default(),
            accel: AccelModel::default(),
            mag: MagModel::default(),
            temperature: ThermalModel {
                reported: false,
                ..ThermalModel::default()
            },
        }
    }

    /// MemSense nIMU (the seed's Table 1: ARW 4.4 deg/sqrt(h), bias drift 80 deg/h,
    /// +-1200 deg/s, +-10 g, 50 Hz). The other numbers are typical of its class.
    pub fn nimu() -> Self {
        Self {
            name: "nimu".into(),
            gyro: GyroModel {
                arw_deg_per_sqrt_h: 4.4,
                bias_instability_deg_per_h: 80.0,
                turn_on_bias_deg_s: 0.5,
                scale_factor_ppm: 300.0,
                scale_temp_ppm: [5.0, 0.3, 0.01],
                misalignment_deg: 0.1,
                g_sensitivity_deg_s_per_g: 0.005,
                range_deg_s: 1200.0,
                bits: 16,
                bandwidth_hz: 50.0,
            },
            accel: AccelModel {
                vrw_mps_per_sqrt_h: 0.3,
                bias_instability_mg: 0.5,
                turn_on_bias_mg: 5.0,
                scale_factor_ppm: 500.0,
                scale_temp_ppm: [10.0, 0.5, 0.01],
                misalignment_deg: 0.1,
                range_g: 10.0,
                bits: 16,
                bandwidth_hz: 50.0,
            },
            mag: MagModel {
                enabled: true,
                noise_ut: 0.1,
                hard_iron_ut: 0.5,
                ..MagModel::default()
            },
            temperature: ThermalModel {
                start_c: 22.0,
                end_c: 30.0,
                time_constant_s: 600.0,
                reported: true,
            },
        }
    }

    /// Silicon Sensing SiIMU01 (the seed's Table 1: ARW 1.0 deg/sqrt(h), bias drift
    /// 5 deg/h, +-1000 deg/s, +-50 g, 75 Hz).
    pub fn siimu01() -> Self {
        Self {
            name: "siimu01".into(),
            gyro: GyroModel {
                arw_deg_per_sqrt_h: 1.0,
                bias_instability_deg_per_h: 5.0,
                turn_on_bias_deg_s: 0.05,
                scale_factor_ppm: 100.0,
                scale_temp_ppm: [1.0, 0.05, 0.002],
                misalignment_deg: 0.05,
                g_sensitivity_deg_s_per_g: 0.001,
                range_deg_s: 1000.0,
                bits: 16,
                bandwidth_hz: 75.0,
            },
            accel: AccelModel {
                vrw_mps_per_sqrt_h: 0.1,
                bias_instability_mg: 0.1,
                turn_on_bias_mg: 2.0,
                scale_factor_ppm: 200.0,
                scale_temp_ppm: [5.0, 0.2, 0.005],
                misalignment_deg: 0.05,
                range_g: 50.0,
                bits: 16,
                bandwidth_hz: 75.0,
            },
            mag: MagModel::default(),
            temperature: ThermalModel {
                start_c: 22.0,
                end_c: 30.0,
                time_constant_s: 600.0,
                reported: true,
            },
        }
    }

    pub fn by_name(name: &str) -> Option<Self> {
        match name {
            "ideal" => Some(Self::ideal()),
            "nimu" => Some(Self::nimu()),
            "siimu01" => Some(Self::siimu01()),
            _ => None,
        }
    }

    /// Checks that every number is usable; `Err((key, message))`.
    pub fn validate(&self) -> Result<(), crate::nav::validate::Invalid> {
        use crate::nav::validate::{Invalid, check_range};
        let g = &self.gyro;
        let a = &self.accel;
        let nonneg = [
            ("gyro.arw_deg_per_sqrt_h", g.arw_deg_per_sqrt_h),
            (
                "gyro.bias_instability_deg_per_h",
                g.bias_instability_deg_per_h,
            ),
            ("gyro.turn_on_bias_deg_s", g.turn_on_bias_deg_s),
            ("gyro.scale_factor_ppm", g.scale_factor_ppm),
            ("gyro.misalignment_deg", g.misalignment_deg),
            (
                "gyro.g_sensitivity_deg_s_per_g",
                g.g_sensitivity_deg_s_per_g,
            ),
            ("gyro.range_deg_s", g.range_deg_s),
            ("gyro.bandwidth_hz", g.bandwidth_hz),
            ("accel.vrw_mps_per_sqrt_h", a.vrw_mps_per_sqrt_h),
            ("accel.bias_instability_mg", a.bias_instability_mg),
            ("accel.turn_on_bias_mg", a.turn_on_bias_mg),
            ("accel.scale_factor_ppm", a.scale_factor_ppm),
            ("accel.misalignment_deg", a.misalignment_deg),
            ("accel.range_g", a.range_g),
            ("accel.bandwidth_hz", a.bandwidth_hz),
            ("mag.field_ut", self.mag.field_ut),
            ("mag.noise_ut", self.mag.noise_ut),
            ("mag.hard_iron_ut", self.mag.hard_iron_ut),
            (
                "temperature.time_constant_s",
                self.temperature.time_constant_s,
            ),
        ];
        for (k, v) in nonneg {
            check_range(k, v, 0.0..=1e9)?;
        }
        for (k, bits, range) in [
            ("gyro.bits", g.bits, g.range_deg_s),
            ("accel.bits", a.bits, a.range_g),
        ] {
            if bits > 0 && (!(4..=32).contains(&bits) || range == 0.0) {
                return Err(Invalid::new(
                    k,
                    format!("must be 0 (none) or 4..32 with a range set, got {bits}"),
                ));
            }
        }
        Ok(())
    }
}

/// Tells the filter the simulated unit's datasheet noise (what a user does for their
/// IMU, see `[nav.imu]`).
pub fn nav_config_for(profile: &SensorProfile, base: &NavConfig) -> NavConfig {
    let mut cfg = base.clone();
    let g = &profile.gyro;
    let a = &profile.accel;
    // An ideal sensor still gets a small floor: the filter needs some process noise.
    cfg.imu.gyro_arw_deg_per_sqrt_h = g.arw_deg_per_sqrt_h.max(0.05);
    cfg.imu.accel_vrw_mps_per_sqrt_h = a.vrw_mps_per_sqrt_h.max(0.01);
    cfg.imu.gyro_bias_instability_deg_per_h = g.bias_instability_deg_per_h.max(0.1);
    cfg.imu.accel_bias_instability_mg = a.bias_instability_mg.max(0.01);
    cfg.imu.initial_accel_bias_mg = a.turn_on_bias_mg.max(0.1);
    cfg
}
