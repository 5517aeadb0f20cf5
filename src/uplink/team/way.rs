//! The way to a walker who is down, at the command post: each walker's trail kept from
//! its footfall messages (in its own frame, with floors), turned into the way from its
//! entry to its last position ([`plan_to`]) and sent to a rescuer as a `way` order
//! ([`CommandPost::send_way`]); the post's map draws the way it sent, and the debrief
//! exports it (a GPX route, a KML LineString, a GeoJSON LineString).

use nalgebra::Vector3;

use super::{CommandPost, TeamBoard, WalkerBoard};
use crate::uplink::StateMessage;
use crate::uplink::message::OrderMessage;
use crate::uplink::rescue::{MAX_WAY_POINTS, WayPlan};
use crate::walk::geo::Origin;
use crate::way::TrailPoint;

/// Footfalls a walker's trail keeps before every other one is let go (about three
/// hours' walk at full resolution; the loop search is quadratic in them).
const TRAIL_KEPT: usize = 10_000;

/// A walker's footfalls in its newest session: local x/y/z, floor, and on the earth when
/// the message said.
#[derive(Debug, Clone, Default)]
pub struct WalkerTrail {
    session: String,
    points: Vec<([f64; 4], Option<[f64; 3]>)>,
}

fn point_of(m: &StateMessage) -> ([f64; 4], Option<[f64; 3]>) {
    let geo = match (m.lat, m.lon) {
        (Some(a), Some(b)) => Some([a, b, m.alt_m.unwrap_or(0.0)]),
        _ => None,
    };
    ([m.x_m, m.y_m, m.z_m, f64::from(m.floor.unwrap_or(0))], geo)
}

impl WalkerTrail {
    /// A state the board took (in order): a footfall is a point of the trail; a new
    /// session starts a new trail.
    pub(super) fn take(&mut self, m: &StateMessage) {
        if m.session != self.session {
            self.session.clone_from(&m.session);
            self.points.clear();
        }
        if m.kind != "footfall" {
            return;
        }
        self.points.push(point_of(m));
        if self.points.len() > TRAIL_KEPT {
            let mut k = 0;
            self.points.retain(|_| {
                k += 1;
                k % 2 == 1
            });
        }
    }

    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
}

/// The way to `w`: its trail from its first footfall to its last position (its newest
/// state), loops and back-and-forth taken out, simplified to at most
/// [`MAX_WAY_POINTS`] points.
pub fn plan_to(w: &WalkerBoard) -> Result<WayPlan, String> {
    let mut pts = w.trail.points.clone();
    let last = point_of(&w.last);
    let here = Vector3::new(last.0[0], last.0[1], last.0[2]);
    let moved = |p: &[f64; 4]| (Vector3::new(p[0], p[1], p[2]) - here).norm() > 0.05;
    if pts.last().is_none_or(|p| moved(&p.0)) {
        pts.push(last);
    }
    let trail: Vec<TrailPoint> = pts
        .iter()
        .enumerate()
        .map(|(k, (p, _))| TrailPoint {
            t_s: k as f64,
            p: Vector3::new(p[0], p[1], p[2]),
            floor: p[3] as i32,
        })
        .collect();
    // From the last position back to the first footfall, the shortcuts taken; then
    // the other way round.
    let mut way = crate::way::without_loops(&trail);
    way.reverse();
    let mut tol = crate::way::TOLERANCE_M;
    let mut simple = crate::way::simplify(&way, tol);
    while simple.len() > MAX_WAY_POINTS {
        tol *= 1.5;
        simple = crate::way::simplify(&way, tol);
    }
    let all_geo = pts.iter().all(|(_, g)| g.is_some());
    let at = |t: &TrailPoint| &pts[t.t_s as usize];
    let round = |v: f64, k: f64| (v * k).round() / k;
    let plan = WayPlan {
        walker: w.name.clone(),
        points: simple
            .iter()
            .map(|t| {
                let p = at(t).0;
                [
                    round(p[0], 100.0),
                    round(p[1], 100.0),
                    round(p[2], 100.0),
                    p[3],
                ]
            })
            .collect(),
        geo: if all_geo {
            simple
                .iter()
                .filter_map(|t| at(t).1)
                .map(|g| [round(g[0], 1e9), round(g[1], 1e9), round(g[2], 100.0)])
                .collect()
        } else {
            Vec::new()
        },
        ce95_m: w
            .last
            .ce95_m
            // An older walker's: a circular normal's 95 % radius is 2.448 sigma.
            .unwrap_or(2.448 * w.last.pos_sigma_m),
    };
    plan.check().map_err(|e| e.to_string())?;
    Ok(plan)
}

/// The latest way the post sent, as its map draws it.
pub struct MapWay {
    pub rescuer: String,
    pub walker: String,
    /// On the shared map, m: the rescuer, then the way from its point nearest the
    /// rescuer to its end.
    pub line: Vec<(f64, f64)>,
}

impl TeamBoard {
    /// The walker a way leads to when the post names none: the one in distress (not
    /// the rescuer); an error names them when there are several, or says there is none.
    pub fn downed_walker(&self, rescuer: &str) -> Result<String, String> {
        let down: Vec<&str> = self
            .alerts()
            .into_iter()
            .map(|w| w.name.as_str())
            .filter(|n| *n != rescuer)
            .collect();
        match down[..] {
            [one] => Ok(one.to_string()),
            [] => Err("no walker is in distress: name the walker the way leads to".into()),
            _ => Err(format!(
                "{} are in distress: name the walker the way leads to",
                down.join(", ")
            )),
        }
    }

    /// The walker nearest to `to` on the map that could go to them: heard from, not
    /// signed off, not in distress itself.
    pub fn nearest_rescuer(&self, to: &str) -> Option<String> {
        let r = self.reference();
        let at = self.shared_position(self.walkers.get(to)?, r.as_ref())?;
        self.walkers
            .values()
            .filter(|w| w.name != to && !w.signed_off && w.alert.is_none())
            .filter_map(|w| {
                let p = self.shared_position(w, r.as_ref())?;
                Some((w.name.clone(), (p.0 - at.0).hypot(p.1 - at.1)))
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(n, _)| n)
    }

    /// The latest way the post sent, on the shared map: the rescuer's position, then
    /// the way from the point of it nearest the rescuer to its end; with the rescuer's
    /// and the downed walker's names.
    pub fn way_on_map(&self) -> Option<MapWay> {
        let (o, _) = self.orders.iter().rev().find(|(o, _)| o.order == "way")?;
        let plan = o.way.as_ref()?;
        let rescuer = o.to.first()?;
        let r = self.reference();
        let downed = self.walkers.get(&plan.walker);
        let pts: Vec<(f64, f64)> = match (&r, plan.geo.is_empty()) {
            (Some(r), false) => plan
                .geo
                .iter()
                .map(|g| crate::walk::geo::east_north_m((r.lat_deg, r.lon_deg), (g[0], g[1])))
                .collect(),
            _ => {
                let (dx, dy) = downed.map_or((0.0, 0.0), |w| {
                    let track_end = w.track.last().copied().unwrap_or_default();
                    let map_end = self.shared_position(w, r.as_ref()).unwrap_or_default();
                    (map_end.0 - track_end.0, map_end.1 - track_end.1)
                });
                plan.points.iter().map(|p| (p[0] + dx, p[1] + dy)).collect()
            }
        };
        let mut line = Vec::new();
        if let Some(at) = self
            .walkers
            .get(rescuer)
            .and_then(|w| self.shared_position(w, r.as_ref()))
        {
            let k = (0..pts.len())
                .min_by(|a, b| {
                    let d = |k: usize| (pts[k].0 - at.0).hypot(pts[k].1 - at.1);
                    d(*a).total_cmp(&d(*b))
                })
                .unwrap_or(0);
            line.push(at);
            line.extend_from_slice(&pts[k..]);
        } else {
            line = pts;
        }
        Some(MapWay {
            rescuer: rescuer.clone(),
            walker: plan.walker.clone(),
            line,
        })
    }
}

impl CommandPost {
    /// Sends `rescuer` the way to `to` (None: the walker in distress): that walker's
    /// trail from its entry to its last position, as a `way` order. The order sent.
    pub fn send_way(&self, rescuer: &str, to: Option<&str>) -> Result<OrderMessage, String> {
        // The walker's board taken out of the lock; the way planned outside it (the
        // loop search takes a while on a long walk, and the post's link waits on it).
        let downed = {
            let g = self.lock();
            if !g.board.walkers.contains_key(rescuer) {
                return Err(format!("no walker {rescuer} has been heard from"));
            }
            let to = match to {
                Some(t) => t.to_string(),
                None => g.board.downed_walker(rescuer)?,
            };
            if to == rescuer {
                return Err(format!("{rescuer} cannot be sent the way to themselves"));
            }
            g.board
                .walkers
                .get(&to)
                .cloned()
                .ok_or_else(|| format!("no walker {to} has been heard from"))?
        };
        let plan = plan_to(&downed)?;
        self.order_with("way", vec![rescuer.to_string()], "", Some(plan))
    }
}

/// A way's points on the earth: its own, else its local points through `origin`.
pub fn way_geodetic(plan: &WayPlan, origin: Option<&Origin>) -> Option<Vec<(f64, f64, f64)>> {
    if !plan.geo.is_empty() {
        return Some(plan.geo.iter().map(|g| (g[0], g[1], g[2])).collect());
    }
    let o = origin?;
    Some(
        plan.points
            .iter()
            .map(|p| o.geodetic(&Vector3::new(p[0], p[1], p[2])))
            .collect(),
    )
}

/// A way the post sent, for a debrief.
pub struct ExportedWay {
    /// "way to w1 for w2 (ID)".
    pub name: String,
    pub description: String,
    /// On the earth: latitude, longitude (degrees), ellipsoidal height (m).
    pub points: Vec<(f64, f64, f64)>,
}

/// The ways the post sent, for a debrief.
pub fn ways_for_export(orders: &[OrderMessage], origin: Option<&Origin>) -> Vec<ExportedWay> {
    orders
        .iter()
        .filter_map(|o| {
            let plan = o.way.as_ref()?;
            let pts = way_geodetic(plan, origin)?;
            Some(ExportedWay {
                name: format!("way to {} for {} ({})", plan.walker, o.to.join(", "), o.id),
                description: format!(
                    "sent {}; ends within {:.1} m (95 %) of {}'s last position",
                    o.t_utc, plan.ce95_m, plan.walker
                ),
                points: pts,
            })
        })
        .collect()
}

/// The ways as GPX routes (`rte`, after the waypoints and before the tracks).
pub fn gpx_routes(orders: &[OrderMessage], origin: Option<&Origin>) -> String {
    let esc = crate::walk::export::xml_escape;
    let mut s = String::new();
    for w in ways_for_export(orders, origin) {
        s.push_str(&format!(
            "  <rte>\n    <name>{}</name>\n    <desc>{}</desc>\n",
            esc(&w.name),
            esc(&w.description)
        ));
        for (lat, lon, h) in w.points {
            s.push_str(&format!(
                "    <rtept lat=\"{lat:.9}\" lon=\"{lon:.9}\"><ele>{h:.3}</ele></rtept>\n"
            ));
        }
        s.push_str("  </rte>\n");
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn footfall(seq: u64, x: f64, y: f64, z: f64, floor: i32) -> Vec<u8> {
        let origin = Origin::parse("52.0,13.0,40,90").unwrap();
        let (lat, lon, alt) = origin.geodetic(&Vector3::new(x, y, z));
        serde_json::to_vec(&serde_json::json!({
            "walker": "w1", "team": "t", "session": "s1", "seq": seq, "kind": "footfall",
            "t_utc": "2026-12-25T12:00:00.000Z", "t_s": seq as f64, "steps": seq,
            "distance_m": seq as f64, "x_m": x, "y_m": y, "z_m": z, "heading_deg": 0.0,
            "pos_sigma_m": 0.5, "ce95_m": 2.5, "drift": "DRIFT OK", "motion": "walk",
            "link": "ok", "queued": 0, "lat": lat, "lon": lon, "alt_m": alt, "floor": floor,
        }))
        .unwrap()
    }

    #[test]
    fn the_post_plans_the_way_to_a_walker_from_its_footfalls() {
        let mut b = TeamBoard::new("t");
        let topic = "pdr/v1/t/w1/state";
        // Along x to 10 m, round a 3 m loop and back onto the line, up a stair of
        // 3 m, on to (14, 2).
        let mut seq = 0;
        let mut send = |x: f64, y: f64, z: f64, floor: i32| {
            seq += 1;
            b.on_message(topic, &footfall(seq, x, y, z, floor), seq as f64);
        };
        for k in 0..=10 {
            send(k as f64, 0.0, 0.0, 0);
        }
        for (x, y) in [(10.0, 3.0), (7.0, 3.0), (7.0, 0.0), (10.0, 0.0)] {
            send(x, y, 0.0, 0);
        }
        for k in 1..=4 {
            send(10.0 + k as f64 * 0.7, 0.0, k as f64 * 0.75, k / 3);
        }
        send(14.0, 2.0, 3.0, 1);
        let w = b.walkers.get("w1").unwrap();
        assert_eq!(w.trail.len(), 20);
        let plan = plan_to(w).unwrap();
        assert_eq!(plan.walker, "w1");
        assert_eq!(plan.geo.len(), plan.points.len());
        assert!((plan.ce95_m - 2.5).abs() < 1e-9);
        // From the first footfall to the last position, the loop left out.
        assert_eq!(plan.points.first().unwrap()[..3], [0.0, 0.0, 0.0]);
        assert_eq!(plan.points.last().unwrap(), &[14.0, 2.0, 3.0, 1.0]);
        assert!(plan.points.iter().all(|p| p[1] < 2.5), "{:?}", plan.points);
        assert!(plan.points.len() < 8, "{:?}", plan.points);
        // No walker in distress: the post must name the walker the way leads to.
        assert!(b.downed_walker("w2").is_err());
    }
}
