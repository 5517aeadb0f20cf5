//! Initial alignment: on a standstill (roll and pitch from gravity, the gyro bias from
//! the mean rate where it has no trend), or, when the walker sets off at once, on the
//! first stance.

use super::*;

/// A trend in the rate this many standard errors from zero is motion, not noise.
const TREND_SIGMAS: f64 = 3.0;

#[derive(Debug, Default, Clone)]
pub(super) struct AlignAcc {
    n: usize,
    t0: f64,
    sum_f: Vector3<f64>,
    sum_w: Vector3<f64>,
    sum_m: Vector3<f64>,
    n_m: usize,
    /// Sums for the rate's linear trend over the window (time from `t0`).
    sum_t: f64,
    sum_tt: f64,
    sum_tw: Vector3<f64>,
    sum_ww: Vector3<f64>,
}

impl AlignAcc {
    pub(super) fn add(&mut self, s: &Prepared) {
        if self.n == 0 {
            self.t0 = s.t_s;
        }
        self.n += 1;
        self.sum_f += s.accel_mps2;
        self.sum_w += s.gyro_rps;
        let t = s.t_s - self.t0;
        self.sum_t += t;
        self.sum_tt += t * t;
        self.sum_tw += s.gyro_rps * t;
        self.sum_ww += s.gyro_rps.component_mul(&s.gyro_rps);
        if let Some(m) = s.mag_ut {
            self.sum_m += m;
            self.n_m += 1;
        }
    }

    /// The gyro bias the standstill's mean rate gives, where the foot was still.
    ///
    /// A bias is constant, and noise has no trend. A rate that ramps across the window
    /// (a foot still settling, or pivoting slowly before it sets off) is motion. Its
    /// mean is then off from the bias by about half the ramp: a ramp from 0.3 to
    /// 1.9 deg/s over half a second, in a recording whose bias is 0.3 at its end,
    /// measures 1.4. On an axis whose trend is significant, the mean is weighed
    /// against the sensor's turn-on bias (zero, 1-sigma `prior_rps`), with half the
    /// ramp as its error. An axis without a significant trend keeps its mean.
    pub(super) fn bias_estimate(&self, prior_rps: f64) -> Vector3<f64> {
        let n = self.n as f64;
        let mut bias = self.sum_w / n.max(1.0);
        if self.n < 10 {
            return bias;
        }
        let tm = self.sum_t / n;
        let stt = self.sum_tt - n * tm * tm;
        if stt <= 0.0 {
            return bias;
        }
        // The samples span about twice their mean time from the first.
        let span = 2.0 * tm;
        let p0 = prior_rps * prior_rps;
        for i in 0..3 {
            let mean = bias[i];
            let slope = (self.sum_tw[i] - tm * self.sum_w[i]) / stt;
            let resid = (self.sum_ww[i] - n * mean * mean - slope * slope * stt) / (n - 2.0);
            let se = (resid.max(0.0) / stt).sqrt();
            if slope.abs() > TREND_SIGMAS * se {
                let err = (slope * span / 2.0).powi(2);
                bias[i] = mean * p0 / (p0 + err);
            }
        }
        bias
    }
}

/// Body-to-navigation attitude from the mean specific force at rest: z up along it,
/// x along the horizontal projection of the forward axis.
pub(super) fn level_attitude(f_b: &Vector3<f64>, fwd_b: &Vector3<f64>) -> UnitQuaternion<f64> {
    let z = f_b.normalize();
    let mut x = fwd_b - z * fwd_b.dot(&z);
    if x.norm() < 0.1 {
        // Forward axis (nearly) vertical: fall back to another axis.
        let alt = if fwd_b.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        x = alt - z * alt.dot(&z);
    }
    let x = x.normalize();
    let y = z.cross(&x);
    // Rows are the navigation axes in body coordinates: that is C_nb.
    let c_nb = Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(c_nb))
}

impl Pipeline {
    pub(super) fn try_align(&mut self, s: &Prepared, ev: &mut Vec<NavEvent>) {
        // A short gap (clock jitter, a dropped sample) does not break a standstill.
        let continuous = s.dt_s <= self.cfg.max_bridge_s;
        if s.still && continuous {
            self.align.add(s);
            if s.t_s - self.align.t0 >= self.cfg.align_s {
                let a = std::mem::take(&mut self.align);
                self.align_now(&a, false, s, ev);
                return;
            }
        } else if self.align.n > 0 && s.t_s - self.align.t0 >= self.cfg.align_min_s {
            let a = std::mem::take(&mut self.align);
            self.align_now(&a, false, s, ev);
            return;
        } else {
            self.align = AlignAcc::default();
        }
        // No standstill long enough: the walker set off at once. The foot is at rest in
        // each stance, so a stance gives roll and pitch from gravity; the gyro bias is
        // left to the filter (and to the first standstill).
        if s.zupt && continuous {
            self.align_stance.add(s);
        } else if self.align_stance.n > 0 {
            let a = std::mem::take(&mut self.align_stance);
            if s.t_s - a.t0 >= self.cfg.step.min_stance_s && self.align.n == 0 {
                self.align_now(&a, true, s, ev);
                return;
            }
        }
        self.counters.before_alignment += 1;
    }

    /// Starts navigation at `s` from the averages `a` of a standstill (or, `moving`, of
    /// a stance).
    fn align_now(&mut self, a: &AlignAcc, moving: bool, s: &Prepared, ev: &mut Vec<NavEvent>) {
        let n = a.n.max(1) as f64;
        let mean_f = a.sum_f / n;
        let imu = &self.cfg.imu;
        let mean_w = if moving {
            Vector3::zeros()
        } else {
            a.bias_estimate(imu.moving_start_gyro_bias_deg_s * DEG)
        };
        let g = self.cfg.gravity_mps2;
        // At rest the accelerometer must read gravity; anything else is a wrong unit, a
        // dead sensor or a scale error too big to navigate with.
        if !(0.8 * g..=1.2 * g).contains(&mean_f.norm()) {
            self.misread_gravity_mps2 = Some(mean_f.norm());
            self.counters.before_alignment += 1;
            return;
        }
        let q = level_attitude(&mean_f, &self.forward_b);
        if a.n_m > 0 {
            self.aids
                .learn_field(&(a.sum_m / a.n_m as f64), &q.to_rotation_matrix());
        }
        let (roll, pitch, _) = q.euler_angles();
        // Initial covariance: position known (the origin), at rest, tilt from gravity,
        // heading defined as 0, biases from the datasheet-level priors.
        let (tilt_deg, bias_deg_s, bias_noise) = if moving {
            (
                self.cfg.filter.moving_start_tilt_deg,
                imu.moving_start_gyro_bias_deg_s,
                0.0,
            )
        } else {
            (
                self.cfg.filter.initial_tilt_deg,
                imu.initial_gyro_bias_deg_s,
                self.noise_w * self.noise_w / n,
            )
        };
        let tilt = tilt_deg * DEG;
        let mut cov = Cov15::from_diagonal_blocks([
            1e-8,
            self.cfg.filter.zupt_sigma_mps.powi(2),
            tilt * tilt,
            (bias_deg_s * DEG).powi(2) + bias_noise,
            (imu.initial_accel_bias_mg * 1e-3 * g).powi(2),
        ]);
        cov.b[TH][TH][(2, 2)] = (0.01 * DEG).powi(2);
        let arw = imu.gyro_arw_deg_per_sqrt_h * DEG / 60.0; // rad/sqrt(s)
        let vrw = imu.accel_vrw_mps_per_sqrt_h / 60.0; // (m/s)/sqrt(s)
        let bg_rw = imu.gyro_bias_instability_deg_per_h * DEG / 3600.0 / imu.bias_tau_s.sqrt();
        let ba_rw = imu.accel_bias_instability_mg * 1e-3 * g / imu.bias_tau_s.sqrt();
        let q_rate = [0.0, vrw * vrw, arw * arw, bg_rw * bg_rw, ba_rw * ba_rw];
        self.start_t = s.t_s;
        // A full window of still samples, and the foot still at its end: the walker
        // stands, for longer than any stance lasts. The standstill (the bias
        // re-estimation, the heading hold) goes on from here rather than from
        // `min_standstill_s` after the window began: most walkers set off within a
        // second or two of the alignment, and those samples were left unused.
        let standstill = !moving && s.still;
        let nav = Nav {
            sd: Strapdown::new(q, g),
            kf: ErrorStateFilter::new(cov, q_rate),
            bg: mean_w,
            ba: Vector3::zeros(),
            stance_run: 0,
            stance_start_t: s.t_s,
            stance_done: true,
            last_fall_p: Vector3::zeros(),
            last_fall_t: None,
            steps: 0,
            distance_m: 0.0,
            distance_3d_m: 0.0,
            stride_length_m: 0.0,
            recent: VecDeque::with_capacity(self.cfg.step.speed_strides + 1),
            still_since: (!moving).then_some(a.t0),
            still_yaw_ref: 0.0,
            standstill,
            last_bias_update_t: s.t_s,
            moving_start: moving,
            rot_since_zupt: 0.0,
            t_since_zupt: 0.0,
            stance_mag: (Vector3::zeros(), 0),
            clip_run: 0,
            stride_clip_run: 0,
            stride_dragged: false,
            motion: MotionClass::Still,
            stride_flag: None,
            integrity_var_m2: 0.0,
            budget: super::super::uncertainty::ErrorBudget::new(self.cfg.uncertainty),
        };
        let mut nav = nav;
        let (p0, hv) = (nav.sd.p_n, nav.kf.cov.b[TH][TH][(2, 2)]);
        nav.budget.start(&p0, hv);
        // The start is the first known point (the local frame's origin is where the
        // walk began): a check-in far enough from it measures the heading walked.
        self.last_check_in = Some(super::checkin::LastCheckIn::start(
            &p0,
            self.cfg.uncertainty.point_sigma_m,
        ));
        ev.push(NavEvent::Aligned {
            t_s: s.t_s,
            roll_rad: roll,
            pitch_rad: pitch,
            gyro_bias_rps: mean_w,
            moving,
        });
        if standstill {
            ev.push(NavEvent::StandstillStart { t_s: s.t_s });
        }
        self.nav = Some(nav);
        self.align = AlignAcc::default();
        self.align_stance = AlignAcc::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 0.5 s standstill at 200 Hz whose rate is `w(t)` plus white noise of 0.5 deg/s.
    fn window(w: impl Fn(f64) -> Vector3<f64>) -> AlignAcc {
        let mut a = AlignAcc::default();
        let mut rng = crate::nav::testing::Lcg::new(12345);
        let mut noise = || rng.gauss();
        for k in 0..100 {
            let t = 2.0 + k as f64 / 200.0;
            let n = Vector3::new(noise(), noise(), noise()) * (0.5 * DEG);
            a.add(&Prepared {
                seq: k,
                t_s: t,
                dt_s: 0.005,
                gyro_rps: w(t - 2.0) + n,
                accel_mps2: Vector3::new(0.0, 0.0, 9.81),
                mag_ut: None,
                gap: false,
                clipped: false,
                zupt: true,
                decided: true,
                slow: false,
                still: true,
                still_decided: true,
            });
        }
        a
    }

    #[test]
    fn a_still_foot_gives_its_mean_rate_as_the_bias() {
        let bias = Vector3::new(0.8, -1.5, 0.4) * DEG;
        let a = window(|_| bias);
        let b = a.bias_estimate(0.5 * DEG);
        assert!((b - a.sum_w / a.n as f64).norm() < 1e-12, "{:?}", b / DEG);
        assert!((b - bias).norm() < 0.2 * DEG, "{:?}", b / DEG);
    }

    #[test]
    fn a_foot_pivoting_in_the_window_is_not_taken_for_bias() {
        // z ramps from 0.3 to 1.9 deg/s (the foot starting to turn); x is a plain bias.
        let a = window(|t| Vector3::new(1.0, 0.0, 0.3 + 3.2 * t) * DEG);
        let mean = a.sum_w / a.n as f64 / DEG;
        let b = a.bias_estimate(0.5 * DEG) / DEG;
        assert!(mean.z > 1.0, "{mean:?}");
        // Weighed against a zero turn-on bias, with half the ramp as its error.
        assert!(b.z < 0.6 && b.z > 0.2, "{b:?}");
        assert!((b.x - mean.x).abs() < 1e-12, "{b:?} {mean:?}");
        assert!((b.y - mean.y).abs() < 1e-12, "{b:?} {mean:?}");
    }
}
