//! The exported track of a walk: positions relative to its start, times from its
//! start time, and the thinned path with every footfall among its points in time order
//! (GPX and KML draw the walk once, footfalls included).

use nalgebra::Vector3;

use super::Walk;
use super::time::{iso_ms, parse_iso};

/// Where and when: a walk's start position and start time.
pub struct Ctx {
    pub t0: Option<f64>,
    pub origin_xyz: Vector3<f64>,
}

impl Ctx {
    pub fn new(w: &Walk) -> Ctx {
        Ctx {
            t0: w.started_utc().and_then(parse_iso),
            origin_xyz: w.start(),
        }
    }

    /// Position relative to the start of the walk.
    pub fn rel(&self, p: &Vector3<f64>) -> Vector3<f64> {
        p - self.origin_xyz
    }

    pub fn time(&self, t_s: f64) -> Option<String> {
        self.t0.map(|t0| iso_ms(t0 + t_s))
    }
}

/// A point of the exported track: its time on the recording's clock, its position
/// (navigation frame), and the step number and floor when it is a footfall.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackPoint {
    pub t_s: f64,
    pub p: Vector3<f64>,
    pub step: Option<u64>,
    pub floor: Option<i32>,
    /// A footfall's honest uncertainty (local frame).
    pub uncertainty: Option<crate::nav::Uncertainty>,
}

/// The track thinned to `rate_hz` with every footfall among its points in time order
/// (a track point at a footfall's very time is that footfall).
pub fn track_points(w: &Walk, rate_hz: f64) -> Vec<TrackPoint> {
    let thinned = w.thinned(rate_hz);
    let mut out = Vec::with_capacity(thinned.len() + w.footfalls.len());
    let (mut i, mut j) = (0, 0);
    while i < thinned.len() || j < w.footfalls.len() {
        let take_fall = match (thinned.get(i), w.footfalls.get(j)) {
            (Some((t, _)), Some(f)) => f.t_s <= *t,
            (None, Some(_)) => true,
            _ => false,
        };
        if take_fall {
            let f = &w.footfalls[j];
            if thinned.get(i).is_some_and(|(t, _)| *t == f.t_s) {
                i += 1;
            }
            out.push(TrackPoint {
                t_s: f.t_s,
                p: f.position_n,
                step: Some(f.step),
                floor: Some(f.floor),
                uncertainty: Some(f.uncertainty),
            });
            j += 1;
        } else {
            let (t, p) = thinned[i];
            out.push(TrackPoint {
                t_s: t,
                p,
                step: None,
                floor: None,
                uncertainty: None,
            });
            i += 1;
        }
    }
    out
}
