//! Sample-by-sample navigation: validation, compensation, stance detection, initial
//! alignment, strapdown, zero-velocity and standstill updates, footfalls and odometer.

use std::collections::VecDeque;

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

use super::compensation::Compensation;
use super::config::{DetectorKind, NavConfig};
use super::detector::{Detector, Prepared, SegmentDetector, ShoeDetector, StillDetector};
use super::eskf::{BA, BG, Cov15, ErrorStateFilter, P, TH, Transition, V};
use super::heading::HeadingAids;
use super::strapdown::{IntervalFit, Strapdown};
use super::types::{DriftStatus, Footfall, ImuSample, InputCounters, NavEvent, NavSnapshot};

const DEG: f64 = std::f64::consts::PI / 180.0;
/// Beyond these a reading is not a physical foot motion (corrupt value): rejected.
const MAX_GYRO_RPS: f64 = 200.0;
const MAX_ACCEL_MPS2: f64 = 2000.0;
/// Consecutive samples whose time goes backwards after which the clock is re-synced
/// (a corrupt timestamp far ahead must not make the rest of the walk "duplicates").
const CLOCK_RESYNC_SAMPLES: u32 = 64;
/// Centred window of the standing-still test, s (half of it is look-ahead).
const STILL_WINDOW_S: f64 = 0.25;

#[derive(Debug, Default, Clone)]
struct AlignAcc {
    n: usize,
    t0: f64,
    sum_f: Vector3<f64>,
    sum_w: Vector3<f64>,
    sum_m: Vector3<f64>,
    n_m: usize,
}

#[derive(Debug, Clone)]
struct Nav {
    sd: Strapdown,
    kf: ErrorStateFilter,
    bg: Vector3<f64>,
    ba: Vector3<f64>,
    // stance / footfall bookkeeping
    stance_run: u32,
    stance_start_t: f64,
    stance_done: bool,
    last_fall_p: Vector3<f64>,
    last_fall_t: Option<f64>,
    steps: u64,
    distance_m: f64,
    distance_3d_m: f64,
    stride_length_m: f64,
    recent: VecDeque<(f64, f64)>,
    // standstill
    still_since: Option<f64>,
    still_yaw_ref: f64,
    standstill: bool,
    last_bias_update_t: f64,
}

/// The navigation pipeline. See the module docs of [`crate::nav`] for frames.
#[derive(Debug, Clone)]
pub struct Pipeline {
    cfg: NavConfig,
    comp: Compensation,
    nominal_dt: f64,
    counters: InputCounters,
    last_t: Option<f64>,
    backwards_run: u32,
    resync: bool,
    seq: u64,
    delay: VecDeque<Prepared>,
    detector: Detector,
    prev: Option<Prepared>,
    /// The sample before `prev` (for the quadratic strapdown fit).
    prev2: Option<Prepared>,
    aids: HeadingAids,
    align: AlignAcc,
    still: StillDetector,
    nav: Option<Nav>,
    start_t: f64,
    t_s: f64,
    stance: bool,
    forward_b: Vector3<f64>,
    r_zupt: Matrix3<f64>,
    r_zaru: Matrix3<f64>,
    /// Per-sample gyro noise, rad/s (1-sigma per axis).
    noise_w: f64,
    /// |f| of the last standstill rejected for alignment because it was not gravity.
    misread_gravity_mps2: Option<f64>,
}

fn yaw_of(q: &UnitQuaternion<f64>, fwd_b: &Vector3<f64>) -> f64 {
    let f = q * fwd_b;
    f.y.atan2(f.x)
}

fn wrap_pi(a: f64) -> f64 {
    let mut x = a % (2.0 * std::f64::consts::PI);
    if x > std::f64::consts::PI {
        x -= 2.0 * std::f64::consts::PI;
    } else if x < -std::f64::consts::PI {
        x += 2.0 * std::f64::consts::PI;
    }
    x
}

/// Body-to-navigation attitude from the mean specific force at rest: z up along it,
/// x along the horizontal projection of the forward axis.
pub(crate) fn level_attitude(f_b: &Vector3<f64>, fwd_b: &Vector3<f64>) -> UnitQuaternion<f64> {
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
    /// `rate_hz` is the source's nominal sample rate (the detector windows and the gap
    /// threshold are derived from it; each sample still uses its own time step).
    /// The config must have passed [`NavConfig::validate`].
    pub fn new(cfg: NavConfig, rate_hz: f64) -> Self {
        let rate_hz = if rate_hz.is_finite() && rate_hz > 0.0 {
            rate_hz
        } else {
            100.0
        };
        let g = cfg.gravity_mps2;
        let detector = match cfg.detector {
            DetectorKind::Shoe => Detector::Shoe(ShoeDetector::new(&cfg.shoe, rate_hz, g)),
            DetectorKind::Segment => {
                Detector::Segment(SegmentDetector::new(&cfg.segment, rate_hz, g))
            }
        };
        let zupt = cfg.filter.zupt_sigma_mps.powi(2);
        // Per-sample noise of the sensor, from its random walks.
        let noise_w = cfg.imu.gyro_arw_deg_per_sqrt_h * DEG / 60.0 * rate_hz.sqrt();
        let noise_f = cfg.imu.accel_vrw_mps_per_sqrt_h / 60.0 * rate_hz.sqrt();
        let zaru = (cfg.filter.zaru_sigma_deg_s * DEG).powi(2) + noise_w * noise_w;
        let still = StillDetector::new(
            STILL_WINDOW_S,
            rate_hz,
            cfg.standstill_gyro_rps,
            noise_w,
            noise_f,
        );
        Self {
            comp: Compensation::new(&cfg.compensation),
            forward_b: cfg.forward_axis.unit(),
            nominal_dt: 1.0 / rate_hz,
            counters: InputCounters::default(),
            last_t: None,
            backwards_run: 0,
            resync: false,
            seq: 0,
            delay: VecDeque::with_capacity(detector.lag().max(still.lag()) + 2),
            detector,
            prev: None,
            prev2: None,
            aids: HeadingAids::new(&cfg.heading),
            align: AlignAcc::default(),
            still,
            nav: None,
            start_t: 0.0,
            t_s: 0.0,
            stance: false,
            r_zupt: Matrix3::identity() * zupt,
            r_zaru: Matrix3::identity() * zaru,
            noise_w,
            misread_gravity_mps2: None,
            cfg,
        }
    }

    pub fn config(&self) -> &NavConfig {
        &self.cfg
    }

    /// Samples of delay between input and output (the detector's look-ahead).
    pub fn lag_samples(&self) -> usize {
        self.detector.lag().max(self.still.lag())
    }

    /// Feeds one sample; returns what happened as a result (events of samples that
    /// left the delay line). No allocation unless there is an event.
    pub fn push(&mut self, s: &ImuSample) -> Vec<NavEvent> {
        let mut ev = Vec::new();
        self.push_into(s, &mut ev);
        ev
    }

    /// Like [`Pipeline::push`], appending events to `ev`.
    pub fn push_into(&mut self, s: &ImuSample, ev: &mut Vec<NavEvent>) {
        self.counters.received += 1;
        if !s.is_finite() {
            self.counters.non_finite += 1;
            return;
        }
        if s.gyro_rps.amax() > MAX_GYRO_RPS || s.accel_mps2.amax() > MAX_ACCEL_MPS2 {
            self.counters.non_finite += 1;
            return;
        }
        let (dt, gap) = match self.last_t {
            None => (self.nominal_dt, false),
            Some(t0) => {
                let dt = s.t_s - t0;
                if dt <= 0.0 {
                    self.counters.duplicates += 1;
                    self.backwards_run += 1;
                    if self.backwards_run < CLOCK_RESYNC_SAMPLES {
                        return;
                    }
                    // The clock really moved back: start a new timeline, held as a gap.
                    self.resync = true;
                    self.counters.duplicates -= 1;
                }
                if self.resync {
                    self.resync = false;
                    (self.cfg.max_bridge_s * 2.0, true)
                } else {
                    (dt, dt > self.cfg.gap_factor * self.nominal_dt)
                }
            }
        };
        self.backwards_run = 0;
        self.last_t = Some(s.t_s);
        if gap {
            self.counters.gaps += 1;
            self.counters.gap_time_s += dt;
        }
        self.counters.accepted += 1;
        let (w, f) = self.comp.apply(&s.gyro_rps, &s.accel_mps2, s.temp_c);
        self.delay.push_back(Prepared {
            seq: self.seq,
            t_s: s.t_s,
            dt_s: dt,
            gyro_rps: w,
            accel_mps2: f,
            mag_ut: s.mag_ut,
            gap,
            zupt: false,
            weak: false,
            decided: false,
            still: false,
            still_decided: false,
        });
        self.seq += 1;
        self.detector.on_push(&mut self.delay);
        self.still.on_push(&mut self.delay);
        while self
            .delay
            .front()
            .is_some_and(|p| p.decided && p.still_decided)
        {
            if let Some(p) = self.delay.pop_front() {
                self.process(&p, ev);
            }
        }
    }

    /// End of stream: processes the samples still in the delay line.
    pub fn finish(&mut self) -> Vec<NavEvent> {
        let mut ev = Vec::new();
        self.detector.flush(&mut self.delay);
        self.still.flush(&mut self.delay);
        while let Some(p) = self.delay.pop_front() {
            self.process(&p, &mut ev);
        }
        ev
    }

    fn process(&mut self, s: &Prepared, ev: &mut Vec<NavEvent>) {
        self.t_s = s.t_s;
        self.stance = s.zupt;
        if s.gap {
            ev.push(NavEvent::Gap {
                t_s: s.t_s,
                dt_s: s.dt_s,
            });
        }
        if self.nav.is_none() {
            self.try_align(s, ev);
        } else {
            self.navigate(s, ev);
        }
        self.prev2 = self.prev;
        self.prev = Some(*s);
    }

    fn try_align(&mut self, s: &Prepared, ev: &mut Vec<NavEvent>) {
        let a = &mut self.align;
        if s.still && !s.gap {
            if a.n == 0 {
                a.t0 = s.t_s;
            }
            a.n += 1;
            a.sum_f += s.accel_mps2;
            a.sum_w += s.gyro_rps;
            if let Some(m) = s.mag_ut {
                a.sum_m += m;
                a.n_m += 1;
            }
            if s.t_s - a.t0 >= self.cfg.align_s {
                self.align_now(s, ev);
            }
        } else if a.n > 0 && s.t_s - a.t0 >= self.cfg.align_min_s {
            self.align_now(s, ev);
        } else {
            self.counters.before_alignment += a.n as u64 + 1;
            self.align = AlignAcc::default();
        }
    }

    fn align_now(&mut self, s: &Prepared, ev: &mut Vec<NavEvent>) {
        let a = &self.align;
        let n = a.n.max(1) as f64;
        let mean_f = a.sum_f / n;
        let mean_w = a.sum_w / n;
        let g = self.cfg.gravity_mps2;
        // At rest the accelerometer must read gravity; anything else is a wrong unit, a
        // dead sensor or a scale error too big to navigate with.
        if !(0.8 * g..=1.2 * g).contains(&mean_f.norm()) {
            self.misread_gravity_mps2 = Some(mean_f.norm());
            self.counters.before_alignment += a.n as u64;
            self.align = AlignAcc::default();
            return;
        }
        let q = level_attitude(&mean_f, &self.forward_b);
        if a.n_m > 0 {
            self.aids
                .learn_field(&(a.sum_m / a.n_m as f64), &q.to_rotation_matrix());
        }
        let imu = &self.cfg.imu;
        let (roll, pitch, _) = q.euler_angles();
        // Initial covariance: position known (the origin), at rest, tilt from gravity,
        // heading defined as 0, biases from the datasheet-level priors.
        let tilt = self.cfg.filter.initial_tilt_deg * DEG;
        let mut cov = Cov15::from_diagonal_blocks([
            1e-8,
            self.cfg.filter.zupt_sigma_mps.powi(2),
            tilt * tilt,
            (imu.initial_gyro_bias_deg_s * DEG).powi(2) + self.noise_w * self.noise_w / n,
            (imu.initial_accel_bias_mg * 1e-3 * g).powi(2),
        ]);
        cov.b[TH][TH][(2, 2)] = (0.01 * DEG).powi(2);
        let arw = imu.gyro_arw_deg_per_sqrt_h * DEG / 60.0; // rad/sqrt(s)
        let vrw = imu.accel_vrw_mps_per_sqrt_h / 60.0; // (m/s)/sqrt(s)
        let bg_rw = imu.gyro_bias_instability_deg_per_h * DEG / 3600.0 / imu.bias_tau_s.sqrt();
        let ba_rw = imu.accel_bias_instability_mg * 1e-3 * g / imu.bias_tau_s.sqrt();
        let q_rate = [0.0, vrw * vrw, arw * arw, bg_rw * bg_rw, ba_rw * ba_rw];
        self.start_t = s.t_s;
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
            still_since: Some(a.t0),
            still_yaw_ref: 0.0,
            standstill: false,
            last_bias_update_t: s.t_s,
        };
        ev.push(NavEvent::Aligned {
            t_s: s.t_s,
            roll_rad: roll,
            pitch_rad: pitch,
            gyro_bias_rps: mean_w,
        });
        self.nav = Some(nav);
        self.align = AlignAcc::default();
    }

    fn navigate(&mut self, s: &Prepared, ev: &mut Vec<NavEvent>) {
        let Some(nav) = self.nav.as_mut() else { return };
        let Some(prev) = self.prev else { return };
        let dt = s.dt_s;
        let w1 = s.gyro_rps - nav.bg;
        let f1 = s.accel_mps2 - nav.ba;
        if dt <= self.cfg.max_bridge_s {
            let w0 = prev.gyro_rps - nav.bg;
            let f0 = prev.accel_mps2 - nav.ba;
            // Quadratic through the sample before when the spacing is regular (a gap
            // or a jump in dt would make the fit extrapolate), else linear.
            let fit = match self.prev2 {
                Some(m) if !s.gap && !prev.gap && prev.dt_s > 0.5 * dt && prev.dt_s < 2.0 * dt => {
                    IntervalFit::quadratic(
                        &(m.gyro_rps - nav.bg),
                        &w0,
                        &w1,
                        &(m.accel_mps2 - nav.ba),
                        &f0,
                        &f1,
                        prev.dt_s,
                        dt,
                    )
                }
                _ => IntervalFit::linear(&w0, &w1, &f0, &f1, dt),
            };
            let f_n = nav.sd.step_fit(&fit);
            let c = nav.sd.q_nb.to_rotation_matrix().into_inner();
            nav.kf.predict(&Transition::new(&c, &f_n, dt));
        } else {
            // A long gap: the motion inside it is unknown. Hold the state and let the
            // uncertainty grow as if it had been integrated.
            let c = nav.sd.q_nb.to_rotation_matrix().into_inner();
            let f_n = nav.sd.q_nb * f1;
            nav.kf.predict(&Transition::new(&c, &f_n, dt.min(10.0)));
        }

        // A rescued (weak) stance where the solution says the foot moves faster than any
        // drift could explain is a mid-air lull, not a footfall.
        let zupt =
            s.zupt && !(s.weak && nav.sd.v_n.norm() > self.cfg.filter.weak_stance_max_speed_mps);
        self.stance = zupt;
        if zupt {
            let y = -nav.sd.v_n;
            if let Some(dx) = nav.kf.cov.update_block(V, &y, &self.r_zupt) {
                inject(nav, &dx);
            }
        }

        // Standstill: gyro bias re-estimation (zero angular rate) and heading hold.
        if s.still {
            let since = match nav.still_since {
                Some(t) => t,
                None => {
                    nav.still_since = Some(s.t_s);
                    nav.still_yaw_ref = yaw_of(&nav.sd.q_nb, &self.forward_b);
                    s.t_s
                }
            };
            if s.t_s - since >= self.cfg.min_standstill_s {
                if !nav.standstill {
                    nav.standstill = true;
                    // The bias may have wandered since it was last seen (warm-up,
                    // temperature) more than its random walk says: open its uncertainty
                    // so the standstill re-estimates it rather than nudging the old value.
                    let r = self.cfg.filter.bias_wander_deg_s_per_sqrt_min * DEG;
                    let minutes = (s.t_s - nav.last_bias_update_t).max(0.0) / 60.0;
                    nav.kf.cov.b[BG][BG] += Matrix3::identity() * (r * r * minutes);
                    ev.push(NavEvent::StandstillStart { t_s: s.t_s });
                }
                let y = s.gyro_rps - nav.bg;
                if let Some(dx) = nav.kf.cov.update_block(BG, &y, &self.r_zaru) {
                    inject(nav, &dx);
                }
                // The foot has not turned since the standstill began: any heading change
                // of the solution since then is drift, and is taken out. This is a
                // relative constraint, so it moves the state but not the covariance
                // (the absolute heading is no better known than when the standstill
                // began).
                if self.cfg.filter.heading_hold {
                    let yaw = yaw_of(&nav.sd.q_nb, &self.forward_b);
                    let y = wrap_pi(nav.still_yaw_ref - yaw);
                    nav.sd.q_nb = UnitQuaternion::from_scaled_axis(Vector3::z() * y) * nav.sd.q_nb;
                }
                nav.last_bias_update_t = s.t_s;
            }
        } else {
            if nav.standstill {
                ev.push(NavEvent::StandstillEnd {
                    t_s: s.t_s,
                    duration_s: s.t_s - nav.still_since.unwrap_or(s.t_s),
                    gyro_bias_rps: nav.bg,
                });
            }
            nav.standstill = false;
            nav.still_since = None;
        }

        // Footfalls: a stance after a real swing. Confirmed once the stance has lasted
        // `min_stance_s`, or when a shorter one ends (rescued stiff stances are short).
        if zupt {
            nav.stance_run += 1;
            if nav.stance_run == 1 {
                nav.stance_start_t = s.t_s;
                nav.stance_done = false;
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
                ev.push(NavEvent::Footfall(Footfall {
                    step: nav.steps,
                    t_s: t,
                    position_n: p,
                    stride_n: d,
                    stride_length_m: len,
                    stride_time_s: stride_t,
                }));
                // Heading aids, once per stride with the foot at rest.
                let sigma = nav.kf.cov.b[TH][TH][(2, 2)].max(0.0).sqrt();
                let foot_yaw = yaw_of(&nav.sd.q_nb, &self.forward_b);
                let hde = self.aids.on_stride(&d, foot_yaw, t, sigma);
                let c_nb = nav.sd.q_nb.to_rotation_matrix();
                let mag = s.mag_ut.and_then(|m| self.aids.on_field(&m, &c_nb));
                for m in [hde, mag].into_iter().flatten() {
                    if let Some(dx) = nav.kf.cov.update_scalar(TH, 2, m.y_rad, m.var_rad2) {
                        inject(nav, &dx);
                    }
                }
            }
        }
    }

    /// Why navigation has not started yet, if there is a reason beyond "no standstill
    /// seen yet".
    pub fn unaligned_reason(&self) -> Option<String> {
        if self.nav.is_some() {
            return None;
        }
        self.misread_gravity_mps2.map(|f| {
            format!(
                "the accelerometer reads {f:.3} m/s^2 at rest, not gravity ({:.3} m/s^2): check its unit and scale",
                self.cfg.gravity_mps2
            )
        })
    }

    pub fn aligned(&self) -> bool {
        self.nav.is_some()
    }

    /// Current position in the navigation frame, m (zero before alignment).
    pub fn position_n(&self) -> Vector3<f64> {
        self.nav.as_ref().map_or_else(Vector3::zeros, |n| n.sd.p_n)
    }

    /// Time of the last processed sample, s.
    pub fn time_s(&self) -> f64 {
        self.t_s
    }

    pub fn steps(&self) -> u64 {
        self.nav.as_ref().map_or(0, |n| n.steps)
    }

    pub fn distance_m(&self) -> f64 {
        self.nav.as_ref().map_or(0.0, |n| n.distance_m)
    }

    pub fn counters(&self) -> InputCounters {
        self.counters
    }

    /// The latest state with everything derived (cheap, but not free: call it at the
    /// UI's frame rate, not per sample).
    pub fn snapshot(&self) -> NavSnapshot {
        let mut snap = NavSnapshot {
            t_s: self.t_s,
            counters: self.counters,
            stance: self.stance,
            ..NavSnapshot::default()
        };
        let Some(nav) = &self.nav else {
            return snap;
        };
        let q = nav.sd.q_nb;
        let (roll, pitch, _) = q.euler_angles();
        let cov = &nav.kf.cov.b;
        let pp = cov[P][P];
        let (dist, time) = nav
            .recent
            .iter()
            .fold((0.0, 0.0), |(d, t), (l, st)| (d + l, t + st));
        snap.aligned = true;
        snap.start_t_s = self.start_t;
        snap.position_n = nav.sd.p_n;
        snap.velocity_n = nav.sd.v_n;
        snap.attitude_nb = q;
        snap.heading_rad = yaw_of(&q, &self.forward_b);
        snap.roll_rad = roll;
        snap.pitch_rad = pitch;
        snap.steps = nav.steps;
        snap.distance_m = nav.distance_m;
        snap.distance_3d_m = nav.distance_3d_m;
        snap.stride_length_m = nav.stride_length_m;
        if time > 0.0 {
            snap.cadence_spm = 60.0 * nav.recent.len() as f64 / time;
            snap.speed_mps = dist / time;
        }
        // A walker who stopped is not walking at the last stride's speed.
        if let Some(t0) = nav.last_fall_t
            && (nav.standstill
                || self.t_s - t0 > 3.0 * (time / nav.recent.len().max(1) as f64).max(0.5))
        {
            snap.speed_mps = 0.0;
            snap.cadence_spm = 0.0;
        }
        snap.standstill = nav.standstill;
        snap.drift = DriftStatus {
            heading_sigma_rad: cov[TH][TH][(2, 2)].max(0.0).sqrt(),
            position_sigma_m: (pp[(0, 0)] + pp[(1, 1)]).max(0.0).sqrt(),
            position_cov_xy: [pp[(0, 0)], pp[(0, 1)], pp[(1, 1)]],
            gyro_bias_rps: nav.bg.into(),
            accel_bias_mps2: nav.ba.into(),
            since_bias_update_s: self.t_s - nav.last_bias_update_t,
            heading_aids: self.aids.status(),
        };
        snap
    }
}

/// Feeds an error-state correction back into the nominal state.
fn inject(nav: &mut Nav, dx: &[Vector3<f64>; 5]) {
    // While standing still the heading is held against integration drift, not against
    // the filter: a correction (the re-estimated bias implies a heading error gained
    // while walking) moves the held heading too.
    if nav.still_since.is_some() {
        nav.still_yaw_ref += dx[TH].z;
    }
    nav.sd.p_n += dx[P];
    nav.sd.v_n += dx[V];
    nav.sd.q_nb = UnitQuaternion::from_scaled_axis(dx[TH]) * nav.sd.q_nb;
    nav.bg += dx[BG];
    nav.ba += dx[BA];
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn level_attitude_maps_gravity_up_and_forward_to_x() {
        let q0 = UnitQuaternion::from_euler_angles(0.4, -0.3, 1.2);
        // Specific force at rest in body = C_bn [0,0,g].
        let f_b = q0.inverse() * Vector3::new(0.0, 0.0, 9.8);
        let q = level_attitude(&f_b, &Vector3::x());
        let up = q * f_b;
        assert!((up.normalize() - Vector3::z()).norm() < 1e-12);
        let fwd = q * Vector3::x();
        assert!(fwd.y.abs() < 1e-12 && fwd.x > 0.0);
    }

    #[test]
    fn wrap() {
        assert!((wrap_pi(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap_pi(-0.5) + 0.5).abs() < 1e-15);
    }
}
