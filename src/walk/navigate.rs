//! Batch navigation: a walk's samples through the navigation loop, once, keeping the
//! track; and what the track says at a time.

use std::path::PathBuf;

use nalgebra::Vector3;

use super::{Walk, describe_compensation};
use crate::imu::recording::RecordingHeader;
use crate::nav::Navigator;
use crate::nav::{Footfall, GnssFix, ImuSample, MotionClass, NavConfig, NavEvent};

/// What of the track a navigation keeps: every sample's position, or a thinned track,
/// plus the exact positions at times asked for in advance (marks, truth waypoints).
/// A thinned track is what keeps a long walk's memory flat.
#[derive(Debug, Clone, Default)]
pub struct TrackKeep {
    /// At most this many track points a second (the first and the last always); `None`
    /// keeps every navigated sample.
    pub rate_hz: Option<f64>,
    /// Times whose position [`Walk::position_at`] gives exactly as from the full
    /// track.
    pub at: Vec<f64>,
}

impl TrackKeep {
    pub fn every_sample() -> Self {
        Self::default()
    }

    pub fn thinned(rate_hz: f64) -> Self {
        Self {
            rate_hz: Some(rate_hz),
            at: Vec::new(),
        }
    }

    pub fn with_times(mut self, times: impl IntoIterator<Item = f64>) -> Self {
        self.at.extend(times);
        self
    }
}

/// Track points: (time, position).
type Points = Vec<(f64, Vector3<f64>)>;

/// Builds the kept track as positions arrive, in time order.
struct TrackBuilder {
    min_dt: Option<f64>,
    points: Vec<(f64, Vector3<f64>)>,
    prev: Option<(f64, Vector3<f64>)>,
    queries: Vec<f64>,
    next_query: usize,
    exact: Vec<(f64, Vector3<f64>)>,
}

impl TrackBuilder {
    fn new(keep: &TrackKeep) -> Self {
        let mut queries: Vec<f64> = keep.at.iter().copied().filter(|t| !t.is_nan()).collect();
        queries.sort_by(f64::total_cmp);
        queries.dedup();
        Self {
            min_dt: keep.rate_hz.map(|r| 1.0 / r - 1e-9),
            points: Vec::new(),
            prev: None,
            exact: Vec::with_capacity(queries.len()),
            queries,
            next_query: 0,
        }
    }

    fn push(&mut self, t: f64, p: Vector3<f64>) {
        // The queries this point settles, as interpolation in the full track would:
        // up to the first point, the first position; between two points, the line.
        while let Some(&q) = self.queries.get(self.next_query) {
            let v = match self.prev {
                None if q <= t => p,
                Some((t0, p0)) if q < t => {
                    let a = if t > t0 { (q - t0) / (t - t0) } else { 0.0 };
                    p0 + (p - p0) * a
                }
                _ => break,
            };
            self.exact.push((q, v));
            self.next_query += 1;
        }
        let keep = match (self.min_dt, self.points.last()) {
            (None, _) | (_, None) => true,
            (Some(d), Some((lt, _))) => t - lt >= d,
        };
        if keep {
            self.points.push((t, p));
        }
        self.prev = Some((t, p));
    }

    fn finish(mut self) -> (Points, Points) {
        if let Some((t, p)) = self.prev {
            // Past the last point: the last position.
            for &q in &self.queries[self.next_query..] {
                self.exact.push((q, p));
            }
            if self.points.last().is_some_and(|(lt, _)| *lt != t) {
                self.points.push((t, p));
            }
        }
        (self.points, self.exact)
    }
}

/// Track points thinned to at most `rate_hz` a second (the first and last kept), as a
/// navigation that keeps its track at that rate would keep them.
pub(super) fn thin(points: &[(f64, Vector3<f64>)], rate_hz: f64) -> Points {
    let mut b = TrackBuilder::new(&TrackKeep::thinned(rate_hz));
    for (t, p) in points {
        b.push(*t, *p);
    }
    b.finish().0
}

/// Runs samples through a fresh navigation loop, keeping every sample's position (a
/// walk with no recording behind it: `Walk::load` adds that).
pub fn navigate(samples: &[ImuSample], cfg: &NavConfig, rate_hz: f64) -> Walk {
    navigate_with_fixes(samples, &[], cfg, rate_hz)
}

/// [`navigate`], with GNSS fixes (sorted by time, on the samples' clock).
pub fn navigate_with_fixes(
    samples: &[ImuSample],
    fixes: &[GnssFix],
    cfg: &NavConfig,
    rate_hz: f64,
) -> Walk {
    navigate_stream(
        samples.iter().copied(),
        fixes,
        cfg,
        rate_hz,
        &TrackKeep::every_sample(),
        &mut |_, _| {},
    )
}

/// Runs a stream of samples through a fresh navigation loop, keeping what `keep` says
/// of the track; `each` sees every navigated position (time, position) as it comes.
/// Each GNSS fix of `fixes` (in time order, on the samples' clock) goes in before the
/// first sample of its time or later, as a live session hands it over.
/// Memory does not grow with the number of samples, only with footfalls and the kept
/// track.
pub fn navigate_stream(
    samples: impl Iterator<Item = ImuSample>,
    fixes: &[GnssFix],
    cfg: &NavConfig,
    rate_hz: f64,
    keep: &TrackKeep,
    each: &mut dyn FnMut(f64, &Vector3<f64>),
) -> Walk {
    navigate_checked(samples, fixes, &[], cfg, rate_hz, keep, each)
}

/// [`navigate_stream`] with check-ins (in time order, on the samples' clock): each goes
/// in after the last sample before its time, as a live session takes it.
pub fn navigate_checked(
    samples: impl Iterator<Item = ImuSample>,
    fixes: &[GnssFix],
    check_ins: &[crate::nav::CheckIn],
    cfg: &NavConfig,
    rate_hz: f64,
    keep: &TrackKeep,
    each: &mut dyn FnMut(f64, &Vector3<f64>),
) -> Walk {
    let mut check_ins = check_ins.iter().peekable();
    let mut shifts: Vec<(f64, Vector3<f64>)> = Vec::new();
    let mut nav = Navigator::new(cfg.clone(), rate_hz);
    let mut track = TrackBuilder::new(keep);
    let mut aligned = false;
    let mut last_t: Option<f64> = None;
    let mut record = |nav: &Navigator, aligned: bool| {
        let p = nav.pipeline();
        if aligned && last_t.is_none_or(|t| t != p.time_s()) {
            let (t, pos) = (p.time_s(), p.position_n());
            last_t = Some(t);
            each(t, &pos);
            track.push(t, pos);
        }
    };
    let started = |ev: &[NavEvent]| ev.iter().any(|e| matches!(e, NavEvent::Aligned { .. }));
    let (mut n, mut first_t, mut end_t) = (0usize, None, 0.0);
    let mut fixes = fixes.iter().peekable();
    for s in samples {
        n += 1;
        while let Some(f) = fixes.next_if(|f| f.t_s <= s.t_s) {
            nav.push_fix(*f);
        }
        first_t.get_or_insert(s.t_s);
        end_t = s.t_s;
        aligned |= started(nav.push(&s));
        while let Some(c) = check_ins.next_if(|c| c.t_s <= s.t_s + 5e-5) {
            if let Some(done) = nav.check_in(c) {
                let t = nav.pipeline().time_s();
                shifts.push((t, Vector3::new(done.shift_xy_m[0], done.shift_xy_m[1], 0.0)));
            }
        }
        record(&nav, aligned);
    }
    for f in fixes {
        nav.push_fix(*f);
    }
    // The delay line flushes several samples at once: record the final position.
    aligned |= started(nav.finish());
    record(&nav, aligned);
    let (track, exact) = track.finish();
    let p = nav.pipeline();
    let unaligned_reason = if p.aligned() {
        None
    } else {
        Some(p.unaligned_reason().unwrap_or_else(|| {
            "the foot never came to rest (no standstill and no stance to start from)".into()
        }))
    };
    let first_t = first_t.unwrap_or(0.0);
    let mut w = Walk {
        recording: PathBuf::new(),
        header: RecordingHeader::new(rate_hz, "", ""),
        samples: n,
        first_sample_t_s: first_t,
        duration_s: end_t - first_t,
        marks: Vec::new(),
        events: Vec::new(),
        calibration: describe_compensation(cfg),
        track,
        track_rate_hz: keep.rate_hz,
        exact,
        final_state: p.snapshot(),
        standstills: nav.standstills,
        standstill_s: nav.standstill_s,
        gaps: nav.gaps as usize,
        footfalls: nav.take_footfalls(),
        unaligned_reason,
        start_uncertainty: cfg.uncertainty.at_start(),
    };
    w.smooth(&shifts);
    w
}

impl Walk {
    /// Each check-in's correction (its time, the move it made) spread back over the
    /// track since the check-in before it (or the start), in proportion to the
    /// distance walked: the past moves with the correction, not only the future. The
    /// positions after a check-in already carry it.
    pub fn smooth(&mut self, shifts: &[(f64, Vector3<f64>)]) {
        if shifts.is_empty() {
            return;
        }
        // The odometer at each footfall, to interpolate the distance walked at any time.
        let mut odo = Vec::with_capacity(self.footfalls.len());
        let mut d = 0.0;
        for f in &self.footfalls {
            d += f.stride_length_m;
            odo.push((f.t_s, d));
        }
        let dist_at = |t: f64| -> f64 {
            let i = odo.partition_point(|(ft, _)| *ft <= t);
            match (i.checked_sub(1).map(|j| odo[j]), odo.get(i)) {
                (None, _) => 0.0,
                (Some((_, d0)), None) => d0,
                (Some((t0, d0)), Some(&(t1, d1))) if t1 > t0 => {
                    d0 + (d1 - d0) * (t - t0) / (t1 - t0)
                }
                (Some((_, d0)), Some(_)) => d0,
            }
        };
        let first = self.track.first().map_or(self.first_sample_t_s, |p| p.0);
        let mut from = first;
        let mut spans = Vec::with_capacity(shifts.len());
        for &(t, shift) in shifts {
            let (d0, d1) = (dist_at(from), dist_at(t));
            spans.push((from, t, d0, d1, shift));
            from = t;
        }
        let moved = |t: f64| -> Vector3<f64> {
            for &(a, b, d0, d1, shift) in &spans {
                if t > a && t < b {
                    let f = if d1 > d0 {
                        ((dist_at(t) - d0) / (d1 - d0)).clamp(0.0, 1.0)
                    } else {
                        (t - a) / (b - a)
                    };
                    return shift * f;
                }
            }
            Vector3::zeros()
        };
        for (t, p) in self.track.iter_mut().chain(self.exact.iter_mut()) {
            *p += moved(*t);
        }
        for f in &mut self.footfalls {
            f.position_n += moved(f.t_s);
        }
    }

    /// Position at time `t` (linear interpolation in the full track; clamped to the
    /// ends). Exact for the times the navigation was asked to keep; other times are
    /// interpolated in the kept (perhaps thinned) track.
    pub fn position_at(&self, t: f64) -> Vector3<f64> {
        if let Ok(i) = self.exact.binary_search_by(|(q, _)| q.total_cmp(&t)) {
            return self.exact[i].1;
        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nav::CheckIn;

    /// A check-in as the foot lands, before that stance's footfall is counted, loses
    /// nothing of the stride under way: the steps and the distance walked are as
    /// without it (once, a check-in set the stride's start to the checked-in position:
    /// the stride walked so far left the odometer and, short, the step count).
    #[test]
    fn a_check_in_as_the_foot_lands_keeps_the_stride_under_way() {
        let (h, rec) = crate::imu::recording::parse_pdr_recording(
            include_str!("../../assets/demo/walk.csv"),
            std::path::Path::new("walk.csv"),
        )
        .unwrap();
        let cfg = NavConfig::default();
        let plain = navigate(&rec.samples, &cfg, h.rate_hz);
        // Every tenth footfall, a check-in 30 ms before its stance instant, at the
        // walk's own position then, a metre off to the side and known to 0.1 m.
        let check_ins: Vec<CheckIn> = plain
            .footfalls
            .iter()
            .skip(5)
            .step_by(10)
            .map(|f| {
                let t = f.t_s - 0.03;
                let p = plain.position_at(t);
                CheckIn {
                    t_s: t,
                    x_m: p.x + 1.0,
                    y_m: p.y,
                    sigma_m: 0.1,
                    floor: None,
                }
            })
            .collect();
        assert!(check_ins.len() >= 8);
        let checked = navigate_checked(
            rec.samples.iter().copied(),
            &[],
            &check_ins,
            &cfg,
            h.rate_hz,
            &TrackKeep::every_sample(),
            &mut |_, _| {},
        );
        let (a, b) = (&plain.final_state, &checked.final_state);
        assert_eq!(a.steps, b.steps);
        assert!(
            (a.distance_m - b.distance_m).abs() < 0.01 * a.distance_m,
            "{} m without check-ins, {} m with",
            a.distance_m,
            b.distance_m
        );
    }
}
