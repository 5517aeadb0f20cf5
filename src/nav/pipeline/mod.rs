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
use super::types::{
    DriftStatus, Footfall, ImuSample, InputCounters, MotionClass, NavEvent, NavSnapshot, Unreliable,
};

mod align;
mod checkin;
mod clip;
mod gnss;
mod lift;
mod snapshot;
mod stride;

use align::AlignAcc;
pub use checkin::{CheckIn, CheckedIn};
use snapshot::no_footfall_limit_s;

const DEG: f64 = std::f64::consts::PI / 180.0;
/// Beyond these a reading is not a physical foot motion (corrupt value): rejected.
const MAX_GYRO_RPS: f64 = 200.0;
const MAX_ACCEL_MPS2: f64 = 2000.0;
/// Consecutive samples whose time goes backwards after which the clock is re-synced
/// (a corrupt timestamp far ahead must not make the rest of the walk "duplicates").
const CLOCK_RESYNC_SAMPLES: u32 = 64;
/// Centred window of the standing-still test, s (half of it is look-ahead).
const STILL_WINDOW_S: f64 = 0.25;
/// This many clipped samples in a row make a stride unreliable.
const CLIP_RUN_UNRELIABLE: u32 = 10;
/// No stance for longer than this many typical strides (and at least
/// `NO_FOOTFALL_MIN_S`) while moving makes the track unreliable.
const NO_FOOTFALL_STRIDES: f64 = 2.0;
const NO_FOOTFALL_MIN_S: f64 = 1.5;
/// A stride faster than this is not a foot's, m/s.
const MAX_STRIDE_SPEED_MPS: f64 = 7.0;
/// Position error growth assumed while no stance removes the velocity error, m/s.
const UNAIDED_DRIFT_MPS: f64 = 1.0;
/// Strides quicker than this, and faster than `RUN_SPEED_MPS`, are running (quick
/// short steps are a shuffle), s.
const RUN_STRIDE_S: f64 = 0.8;
const RUN_SPEED_MPS: f64 = 1.5;
/// Strides shorter than this are shuffling, m.
const SHUFFLE_STRIDE_M: f64 = 0.5;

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
    /// Aligned on a stance, without a standstill: the gyro bias has not been measured.
    moving_start: bool,
    /// Rotation of the foot since the last zero-velocity update, rad.
    rot_since_zupt: f64,
    /// Magnetometer readings of the current stance (sum, count), uT.
    stance_mag: (Vector3<f64>, u32),
    /// Clipped samples in a row now, and the longest run in the current stride.
    clip_run: u32,
    stride_clip_run: u32,
    /// A stance sample of the current stride was refused as a slide, or the detector
    /// found the foot moving slowly under the stance test (dragged, lifted, lowered).
    stride_dragged: bool,
    /// The class of the last stride.
    motion: MotionClass,
    /// Why the last stride is not to be trusted.
    stride_flag: Option<Unreliable>,
    /// Position variance the filter does not know of: strides that could not be
    /// trusted and spans without a stance, m^2.
    integrity_var_m2: f64,
    /// Time since the last zero-velocity update, s.
    t_since_zupt: f64,
    /// What the filter does not model, stride by stride (the honest uncertainty).
    budget: super::uncertainty::ErrorBudget,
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
    /// The current stance, for an alignment without a standstill.
    align_stance: AlignAcc,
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
    /// Clipped readings, and the gyro's rebuilt.
    clip: clip::FlatTops,
    gnss: gnss::GnssState,
    lift: lift::LiftState,
    floors: super::floors::FloorTracker,
    /// The last check-in (the next may measure the heading).
    last_check_in: Option<checkin::LastCheckIn>,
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

impl Pipeline {
    /// `rate_hz` is the source's nominal sample rate (the detector windows and the gap
    /// threshold are derived from it; each sample still uses its own time step).
    /// The config must have passed [`NavConfig::validate`].
    pub fn new(cfg: NavConfig, rate_hz: f64) -> Self {
        // The readers refuse rates outside this range with a message; a library caller
        // that passes one anyway gets the nearest rate, not an allocation failure.
        let range = crate::nav::validate::RATE_RANGE_HZ;
        let rate_hz = if rate_hz.is_nan() {
            200.0
        } else {
            rate_hz.clamp(*range.start(), *range.end())
        };
        let rate_hz = if rate_hz.is_finite() && rate_hz > 0.0 {
            rate_hz
        } else {
            100.0
        };
        let g = cfg.gravity_mps2;
        let detector = match cfg.detector {
            DetectorKind::Shoe => {
                Detector::Shoe(Box::new(ShoeDetector::new(&cfg.shoe, rate_hz, g)))
            }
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
        let clip = clip::FlatTops::new(rate_hz);
        Self {
            comp: Compensation::new(&cfg.compensation),
            forward_b: cfg.forward_axis.unit(),
            nominal_dt: 1.0 / rate_hz,
            counters: InputCounters::default(),
            last_t: None,
            backwards_run: 0,
            resync: false,
            seq: 0,
            // A top the flat-top stage rebuilds holds the line longer.
            delay: VecDeque::with_capacity(detector.lag().max(still.lag()) + 2 + clip.max_hold()),
            detector,
            prev: None,
            prev2: None,
            aids: HeadingAids::new(&cfg.heading),
            align: AlignAcc::default(),
            align_stance: AlignAcc::default(),
            still,
            nav: None,
            start_t: 0.0,
            t_s: 0.0,
            stance: false,
            r_zupt: Matrix3::identity() * zupt,
            r_zaru: Matrix3::identity() * zaru,
            noise_w,
            misread_gravity_mps2: None,
            clip,
            gnss: gnss::GnssState::default(),
            lift: lift::LiftState::default(),
            floors: super::floors::FloorTracker::new(&cfg.floors),
            last_check_in: None,
            cfg,
        }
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
        // A magnetometer reading that is not a number (some IMUs write NaN when the
        // magnetometer has no new value) is no reading; the sample stays.
        let mag_ut = s.mag_ut.filter(|m| m.iter().all(|v| v.is_finite()));
        if s.mag_ut.is_some() && mag_ut.is_none() {
            self.counters.mag_missing += 1;
        }
        let (w, f) = self.comp.apply(&s.gyro_rps, &s.accel_mps2, s.temp_c);
        let mut p = Prepared {
            seq: self.seq,
            t_s: s.t_s,
            dt_s: dt,
            gyro_rps: w,
            accel_mps2: f,
            mag_ut,
            gap,
            clipped: false,
            zupt: false,
            decided: false,
            slow: false,
            still: false,
            still_decided: false,
        };
        self.seq += 1;
        let clipped = self
            .clip
            .on_sample(&s.gyro_rps, &s.accel_mps2, &mut p, &mut self.delay);
        self.delay.push_back(p);
        if clipped {
            self.counters.clipped += 1;
        }
        self.detector.on_push(&mut self.delay);
        self.still.on_push(&mut self.delay);
        // Processing a sample does not touch the flat-top stage: what it holds stays.
        let held = self.clip.holds().unwrap_or(u64::MAX);
        while self
            .delay
            .front()
            .is_some_and(|p| p.decided && p.still_decided && p.seq < held)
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
        self.clip.flush(&mut self.delay);
        while let Some(p) = self.delay.pop_front() {
            self.process(&p, &mut ev);
        }
        self.apply_fixes(true, &mut ev);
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
        if !self.gnss.pending.is_empty() {
            self.apply_fixes(false, ev);
        }
        self.prev2 = self.prev;
        self.prev = Some(*s);
    }

    fn navigate(&mut self, s: &Prepared, ev: &mut Vec<NavEvent>) {
        let Some(nav) = self.nav.as_mut() else { return };
        let Some(prev) = self.prev else { return };
        let dt = s.dt_s;
        let w1 = s.gyro_rps - nav.bg;
        let f1 = s.accel_mps2 - nav.ba;
        let a_up;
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
            a_up = f_n.z - self.cfg.gravity_mps2;
            let c = nav.sd.q_nb.to_rotation_matrix().into_inner();
            let t = Transition::new(&c, &f_n, dt);
            // While the heading is held (below), the solution's heading stays where the
            // standstill found it: its error does not grow from the gyro bias. A filter
            // that let it grow would learn a heading "error" the hold has already taken
            // out, and each re-estimate of the bias would then turn the held heading
            // by it (up to 0.36 deg over a 30 s standstill in the simulated long walks).
            let held = nav.standstill && self.cfg.filter.heading_hold;
            if held {
                nav.kf.predict_yaw_held(&t);
            } else {
                nav.kf.predict(&t);
            }
        } else {
            // A long gap: the motion inside it is unknown. Hold the state and let the
            // uncertainty grow as if it had been integrated.
            let c = nav.sd.q_nb.to_rotation_matrix().into_inner();
            let f_n = nav.sd.q_nb * f1;
            a_up = f_n.z - self.cfg.gravity_mps2;
            nav.kf.predict(&Transition::new(&c, &f_n, dt.min(10.0)));
        }

        nav.rot_since_zupt += w1.norm() * dt.min(self.cfg.max_bridge_s);
        nav.t_since_zupt += dt;
        // A foot at rest after a swing shows the velocity error the swing left, and that
        // grows with how far the foot turned (attitude error leaks gravity, scale
        // errors grow with the rate). A foot that barely turned yet moves faster than
        // that, soon after its last rest, is sliding or being dragged (crawling,
        // kneeling), not at rest. The gate widens as the foot turns and lapses
        // `zupt_gate_max_s` after the last update, so a missed stance (or a velocity
        // gone wrong) can never lock updates out. (The strict standstill test cannot
        // override it: a smooth drag at constant speed passes that test too.)
        let fc = &self.cfg.filter;
        let gate = fc.zupt_gate_speed_mps + fc.zupt_gate_mps_per_rad * nav.rot_since_zupt;
        let zupt = s.zupt && (nav.t_since_zupt > fc.zupt_gate_max_s || nav.sd.v_n.norm() <= gate);
        if s.zupt && !zupt {
            self.counters.gated_stance += 1;
            nav.stride_dragged = true;
        }
        if s.slow {
            nav.stride_dragged = true;
        }
        if s.clipped {
            nav.clip_run += 1;
            nav.stride_clip_run = nav.stride_clip_run.max(nav.clip_run);
        } else {
            nav.clip_run = 0;
        }
        self.stance = zupt;
        if zupt {
            // A span without stances leaves a position error the filter never saw.
            let limit = no_footfall_limit_s(&nav.recent);
            if nav.t_since_zupt > limit {
                nav.integrity_var_m2 += (UNAIDED_DRIFT_MPS * (nav.t_since_zupt - limit)).powi(2);
            }
            nav.rot_since_zupt = 0.0;
            nav.t_since_zupt = 0.0;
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
            if nav.standstill || s.t_s - since >= self.cfg.min_standstill_s {
                if !nav.standstill {
                    nav.standstill = true;
                    // The bias may have wandered since it was last seen (warm-up,
                    // temperature) more than its random walk says: open its uncertainty
                    // so the standstill re-estimates it rather than nudging the old value.
                    let r = self.cfg.filter.bias_wander_deg_s_per_sqrt_min * DEG;
                    let minutes = (s.t_s - nav.last_bias_update_t).max(0.0) / 60.0;
                    nav.kf.cov.b[BG][BG] += Matrix3::identity() * (r * r * minutes);
                    nav.moving_start = false;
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

        self.track_lift(s, zupt, &w1, a_up, ev);
        self.on_stance(s, zupt, ev);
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
    use super::align::level_attitude;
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
