//! The simulator's lift rides: a smooth speed-up to a top speed, a cruise and a smooth
//! stop, with the doors' waits before and after.

use std::f64::consts::TAU;

/// A lift ride in the plan: it starts this long after the walker stops (s), and moves
/// them this far up (m).
pub(super) type RideAt = (f64, f64);
/// Waiting in the lift before it moves (doors), and after it stops, s.
pub(super) const LIFT_WAIT_BEFORE_S: f64 = 3.0;
pub(super) const LIFT_WAIT_AFTER_S: f64 = 2.5;
/// A lift's peak acceleration, m/s^2, and its top speed range, m/s.
const LIFT_ACCEL_MPS2: f64 = 1.0;
const LIFT_SPEED_MIN_MPS: f64 = 1.0;
const LIFT_SPEED_MAX_MPS: f64 = 2.5;

/// One lift ride: a smooth speed-up to a top speed, a cruise and a smooth stop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ride {
    pub start_s: f64,
    /// Signed travel, m.
    pub height_m: f64,
    speed_mps: f64,
    /// Duration of the speed-up (and of the stop), and of the cruise, s.
    ramp_s: f64,
    cruise_s: f64,
}

impl Ride {
    pub fn new(start_s: f64, height_m: f64) -> Self {
        let h = height_m.abs();
        // The speed-up is v * ease(u): its peak acceleration is 2 v / ramp.
        let mut v = (0.25 * h).clamp(LIFT_SPEED_MIN_MPS, LIFT_SPEED_MAX_MPS);
        let mut ramp = 2.0 * v / LIFT_ACCEL_MPS2;
        if v * ramp > h {
            // Too short to reach it: up and straight down again.
            v = (h * LIFT_ACCEL_MPS2 / 2.0).sqrt();
            ramp = 2.0 * v / LIFT_ACCEL_MPS2;
        }
        Self {
            start_s,
            height_m,
            speed_mps: v,
            ramp_s: ramp,
            cruise_s: ((h - v * ramp) / v.max(1e-9)).max(0.0),
        }
    }

    pub fn duration_s(&self) -> f64 {
        2.0 * self.ramp_s + self.cruise_s
    }

    /// (displacement, velocity, acceleration) upwards at `t_s`.
    pub fn at(&self, t_s: f64) -> (f64, f64, f64) {
        let sg = self.height_m.signum();
        let (v, r) = (self.speed_mps, self.ramp_s);
        // Within a ramp: speed v ease(u), distance v r (u^2/2 + (cos 2 pi u - 1)/(4 pi^2)).
        let ramp = |u: f64| {
            let d = v * r * (u * u / 2.0 + ((TAU * u).cos() - 1.0) / (TAU * TAU));
            let vel = v * (u - (TAU * u).sin() / TAU);
            let acc = v / r * (1.0 - (TAU * u).cos());
            (d, vel, acc)
        };
        let t = t_s - self.start_s;
        if t <= 0.0 {
            return (0.0, 0.0, 0.0);
        }
        let total = self.duration_s();
        if t >= total {
            return (self.height_m, 0.0, 0.0);
        }
        let (d, vel, acc) = if t < r {
            ramp(t / r)
        } else if t < r + self.cruise_s {
            (v * r / 2.0 + v * (t - r), v, 0.0)
        } else {
            let (d, vel, acc) = ramp((total - t) / r);
            (self.height_m.abs() - d, vel, -acc)
        };
        (sg * d, sg * vel, sg * acc)
    }
}
