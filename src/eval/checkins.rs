//! `pdr eval --check-ins EVERY_M`: the truth waypoint nearest each `EVERY_M` metres of
//! the truth's path is a check-in at its time (a surveyed mark the walker stands on),
//! so the check-ins' effect is measured on the other waypoints.
//!
//! The truth's frame is put in the walk's by the same alignment as the score (the
//! rotation that fits the walk without check-ins best, about the first waypoint): the
//! survey's frame as the walker's origin and heading at the door would give it.

use nalgebra::Vector2;

use crate::nav::CheckIn;
use crate::walk::Walk;

/// How well a surveyed mark the walker stands on is known, m (DRMS): the foot on it.
pub const MARK_SIGMA_M: f64 = 0.1;

/// The check-ins of a walk, and which waypoints they are.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Plan {
    pub check_ins: Vec<CheckIn>,
    /// Their indices in the waypoints.
    pub used: Vec<usize>,
}

/// A walker checks in standing on the mark: a waypoint is one to check in at when the
/// foot is at rest there, by the truth: its neighbours are at least `FOOTPRINT_S` apart
/// (a survey of footprints: every waypoint is one) or the truth moves through it slower
/// than `REST_MPS` (a motion capture's 5 Hz samples, the foot on the floor).
fn at_rest(wps: &[(f64, Vector2<f64>)], i: usize) -> bool {
    const FOOTPRINT_S: f64 = 0.5;
    const REST_MPS: f64 = 0.3;
    let a = wps[i.saturating_sub(1)];
    let b = wps[(i + 1).min(wps.len() - 1)];
    let dt = b.0 - a.0;
    if dt <= 0.0 {
        return false;
    }
    let gap = (wps[i].0 - a.0).min(b.0 - wps[i].0);
    gap >= FOOTPRINT_S || (b.1 - a.1).norm() / dt < REST_MPS
}

/// The waypoint at rest nearest each `every_m` metres along the truth's path (not the
/// first; none where no waypoint at rest is within half of `every_m`).
pub fn plan(walk: &Walk, wps: &[(f64, Vector2<f64>)], every_m: f64) -> Plan {
    let mut out = Plan::default();
    if wps.len() < 2 || !(every_m.is_finite() && every_m > 0.0) {
        return out;
    }
    let (pairs, th) = super::coverage::aligned_pairs(walk, wps);
    let e0 = walk.position_at(wps[0].0).xy();
    // Truth (relative to the first waypoint) into the walk's frame: the inverse turn.
    let (s, c) = (-th).sin_cos();
    let mut along = Vec::with_capacity(wps.len());
    let mut d = 0.0;
    for (i, w) in wps.iter().enumerate() {
        if i > 0 {
            d += (w.1 - wps[i - 1].1).norm();
        }
        along.push(d);
    }
    let rest: Vec<usize> = (1..wps.len()).filter(|&i| at_rest(wps, i)).collect();
    let mut k = 1.0;
    while k * every_m <= d {
        let target = k * every_m;
        // The waypoint at rest nearest the target, within half the spacing of it.
        let i = rest
            .iter()
            .copied()
            .min_by(|&a, &b| {
                (along[a] - target)
                    .abs()
                    .total_cmp(&(along[b] - target).abs())
            })
            .filter(|&i| (along[i] - target).abs() <= every_m / 2.0);
        if let Some(i) = i.filter(|i| !out.used.contains(i)) {
            let t = pairs[i].1;
            let p = e0 + Vector2::new(c * t.x - s * t.y, s * t.x + c * t.y);
            out.check_ins.push(CheckIn {
                t_s: wps[i].0,
                x_m: p.x,
                y_m: p.y,
                sigma_m: MARK_SIGMA_M,
                floor: None,
            });
            out.used.push(i);
        }
        k += 1.0;
    }
    out
}
