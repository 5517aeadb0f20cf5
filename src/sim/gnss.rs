//! A simulated GNSS receiver: fixes of the walker's true position with white noise and
//! a slowly wandering multipath bias, under open sky (`outdoors = true` legs); poor
//! fixes with honest large accuracy estimates near a door; none deeper inside.

use nalgebra::{Vector2, Vector3};
use serde::Deserialize;

use super::noise::Xorshift64;
use super::path::Path;
use super::walk::FootMotion;
use crate::nav::geo::Origin;
use crate::nav::{FixMode, GnssFix};

/// UTC of a simulated walk's start: 2026-01-01T00:00:00Z.
pub const SIM_START_UTC_S: f64 = 1_767_225_600.0;

/// `[gnss]` of a scenario file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GnssSpec {
    /// Where the simulated world's origin is, and the bearing of its x axis:
    /// `LAT,LON,ALT_M,HEADING_DEG`.
    pub origin: String,
    pub rate_hz: Option<f64>,
    /// White noise of each horizontal axis, 1 sigma, m (vertical: twice it).
    pub noise_m: Option<f64>,
    /// The multipath bias of each axis, 1 sigma, m, and its correlation time, s.
    pub multipath_m: Option<f64>,
    pub multipath_s: Option<f64>,
    /// Satellites in view under open sky.
    pub sats: Option<u32>,
    /// Indoors this close to open sky the receiver still fixes, poorly, m.
    pub door_m: Option<f64>,
}

/// The simulated receiver, validated.
#[derive(Debug, Clone, PartialEq)]
pub struct GnssSim {
    pub origin: Origin,
    pub rate_hz: f64,
    pub noise_m: f64,
    pub multipath_m: f64,
    pub multipath_s: f64,
    pub sats: u32,
    pub door_m: f64,
}

/// Error of a fix indoors near a door, per axis, 1 sigma, m.
const DOOR_NOISE_M: f64 = 10.0;

impl GnssSim {
    pub fn from_spec(s: &GnssSpec) -> Result<Self, (String, String)> {
        let origin = Origin::parse(&s.origin).map_err(|m| ("gnss.origin".to_string(), m))?;
        let g = Self {
            origin,
            rate_hz: s.rate_hz.unwrap_or(1.0),
            noise_m: s.noise_m.unwrap_or(1.5),
            multipath_m: s.multipath_m.unwrap_or(1.0),
            multipath_s: s.multipath_s.unwrap_or(60.0),
            sats: s.sats.unwrap_or(9),
            door_m: s.door_m.unwrap_or(10.0),
        };
        let checks = [
            ("gnss.rate_hz", g.rate_hz, 0.1..=20.0),
            ("gnss.noise_m", g.noise_m, 0.0..=100.0),
            ("gnss.multipath_m", g.multipath_m, 0.0..=100.0),
            ("gnss.multipath_s", g.multipath_s, 1.0..=10_000.0),
            ("gnss.sats", f64::from(g.sats), 0.0..=64.0),
            ("gnss.door_m", g.door_m, 0.0..=1000.0),
        ];
        for (k, v, r) in checks {
            crate::nav::validate::check_range(k, v, r).map_err(|e| (e.key, e.message))?;
        }
        Ok(g)
    }

    /// The fixes of one walk: `outdoors[i]` says whether leg `i` of `path` is under
    /// open sky.
    pub fn fixes(
        &self,
        path: &Path,
        outdoors: &[bool],
        motion: &FootMotion,
        seed: u64,
    ) -> Vec<GnssFix> {
        let sky = SkyMap::new(path, outdoors);
        if !sky.any_outdoors() {
            return Vec::new();
        }
        let mut rng = Xorshift64::new(seed ^ 0x6a55_f1c5_0000_0001);
        let dt = 1.0 / self.rate_hz;
        let phi = (-dt / self.multipath_s).exp();
        let kick = (1.0 - phi * phi).sqrt() * self.multipath_m;
        let mut bias = Vector3::new(rng.gauss(), rng.gauss(), rng.gauss()) * self.multipath_m;
        let mut out = Vec::new();
        let dur = motion.duration_s();
        let mut k = 0u64;
        loop {
            let t = dt * (k as f64 + 0.5);
            k += 1;
            if t > dur {
                break;
            }
            bias = bias * phi + Vector3::new(rng.gauss(), rng.gauss(), rng.gauss()) * kick;
            let truth = motion.state_at(t).position_n;
            let (open, door) = sky.at(&truth.xy(), self.door_m);
            let (sigma, sats) = if open {
                (self.noise_m, self.sats)
            } else if door {
                (
                    DOOR_NOISE_M,
                    self.sats.min(4 + (rng.uniform() * 3.0) as u32),
                )
            } else {
                continue;
            };
            let err = Vector3::new(rng.gauss(), rng.gauss(), 2.0 * rng.gauss()) * sigma + bias;
            let (lat_deg, lon_deg, h) = self.origin.geodetic(&(truth + err));
            // The receiver's own estimate: about right, never exact.
            let est = sigma.hypot(self.multipath_m) * (0.8 + 0.4 * rng.uniform());
            out.push(GnssFix {
                t_s: t,
                utc_s: Some(SIM_START_UTC_S + t),
                lat_deg,
                lon_deg,
                height_m: Some(h),
                eph_m: Some(est * std::f64::consts::SQRT_2),
                epv_m: Some(2.0 * est),
                hdop: Some(est / 2.5),
                mode: FixMode::ThreeD,
                sats: Some(sats),
            });
        }
        out
    }
}

/// Points every half metre along the path, each marked open sky or not.
struct SkyMap {
    points: Vec<(Vector2<f64>, bool)>,
}

impl SkyMap {
    fn new(path: &Path, outdoors: &[bool]) -> Self {
        let mut points = Vec::new();
        for (i, leg) in path.legs().iter().enumerate() {
            let open = outdoors.get(i).copied().unwrap_or(false);
            let n = (leg.length_m() / 0.5).ceil().max(1.0) as usize;
            for j in 0..=n {
                let s = leg.length_m() * j as f64 / n as f64;
                points.push((path.point(i, s).position.xy(), open));
            }
        }
        Self { points }
    }

    fn any_outdoors(&self) -> bool {
        self.points.iter().any(|(_, o)| *o)
    }

    /// (under open sky, indoors within `door_m` of open sky) at a position.
    fn at(&self, p: &Vector2<f64>, door_m: f64) -> (bool, bool) {
        let mut best = (f64::INFINITY, false);
        let mut nearest_open = f64::INFINITY;
        for (q, open) in &self.points {
            let d = (q - p).norm_squared();
            if d < best.0 {
                best = (d, *open);
            }
            if *open {
                nearest_open = nearest_open.min(d);
            }
        }
        (best.1, !best.1 && nearest_open.sqrt() <= door_m)
    }
}
