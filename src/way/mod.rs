//! The way back out, and the way to a walker who is down: a walker's own trail from an
//! entry point (the start, a check-in, a mark) turned into directions a person can
//! follow without a map: straight runs, turns, stairs and lifts with their floors.
//!
//! The trail is the walk's footfalls (each one the foot at rest: where the walker
//! really stood). Where it comes back within [`REACH_M`] of itself on the same level,
//! what lies between is a loop or a back-and-forth, and the way takes the shortcut;
//! the rest is simplified to the fewest legs that keep within [`TOLERANCE_M`] of it.
//! Pure: a walk in, legs and words out.

mod legs;

use nalgebra::Vector3;

pub use legs::{Leg, next_words, plan_legs};

use crate::nav::Footfall;
use crate::walk::Walk;

/// Two passes closer than this on one level are one way (a corridor's width), m.
pub const REACH_M: f64 = 1.2;
/// The simplified way keeps within this of the trail, m.
pub const TOLERANCE_M: f64 = 0.35;
/// Two points more than this apart in height are not on one level, m.
const LEVEL_M: f64 = 0.5;

/// A point of the trail: where the walker stood, when, and on which floor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrailPoint {
    pub t_s: f64,
    pub p: Vector3<f64>,
    pub floor: i32,
}

/// Where the way starts: the walker's position and heading (rad, from x towards y) at
/// `t_s`, and how well the position is known there (the honest 95 % radius, m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Here {
    pub t_s: f64,
    pub p: Vector3<f64>,
    pub heading_rad: f64,
    pub floor: i32,
    pub ce95_m: f64,
}

impl Here {
    /// Where the walker stands, as a point of a trail.
    pub fn point(&self) -> TrailPoint {
        TrailPoint {
            t_s: self.t_s,
            p: self.p,
            floor: self.floor,
        }
    }
}

/// The floor of the last footfall at or before `t_s` (0 before the first).
fn floor_at(footfalls: &[Footfall], t_s: f64) -> i32 {
    let i = footfalls.partition_point(|f| f.t_s <= t_s);
    i.checked_sub(1).map_or(0, |k| footfalls[k].floor)
}

/// A way: from `here` to the entry, as the points it passes (the first is here, the
/// last the entry) and the legs that walk it.
#[derive(Debug, Clone, PartialEq)]
pub struct Way {
    pub here: Here,
    pub entry: TrailPoint,
    /// The simplified way, here first.
    pub points: Vec<TrailPoint>,
    pub legs: Vec<Leg>,
    /// Along the way, m.
    pub length_m: f64,
    /// How far the walker is from the trail, m (the way's first run goes to it).
    pub off_trail_m: f64,
}

/// The way to another walker, as a rescuer holds it: the other walker's trail from its
/// entry to its last position (the post's [`crate::uplink`] order), in the rescuer's
/// frame.
#[derive(Debug, Clone, PartialEq)]
pub struct WayTo {
    /// The post's order that sent it.
    pub order_id: String,
    /// The walker it leads to.
    pub walker: String,
    /// From that walker's entry to its last position.
    pub trail: Vec<TrailPoint>,
    /// That walker's 95 % radius at its last position, m.
    pub end_ce95_m: f64,
    /// The two walkers' local frames taken as one (they set off from the same marked
    /// point facing the same way), not joined on the earth.
    pub shared_start: bool,
}

/// The way from `here` to the walker of `to`: onto its trail at the point nearest here
/// (on this level when one is), then along it to its last position, loops taken out.
pub fn way_to_walker(to: &WayTo, here: Here) -> Way {
    let towards: Vec<TrailPoint> = to.trail.iter().rev().copied().collect();
    way_to_entry(&towards, here)
}

/// The trail from `entry` to `until_t_s`: the entry, then every footfall after it.
pub fn trail(footfalls: &[Footfall], entry: TrailPoint, until_t_s: f64) -> Vec<TrailPoint> {
    let mut out = vec![entry];
    out.extend(
        footfalls
            .iter()
            .filter(|f| f.t_s > entry.t_s && f.t_s <= until_t_s)
            .map(|f| TrailPoint {
                t_s: f.t_s,
                p: f.position_n,
                floor: f.floor,
            }),
    );
    out
}

/// The walk's start as the entry: where it began, on the floor of its first footfall.
pub fn start_of(walk: &Walk) -> TrailPoint {
    let t_s = walk
        .track
        .first()
        .map_or(walk.first_sample_t_s, |(t, _)| *t);
    TrailPoint {
        t_s,
        p: walk.start(),
        floor: walk.footfalls.first().map_or(0, |f| f.floor),
    }
}

/// Two ends of stairs (or of a lift ride) on one level closer than this are one
/// stairwell: the trail comes back to it after minutes on other floors, with the
/// drift of those minutes, m.
pub const STAIRWELL_M: f64 = 4.0;
/// A stride rising at least this is on stairs (or a ride), m.
const CLIMB_M: f64 = 0.25;

/// Whether two points are one place on one level: within [`REACH_M`], or both where
/// the trail leaves or reaches a level by stairs or a lift, within [`STAIRWELL_M`].
fn near(trail: &[TrailPoint], ends: &[bool], a: usize, b: usize) -> bool {
    let (pa, pb) = (&trail[a].p, &trail[b].p);
    let d = (pa.xy() - pb.xy()).norm();
    (pa.z - pb.z).abs() < LEVEL_M && (d < REACH_M || (ends[a] && ends[b] && d < STAIRWELL_M))
}

/// Which points of the trail are the ends of a climb: one stride beside them climbs,
/// the other does not (the foot or the head of stairs, a lift's doors).
fn climb_ends(trail: &[TrailPoint]) -> Vec<bool> {
    let climbs = |a: usize, b: usize| (trail[b].p.z - trail[a].p.z).abs() >= CLIMB_M;
    (0..trail.len())
        .map(|k| {
            let before = k > 0 && climbs(k - 1, k);
            let after = k + 1 < trail.len() && climbs(k, k + 1);
            before != after
        })
        .collect()
}

/// The trail walked back from its last point to its first, loops and back-and-forth
/// taken out (a floor gone up to and come back down from, too): from each point, on
/// to the earliest point of the trail near it.
pub fn without_loops(trail: &[TrailPoint]) -> Vec<TrailPoint> {
    let Some(last) = trail.len().checked_sub(1) else {
        return Vec::new();
    };
    let ends = climb_ends(trail);
    let mut out = vec![trail[last]];
    let mut i = last;
    while i > 0 {
        let j = (0..i).find(|&j| near(trail, &ends, j, i)).unwrap_or(i - 1);
        // A jump lands on the earlier pass; a step goes to the point before.
        i = if j < i - 1 { j } else { i - 1 };
        out.push(trail[i]);
    }
    out
}

/// Douglas-Peucker in three dimensions (height counted three times over, so a flight's
/// ends are kept): the fewest points within `tol` of the line.
pub fn simplify(pts: &[TrailPoint], tol: f64) -> Vec<TrailPoint> {
    if pts.len() <= 2 {
        return pts.to_vec();
    }
    let w = |p: &Vector3<f64>| Vector3::new(p.x, p.y, 3.0 * p.z);
    let mut keep = vec![false; pts.len()];
    keep[0] = true;
    keep[pts.len() - 1] = true;
    let mut stack = vec![(0, pts.len() - 1)];
    while let Some((a, b)) = stack.pop() {
        let (pa, pb) = (w(&pts[a].p), w(&pts[b].p));
        let ab = pb - pa;
        let far = (a + 1..b)
            .map(|k| {
                let q = w(&pts[k].p) - pa;
                let d = if ab.norm_squared() > 0.0 {
                    let s = (q.dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
                    (q - ab * s).norm()
                } else {
                    q.norm()
                };
                (k, d)
            })
            .max_by(|x, y| x.1.total_cmp(&y.1));
        if let Some((k, d)) = far
            && d > tol
        {
            keep[k] = true;
            stack.push((a, k));
            stack.push((k, b));
        }
    }
    pts.iter()
        .zip(keep)
        .filter_map(|(p, k)| k.then_some(*p))
        .collect()
}

/// The walker at `p` at `t_s` (the footfalls so far): the heading of the last stride
/// (the way the walker faces), the floor of the last footfall, the 95 % radius.
pub fn here_from(footfalls: &[Footfall], t_s: f64, p: Vector3<f64>, ce95_m: f64) -> Here {
    let i = footfalls.partition_point(|f| f.t_s <= t_s);
    let heading_rad = footfalls[..i]
        .iter()
        .rev()
        .find(|f| f.stride_n.xy().norm() > 0.2)
        .map_or(0.0, |f| f.stride_n.y.atan2(f.stride_n.x));
    Here {
        t_s,
        p,
        heading_rad,
        floor: floor_at(footfalls, t_s),
        ce95_m,
    }
}

/// The walker of a running session now: where its navigation says it is, with its
/// footfalls so far and its honest 95 % radius.
pub fn here_now(footfalls: &[Footfall], sn: &crate::nav::NavSnapshot) -> Here {
    here_from(
        footfalls,
        sn.t_s,
        sn.position_n,
        sn.drift.uncertainty.ce95_m(),
    )
}

/// A recorded walk's entry named `name`: a mark's label or a check-in's point (the
/// last of that name before `before_t_s`), or `start` (or nothing): the walk's start.
/// None when there is none of that name.
pub fn entry_named(walk: &Walk, name: Option<&str>, before_t_s: f64) -> Option<TrailPoint> {
    let Some(name) = name.filter(|n| *n != "start") else {
        return Some(start_of(walk));
    };
    let marks = walk.marks.iter().map(|m| (m.t_s, m.label.as_str()));
    let check_ins = walk
        .events
        .iter()
        .filter(|e| e.kind == crate::imu::events_log::EventKind::CheckIn)
        .map(|e| (e.t_s, e.what.as_str()));
    let t_s = marks
        .chain(check_ins)
        .filter(|(t, n)| *t <= before_t_s && n.eq_ignore_ascii_case(name))
        .map(|(t, _)| t)
        .max_by(f64::total_cmp)?;
    Some(TrailPoint {
        t_s,
        p: walk.position_at(t_s),
        floor: floor_at(&walk.footfalls, t_s),
    })
}

/// The walker of a recorded walk at `t_s`.
pub fn here(walk: &Walk, t_s: f64) -> Here {
    here_from(
        &walk.footfalls,
        t_s,
        walk.position_at(t_s),
        walk.uncertainty_at(t_s).ce95_m(),
    )
}

/// The way back from the walker at `at_t_s` to `entry` along the walker's own trail.
pub fn way_back(walk: &Walk, entry: TrailPoint, at_t_s: f64) -> Way {
    way_to_entry(&trail(&walk.footfalls, entry, at_t_s), here(walk, at_t_s))
}

/// The way from `here` to the trail's entry (its first point): to the trail's nearest
/// point on the walker's level (any level when none is near), then back along the
/// trail, loops and back-and-forth taken out.
pub fn way_to_entry(trail: &[TrailPoint], here: Here) -> Way {
    let on_level = |t: &TrailPoint| (t.p.z - here.p.z).abs() < LEVEL_M;
    let dist = |t: &TrailPoint| (t.p.xy() - here.p.xy()).norm();
    let nearest = |level: bool| {
        trail
            .iter()
            .enumerate()
            .filter(|(_, t)| !level || on_level(t))
            .min_by(|a, b| dist(a.1).total_cmp(&dist(b.1)))
            .map(|(k, _)| k)
    };
    let Some(k) = nearest(true).or_else(|| nearest(false)) else {
        return way_along(here, &[], 0.0);
    };
    let off = dist(&trail[k]);
    let mut back = vec![here.point()];
    back.extend(without_loops(&trail[..=k]));
    way_along(here, &back, off)
}

/// The way from `here` along `back` (its first point where the way starts, its last
/// the entry; `off_trail_m` from here to the trail): simplified and planned into legs.
pub fn way_along(here: Here, back: &[TrailPoint], off_trail_m: f64) -> Way {
    let mut points = simplify(back, TOLERANCE_M);
    if points.is_empty() {
        points.push(here.point());
    }
    let entry = *points.last().unwrap_or(&points[0]);
    let legs = plan_legs(&here, &points);
    let length_m = legs.iter().map(Leg::length_m).sum();
    Way {
        here,
        entry,
        points,
        legs,
        length_m,
        off_trail_m,
    }
}

impl Way {
    /// The way in words, a line a leg (turns joined to the run after them; a stair's
    /// flights and landings one instruction with its floors), and what is known of it.
    pub fn directions(&self) -> Vec<String> {
        legs::directions(&self.legs, self.here.floor)
    }

    /// The next instruction, and the state of the way, in one line for the screen:
    /// "WAY BACK turn left 90 deg in 4 m · 54 m to the entry · +-3 m", or how far the
    /// walker is off the trail.
    pub fn line(&self) -> String {
        self.line_to("the entry")
    }

    /// [`Way::line`], to `end` ("the entry", "w1").
    pub fn line_to(&self, end: &str) -> String {
        let off = if self.off_trail_m >= REACH_M {
            format!("OFF THE TRAIL by {:.0} m · ", self.off_trail_m)
        } else {
            String::new()
        };
        format!(
            "{off}{} · {:.0} m to {end} · +-{:.0} m (95 %)",
            next_words(&self.legs, self.here.floor),
            self.length_m,
            self.here.ce95_m
        )
    }
}

#[cfg(test)]
mod tests;
