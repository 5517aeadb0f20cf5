//! How honest the stated uncertainty is: the share of truth waypoints whose horizontal
//! error (after the same alignment as the RMSE) lies inside the stated 95 % circle, and
//! how large that circle is. Both tracks are taken relative to the first waypoint, so
//! the uncertainty is too: the variance at a waypoint less the variance at the first,
//! and the point's own error (white: see `UncertaintyConfig::point_sigma_m`) at both.

use nalgebra::Vector2;

use crate::walk::Walk;

/// A waypoint's estimate and truth, both relative to the first waypoint.
pub type Pair = (Vector2<f64>, Vector2<f64>);

/// The coverage of one recording's waypoints.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Coverage {
    /// Waypoints inside their stated 95 % circle, of those scored (all but the first,
    /// which is the alignment's own point).
    pub inside: usize,
    pub scored: usize,
    /// The stated 95 % radius at each scored waypoint, m.
    pub radii_m: Vec<f64>,
    /// The horizontal error at each, m.
    pub errors_m: Vec<f64>,
}

impl Coverage {
    pub fn share(&self) -> f64 {
        if self.scored == 0 {
            f64::NAN
        } else {
            self.inside as f64 / self.scored as f64
        }
    }
}

/// The coverage of the waypoints at `times` whose errors (aligned) are `errors_m`.
pub fn coverage(walk: &Walk, times: &[f64], errors_m: &[f64]) -> Coverage {
    let Some(&t0) = times.first() else {
        return Coverage::default();
    };
    let v0 = walk.uncertainty_at(t0).h_drms_m.powi(2);
    let point = walk.start_uncertainty.h_drms_m.powi(2);
    let mut c = Coverage::default();
    for (t, e) in times.iter().zip(errors_m).skip(1) {
        let drms = ((walk.uncertainty_at(*t).h_drms_m.powi(2) - v0).max(0.0) + 2.0 * point).sqrt();
        let r = crate::nav::uncertainty::CE95_PER_DRMS * drms;
        c.scored += 1;
        if *e <= r {
            c.inside += 1;
        }
        c.radii_m.push(r);
        c.errors_m.push(*e);
    }
    c
}

/// Both tracks relative to the first waypoint (estimate, truth), and the angle of the
/// single rotation of the estimate that fits the truth best.
pub fn aligned_pairs(walk: &Walk, wps: &[(f64, Vector2<f64>)]) -> (Vec<Pair>, f64) {
    let Some(&(w0, t0)) = wps.first() else {
        return (Vec::new(), 0.0);
    };
    let e0 = walk.position_at(w0).xy();
    let pairs: Vec<Pair> = wps
        .iter()
        .map(|(t, p)| {
            let e = walk.position_at(*t).xy() - e0;
            (e, p - t0)
        })
        .collect();
    // Best rotation angle: maximise sum t . R e  ->  atan2(sum e x t, sum e . t).
    let (mut sc, mut sd) = (0.0, 0.0);
    for (e, t) in &pairs {
        sd += e.dot(t);
        sc += e.x * t.y - e.y * t.x;
    }
    (pairs, sc.atan2(sd))
}
