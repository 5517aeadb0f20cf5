//! Heading aids (off by default).
//!
//! Heuristic drift elimination (HDE, after Borenstein and Ojeda): inside buildings most
//! walking follows a few dominant directions, corridors parallel or at right angles.
//! While the walker goes straight near one of them, the heading error is measured as
//! the difference and fed to the filter as a scalar update of the yaw error, with a
//! noise that grows with the angular distance. No update while turning, on stairs or
//! slopes, or when the heading is far from every dominant direction (the false-match
//! guard). As in Borenstein's HDE, it is the heading itself that is compared: the foot's
//! yaw at rest, once per stride. (The strides' displacement directions scatter more:
//! walkers weave from foot to foot by a few degrees; on the shared recordings the yaw
//! gave 0.07 and 0.25-0.28 % where the displacement gave 0.18 and 0.32 %.) The foot's
//! toe-out is a constant offset, which the learned grid absorbs.
//!
//! Magnetometer heading: the field's horizontal direction in the navigation frame,
//! against the one learned at the start, used only while the field's magnitude and dip
//! stay near their values at the start (indoor steel disturbs both).

use super::validate::{Invalid, check_count, check_range};
use nalgebra::{Rotation3, Vector3};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum HeadingMode {
    Off,
    /// HDE: the building's dominant directions.
    Building,
}

/// `[nav.heading]` in the config file.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct HeadingConfig {
    pub mode: HeadingMode,
    /// Spacing of the dominant directions, deg (90, or 45 for buildings with diagonal
    /// corridors).
    pub dominant_step_deg: f64,
    /// One dominant direction in the navigation frame, deg; absent (the default):
    /// learned from the first straight stretch of the walk.
    pub reference_deg: Option<f64>,
    /// Straight walking: this many strides ...
    pub straight_strides: usize,
    /// ... each within this of their mean direction, deg.
    pub straight_tol_deg: f64,
    /// Stairs and slopes: no update when the strides climb more than this per metre.
    pub max_grade: f64,
    /// The false-match guard: no update farther than this from a dominant direction, deg.
    pub match_tol_deg: f64,
    /// Update noise: sigma = base + growth x the angular distance (deg, deg/deg).
    pub sigma_base_deg: f64,
    pub sigma_growth: f64,
    /// Only while the filter's own heading 1-sigma is above this, deg: walkers keep to a
    /// corridor's axis only to a degree or two, and that error is the same for every
    /// stretch of one corridor, so an aid that knows less than the filter would only
    /// add it.
    pub min_heading_sigma_deg: f64,
    /// Magnetometer heading updates (where the IMU has a magnetometer).
    pub magnetometer: bool,
    /// Field magnitude accepted within this fraction of the start's, and dip within
    /// this many degrees.
    pub mag_magnitude_tol: f64,
    pub mag_dip_tol_deg: f64,
    pub mag_sigma_deg: f64,
}

impl Default for HeadingConfig {
    fn default() -> Self {
        Self {
            mode: HeadingMode::Off,
            dominant_step_deg: 90.0,
            reference_deg: None,
            straight_strides: 4,
            straight_tol_deg: 6.0,
            max_grade: 0.08,
            match_tol_deg: 10.0,
            sigma_base_deg: 1.5,
            sigma_growth: 0.3,
            min_heading_sigma_deg: 0.5,
            magnetometer: false,
            mag_magnitude_tol: 0.05,
            mag_dip_tol_deg: 3.0,
            mag_sigma_deg: 4.0,
        }
    }
}

impl HeadingConfig {
    /// Checks every key (names relative to the section: `dominant_step_deg`).
    pub fn validate(&self) -> Result<(), Invalid> {
        for (k, v, range) in [
            ("dominant_step_deg", self.dominant_step_deg, 1.0..=180.0),
            ("straight_tol_deg", self.straight_tol_deg, 1e-3..=90.0),
            ("max_grade", self.max_grade, 1e-3..=100.0),
            ("match_tol_deg", self.match_tol_deg, 1e-3..=90.0),
            ("sigma_base_deg", self.sigma_base_deg, 1e-3..=180.0),
            (
                "min_heading_sigma_deg",
                self.min_heading_sigma_deg,
                0.0..=180.0,
            ),
            ("mag_magnitude_tol", self.mag_magnitude_tol, 1e-3..=100.0),
            ("mag_dip_tol_deg", self.mag_dip_tol_deg, 1e-3..=180.0),
            ("mag_sigma_deg", self.mag_sigma_deg, 1e-3..=180.0),
            ("sigma_growth", self.sigma_growth, 0.0..=1e3),
        ] {
            check_range(k, v, range)?;
        }
        if (360.0 / self.dominant_step_deg).fract().abs() >= 1e-9 {
            return Err(Invalid::new(
                "dominant_step_deg",
                format!(
                    "must divide 360 (e.g. 90 or 45), got {}",
                    self.dominant_step_deg
                ),
            ));
        }
        check_count("straight_strides", self.straight_strides, 2..=1000)?;
        if let Some(r) = self.reference_deg {
            check_range("reference_deg", r, -360.0..=360.0)?;
        }
        if self.match_tol_deg >= self.dominant_step_deg / 2.0 {
            return Err(Invalid::new(
                "match_tol_deg",
                "must be under half the dominant step (or every heading matches)",
            ));
        }
        Ok(())
    }
}

fn wrap(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let w = a.rem_euclid(t);
    if w > std::f64::consts::PI { w - t } else { w }
}

pub use super::types::HeadingAidStatus;

/// A heading measurement for the filter: the yaw error and its variance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct YawMeasurement {
    pub y_rad: f64,
    pub var_rad2: f64,
}

#[derive(Debug, Clone)]
pub struct HeadingAids {
    cfg: HeadingConfig,
    strides: Vec<Vector3<f64>>,
    reference: Option<f64>,
    /// Learned grid: the sum of the straight stretches' directions times the grid's
    /// symmetry (360 / step), weighted by their lengths.
    grid_sum: nalgebra::Vector2<f64>,
    fixed_reference: bool,
    mag_ref: Option<(f64, f64, f64)>,
    status: HeadingAidStatus,
}

impl HeadingAids {
    pub fn new(cfg: &HeadingConfig) -> Self {
        let reference = cfg.reference_deg.map(f64::to_radians);
        Self {
            cfg: cfg.clone(),
            strides: Vec::new(),
            reference,
            grid_sum: nalgebra::Vector2::zeros(),
            fixed_reference: reference.is_some(),
            mag_ref: None,
            status: HeadingAidStatus {
                hde_on: cfg.mode == HeadingMode::Building,
                hde_last_t_s: None,
                hde_reference_deg: reference.map(f64::to_degrees),
                mag_on: cfg.magnetometer,
                ..HeadingAidStatus::default()
            },
        }
    }

    pub fn status(&self) -> HeadingAidStatus {
        self.status
    }

    /// A stride ended (its displacement in the navigation frame, and the foot's yaw at
    /// rest): an HDE measurement when the last `straight_strides` strides were
    /// straight, level and near a dominant direction, and the filter's heading is
    /// uncertain enough to gain from it. (One measurement per corridor pass, on the
    /// grounds that the walker's deviation from the axis is shared along it, measured
    /// worse on both the simulated and the real walks: the windows are kept.)
    pub fn on_stride(
        &mut self,
        stride_n: &Vector3<f64>,
        foot_yaw_rad: f64,
        t_s: f64,
        heading_sigma_rad: f64,
    ) -> Option<YawMeasurement> {
        if self.cfg.mode != HeadingMode::Building {
            return None;
        }
        let len = stride_n.xy().norm();
        if len < 0.3 || stride_n.z.abs() > self.cfg.max_grade * len {
            // Shuffling, a turn on the spot, stairs or a slope: start over.
            self.strides.clear();
            return None;
        }
        // The heading, weighted by the stride's length.
        self.strides.push(Vector3::new(
            len * foot_yaw_rad.cos(),
            len * foot_yaw_rad.sin(),
            0.0,
        ));
        let n = self.cfg.straight_strides;
        if self.strides.len() > n {
            self.strides.remove(0);
        }
        if self.strides.len() < n {
            return None;
        }
        let sum: Vector3<f64> = self.strides.iter().sum();
        let dir = sum.y.atan2(sum.x);
        let tol = self.cfg.straight_tol_deg.to_radians();
        if !self
            .strides
            .iter()
            .all(|s| wrap(s.y.atan2(s.x) - dir).abs() <= tol)
        {
            return None;
        }
        self.strides.clear();
        let step = self.cfg.dominant_step_deg.to_radians();
        let sym = std::f64::consts::TAU / step;
        let weight = sum.xy().norm();
        let Some(mut reference) = self.reference else {
            // The first straight stretch defines the building's grid.
            self.reference = Some(dir);
            self.grid_sum = nalgebra::Vector2::new((sym * dir).cos(), (sym * dir).sin()) * weight;
            self.status.hde_reference_deg = Some(dir.to_degrees());
            return None;
        };
        // A learned grid is refined by every stretch that matches it: the mean of the
        // corridors walked (mod the step), not just the first one.
        let k0 = (wrap(dir - reference) / step).round();
        let e0 = wrap(reference + k0 * step - dir);
        if !self.fixed_reference && e0.abs() <= self.cfg.match_tol_deg.to_radians() {
            self.grid_sum += nalgebra::Vector2::new((sym * dir).cos(), (sym * dir).sin()) * weight;
            let mean = self.grid_sum.y.atan2(self.grid_sum.x) / sym;
            // Keep the reference near the old one (the same family of grid lines).
            let kk = (wrap(reference - mean) / step).round();
            reference = mean + kk * step;
            self.reference = Some(reference);
            self.status.hde_reference_deg = Some(reference.to_degrees());
        }
        let k = (wrap(dir - reference) / step).round();
        let e = wrap(reference + k * step - dir);
        if e.abs() > self.cfg.match_tol_deg.to_radians()
            || heading_sigma_rad < self.cfg.min_heading_sigma_deg.to_radians()
        {
            return None;
        }
        let sigma =
            (self.cfg.sigma_base_deg + self.cfg.sigma_growth * e.abs().to_degrees()).to_radians();
        self.status.hde_updates += 1;
        self.status.hde_last_t_s = Some(t_s);
        Some(YawMeasurement {
            y_rad: e,
            var_rad2: sigma * sigma,
        })
    }

    /// Learns the field at the start (the mean reading while aligning, body frame, and
    /// the attitude then).
    pub fn learn_field(&mut self, mag_b: &Vector3<f64>, c_nb: &Rotation3<f64>) {
        let b_n = c_nb * mag_b;
        let h = b_n.xy().norm();
        if b_n.norm() > 1.0 {
            self.mag_ref = Some((b_n.norm(), (-b_n.z).atan2(h), b_n.y.atan2(b_n.x)));
        }
    }

    /// A magnetometer reading at rest: a yaw measurement, or a rejection when the field
    /// is disturbed.
    pub fn on_field(
        &mut self,
        mag_b: &Vector3<f64>,
        c_nb: &Rotation3<f64>,
    ) -> Option<YawMeasurement> {
        if !self.cfg.magnetometer {
            return None;
        }
        let Some((m0, dip0, dir0)) = self.mag_ref else {
            self.status.mag_no_reference += 1;
            return None;
        };
        let b_n = c_nb * mag_b;
        let m = b_n.norm();
        let dip = (-b_n.z).atan2(b_n.xy().norm());
        let bad_magnitude = (m / m0 - 1.0).abs() > self.cfg.mag_magnitude_tol;
        if bad_magnitude || (dip - dip0).abs() > self.cfg.mag_dip_tol_deg.to_radians() {
            self.status.mag_rejected += 1;
            if bad_magnitude {
                self.status.mag_rejected_magnitude += 1;
            } else {
                self.status.mag_rejected_dip += 1;
            }
            return None;
        }
        self.status.mag_updates += 1;
        let sigma = self.cfg.mag_sigma_deg.to_radians();
        Some(YawMeasurement {
            y_rad: wrap(dir0 - b_n.y.atan2(b_n.x)),
            var_rad2: sigma * sigma,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn building() -> HeadingAids {
        HeadingAids::new(&HeadingConfig {
            mode: HeadingMode::Building,
            ..HeadingConfig::default()
        })
    }

    fn stride(deg: f64) -> Vector3<f64> {
        let a = deg.to_radians();
        Vector3::new(1.4 * a.cos(), 1.4 * a.sin(), 0.0)
    }

    #[test]
    fn learns_the_grid_then_pulls_towards_it() {
        let mut h = building();
        for _ in 0..4 {
            assert!(
                h.on_stride(&stride(10.0), f64::to_radians(10.0), 0.0, 0.1)
                    .is_none()
            );
        }
        assert!((h.status().hde_reference_deg.unwrap() - 10.0).abs() < 1e-9);
        // Walking at 103 degrees: the grid learns from it too (to 11.5), and the
        // heading is pulled towards the corridor at 101.5.
        let mut got = None;
        for _ in 0..4 {
            got = h
                .on_stride(&stride(103.0), f64::to_radians(103.0), 5.0, 0.1)
                .or(got);
        }
        let m = got.unwrap();
        assert!(
            (m.y_rad.to_degrees() + 1.5).abs() < 1e-9,
            "{}",
            m.y_rad.to_degrees()
        );
        assert_eq!(h.status().hde_updates, 1);
        // With the grid given, 3 degrees off the corridor at 100, and no update while
        // the filter already knows its heading better than the aid.
        let mut h = HeadingAids::new(&HeadingConfig {
            mode: HeadingMode::Building,
            reference_deg: Some(10.0),
            ..HeadingConfig::default()
        });
        let mut got = None;
        for _ in 0..4 {
            got = h
                .on_stride(&stride(103.0), f64::to_radians(103.0), 5.0, 0.1)
                .or(got);
        }
        assert!((got.unwrap().y_rad.to_degrees() + 3.0).abs() < 1e-9);
        for _ in 0..4 {
            assert!(
                h.on_stride(&stride(103.0), f64::to_radians(103.0), 6.0, 0.001)
                    .is_none()
            );
        }
    }

    #[test]
    fn no_update_when_turning_on_stairs_or_far_from_the_grid() {
        let mut h = building();
        for _ in 0..4 {
            h.on_stride(&stride(0.0), f64::to_radians(0.0), 0.0, 0.1);
        }
        // 45 degrees off every corridor: the guard.
        for _ in 0..8 {
            assert!(
                h.on_stride(&stride(45.0), f64::to_radians(45.0), 1.0, 0.1)
                    .is_none()
            );
        }
        // Turning: directions spread over 40 degrees.
        for d in [80.0, 90.0, 100.0, 110.0, 120.0] {
            assert!(
                h.on_stride(&stride(d), f64::to_radians(d), 2.0, 0.1)
                    .is_none()
            );
        }
        // Stairs: 0.34 m up per 0.56 m stride.
        for _ in 0..8 {
            assert!(
                h.on_stride(&Vector3::new(0.56, 0.0, 0.34), 0.0, 3.0, 0.1)
                    .is_none()
            );
        }
        assert_eq!(h.status().hde_updates, 0);
    }
}
