//! Lift rides: the foot stands still while the lift carries it up or down. The stance
//! updates hold the velocity at zero, so the ride is found afterwards: over each span
//! of rest the vertical acceleration is integrated twice, the velocity's drift (the
//! accelerometer's bias) taken out by the rest at both ends, and a displacement of
//! over a metre with a lift's acceleration pulses and speed is a ride.

use std::collections::VecDeque;

use super::*;

/// The gyro under this: the foot is at rest (a lift does not turn it), rad/s.
const REST_GYRO_RPS: f64 = 0.3;
/// Rests shorter than this hold no ride (a lift's doors alone take longer), s.
const MIN_REST_S: f64 = 4.0;
/// The longest rest kept for a ride, s (the newest part of longer ones).
const MAX_REST_S: f64 = 180.0;
/// A ride: at least this far, this fast at its peak, and pulses this strong (about
/// 0.02-0.3 g; walking in place and swaying stay well under the speed).
const MIN_RIDE_M: f64 = 1.0;
const MIN_RIDE_SPEED_MPS: f64 = 0.3;
const RIDE_ACCEL_MPS2: (f64, f64) = (0.2, 3.0);
/// The pulses are judged on a moving mean of this length, s.
const PULSE_WINDOW_S: f64 = 0.5;

#[derive(Debug, Clone, Default)]
pub(super) struct LiftState {
    /// (dt, vertical acceleration) of the current rest.
    rest: VecDeque<(f64, f64)>,
    rest_s: f64,
    /// The filter's height when the rest began.
    z_start: f64,
}

/// A ride found in a rest: its displacement, and its peak speed and acceleration.
fn ride_in(rest: &VecDeque<(f64, f64)>, rest_s: f64) -> Option<f64> {
    if rest_s < MIN_REST_S {
        return None;
    }
    // Velocity at each sample, then its drift over the rest removed (the foot was at
    // rest at both ends: a constant bias shows as a velocity growing linearly).
    let mut v = 0.0;
    let mut t = 0.0;
    let mut vs = Vec::with_capacity(rest.len());
    for &(dt, a) in rest {
        v += a * dt;
        t += dt;
        vs.push((t, v));
    }
    let v_end = v;
    let (mut z, mut peak_v) = (0.0, 0.0f64);
    let mut prev_t = 0.0;
    for &(ti, vi) in &vs {
        let vc = vi - v_end * ti / t;
        z += vc * (ti - prev_t);
        prev_t = ti;
        peak_v = peak_v.max(vc.abs());
    }
    if z.abs() < MIN_RIDE_M || peak_v < MIN_RIDE_SPEED_MPS {
        return None;
    }
    // The pulses: a moving mean of the acceleration (bias removed).
    let bias = v_end / t;
    let n = rest.len();
    let w = ((PULSE_WINDOW_S / (t / n as f64)).round() as usize).clamp(1, n);
    let (mut sum, mut peak_a) = (0.0, 0.0f64);
    for (i, &(_, a)) in rest.iter().enumerate() {
        sum += a - bias;
        if i >= w {
            sum -= rest[i - w].1 - bias;
        }
        if i + 1 >= w {
            peak_a = peak_a.max((sum / w as f64).abs());
        }
    }
    (RIDE_ACCEL_MPS2.0..=RIDE_ACCEL_MPS2.1)
        .contains(&peak_a)
        .then_some(z)
}

impl Pipeline {
    /// After a sample's updates: a rest goes on, or ends (and may have been a ride).
    pub(super) fn track_lift(
        &mut self,
        s: &Prepared,
        zupt: bool,
        w: &Vector3<f64>,
        a_up: f64,
        ev: &mut Vec<NavEvent>,
    ) {
        let Some(nav) = self.nav.as_mut() else { return };
        let l = &mut self.lift;
        if zupt && w.norm() < REST_GYRO_RPS && s.dt_s <= self.cfg.max_bridge_s {
            if l.rest.is_empty() {
                l.z_start = nav.sd.p_n.z;
                l.rest_s = 0.0;
            }
            l.rest.push_back((s.dt_s, a_up));
            l.rest_s += s.dt_s;
            while l.rest_s > MAX_REST_S {
                if let Some((dt, _)) = l.rest.pop_front() {
                    l.rest_s -= dt;
                }
            }
            return;
        }
        if l.rest.is_empty() {
            return;
        }
        let ride = ride_in(&l.rest, l.rest_s);
        l.rest.clear();
        let Some(dz) = ride.map(|dz| self.floors.snap_ride(dz)) else {
            return;
        };
        // What the filter's height did over the rest is replaced by the ride.
        let moved = nav.sd.p_n.z - l.z_start;
        nav.sd.p_n.z += dz - moved;
        nav.last_fall_p.z += dz - moved;
        let sigma = 0.05 * dz.abs() + 0.05;
        nav.kf.cov.b[P][P][(2, 2)] += sigma * sigma;
        let floor = self.floors.on_lift(nav.sd.p_n.z);
        ev.push(NavEvent::Lift {
            t_s: s.t_s,
            dz_m: dz,
            floor,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ride_and_a_biased_rest() {
        let dt = 0.005;
        // 3 s still, up 6 m (1 m/s^2 for 1.5 s, 1.5 m/s cruise, -1 m/s^2), 2 s still,
        // all with a 0.05 m/s^2 bias.
        let mut rest = VecDeque::new();
        let mut push = |secs: f64, a: f64| {
            for _ in 0..(secs / dt).round() as usize {
                rest.push_back((dt, a + 0.05));
            }
        };
        push(3.0, 0.0);
        push(1.5, 1.0);
        push(2.5, 0.0);
        push(1.5, -1.0);
        push(2.0, 0.0);
        let t: f64 = rest.iter().map(|r| r.0).sum();
        let z = ride_in(&rest, t).unwrap();
        assert!((z - 6.0).abs() < 0.05, "{z}");
        // The bias alone is no ride.
        let still: VecDeque<(f64, f64)> = (0..2000).map(|_| (dt, 0.05)).collect();
        assert!(ride_in(&still, 10.0).is_none());
    }
}
