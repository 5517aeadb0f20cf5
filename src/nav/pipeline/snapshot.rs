//! The latest state with everything derived, and the track's integrity.

use super::*;

impl Pipeline {
    /// The latest state with everything derived (cheap, but not free: call it at the
    /// UI's frame rate, not per sample).
    pub fn snapshot(&self) -> NavSnapshot {
        let mut snap = NavSnapshot {
            t_s: self.t_s,
            counters: self.counters,
            stance: self.stance,
            gnss: self.gnss.status,
            floor: self.floors.floor(),
            storey_m: self.floors.storey_m().0,
            storey_learned: self.floors.storey_m().1,
            lifts: self.floors.lifts,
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
        snap.moving_start = nav.moving_start;
        snap.motion = if nav.standstill {
            MotionClass::Still
        } else {
            nav.motion
        };
        let limit = no_footfall_limit_s(&nav.recent);
        let mut extra_var = nav.integrity_var_m2;
        let unreliable = if !nav.standstill && nav.t_since_zupt > limit {
            extra_var += (UNAIDED_DRIFT_MPS * (nav.t_since_zupt - limit)).powi(2);
            Some(Unreliable::NoFootfall {
                for_s: nav.t_since_zupt,
            })
        } else if nav.sd.v_n.norm() > 3.0 * MAX_STRIDE_SPEED_MPS {
            Some(Unreliable::ImplausibleSpeed {
                mps: nav.sd.v_n.norm(),
            })
        } else {
            nav.stride_flag
        };
        snap.drift = DriftStatus {
            heading_sigma_rad: cov[TH][TH][(2, 2)].max(0.0).sqrt(),
            position_sigma_m: (pp[(0, 0)] + pp[(1, 1)] + extra_var).max(0.0).sqrt(),
            vertical_sigma_m: pp[(2, 2)].max(0.0).sqrt(),
            position_cov_xy: [pp[(0, 0)], pp[(0, 1)], pp[(1, 1)]],
            gyro_bias_rps: nav.bg.into(),
            accel_bias_mps2: nav.ba.into(),
            since_bias_update_s: self.t_s - nav.last_bias_update_t,
            heading_aids: self.aids.status(),
            unreliable,
            uncertainty: nav.budget.at(
                &nav.sd.p_n,
                pp[(0, 0)] + pp[(1, 1)] + extra_var,
                pp[(2, 2)],
                cov[TH][TH][(2, 2)],
            ),
        };
        snap
    }
}

/// How long the foot may go without a stance while moving before the track is
/// unreliable: two typical strides, and at least `NO_FOOTFALL_MIN_S`.
pub(super) fn no_footfall_limit_s(recent: &VecDeque<(f64, f64)>) -> f64 {
    let n = recent.len();
    let typical = if n > 0 {
        recent.iter().map(|r| r.1).sum::<f64>() / n as f64
    } else {
        0.0
    };
    (NO_FOOTFALL_STRIDES * typical).max(NO_FOOTFALL_MIN_S)
}
