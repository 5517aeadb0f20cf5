//! GNSS fixes in the pipeline: judged, fitted into the geo-reference, then fused as
//! loosely coupled position updates of the error-state filter.

use nalgebra::Matrix2;

use super::*;
use crate::nav::gnss::{Georeferencer, GnssFix, GnssStatus, Offered, Unfit};

/// Fixes waiting for the samples of their time (the detectors' delay); more than this
/// and the oldest are stale.
const MAX_PENDING: usize = 64;
/// A regained fix more than this far from the dead-reckoned position (beyond this share
/// of the distance walked since a fix was last used) is not a correction a walk could
/// need, m: dead reckoning drifts with the distance it is left alone, so a receiver
/// that jumps 44 m while its fixes were being used a few metres back is an outlier.
/// The share is generous (pdr's loops return within 1 % of their length): a walk whose
/// heading went badly wrong indoors is still corrected when it comes out.
const REGAIN_BASE_M: f64 = 10.0;
const REGAIN_SHARE: f64 = 0.2;
/// Height variance of a fix without a height: none, in effect, m^2.
const NO_HEIGHT_VAR_M2: f64 = 1e8;

#[derive(Debug, Clone, Default)]
pub(super) struct GnssState {
    pub(super) pending: VecDeque<GnssFix>,
    fit: Georeferencer,
    pub(super) status: GnssStatus,
    last_good_utc: Option<f64>,
    /// Innovations of the gate refusals in a row, m.
    regain: Vec<Vector3<f64>>,
    /// The distance walked when a fix was last used (or placed the walk), m.
    distance_at_used_m: f64,
}

impl Pipeline {
    /// One GNSS fix, stamped on the IMU's clock. It is used when navigation reaches its
    /// time (samples wait in the detectors' delay line a little), so a fix may be pushed
    /// as soon as it arrives.
    pub fn push_fix(&mut self, fix: GnssFix) {
        self.gnss.status.received += 1;
        if self.gnss.pending.len() >= MAX_PENDING {
            self.gnss.pending.pop_front();
            self.gnss.status.refused.stale += 1;
        }
        self.gnss.pending.push_back(fix);
    }

    /// What GNSS is doing.
    pub fn gnss_status(&self) -> GnssStatus {
        self.gnss.status
    }

    /// Applies the fixes whose time has come (all of them at the end of the input).
    pub(super) fn apply_fixes(&mut self, all: bool, ev: &mut Vec<NavEvent>) {
        while let Some(f) = self.gnss.pending.front().copied() {
            if !all && f.t_s > self.t_s {
                break;
            }
            self.gnss.pending.pop_front();
            self.apply_fix(&f, ev);
        }
    }

    fn apply_fix(&mut self, fix: &GnssFix, ev: &mut Vec<NavEvent>) {
        let cfg = self.cfg.gnss.clone();
        let st = &mut self.gnss.status;
        st.last = Some(*fix);
        let r = &mut st.refused;
        let on_earth = fix.lat_deg.is_finite()
            && fix.lon_deg.is_finite()
            && fix.lat_deg.abs() <= 90.0
            && fix.lon_deg.abs() <= 180.0
            && fix.height_m.is_none_or(|h| h.is_finite() && h.abs() < 1e5);
        if !cfg.enabled {
            r.disabled += 1;
            return;
        }
        if !on_earth || !fix.t_s.is_finite() {
            r.unusable += 1;
            return;
        }
        let sigma = match fix.fitness(&cfg) {
            Ok(s) => s,
            Err(why) => {
                match why {
                    Unfit::NotThreeD => r.not_3d += 1,
                    Unfit::FewSats => r.few_sats += 1,
                    Unfit::Inaccurate => r.inaccurate += 1,
                }
                return;
            }
        };
        let late = self.t_s - fix.t_s > cfg.max_age_s;
        let backwards =
            matches!((fix.utc_s, self.gnss.last_good_utc), (Some(u), Some(l)) if u <= l);
        if late || backwards {
            r.stale += 1;
            return;
        }
        let Some(nav) = self.nav.as_mut() else {
            r.unusable += 1;
            return;
        };
        if let Some(u) = fix.utc_s {
            self.gnss.last_good_utc = Some(u);
        }
        st.good += 1;
        let Some(geo) = st.georef else {
            let before = self.gnss.fit.outliers;
            let offered = self.gnss.fit.offer(fix, &nav.sd.p_n, sigma, &cfg);
            st.refused.gate += self.gnss.fit.outliers - before;
            if let Offered::Fitted(g) = offered {
                st.georef = Some(g);
                // The position on the earth is the fixes' from now on.
                st.last_used_t_s = Some(fix.t_s);
                self.gnss.distance_at_used_m = nav.distance_m;
                // The filter's heading and position are now relative to the fitted
                // frame, known as well as the fit: let the fixes correct them.
                let b = &mut nav.kf.cov.b;
                let pv = g.position_sigma_m.powi(2) / 2.0;
                b[P][P][(0, 0)] += pv;
                b[P][P][(1, 1)] += pv;
                b[TH][TH][(2, 2)] += g.heading_sigma_deg.to_radians().powi(2);
                ev.push(NavEvent::Georeferenced {
                    t_s: self.t_s,
                    georef: g,
                });
            }
            return;
        };
        let o = &geo.origin;
        let z = o.local_of(
            fix.lat_deg,
            fix.lon_deg,
            fix.height_m.unwrap_or(o.alt_m + nav.sd.p_n.z),
        );
        let y = z - nav.sd.p_n;
        let s2 = sigma * sigma / 2.0;
        let v2 = match (
            fix.height_m,
            fix.epv_m.filter(|e| e.is_finite() && *e > 0.0),
        ) {
            (None, _) => NO_HEIGHT_VAR_M2,
            (Some(_), Some(e)) => e * e,
            (Some(_), None) => 2.0 * sigma * sigma,
        };
        let r = Matrix3::from_diagonal(&Vector3::new(s2, s2, v2));
        let pp = nav.kf.cov.b[P][P];
        let s_h = Matrix2::new(pp[(0, 0)] + s2, pp[(0, 1)], pp[(1, 0)], pp[(1, 1)] + s2);
        let d2 = s_h.try_inverse().map_or(f64::INFINITY, |si| {
            (y.xy().transpose() * si * y.xy())[(0, 0)]
        });
        if d2 > cfg.gate_sigma * cfg.gate_sigma {
            self.gnss.regain.push(y);
            let n = self.gnss.regain.len();
            let mean = self.gnss.regain.iter().sum::<Vector3<f64>>() / n as f64;
            let agree = self
                .gnss
                .regain
                .iter()
                .all(|yi| (yi - mean).xy().norm() <= 3.0 * sigma + 2.0);
            let alone_m = (nav.distance_m - self.gnss.distance_at_used_m).max(0.0);
            let plausible = mean.xy().norm() <= REGAIN_BASE_M + REGAIN_SHARE * alone_m;
            if n < cfg.regain_fixes as usize || !agree || !plausible {
                if !agree {
                    // The oldest disagrees with the newest: start the run again.
                    self.gnss.regain.remove(0);
                }
                st.refused.gate += 1;
                return;
            }
            // Regained far off: the dead-reckoned position was worse than the filter
            // thought. Open its uncertainty to the offset, then correct.
            let b = &mut nav.kf.cov.b;
            b[P][P][(0, 0)] += mean.x * mean.x;
            b[P][P][(1, 1)] += mean.y * mean.y;
            let before = nav.sd.p_n;
            if let Some(dx) = nav.kf.cov.update_block(P, &y, &r) {
                inject(nav, &dx);
            }
            moved_by_fix(nav, &before);
            let shift_m = (nav.sd.p_n - before).xy().norm();
            st.corrections += 1;
            st.last_correction_m = Some(shift_m);
            ev.push(NavEvent::GnssCorrection {
                t_s: self.t_s,
                shift_m,
            });
        } else if let Some(dx) = nav.kf.cov.update_block(P, &y, &r) {
            let before = nav.sd.p_n;
            inject(nav, &dx);
            moved_by_fix(nav, &before);
        }
        self.gnss.regain.clear();
        self.gnss.distance_at_used_m = nav.distance_m;
        st.used += 1;
        st.last_used_t_s = Some(fix.t_s);
    }
}

/// A fix moved the position from `before`: the track moves with it, the distance walked
/// does not (the odometer is the sum of strides, and the next stride is measured from
/// the last footfall moved by the same amount).
fn moved_by_fix(nav: &mut Nav, before: &Vector3<f64>) {
    nav.last_fall_p += nav.sd.p_n - before;
}
