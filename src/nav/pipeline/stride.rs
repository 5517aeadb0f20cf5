//! Footfalls: a stance after a real swing is a step; each stride gets its motion class
//! and integrity flags, the odometer its length, and the heading aids their chance.

use super::*;

/// A GNSS fix used this recently: the walker is outdoors, s.
const OUTDOORS_S: f64 = 10.0;
/// The height of a foot on a level floor about the floor's level, 1 sigma, m.
const HOLD_SIGMA_M: f64 = 0.01;

impl Pipeline {
    /// After the updates of a sample that may be in a stance (`zupt`: it got its
    /// zero-velocity update).
    pub(super) fn on_stance(&mut self, s: &Prepared, zupt: bool, ev: &mut Vec<NavEvent>) {
        let Some(nav) = self.nav.as_mut() else { return };
        // Footfalls: a stance after a real swing. Confirmed once the stance has lasted
        // `min_stance_s`, or when a shorter one ends (rescued stiff stances are short).
        if zupt {
            nav.stance_run += 1;
            if nav.stance_run == 1 {
                nav.stance_start_t = s.t_s;
                nav.stance_done = false;
                nav.stance_mag = (Vector3::zeros(), 0);
            }
            if let Some(m) = s.mag_ut {
                nav.stance_mag.0 += m;
                nav.stance_mag.1 += 1;
            }
        }
        let confirm = !nav.stance_done
            && (self.detector.marks_instants()
                || !zupt
                || s.t_s - nav.stance_start_t >= self.cfg.step.min_stance_s);
        if !zupt {
            nav.stance_run = 0;
        }
        if confirm {
            nav.stance_done = true;
            let p = nav.sd.p_n;
            let d = p - nav.last_fall_p;
            if d.norm() >= self.cfg.step.min_stride_m {
                let len = d.xy().norm();
                let t = nav.stance_start_t;
                let stride_t = nav.last_fall_t.map_or(0.0, |t0| t - t0);
                let motion = if std::mem::take(&mut nav.stride_dragged) {
                    MotionClass::Crawl
                } else if stride_t > 0.0
                    && stride_t < RUN_STRIDE_S
                    && len / stride_t >= RUN_SPEED_MPS
                {
                    MotionClass::Run
                } else if len < SHUFFLE_STRIDE_M {
                    MotionClass::Shuffle
                } else {
                    MotionClass::Walk
                };
                nav.motion = motion;
                // Crawling and kneeling happen on a floor: a stride whose foot slid, or
                // a short one steeper than any stair (45 degrees), is put back at the
                // height of the footfall before it. A slow lift or set-down that passes
                // the stance test otherwise ratchets the height up, metres over a
                // minute of kneeling. The filter never saw that error (its height is
                // certain to millimetres), so the height is reset, not updated.
                let steep = d.z.abs() > len;
                let (p, d) =
                    if motion == MotionClass::Crawl || (motion == MotionClass::Shuffle && steep) {
                        nav.sd.p_n.z = nav.last_fall_p.z;
                        (nav.sd.p_n, nav.sd.p_n - nav.last_fall_p)
                    } else {
                        (p, d)
                    };
                let clip = std::mem::take(&mut nav.stride_clip_run);
                nav.stride_flag = if stride_t > 0.0 && len / stride_t > MAX_STRIDE_SPEED_MPS {
                    Some(Unreliable::ImplausibleSpeed {
                        mps: len / stride_t,
                    })
                } else if clip >= CLIP_RUN_UNRELIABLE {
                    Some(Unreliable::Clipping { samples: clip })
                } else {
                    None
                };
                if nav.stride_flag.is_some() {
                    nav.integrity_var_m2 += len * len;
                }
                nav.steps += 1;
                nav.distance_m += len;
                nav.distance_3d_m += d.norm();
                nav.stride_length_m = len;
                if stride_t > 0.0 {
                    if nav.recent.len() == self.cfg.step.speed_strides {
                        nav.recent.pop_front();
                    }
                    nav.recent.push_back((len, stride_t));
                }
                nav.last_fall_p = p;
                nav.last_fall_t = Some(t);
                let z_sigma = nav.kf.cov.b[P][P][(2, 2)].max(0.0).sqrt();
                let floor = self.floors.on_footfall(p.z, z_sigma, d.z, len);
                // On a level floor the height is held to the floor's level (as first
                // walked): the filter's height and its uncertainty stop drifting
                // between flights, and the drift since a floor was last walked is
                // taken out when it is walked again. The hold corrects the height
                // alone (it says nothing of the rest).
                // Not under open sky: outdoors the fixes measure the height, and a
                // street or a yard is no floor.
                let outdoors = self
                    .gnss
                    .status
                    .last_used_t_s
                    .is_some_and(|u| t - u < OUTDOORS_S);
                if let Some((h, sigma)) = self.floors.hold_height().filter(|_| !outdoors) {
                    nav.kf
                        .cov
                        .hold_component(P, 2, sigma * sigma + HOLD_SIGMA_M * HOLD_SIGMA_M);
                    nav.sd.p_n.z = h;
                    nav.last_fall_p.z = h;
                }
                let cov = &nav.kf.cov.b;
                let (pp, hv) = (cov[P][P], cov[TH][TH][(2, 2)]);
                let foot_yaw = yaw_of(&nav.sd.q_nb, &self.forward_b);
                nav.budget.on_footfall(&nav.last_fall_p, d.z, foot_yaw, hv);
                let uncertainty = nav.budget.at(
                    &nav.last_fall_p,
                    pp[(0, 0)] + pp[(1, 1)] + nav.integrity_var_m2,
                    pp[(2, 2)],
                    hv,
                );
                ev.push(NavEvent::Footfall(Footfall {
                    step: nav.steps,
                    t_s: t,
                    position_n: nav.last_fall_p,
                    stride_n: d,
                    stride_length_m: len,
                    stride_time_s: stride_t,
                    motion,
                    floor,
                    uncertainty,
                }));
                // Heading aids, once per stride with the foot at rest.
                let sigma = nav.kf.cov.b[TH][TH][(2, 2)].max(0.0).sqrt();
                let foot_yaw = yaw_of(&nav.sd.q_nb, &self.forward_b);
                let hde = self.aids.on_stride(&d, foot_yaw, t, sigma);
                let c_nb = nav.sd.q_nb.to_rotation_matrix();
                // The field at rest: the mean of the stance's readings so far.
                let (sum_m, n_m) = nav.stance_mag;
                let mag = (n_m > 0)
                    .then(|| sum_m / f64::from(n_m))
                    .and_then(|m| self.aids.on_field(&m, &c_nb));
                for m in [hde, mag].into_iter().flatten() {
                    if let Some(dx) = nav.kf.cov.update_scalar(TH, 2, m.y_rad, m.var_rad2) {
                        inject(nav, &dx);
                    }
                }
            }
        }
    }
}
