//! How sure the position is, honestly: the filter's own covariance plus what the filter
//! does not know of, grown stride by stride. Pure: footfalls in, a figure out.
//!
//! The error-state filter models the sensor's noise and bias walks; on a real walk the
//! error is dominated by what it does not model: the heading error's lever arm (a
//! heading error made at one stride turns every stride after it), the gyro's scale
//! factor (an error in every turn, the same sign in turns the same way), the stride
//! length's scale (ZUPT timing, sensor scale: the whole track stretched) and each
//! stride's own small error. Each term is a variance of the horizontal error vector
//! (its expected squared length, a DRMS squared):
//!
//! - filter: the position covariance's horizontal trace, as the filter has it;
//! - heading lever arm: every growth `dv` of the filter's heading variance between
//!   footfalls turns what comes after: `sum dv * |p - p_k|^2` (independent increments);
//! - gyro scale factor `s_g`: a heading error `e * theta(t)` (theta the signed angle
//!   turned): `s_g^2 * |sum theta_k * dp_k|^2`;
//! - stride length scale `s_l`: the track stretched about its start: `s_l^2 *
//!   |p - p0|^2`;
//! - each stride's own error, `s_s` of its length `l_k`: `sum (s_s * l_k)^2`;
//! - where on the boot the position is (`point_sigma_m`): the same at every moment.
//!
//! With an origin (typed or fitted from GNSS) its own position and heading errors add:
//! `o_p^2 + o_h^2 * |p - p0|^2` ([`Uncertainty::with_origin`]). A 2-D error with equal
//! axes lies within `1.7308 * DRMS` 95 % of the time and within `1.5174 * DRMS` 90 %.

use nalgebra::{Vector2, Vector3};
use serde::{Deserialize, Serialize};

use super::validate::{Invalid, check_range};

/// The 95 % circle of a circular 2-D Gaussian error, in DRMS: sqrt(-ln 0.05).
pub const CE95_PER_DRMS: f64 = 1.730_818;
/// The 90 % circle, in DRMS: sqrt(-ln 0.10).
pub const CE90_PER_DRMS: f64 = 1.517_427;
/// A 1-D Gaussian's 95 % interval, in sigma.
pub const LE95_PER_SIGMA: f64 = 1.959_964;

/// `[nav.uncertainty]`: the errors the filter does not model, 1 sigma. Defaults are
/// the sensor's and the gait's, not any walk's: a MEMS gyro's scale factor is known to
/// about 0.5 % uncalibrated; a foot-mounted INS's odometry error is mostly systematic
/// (the same stance detector, gait and sensor scale in every stride: Ojeda and
/// Borenstein report under 2 % for a walk, and a faster gait's shorter stance makes it
/// larger), 2 % as one figure for every gait; a stride's own, independent error is a
/// couple of centimetres (1.5 % of it: the residual velocity of a ZUPT over a swing).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct UncertaintyConfig {
    /// The gyro's scale factor error (the heading error per radian turned, the same in
    /// every turn), fraction.
    pub gyro_scale_sigma: f64,
    /// Each turn's own heading error (the turn's dynamics: the boot's rotation about
    /// other axes, misalignment, g-sensitivity), per radian of that turn, fraction.
    pub turn_sigma: f64,
    /// The stride length's scale error (the track stretched), fraction.
    pub stride_scale_sigma: f64,
    /// Each stride's own horizontal error, per metre of the stride (a long, quick stride
    /// has a short stance to take its velocity error out), fraction.
    pub stride_sigma: f64,
    /// A typed origin's position error (a pin on a map, a door), m (DRMS).
    pub typed_origin_sigma_m: f64,
    /// A typed origin's heading error (a compass, a wall's direction), deg.
    pub typed_origin_heading_sigma_deg: f64,
    /// Where on the boot the position is, m (DRMS): the track is the sensor's, and the
    /// boot's point on the floor (heel, toe, the sole's middle) is centimetres from it;
    /// a foot at rest is still only to about a centimetre (heel-toe roll). Its own
    /// error, the same at every moment, not grown: never zero, not even at the start.
    pub point_sigma_m: f64,
}

impl Default for UncertaintyConfig {
    fn default() -> Self {
        Self {
            gyro_scale_sigma: 0.005,
            turn_sigma: 0.01,
            stride_scale_sigma: 0.02,
            stride_sigma: 0.015,
            typed_origin_sigma_m: 3.0,
            typed_origin_heading_sigma_deg: 5.0,
            point_sigma_m: 0.02,
        }
    }
}

impl UncertaintyConfig {
    /// How well a typed origin is known: its position (m, DRMS) and heading (rad).
    pub fn typed_origin_error(&self) -> (f64, f64) {
        (
            self.typed_origin_sigma_m,
            self.typed_origin_heading_sigma_deg.to_radians(),
        )
    }

    pub fn validate(&self) -> Result<(), Invalid> {
        let c = |e: Invalid| e;
        check_range("gyro_scale_sigma", self.gyro_scale_sigma, 0.0..=0.2).map_err(c)?;
        check_range("turn_sigma", self.turn_sigma, 0.0..=0.5).map_err(c)?;
        check_range("stride_scale_sigma", self.stride_scale_sigma, 0.0..=0.5).map_err(c)?;
        check_range("stride_sigma", self.stride_sigma, 0.0..=0.5).map_err(c)?;
        check_range(
            "typed_origin_sigma_m",
            self.typed_origin_sigma_m,
            0.0..=1000.0,
        )
        .map_err(c)?;
        check_range(
            "typed_origin_heading_sigma_deg",
            self.typed_origin_heading_sigma_deg,
            0.0..=180.0,
        )
        .map_err(c)?;
        check_range("point_sigma_m", self.point_sigma_m, 0.0..=1.0).map_err(c)
    }

    /// The uncertainty at the start (the local frame's origin): the point's own.
    pub fn at_start(&self) -> Uncertainty {
        Uncertainty {
            h_drms_m: self.point_sigma_m,
            ..Uncertainty::default()
        }
    }
}

/// The honest uncertainty of a position.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Uncertainty {
    /// Horizontal, DRMS (the root of the expected squared error), m.
    pub h_drms_m: f64,
    /// Vertical, 1 sigma, m.
    pub v_sigma_m: f64,
    /// Heading, 1 sigma, rad.
    pub heading_sigma_rad: f64,
    /// Horizontal distance from the start, m (the lever arm of an origin's heading).
    pub from_start_m: f64,
}

impl Uncertainty {
    /// The radius the horizontal error stays within 95 % of the time, m.
    pub fn ce95_m(&self) -> f64 {
        CE95_PER_DRMS * self.h_drms_m
    }

    /// The 90 % radius (what ATAK reads as `ce`), m.
    pub fn ce90_m(&self) -> f64 {
        CE90_PER_DRMS * self.h_drms_m
    }

    /// The vertical 95 % interval's half width, m.
    pub fn le95_m(&self) -> f64 {
        LE95_PER_SIGMA * self.v_sigma_m
    }

    /// On the earth through an origin known to `sigma_m` (DRMS) and its heading to
    /// `heading_sigma_rad`.
    pub fn with_origin(&self, sigma_m: f64, heading_sigma_rad: f64) -> Uncertainty {
        let arm = heading_sigma_rad * self.from_start_m;
        Uncertainty {
            h_drms_m: (self.h_drms_m.powi(2) + sigma_m * sigma_m + arm * arm).sqrt(),
            heading_sigma_rad: self.heading_sigma_rad.hypot(heading_sigma_rad),
            ..*self
        }
    }
}

/// The uncertainty on the earth: through a typed origin known to `typed` (m, rad), else
/// through the walk's own GNSS fit, else (local frame) as it is.
pub fn on_earth(
    local: &Uncertainty,
    typed: Option<(f64, f64)>,
    georef: Option<&super::Georef>,
) -> Uncertainty {
    match (typed, georef) {
        (Some((m, rad)), _) => local.with_origin(m, rad),
        (None, Some(g)) => local.with_origin(g.position_sigma_m, g.heading_sigma_deg.to_radians()),
        (None, None) => *local,
    }
}

/// How far a position can be trusted, at a glance: its 95 % radius against the 3 m
/// (95 %) that NIST's requirement for responder tracking asks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Confidence {
    /// Within 3 m (95 %): the room.
    High,
    /// Within 10 m: the part of the building.
    Medium,
    /// Within 30 m: the building.
    Low,
    /// Past 30 m: a check-in or GNSS is needed.
    Lost,
}

impl Confidence {
    pub fn of(ce95_m: f64) -> Self {
        match ce95_m {
            r if r <= 3.0 => Confidence::High,
            r if r <= 10.0 => Confidence::Medium,
            r if r <= 30.0 => Confidence::Low,
            _ => Confidence::Lost,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Confidence::High => "HIGH",
            Confidence::Medium => "MEDIUM",
            Confidence::Low => "LOW",
            Confidence::Lost => "LOST",
        }
    }
}

/// The accumulators, stride by stride (see the module).
#[derive(Debug, Clone, Default)]
pub struct ErrorBudget {
    cfg: UncertaintyConfig,
    p0: Option<Vector2<f64>>,
    last_p: Vector2<f64>,
    last_yaw: Option<f64>,
    /// Signed angle turned since the start, rad.
    theta: f64,
    last_heading_var: f64,
    /// sum dv, sum dv * p_k, sum dv * |p_k|^2.
    a: f64,
    b: Vector2<f64>,
    c: f64,
    /// sum theta_k * dp_k.
    s: Vector2<f64>,
    strides: u64,
    climbed_m: f64,
    /// The turns' own heading variance, summed, rad^2.
    turn_var: f64,
    /// The strides' own errors, summed, m^2.
    own_var: f64,
}

impl ErrorBudget {
    pub fn new(cfg: UncertaintyConfig) -> Self {
        Self {
            cfg,
            ..Self::default()
        }
    }

    /// Navigation starts at `p` (the start of the lever arms).
    pub fn start(&mut self, p: &Vector3<f64>, heading_var: f64) {
        self.p0 = Some(p.xy());
        self.last_p = p.xy();
        self.last_heading_var = heading_var;
    }

    /// A check-in at `p` (the filter has the point's own uncertainty now): the lever
    /// arms, the stretch and the strides' own errors start again from it; the turns'
    /// heading errors are the filter's to keep from now on.
    ///
    /// The heading error the filter does not know of (the turns') stays, and turns the
    /// strides from the point on, unless the check-in measured the heading
    /// (`heading_measured`: the filter has it then).
    pub fn restart(&mut self, p: &Vector3<f64>, heading_var: f64, heading_measured: bool) {
        let carried = if heading_measured {
            (0.0, 0.0)
        } else {
            (self.theta, self.turn_var)
        };
        let h = (self.cfg.gyro_scale_sigma * carried.0).powi(2) + carried.1;
        *self = Self {
            cfg: self.cfg,
            last_yaw: self.last_yaw,
            climbed_m: self.climbed_m,
            theta: carried.0,
            turn_var: carried.1,
            ..Self::default()
        };
        self.start(p, heading_var);
        let q = p.xy();
        self.a = h;
        self.b = q * h;
        self.c = h * q.norm_squared();
    }

    /// A footfall at `p`, the foot's yaw `yaw`, the filter's heading variance then.
    pub fn on_footfall(&mut self, p: &Vector3<f64>, dz_m: f64, yaw: f64, heading_var: f64) {
        if self.p0.is_none() {
            self.start(p, heading_var);
        }
        let q = p.xy();
        let turn = self.last_yaw.map_or(0.0, |y| wrap(yaw - y));
        self.last_yaw = Some(yaw);
        // The heading error made over this stride (the filter's growth, and this
        // turn's own) turns what comes after it.
        let dv =
            (heading_var - self.last_heading_var).max(0.0) + (self.cfg.turn_sigma * turn).powi(2);
        self.last_heading_var = heading_var;
        self.turn_var += (self.cfg.turn_sigma * turn).powi(2);
        let from = self.last_p;
        self.a += dv;
        self.b += from * dv;
        self.c += dv * from.norm_squared();
        let mid_theta = self.theta + 0.5 * turn;
        self.theta += turn;
        self.s += (q - from) * mid_theta;
        self.strides += 1;
        self.own_var += (self.cfg.stride_sigma * (q - from).norm()).powi(2);
        self.climbed_m += dz_m.abs();
        self.last_p = q;
    }

    /// The uncertainty at `p` given the filter's horizontal variance (trace), its
    /// vertical variance and its heading variance now.
    pub fn at(
        &self,
        p: &Vector3<f64>,
        filter_h_var: f64,
        filter_v_var: f64,
        heading_var: f64,
    ) -> Uncertainty {
        let q = p.xy();
        let p0 = self.p0.unwrap_or(q);
        let cfg = &self.cfg;
        let lever = (self.a * q.norm_squared() - 2.0 * q.dot(&self.b) + self.c).max(0.0);
        let scale = (cfg.gyro_scale_sigma * self.s.norm()).powi(2);
        let r = (q - p0).norm();
        let stretch = (cfg.stride_scale_sigma * r).powi(2);
        let own = self.own_var;
        let point = cfg.point_sigma_m.powi(2);
        let h = filter_h_var.max(0.0) + lever + scale + stretch + own + point;
        let v = filter_v_var.max(0.0) + (cfg.stride_scale_sigma * self.climbed_m).powi(2);
        let heading =
            heading_var.max(0.0) + (cfg.gyro_scale_sigma * self.theta).powi(2) + self.turn_var;
        Uncertainty {
            h_drms_m: h.sqrt(),
            v_sigma_m: v.sqrt(),
            heading_sigma_rad: heading.sqrt(),
            from_start_m: r,
        }
    }

    /// A bearing measured between the start (or the last check-in) and here, against
    /// the bearing walked, has the heading error now plus, for a gyro scale factor
    /// error `e`, `e * f` with `f` this (rad per unit of `e`; `None` before a stride):
    /// a heading error `e * theta_k` on each stride `dp_k` moves the end by `e * R90 *
    /// sum theta_k dp_k`, whose part across the way `D` walked, over `|D|`, is `e * (D^
    /// . s / |D|)`, while the error now is `e * theta`. On a straight way `f` is 0; on
    /// an out-and-back it is several radians: the bearing then says little of the
    /// heading now.
    pub fn bearing_scale_lever(&self) -> Option<f64> {
        let d = self.last_p - self.p0?;
        let n = d.norm();
        (n > 0.0).then(|| d.dot(&self.s) / (n * n) - self.theta)
    }

    /// The gyro scale factor's variance in such a bearing, rad^2: `(s_g * f)^2`; before
    /// a stride, a quarter of its share of the heading's.
    pub fn bearing_scale_var(&self) -> f64 {
        self.bearing_scale_lever()
            .map_or(self.scale_heading_var() / 4.0, |f| {
                (self.cfg.gyro_scale_sigma * f).powi(2)
            })
    }

    /// The gyro scale factor's share of the honest heading variance now, rad^2.
    pub fn scale_heading_var(&self) -> f64 {
        (self.cfg.gyro_scale_sigma * self.theta).powi(2)
    }

    /// The strides' own errors since the start (or the last check-in), summed, m^2.
    pub fn strides_var(&self) -> f64 {
        self.own_var
    }

    pub fn config(&self) -> &UncertaintyConfig {
        &self.cfg
    }
}

/// An angle into -pi..pi.
fn wrap(a: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    let x = a.rem_euclid(tau);
    if x > std::f64::consts::PI { x - tau } else { x }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn walk(budget: &mut ErrorBudget, pts: &[(f64, f64, f64)], var_per_stride: f64) {
        let mut var = 0.0;
        for &(x, y, yaw) in pts {
            var += var_per_stride;
            budget.on_footfall(&Vector3::new(x, y, 0.0), 0.0, yaw, var);
        }
    }

    #[test]
    fn a_straight_walk_grows_with_the_lever_arm_and_the_stretch() {
        let cfg = UncertaintyConfig {
            stride_scale_sigma: 0.01,
            stride_sigma: 0.03,
            point_sigma_m: 0.02,
            ..UncertaintyConfig::default()
        };
        let mut b = ErrorBudget::new(cfg);
        b.start(&Vector3::zeros(), 0.0);
        let pts: Vec<_> = (1..=100).map(|k| (k as f64, 0.0, 0.0)).collect();
        let dv = 1e-6;
        walk(&mut b, &pts, dv);
        let u = b.at(&Vector3::new(100.0, 0.0, 0.0), 0.0, 0.0, 100.0 * dv);
        // Lever arm: sum dv (100 - (k-1))^2 over k; the stretch 1 m; 100 strides' own;
        // the point's.
        let lever: f64 = (1..=100).map(|k| dv * (101.0 - k as f64).powi(2)).sum();
        let want = lever + 1.0 + 100.0 * 0.03f64.powi(2) + 0.02f64.powi(2);
        assert!(
            (u.h_drms_m - want.sqrt()).abs() < 1e-9,
            "{u:?} {}",
            want.sqrt()
        );
        assert_eq!(u.from_start_m, 100.0);
        // No turn: no scale-factor term, and the heading is the filter's.
        assert!((u.heading_sigma_rad - (100.0 * dv).sqrt()).abs() < 1e-12);
        // An origin adds its own error and its heading's lever arm.
        let o = u.with_origin(3.0, 0.1);
        let want_o = (want + 9.0 + 100.0).sqrt();
        assert!((o.h_drms_m - want_o).abs() < 1e-9);
        assert!((o.ce95_m() / o.h_drms_m - 1.7308).abs() < 1e-3);
    }

    #[test]
    fn turns_the_same_way_add_up_and_a_return_does_not_cancel_the_stretch() {
        let cfg = UncertaintyConfig {
            stride_sigma: 0.0,
            stride_scale_sigma: 0.0,
            turn_sigma: 0.0,
            ..UncertaintyConfig::default()
        };
        // A 10 m square, walked anticlockwise: four left turns.
        let mut pts = Vec::new();
        let legs = [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)];
        let (mut x, mut y) = (0.0, 0.0);
        for (k, (dx, dy)) in legs.iter().enumerate() {
            for _ in 0..10 {
                x += dx;
                y += dy;
                pts.push((x, y, k as f64 * std::f64::consts::FRAC_PI_2));
            }
        }
        let mut b = ErrorBudget::new(cfg);
        b.start(&Vector3::zeros(), 0.0);
        walk(&mut b, &pts, 0.0);
        let u = b.at(&Vector3::new(x, y, 0.0), 0.0, 0.0, 0.0);
        // The scale factor's heading error, 0.5 % of 270 deg, turned the later legs.
        assert!(u.h_drms_m > 0.1 && u.h_drms_m < 1.0, "{u:?}");
        assert!((u.heading_sigma_rad - 0.005 * 1.5 * std::f64::consts::PI).abs() < 1e-9);
        // Each turn's own error (independent) adds to the heading, and through the
        // lever arm of what follows it.
        let mut own = ErrorBudget::new(UncertaintyConfig {
            turn_sigma: 0.01,
            ..cfg
        });
        own.start(&Vector3::zeros(), 0.0);
        walk(&mut own, &pts, 0.0);
        let v = own.at(&Vector3::new(x, y, 0.0), 0.0, 0.0, 0.0);
        let turns = 3.0 * (0.01 * std::f64::consts::FRAC_PI_2).powi(2);
        assert!((v.heading_sigma_rad.powi(2) - u.heading_sigma_rad.powi(2) - turns).abs() < 1e-12);
        assert!(v.h_drms_m > u.h_drms_m);
        // A confidence level reads at a glance.
        assert_eq!(Confidence::of(2.0).name(), "HIGH");
        assert_eq!(Confidence::of(45.0), Confidence::Lost);
    }
}
