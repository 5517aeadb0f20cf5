//! The geo-reference: a 2-D rigid fit (rotation and translation) of the walked track
//! onto the GNSS track, from the first good fixes.

use nalgebra::{Vector2, Vector3};

use super::{Georef, GnssConfig, GnssFix};
use crate::nav::geo::Origin;

/// Fixes whose time span is shorter than this count as one independent error draw:
/// a receiver's error (multipath, atmosphere) wanders over tens of seconds, so 30
/// fixes a second apart are not 30 independent measurements.
const CORRELATION_S: f64 = 30.0;
/// A fix this much farther from the fitted track than its own sigma says (and at least
/// `OUTLIER_MIN_M`) is not used for the fit.
const OUTLIER_SIGMA: f64 = 4.0;
const OUTLIER_MIN_M: f64 = 5.0;
/// At most this many fixes are kept for the fit (the newest after).
const MAX_PAIRS: usize = 4000;

/// The rigid 2-D transform `q = R(theta) p + t` that best fits the weighted pairs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rigid2 {
    pub theta_rad: f64,
    pub t: Vector2<f64>,
}

impl Rigid2 {
    pub fn apply(&self, p: &Vector2<f64>) -> Vector2<f64> {
        let (s, c) = self.theta_rad.sin_cos();
        Vector2::new(c * p.x - s * p.y, s * p.x + c * p.y) + self.t
    }
}

/// Least-squares rotation and translation of `p` onto `q`, weights `w` (Procrustes in
/// 2-D: closed form). `None` with fewer than two points or no spread.
pub fn fit_rigid_2d(p: &[Vector2<f64>], q: &[Vector2<f64>], w: &[f64]) -> Option<Rigid2> {
    let sw: f64 = w.iter().sum();
    if p.len() < 2 || p.len() != q.len() || p.len() != w.len() || sw <= 0.0 {
        return None;
    }
    let pc = p.iter().zip(w).map(|(x, wi)| x * *wi).sum::<Vector2<f64>>() / sw;
    let qc = q.iter().zip(w).map(|(x, wi)| x * *wi).sum::<Vector2<f64>>() / sw;
    let (mut sin, mut cos) = (0.0, 0.0);
    for ((a, b), wi) in p.iter().zip(q).zip(w) {
        let (a, b) = (a - pc, b - qc);
        sin += wi * (a.x * b.y - a.y * b.x);
        cos += wi * (a.x * b.x + a.y * b.y);
    }
    if sin == 0.0 && cos == 0.0 {
        return None;
    }
    let theta_rad = sin.atan2(cos);
    let r = Rigid2 {
        theta_rad,
        t: Vector2::zeros(),
    };
    Some(Rigid2 {
        theta_rad,
        t: qc - r.apply(&pc),
    })
}

#[derive(Debug, Clone, Copy)]
struct Pair {
    t_s: f64,
    /// Local position (navigation frame), m.
    p: Vector3<f64>,
    /// East, north, up from the anchor, m (up only when the fix had a height).
    q: Vector3<f64>,
    has_height: bool,
    /// Per-axis horizontal sigma, m.
    sigma_m: f64,
}

/// What offering a fix to the fit did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Offered {
    /// Kept for the fit, which is not ready yet.
    Kept,
    /// The fit is made: the local frame is on the earth.
    Fitted(Georef),
}

/// Collects good fixes beside the dead-reckoned positions of the same instants until
/// they span enough of the walk to fit the heading.
#[derive(Debug, Clone, Default)]
pub struct Georeferencer {
    anchor: Option<Origin>,
    pairs: Vec<Pair>,
    /// Fixes left out of a fit as outliers.
    pub outliers: u64,
}

impl Georeferencer {
    /// Offers a good fix taken at local position `p`; `sigma_h_m` is its horizontal
    /// accuracy (1 sigma, radial).
    pub fn offer(
        &mut self,
        fix: &GnssFix,
        p: &Vector3<f64>,
        sigma_h_m: f64,
        cfg: &GnssConfig,
    ) -> Offered {
        let h = fix.height_m.filter(|h| h.is_finite());
        let anchor = *self.anchor.get_or_insert(Origin {
            lat_deg: fix.lat_deg,
            lon_deg: fix.lon_deg,
            alt_m: h.unwrap_or(0.0),
            heading_deg: 90.0,
        });
        let q = anchor.enu_of(fix.lat_deg, fix.lon_deg, h.unwrap_or(anchor.alt_m));
        if self.pairs.len() >= MAX_PAIRS {
            self.pairs.remove(0);
        }
        self.pairs.push(Pair {
            t_s: fix.t_s,
            p: *p,
            q,
            has_height: h.is_some(),
            sigma_m: (sigma_h_m / std::f64::consts::SQRT_2).max(0.05),
        });
        match self.try_fit(cfg) {
            Some(g) => Offered::Fitted(g),
            None => Offered::Kept,
        }
    }

    fn spread_m(&self) -> f64 {
        let Some(first) = self.pairs.first() else {
            return 0.0;
        };
        self.pairs
            .iter()
            .map(|x| (x.p - first.p).xy().norm())
            .fold(0.0, f64::max)
    }

    fn fit(&self) -> Option<(Rigid2, Vec<f64>)> {
        let p: Vec<Vector2<f64>> = self.pairs.iter().map(|x| x.p.xy()).collect();
        let q: Vec<Vector2<f64>> = self.pairs.iter().map(|x| x.q.xy()).collect();
        let w: Vec<f64> = self
            .pairs
            .iter()
            .map(|x| 1.0 / (x.sigma_m * x.sigma_m))
            .collect();
        let r = fit_rigid_2d(&p, &q, &w)?;
        let res = p
            .iter()
            .zip(&q)
            .map(|(a, b)| (r.apply(a) - b).norm())
            .collect();
        Some((r, res))
    }

    fn try_fit(&mut self, cfg: &GnssConfig) -> Option<Georef> {
        if self.pairs.len() < 5 || self.spread_m() < cfg.fit_min_m {
            return None;
        }
        // Leave out the fixes far off the fitted track, the worst first (one far fix
        // pulls the whole fit towards it), and fit again.
        let limit =
            |x: &Pair| (OUTLIER_SIGMA * x.sigma_m * std::f64::consts::SQRT_2).max(OUTLIER_MIN_M);
        for _ in 0..(self.pairs.len() / 10).max(1) {
            let (_, res) = self.fit()?;
            let worst = (0..res.len())
                .filter(|&i| res[i] > limit(&self.pairs[i]))
                .max_by(|&i, &j| res[i].total_cmp(&res[j]));
            let Some(i) = worst else { break };
            self.pairs.remove(i);
            self.outliers += 1;
        }
        // A track that still does not fit rigidly (the dead reckoning turned while the
        // fixes were collected): the oldest fixes go, until the rest fit.
        let (_, res) = self.fit()?;
        let med = |mut v: Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        let typical_sigma = med(self.pairs.iter().map(|x| x.sigma_m).collect());
        if med(res) > 2.0 * std::f64::consts::SQRT_2 * typical_sigma {
            let drop = (self.pairs.len() / 10).max(1);
            self.pairs.drain(..drop);
            return None;
        }
        if self.pairs.len() < 5 || self.spread_m() < cfg.fit_min_m {
            return None;
        }
        let (r, res) = self.fit()?;
        let n = self.pairs.len() as f64;
        let rms = (res.iter().map(|x| x * x).sum::<f64>() / (2.0 * n)).sqrt();
        // Per-axis sigma of each fix: what it says, or what the residuals show.
        let s: Vec<f64> = self.pairs.iter().map(|x| x.sigma_m.max(rms)).collect();
        let sw: f64 = s.iter().map(|si| 1.0 / (si * si)).sum();
        let pc = self
            .pairs
            .iter()
            .zip(&s)
            .map(|(x, si)| x.p.xy() / (si * si))
            .sum::<Vector2<f64>>()
            / sw;
        let spread: f64 = self
            .pairs
            .iter()
            .zip(&s)
            .map(|(x, si)| (x.p.xy() - pc).norm_squared() / (si * si))
            .sum();
        let (t0, t1) = (
            self.pairs.first().map_or(0.0, |x| x.t_s),
            self.pairs.last().map_or(0.0, |x| x.t_s),
        );
        let independent = ((t1 - t0) / CORRELATION_S + 1.0).min(n);
        let inflate = n / independent;
        let var_theta = inflate / spread.max(1e-12);
        let heading_sigma_deg = var_theta.sqrt().to_degrees();
        let var_pos = inflate / sw + var_theta * pc.norm_squared();
        let position_sigma_m = (2.0 * var_pos).sqrt();
        if heading_sigma_deg > cfg.fit_max_heading_sigma_deg
            || position_sigma_m > cfg.fit_max_origin_sigma_m
        {
            return None;
        }
        let heights: Vec<f64> = self
            .pairs
            .iter()
            .filter(|x| x.has_height)
            .map(|x| x.q.z - x.p.z)
            .collect();
        let dz = if heights.is_empty() {
            0.0
        } else {
            heights.iter().sum::<f64>() / heights.len() as f64
        };
        let anchor = self.anchor?;
        let (lat_deg, lon_deg, alt_m) = anchor.geodetic(&Vector3::new(r.t.x, r.t.y, dz));
        let heading_deg = (90.0 - r.theta_rad.to_degrees()).rem_euclid(360.0);
        Some(Georef {
            origin: Origin {
                lat_deg,
                lon_deg,
                alt_m,
                heading_deg,
            },
            position_sigma_m,
            heading_sigma_deg,
            t_s: t1,
            fixes: self.pairs.len(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn procrustes_recovers_a_rotation_and_shift() {
        let truth = Rigid2 {
            theta_rad: 0.7,
            t: Vector2::new(12.0, -3.0),
        };
        let p: Vec<Vector2<f64>> = (0..20)
            .map(|i| Vector2::new(i as f64 * 2.0, (i as f64 * 0.3).sin() * 5.0))
            .collect();
        let q: Vec<Vector2<f64>> = p.iter().map(|x| truth.apply(x)).collect();
        let r = fit_rigid_2d(&p, &q, &vec![1.0; p.len()]).unwrap();
        assert!((r.theta_rad - 0.7).abs() < 1e-12 && (r.t - truth.t).norm() < 1e-9);
        assert!(fit_rigid_2d(&p[..1], &q[..1], &[1.0]).is_none());
    }

    fn fix_at(o: &Origin, p: &Vector3<f64>, t_s: f64) -> GnssFix {
        let (lat_deg, lon_deg, h) = o.geodetic(p);
        GnssFix {
            t_s,
            utc_s: None,
            lat_deg,
            lon_deg,
            height_m: Some(h),
            eph_m: Some(2.0),
            epv_m: Some(3.0),
            hdop: None,
            mode: super::super::FixMode::ThreeD,
            sats: Some(9),
        }
    }

    #[test]
    fn a_straight_walk_places_the_frame_and_leaves_out_a_far_fix() {
        let o = Origin::parse("52.1,-1.2,80,37").unwrap();
        let cfg = GnssConfig::default();
        let mut g = Georeferencer::default();
        let mut out = None;
        for i in 0..120 {
            let p = Vector3::new(20.0 + i as f64 * 1.2, 0.3 * (i as f64 * 0.2).sin(), 0.0);
            let mut f = fix_at(&o, &p, i as f64);
            if i == 10 {
                // 100 km away.
                f.lat_deg += 0.9;
            }
            if let Offered::Fitted(r) = g.offer(&f, &p, 2.0, &cfg) {
                out = Some(r);
                break;
            }
        }
        let r = out.expect("fitted");
        assert_eq!(g.outliers, 1);
        assert!((r.origin.heading_deg - 37.0).abs() < 1e-3, "{r:?}");
        let (e, n) = crate::nav::geo::east_north_m(
            (o.lat_deg, o.lon_deg),
            (r.origin.lat_deg, r.origin.lon_deg),
        );
        assert!(
            e.hypot(n) < 0.01 && (r.origin.alt_m - 80.0).abs() < 1e-3,
            "{r:?}"
        );
        assert!(r.heading_sigma_deg > 0.0 && r.heading_sigma_deg <= cfg.fit_max_heading_sigma_deg);
    }
}
