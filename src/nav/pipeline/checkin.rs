//! Check-ins: the walker says they are at a known point (a pin on a door, a stairwell,
//! a surveyed mark). The point is a position update in the filter with the point's
//! own uncertainty; two check-ins far enough apart also measure the heading (the
//! bearing between the points against the bearing walked between them), and so does
//! the first, against the walk's start (the local frame's origin). The honest
//! uncertainty starts again from the point's.

use nalgebra::Vector2;

use super::*;

/// Two check-ins at least this far apart measure the heading, m.
const HEADING_FROM_M: f64 = 5.0;

/// A check-in: where the walker is (local frame, m) and how well the point is known
/// (its horizontal DRMS, m), at a time on the samples' clock.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct CheckIn {
    pub t_s: f64,
    pub x_m: f64,
    pub y_m: f64,
    pub sigma_m: f64,
    /// The point's floor, when it has one: the floor count is set to it (every level
    /// walked so far keeps its place relative to it).
    pub floor: Option<i32>,
}

/// What a check-in did.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct CheckedIn {
    /// How far the position moved, m.
    pub shift_m: f64,
    /// The move itself (x, y), m.
    pub shift_xy_m: [f64; 2],
    /// The heading's correction, rad, when the previous check-in was far enough away.
    pub heading_rad: Option<f64>,
}

/// The last check-in, for the heading of the next.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct LastCheckIn {
    /// Where the walk was estimated to be just before it (the dead-reckoned position).
    est: Vector2<f64>,
    /// The point itself.
    at: Vector2<f64>,
    sigma_m: f64,
}

impl LastCheckIn {
    /// The start of the walk, known to `sigma_m` (the local frame's origin).
    pub(super) fn start(p: &nalgebra::Vector3<f64>, sigma_m: f64) -> Self {
        Self {
            est: p.xy(),
            at: p.xy(),
            sigma_m: sigma_m.max(0.01),
        }
    }
}

impl Pipeline {
    /// The walker is at `c` now (before navigation has started: nothing, `None`).
    pub fn check_in(&mut self, c: &CheckIn) -> Option<CheckedIn> {
        if !(c.x_m.is_finite() && c.y_m.is_finite() && c.sigma_m.is_finite() && c.sigma_m >= 0.0) {
            return None;
        }
        let nav = self.nav.as_mut()?;
        let at = Vector2::new(c.x_m, c.y_m);
        let est = nav.sd.p_n.xy();
        let sigma = c.sigma_m.max(0.01);
        // The filter knows its sensor's noise, not what the honest uncertainty adds to
        // it (the turns, the stride's scale, the lever arms): it is told first, so the
        // point moves the position (and the heading) as far as they are really in doubt,
        // not as far as the filter alone would believe.
        let cov = &nav.kf.cov.b;
        let (pp, hv) = (cov[P][P], cov[TH][TH][(2, 2)]);
        let filter_h = pp[(0, 0)] + pp[(1, 1)] + nav.integrity_var_m2;
        let honest = nav.budget.at(&nav.sd.p_n, filter_h, pp[(2, 2)], hv);
        let point = nav.budget.config().point_sigma_m.powi(2);
        let extra_h = (honest.h_drms_m.powi(2) - point - filter_h).max(0.0) / 2.0;
        let extra_th = (honest.heading_sigma_rad.powi(2) - hv).max(0.0);
        for k in 0..2 {
            nav.kf.cov.b[P][P][(k, k)] += extra_h;
        }
        nav.kf.cov.b[TH][TH][(2, 2)] += extra_th;
        // The heading: the bearing between the two points against the bearing walked.
        let mut heading_rad = None;
        if let Some(prev) = self.last_check_in {
            let (dm, de) = (at - prev.at, est - prev.est);
            if dm.norm() >= HEADING_FROM_M && de.norm() >= HEADING_FROM_M {
                let dpsi = wrap_pi(dm.y.atan2(dm.x) - de.y.atan2(de.x));
                // The bearing walked is only as good as the track since the last
                // point: the strides' own errors are in the measurement's, with both
                // points' (a stretched track keeps its bearings; a turned one is
                // what is measured). And the bearing gives the mean heading error
                // over the way, not the one at its end: a drifting heading's differs
                // by about half its growth (bounded by half the honest heading's);
                // the gyro scale factor's, by its lever over the way's turns (see
                // `bearing_scale_lever`: nothing on a straight way, most on a way
                // out and back).
                let scale_now = nav.budget.scale_heading_var();
                let var = (prev.sigma_m.powi(2) + sigma * sigma + nav.budget.strides_var())
                    / dm.norm_squared()
                    + (honest.heading_sigma_rad.powi(2) - scale_now).max(0.0) / 4.0
                    + nav.budget.bearing_scale_var();
                if let Some(dx) = nav.kf.cov.update_scalar(TH, 2, dpsi, var) {
                    inject(nav, &dx);
                    heading_rad = Some(dx[TH].z);
                }
            }
        }
        // The position, each axis with half the point's DRMS squared.
        let r = sigma * sigma / 2.0;
        for k in 0..2 {
            let y = at[k] - nav.sd.p_n[k];
            if let Some(dx) = nav.kf.cov.update_scalar(P, k, y, r) {
                inject(nav, &dx);
            }
        }
        if let Some(f) = c.floor {
            self.floors.set_floor(f);
        }
        let shift = nav.sd.p_n.xy() - est;
        let shift_m = shift.norm();
        // What the filter does not know of starts again from here.
        nav.integrity_var_m2 = 0.0;
        let hv = nav.kf.cov.b[TH][TH][(2, 2)];
        let p = nav.sd.p_n;
        nav.budget.restart(&p, hv, heading_rad.is_some());
        // The stride under way keeps its length: its start moves with the position
        // (as a GNSS fix moves it), not to it, which would lose the stride walked so
        // far from the odometer and the step count.
        nav.last_fall_p.x += shift.x;
        nav.last_fall_p.y += shift.y;
        self.last_check_in = Some(LastCheckIn {
            est,
            at,
            sigma_m: sigma,
        });
        Some(CheckedIn {
            shift_m,
            shift_xy_m: [shift.x, shift.y],
            heading_rad,
        })
    }
}
