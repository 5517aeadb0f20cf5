//! Deterministic sensor error compensation, applied to each raw sample before anything
//! else. Identity by default.
//!
//! Gyro model (per axis i, x = raw rate minus bias, dT = temperature minus reference):
//!   scale_i = 1 + c1 x + c2 x^2 + c3 x^3 + d1 dT + d2 dT^2 + d3 dT^3
//!   omega   = M_g (x / scale) - G f
//! where `M_g` is the misalignment matrix and `G` the 3x3 g-sensitivity matrix in
//! (rad/s)/(m/s^2): the seed paper's `omega_z = omega_z0 - a_x B_gx` is `G[2][0] = B_gx`.
//! Accelerometer: f = M_a ((raw - b_a) / (1 + s + d1 dT + d2 dT^2 + d3 dT^3)).

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

type Rows3 = [[f64; 3]; 3];
const IDENTITY: Rows3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
const ZERO3: Rows3 = [[0.0; 3]; 3];

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct GyroCompensation {
    pub bias_rps: [f64; 3],
    /// Per axis [c1, c2, c3]: scale-factor polynomial in the rate (rad/s).
    pub scale_rate: Rows3,
    /// Per axis [d1, d2, d3]: scale-factor polynomial in temperature (degC from reference).
    pub scale_temp: Rows3,
    pub temp_ref_c: f64,
    /// Row-major 3x3, applied after the scale factor.
    pub misalignment: Rows3,
    /// Row-major 3x3, (rad/s) per (m/s^2) of specific force.
    pub g_sensitivity: Rows3,
}

impl Default for GyroCompensation {
    fn default() -> Self {
        Self {
            bias_rps: [0.0; 3],
            scale_rate: ZERO3,
            scale_temp: ZERO3,
            temp_ref_c: 25.0,
            misalignment: IDENTITY,
            g_sensitivity: ZERO3,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct AccelCompensation {
    pub bias_mps2: [f64; 3],
    /// Per-axis scale-factor error (0 = nominal).
    pub scale: [f64; 3],
    /// Per axis [d1, d2, d3]: scale-factor polynomial in temperature.
    pub scale_temp: Rows3,
    pub temp_ref_c: f64,
    pub misalignment: Rows3,
}

impl Default for AccelCompensation {
    fn default() -> Self {
        Self {
            bias_mps2: [0.0; 3],
            scale: [0.0; 3],
            scale_temp: ZERO3,
            temp_ref_c: 25.0,
            misalignment: IDENTITY,
        }
    }
}

/// The `[nav.compensation]` config section.
#[derive(Debug, Clone, Default, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensorCompensation {
    pub gyro: GyroCompensation,
    pub accel: AccelCompensation,
}

impl SensorCompensation {
    pub fn validate(&self) -> Result<(), super::validate::Invalid> {
        use super::validate::Invalid;
        let finite = |key: &str, vals: &[f64]| {
            if vals.iter().all(|v| v.is_finite()) {
                Ok(())
            } else {
                Err(Invalid::new(key, "must be finite numbers"))
            }
        };
        let g = &self.gyro;
        finite("gyro.bias_rps", &g.bias_rps)?;
        finite("gyro.scale_rate", g.scale_rate.as_flattened())?;
        finite("gyro.scale_temp", g.scale_temp.as_flattened())?;
        finite("gyro.temp_ref_c", &[g.temp_ref_c])?;
        finite("gyro.misalignment", g.misalignment.as_flattened())?;
        finite("gyro.g_sensitivity", g.g_sensitivity.as_flattened())?;
        let a = &self.accel;
        finite("accel.bias_mps2", &a.bias_mps2)?;
        finite("accel.scale", &a.scale)?;
        finite("accel.scale_temp", a.scale_temp.as_flattened())?;
        finite("accel.temp_ref_c", &[a.temp_ref_c])?;
        finite("accel.misalignment", a.misalignment.as_flattened())?;
        // Finite is not enough: a coefficient past these is no sensor's (1e308 turns
        // every reading into infinity). A scale error of 100 % per unit of rate or
        // temperature, a bias of 10 rad/s or 100 m/s^2, a g-sensitivity of 1 rad/s
        // per m/s^2 are far beyond any MEMS part.
        let bounded = |key: &str, vals: &[f64], max: f64| {
            if vals.iter().all(|v| v.abs() <= max) {
                Ok(())
            } else {
                Err(Invalid::new(key, format!("must be within +-{max}")))
            }
        };
        bounded("gyro.bias_rps", &g.bias_rps, 10.0)?;
        bounded("gyro.scale_rate", g.scale_rate.as_flattened(), 1.0)?;
        bounded("gyro.scale_temp", g.scale_temp.as_flattened(), 1.0)?;
        bounded("gyro.temp_ref_c", &[g.temp_ref_c], 200.0)?;
        bounded("gyro.g_sensitivity", g.g_sensitivity.as_flattened(), 1.0)?;
        bounded("accel.bias_mps2", &a.bias_mps2, 100.0)?;
        bounded("accel.scale", &a.scale, 10.0)?;
        bounded("accel.scale_temp", a.scale_temp.as_flattened(), 1.0)?;
        bounded("accel.temp_ref_c", &[a.temp_ref_c], 200.0)?;
        if a.scale.iter().any(|s| *s <= -1.0) {
            return Err(Invalid::new(
                "accel.scale",
                "a scale error of -1 or less would flip the axis",
            ));
        }
        for (name, m) in [
            ("gyro.misalignment", &g.misalignment),
            ("accel.misalignment", &a.misalignment),
        ] {
            if rows(m).determinant().abs() < 1e-6 {
                return Err(Invalid::new(name, "the matrix is singular"));
            }
        }
        Ok(())
    }
}

fn rows(m: &Rows3) -> Matrix3<f64> {
    Matrix3::from_row_slice(m.as_flattened())
}

/// Runtime form of [`SensorCompensation`].
#[derive(Debug, Clone)]
pub struct Compensation {
    identity: bool,
    g_bias: Vector3<f64>,
    g_scale_rate: Matrix3<f64>,
    g_scale_temp: Matrix3<f64>,
    g_temp_ref: f64,
    g_mis: Matrix3<f64>,
    g_sens: Matrix3<f64>,
    a_bias: Vector3<f64>,
    a_scale: Vector3<f64>,
    a_scale_temp: Matrix3<f64>,
    a_temp_ref: f64,
    a_mis: Matrix3<f64>,
}

fn poly3(c: &[f64], x: f64) -> f64 {
    x * (c[0] + x * (c[1] + x * c[2]))
}

impl Compensation {
    pub fn new(cfg: &SensorCompensation) -> Self {
        Self {
            identity: *cfg == SensorCompensation::default(),
            g_bias: Vector3::from(cfg.gyro.bias_rps),
            g_scale_rate: rows(&cfg.gyro.scale_rate),
            g_scale_temp: rows(&cfg.gyro.scale_temp),
            g_temp_ref: cfg.gyro.temp_ref_c,
            g_mis: rows(&cfg.gyro.misalignment),
            g_sens: rows(&cfg.gyro.g_sensitivity),
            a_bias: Vector3::from(cfg.accel.bias_mps2),
            a_scale: Vector3::from(cfg.accel.scale),
            a_scale_temp: rows(&cfg.accel.scale_temp),
            a_temp_ref: cfg.accel.temp_ref_c,
            a_mis: rows(&cfg.accel.misalignment),
        }
    }

    /// Compensated (gyro rad/s, specific force m/s^2).
    pub fn apply(
        &self,
        gyro_rps: &Vector3<f64>,
        accel_mps2: &Vector3<f64>,
        temp_c: Option<f64>,
    ) -> (Vector3<f64>, Vector3<f64>) {
        if self.identity {
            return (*gyro_rps, *accel_mps2);
        }
        let mut f = accel_mps2 - self.a_bias;
        let dta = temp_c.map_or(0.0, |t| t - self.a_temp_ref);
        for i in 0..3 {
            let row = self.a_scale_temp.row(i);
            let sf = 1.0 + self.a_scale[i] + poly3(&[row[0], row[1], row[2]], dta);
            f[i] /= sf;
        }
        let f = self.a_mis * f;
        let mut w = gyro_rps - self.g_bias;
        let dtg = temp_c.map_or(0.0, |t| t - self.g_temp_ref);
        for i in 0..3 {
            let r = self.g_scale_rate.row(i);
            let t = self.g_scale_temp.row(i);
            let sf = 1.0 + poly3(&[r[0], r[1], r[2]], w[i]) + poly3(&[t[0], t[1], t[2]], dtg);
            // A polynomial fitted over the sensor's range stays positive there; guard
            // against a wild extrapolation flipping the sign.
            if sf > 0.1 {
                w[i] /= sf;
            }
        }
        let w = self.g_mis * w - self.g_sens * f;
        (w, f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identity_by_default() {
        let c = Compensation::new(&SensorCompensation::default());
        let w = Vector3::new(0.1, -0.2, 0.3);
        let f = Vector3::new(1.0, 2.0, 9.0);
        assert_eq!(c.apply(&w, &f, Some(40.0)), (w, f));
    }

    #[test]
    fn paper_g_sensitivity_entry() {
        let mut cfg = SensorCompensation::default();
        cfg.gyro.g_sensitivity[2][0] = 0.001;
        let c = Compensation::new(&cfg);
        let (w, _) = c.apply(
            &Vector3::new(0.0, 0.0, 0.5),
            &Vector3::new(2.0, 0.0, 9.8),
            None,
        );
        assert!((w.z - (0.5 - 2.0 * 0.001)).abs() < 1e-12);
    }

    #[test]
    fn bias_and_scale_removed() {
        let mut cfg = SensorCompensation::default();
        cfg.gyro.bias_rps = [0.01, 0.0, 0.0];
        cfg.gyro.scale_temp[0] = [0.001, 0.0, 0.0];
        cfg.accel.scale = [0.0, 0.02, 0.0];
        let c = Compensation::new(&cfg);
        let (w, f) = c.apply(
            &Vector3::new(1.02, 0.0, 0.0),
            &Vector3::new(0.0, 1.02, 0.0),
            Some(35.0),
        );
        // 10 degC above reference: scale 1.01
        assert!((w.x - 1.0).abs() < 1e-9, "{w}");
        assert!((f.y - 1.0).abs() < 1e-12);
    }

    #[test]
    fn singular_misalignment_rejected() {
        let mut cfg = SensorCompensation::default();
        cfg.accel.misalignment = [[0.0; 3]; 3];
        assert_eq!(cfg.validate().unwrap_err().key, "accel.misalignment");
    }
}
