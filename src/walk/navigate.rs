//! Batch navigation: a walk's samples through the navigation loop, once, keeping the
//! track; and what the track says at a time.

use std::path::PathBuf;

use nalgebra::Vector3;

use super::{Walk, describe_compensation};
use crate::imu::recording::RecordingHeader;
use crate::nav::{Footfall, ImuSample, MotionClass, NavConfig, NavEvent};
use crate::session::Navigator;

/// Runs samples through a fresh navigation loop, keeping the track (a walk with no
/// recording behind it: `Walk::load` adds that).
pub fn navigate(samples: &[ImuSample], cfg: &NavConfig, rate_hz: f64) -> Walk {
    let mut nav = Navigator::new(cfg.clone(), rate_hz);
    let mut track = Vec::with_capacity(samples.len());
    let mut aligned = false;
    let record = |nav: &Navigator, aligned: bool, track: &mut Vec<(f64, Vector3<f64>)>| {
        let p = nav.pipeline();
        if aligned && track.last().is_none_or(|(t, _)| *t != p.time_s()) {
            track.push((p.time_s(), p.position_n()));
        }
    };
    let started = |ev: &[NavEvent]| ev.iter().any(|e| matches!(e, NavEvent::Aligned { .. }));
    for s in samples {
        aligned |= started(nav.push(s));
        record(&nav, aligned, &mut track);
    }
    // The delay line flushes several samples at once: record the final position.
    aligned |= started(nav.finish());
    record(&nav, aligned, &mut track);
    let p = nav.pipeline();
    let unaligned_reason = if p.aligned() {
        None
    } else {
        Some(p.unaligned_reason().unwrap_or_else(|| {
            "the foot never came to rest (no standstill and no stance to start from)".into()
        }))
    };
    Walk {
        recording: PathBuf::new(),
        header: RecordingHeader::new(rate_hz, "", ""),
        samples: samples.len(),
        marks: Vec::new(),
        calibration: describe_compensation(cfg),
        track,
        final_state: p.snapshot(),
        standstills: nav.standstills,
        standstill_s: nav.standstill_s,
        gaps: nav.gaps as usize,
        footfalls: nav.take_footfalls(),
        unaligned_reason,
    }
}

impl Walk {
    /// Position at time `t` (linear interpolation; clamped to the ends).
    pub fn position_at(&self, t: f64) -> Vector3<f64> {
        let tr = &self.track;
        let (Some(first), Some(last)) = (tr.first(), tr.last()) else {
            return Vector3::zeros();
        };
        if t.is_nan() || t <= first.0 {
            return first.1;
        }
        if t >= last.0 {
            return last.1;
        }
        let i = tr
            .partition_point(|(ti, _)| *ti <= t)
            .clamp(1, tr.len() - 1);
        let (t0, p0) = tr[i - 1];
        let (t1, p1) = tr[i];
        let a = if t1 > t0 { (t - t0) / (t1 - t0) } else { 0.0 };
        p0 + (p1 - p0) * a
    }

    /// Share of the walk's time in each motion class: each stride's time goes to its
    /// class, standstills to `still`. Classes never seen are left out.
    pub fn motion_fractions(&self) -> std::collections::BTreeMap<MotionClass, f64> {
        let mut m = std::collections::BTreeMap::new();
        if self.standstill_s > 0.0 {
            m.insert(MotionClass::Still, self.standstill_s);
        }
        for f in &self.footfalls {
            *m.entry(f.motion).or_insert(0.0) += f.stride_time_s;
        }
        let total: f64 = m.values().sum();
        if total > 0.0 {
            for v in m.values_mut() {
                *v /= total;
            }
        }
        m
    }

    /// Odometer reading at time `t` (footfalls up to and including t).
    pub fn distance_at(&self, t: f64) -> f64 {
        odometer_at(&self.footfalls, t)
    }
}

/// The odometer at time `t`: stride lengths of the footfalls up to and including t.
pub fn odometer_at(footfalls: &[Footfall], t: f64) -> f64 {
    footfalls
        .iter()
        .take_while(|f| f.t_s <= t)
        .map(|f| f.stride_length_m)
        .sum()
}
