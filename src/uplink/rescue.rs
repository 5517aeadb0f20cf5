//! The way to a walker who is down, as the command post sends it to a rescuer: an order
//! of kind `way` to one walker, carrying the downed walker's own trail from its entry to
//! its last position (loops and back-and-forth taken out, simplified), in that walker's
//! local frame and, when its messages had them, on the earth. The rescuer puts it in its
//! own frame ([`WayPlan::way_to`]) and follows it as it follows the way back.
//!
//! Frames: when both walkers are on the earth (an origin typed, or fitted by GNSS) the
//! trail goes through latitude and longitude; otherwise the two local frames are taken
//! as one, which holds only for walkers who set off from the same marked point facing
//! the same way (the rescuer's screen says so).

use serde::{Deserialize, Serialize};

use crate::nav::floors::FLOOR_RANGE;
use crate::walk::geo::Origin;
use crate::way::{TrailPoint, WayTo};

/// The most points a way carries (a way of 150 legs is longer than any building's; the
/// message stays under 10 KiB).
pub const MAX_WAY_POINTS: usize = 150;
/// Local positions within this of the walker's start, m (as state messages).
const MAX_LOCAL_M: f64 = 1e6;
/// The largest 95 % radius a way's end may state, m.
const MAX_CE95_M: f64 = 1e5;

/// The way to a walker, in an order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WayPlan {
    /// The walker the way leads to.
    pub walker: String,
    /// From the walker's entry to its last position: x, y, z (m, the walker's own local
    /// frame) and the floor.
    pub points: Vec<[f64; 4]>,
    /// The same points on the earth (latitude, longitude in degrees, ellipsoidal height
    /// in m), when the walker's messages had them.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub geo: Vec<[f64; 3]>,
    /// The walker's honest 95 % radius at its last position, m.
    pub ce95_m: f64,
}

impl WayPlan {
    /// Within what a post sends: 1..=[`MAX_WAY_POINTS`] points of finite local
    /// positions and whole floors, as many on the earth (or none), a radius.
    pub fn check(&self) -> Result<(), String> {
        super::check_name("way.walker", &self.walker)
            .map_err(|e| format!("the way's walker: {e}"))?;
        if self.points.is_empty() || self.points.len() > MAX_WAY_POINTS {
            return Err(format!(
                "a way of {} points (1 to {MAX_WAY_POINTS} taken)",
                self.points.len()
            ));
        }
        for [x, y, z, floor] in &self.points {
            if ![x, y, z]
                .iter()
                .all(|v| v.is_finite() && v.abs() <= MAX_LOCAL_M)
            {
                return Err("a way's point is not a local position".into());
            }
            if floor.fract() != 0.0 || !FLOOR_RANGE.contains(&(*floor as i32)) {
                return Err(format!("a way's floor {floor} is not a floor"));
            }
        }
        if !self.geo.is_empty() && self.geo.len() != self.points.len() {
            return Err("a way's points on the earth are not as many as its points".into());
        }
        for [lat, lon, h] in &self.geo {
            let ok = (-90.0..=90.0).contains(lat)
                && (-180.0..=180.0).contains(lon)
                && h.is_finite()
                && h.abs() <= 1e5;
            if !ok {
                return Err("a way's point is not on the earth".into());
            }
        }
        if !(self.ce95_m.is_finite() && (0.0..=MAX_CE95_M).contains(&self.ce95_m)) {
            return Err(format!("a way's radius {} m", self.ce95_m));
        }
        Ok(())
    }

    /// The way in the rescuer's frame: through the earth when both it and the rescuer
    /// (`own`, the rescuer's origin) are on it, else the walker's local frame taken as
    /// the rescuer's (the shared start).
    pub fn way_to(&self, order_id: &str, own: Option<&Origin>) -> WayTo {
        let through_earth = own.filter(|_| !self.geo.is_empty());
        let trail = self
            .points
            .iter()
            .enumerate()
            .map(|(k, [x, y, z, floor])| {
                let p = match (through_earth, self.geo.get(k)) {
                    (Some(o), Some([lat, lon, h])) => o.local_of(*lat, *lon, *h),
                    _ => nalgebra::Vector3::new(*x, *y, *z),
                };
                TrailPoint {
                    t_s: k as f64,
                    p,
                    floor: *floor as i32,
                }
            })
            .collect();
        WayTo {
            order_id: order_id.to_string(),
            walker: self.walker.clone(),
            trail,
            end_ce95_m: self.ce95_m,
            shared_start: through_earth.is_none(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan() -> WayPlan {
        WayPlan {
            walker: "w1".into(),
            points: vec![
                [0.0, 0.0, 0.0, 0.0],
                [10.0, 0.0, 0.0, 0.0],
                [10.0, 5.0, 3.0, 1.0],
            ],
            geo: Vec::new(),
            ce95_m: 2.5,
        }
    }

    #[test]
    fn a_way_goes_through_the_earth_only_when_both_walkers_are_on_it() {
        let downed = Origin::parse("52.0,13.0,40,90").unwrap();
        let rescuer = Origin::parse("52.00004,13.00006,41,30").unwrap();
        let mut p = plan();
        p.geo = p
            .points
            .iter()
            .map(|[x, y, z, _]| {
                let (a, b, h) = downed.geodetic(&nalgebra::Vector3::new(*x, *y, *z));
                [a, b, h]
            })
            .collect();
        assert!(p.check().is_ok());
        let w = p.way_to("p-1", Some(&rescuer));
        assert!(!w.shared_start);
        // Each point is where the downed walker's was, seen from the rescuer's origin.
        for (t, [x, y, z, f]) in w.trail.iter().zip(&p.points) {
            let (a, b, h) = rescuer.geodetic(&t.p);
            let back = downed.local_of(a, b, h);
            assert!((back - nalgebra::Vector3::new(*x, *y, *z)).norm() < 1e-6);
            assert_eq!(t.floor, *f as i32);
        }
        assert!((w.trail[0].p.norm() - 0.0).abs() > 1.0, "{:?}", w.trail[0]);
        // The rescuer without an origin: the shared start.
        let w = p.way_to("p-1", None);
        assert!(w.shared_start);
        assert_eq!(w.trail[1].p, nalgebra::Vector3::new(10.0, 0.0, 0.0));
    }

    #[test]
    fn a_way_order_out_of_range_is_refused() {
        let bad = [
            WayPlan {
                points: Vec::new(),
                ..plan()
            },
            WayPlan {
                points: vec![[f64::NAN, 0.0, 0.0, 0.0]],
                ..plan()
            },
            WayPlan {
                points: vec![[0.0, 0.0, 0.0, 0.5]],
                ..plan()
            },
            WayPlan {
                points: vec![[0.0; 4]; MAX_WAY_POINTS + 1],
                ..plan()
            },
            WayPlan {
                geo: vec![[91.0, 0.0, 0.0]; 3],
                ..plan()
            },
            WayPlan {
                geo: vec![[50.0, 0.0, 0.0]],
                ..plan()
            },
            WayPlan {
                ce95_m: -1.0,
                ..plan()
            },
            WayPlan {
                walker: "a b".into(),
                ..plan()
            },
        ];
        for p in bad {
            assert!(p.check().is_err(), "{p:?}");
        }
    }
}
