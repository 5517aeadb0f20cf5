//! A way's legs, as a walker (or the simulator) follows them: from where the walker
//! stands and faces, a turn onto each run of the way (on an arc, as a person turns),
//! the run itself (level, a ramp, stairs), or a lift ride. Each turn is planned so that
//! the run after it leads exactly to the way's next point: the arc's own displacement
//! is taken into account (the tangent from the turning circle to the point).

use std::f64::consts::{PI, TAU};

use nalgebra::Vector2;

use super::{Here, TrailPoint};

/// The radius a walker turns on, m (tighter where the next point is close).
pub const TURN_RADIUS_M: f64 = 0.5;
/// A rise over a run of at least this is a climb (below: the height's own noise), m.
const RISE_M: f64 = 0.3;
/// A climb steeper than this (rise over run) is stairs; gentler, a ramp (a ramp is
/// 1:12 at most, a stair 1:2 or so).
const STAIR_GRADE: f64 = 0.25;
/// A height change of at least this, steeper than [`LIFT_GRADE`] (no stair is: a
/// steep one is 1:1), is a lift ride (the run is the step out of the car).
const LIFT_RISE_M: f64 = 1.0;
const LIFT_GRADE: f64 = 1.5;
/// A point of the way nearer than this on the level is passed by, m.
const MIN_RUN_M: f64 = 1.0;
/// A turn of less than this is no turn, rad.
const NO_TURN_RAD: f64 = 0.2 * PI / 180.0;

/// One leg of a way. Turns are positive to the left (anticlockwise seen from above),
/// as the simulator's `turn_deg`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Leg {
    /// A run ahead: `length_m` horizontally, rising `rise_m` (stairs or a ramp), ending
    /// on `floor`.
    Straight {
        length_m: f64,
        rise_m: f64,
        stairs: bool,
        floor: i32,
    },
    /// A turn on an arc of `radius_m`.
    Turn { deg: f64, radius_m: f64 },
    /// A lift ride of `rise_m`, to `floor`.
    Lift { rise_m: f64, floor: i32 },
}

impl Leg {
    /// How far it walks, m.
    pub fn length_m(&self) -> f64 {
        match *self {
            Leg::Straight { length_m, .. } => length_m,
            Leg::Turn { deg, radius_m } => deg.to_radians().abs() * radius_m,
            Leg::Lift { .. } => 0.0,
        }
    }

    /// The leg as one of a `pdr simulate` scenario's `legs` (its own keys).
    pub fn scenario(&self) -> String {
        match *self {
            Leg::Straight {
                length_m,
                rise_m,
                stairs,
                ..
            } => match (rise_m != 0.0, stairs) {
                (false, _) => format!("{{ straight_m = {length_m:.3} }}"),
                (true, false) => format!("{{ straight_m = {length_m:.3}, rise_m = {rise_m:.3} }}"),
                (true, true) => {
                    format!("{{ straight_m = {length_m:.3}, rise_m = {rise_m:.3}, stairs = true }}")
                }
            },
            Leg::Turn { deg, radius_m } => {
                format!("{{ turn_deg = {deg:.2}, radius_m = {radius_m:.3} }}")
            }
            Leg::Lift { rise_m, .. } => format!("{{ lift_m = {rise_m:.3} }}"),
        }
    }
}

/// An angle into (-pi, pi].
fn wrap_pi(a: f64) -> f64 {
    let w = a.rem_euclid(TAU);
    if w > PI { w - TAU } else { w }
}

/// The turn from `p` facing `psi` towards `q` on a circle of radius `r`, to the side
/// `s` (1 left, -1 right): the angle turned (signed), where the arc ends and the
/// heading there; None when `q` is inside the circle.
fn tangent_turn(
    p: Vector2<f64>,
    psi: f64,
    q: Vector2<f64>,
    r: f64,
    s: f64,
) -> Option<(f64, Vector2<f64>, f64)> {
    let c = p + s * r * Vector2::new(-psi.sin(), psi.cos());
    let v = q - c;
    let d = v.norm();
    if d <= r * 1.001 {
        return None;
    }
    let l = (d * d - r * r).sqrt();
    let phi = v.y.atan2(v.x) + s * r.atan2(l);
    let turned = s * (s * (phi - psi)).rem_euclid(TAU);
    let end = c + s * r * Vector2::new(phi.sin(), -phi.cos());
    Some((turned, end, phi))
}

/// The legs that walk `points` (the first where the walker is) from `here`.
pub fn plan_legs(here: &Here, points: &[TrailPoint]) -> Vec<Leg> {
    let mut legs = Vec::new();
    let (mut p, mut psi) = (here.p.xy(), here.heading_rad);
    let mut from = match points.first() {
        Some(f) => *f,
        None => return legs,
    };
    for (k, to) in points.iter().enumerate().skip(1) {
        let run = (to.p.xy() - from.p.xy()).norm();
        let dz = to.p.z - from.p.z;
        // A point less than a stride ahead on the level (a wiggle of the trail) is
        // passed by: the run goes on to the next.
        if k + 1 < points.len() && (to.p.xy() - p).norm() < MIN_RUN_M && dz.abs() < RISE_M {
            continue;
        }
        from = *to;
        if dz.abs() >= LIFT_RISE_M && dz.abs() > LIFT_GRADE * run {
            legs.push(Leg::Lift {
                rise_m: dz,
                floor: to.floor,
            });
            continue;
        }
        let q = to.p.xy();
        let d = q - p;
        if d.norm() < 0.05 {
            continue;
        }
        let delta = wrap_pi(d.y.atan2(d.x) - psi);
        if delta.abs() > NO_TURN_RAD {
            // The side that turns least (an arc's own offset can make the other one
            // shorter near a half turn).
            let turn = [TURN_RADIUS_M, TURN_RADIUS_M / 2.0, TURN_RADIUS_M / 5.0]
                .into_iter()
                .find_map(|r| {
                    [1.0, -1.0]
                        .into_iter()
                        .filter_map(|s| tangent_turn(p, psi, q, r, s))
                        .min_by(|a, b| a.0.abs().total_cmp(&b.0.abs()))
                        .map(|t| (r, t))
                });
            if let Some((r, (turned, end, phi))) = turn
                && turned.abs() > NO_TURN_RAD
            {
                legs.push(Leg::Turn {
                    deg: turned.to_degrees(),
                    radius_m: r,
                });
                p = end;
                psi = phi;
            }
        }
        let length_m = (q - p).norm();
        if length_m < 0.01 {
            continue;
        }
        let climb = dz.abs() >= RISE_M;
        legs.push(Leg::Straight {
            length_m,
            rise_m: if climb { dz } else { 0.0 },
            stairs: climb && dz.abs() >= STAIR_GRADE * run.max(1e-9),
            floor: to.floor,
        });
        // Along the run: facing the point reached.
        psi = (q - p).y.atan2((q - p).x);
        p = q;
    }
    legs
}

/// A turn in words: "turn left 90 deg", "bear right 20 deg", "turn around".
fn turn_words(deg: f64) -> String {
    let side = if deg > 0.0 { "left" } else { "right" };
    match deg.abs() {
        a if a >= 150.0 => format!("turn around ({side} {a:.0} deg)"),
        a if a >= 45.0 => format!("turn {side} {a:.0} deg"),
        a => format!("bear {side} {a:.0} deg"),
    }
}

/// A floor change in words: "up 2 floors, to floor 2".
fn floors_words(from: i32, to: i32) -> String {
    let n = (to - from).abs();
    let way = if to > from { "up" } else { "down" };
    let s = if n == 1 { "" } else { "s" };
    format!("{way} {n} floor{s}, to floor {to}")
}

/// The legs in words: a line an instruction, each with the distance walked by its end
/// and what is left after it. A turn joins the run after it; a stair's flights with
/// the landings between them are one instruction naming the floors.
pub fn directions(legs: &[Leg], start_floor: i32) -> Vec<String> {
    let total: f64 = legs.iter().map(Leg::length_m).sum();
    let mut out = Vec::new();
    let (mut done, mut floor) = (0.0, start_floor);
    let mut k = 0;
    while k < legs.len() {
        let first_stair = legs[k..]
            .iter()
            .take_while(|l| matches!(l, Leg::Turn { .. }))
            .count();
        // Stairs: from the first flight to the last one before a level run of 3 m.
        if let Some(Leg::Straight { stairs: true, .. }) = legs.get(k + first_stair) {
            let mut end = k + first_stair;
            let mut j = end + 1;
            while j < legs.len() {
                match legs[j] {
                    Leg::Straight { stairs: true, .. } => end = j,
                    Leg::Turn { .. } => {}
                    Leg::Straight { length_m, .. } if length_m < 3.0 => {}
                    _ => break,
                }
                j += 1;
            }
            let (rise, to): (f64, i32) = legs[k..=end].iter().fold((0.0, floor), |a, l| match l {
                Leg::Straight { rise_m, floor, .. } => (a.0 + rise_m, *floor),
                _ => a,
            });
            let flights = legs[k..=end]
                .iter()
                .filter(|l| matches!(l, Leg::Straight { stairs: true, .. }))
                .count();
            done += legs[k..=end].iter().map(Leg::length_m).sum::<f64>();
            let what = if to != floor {
                floors_words(floor, to)
            } else {
                format!(
                    "{} {:.1} m",
                    if rise > 0.0 { "up" } else { "down" },
                    rise.abs()
                )
            };
            let s = if flights == 1 { "" } else { "s" };
            out.push(format!(
                "stairs {what} ({flights} flight{s}; {done:.0} m, {:.0} m left)",
                (total - done).max(0.0)
            ));
            floor = to;
            k = end + 1;
            continue;
        }
        let mut words = Vec::new();
        while let Some(Leg::Turn { deg, .. }) = legs.get(k) {
            words.push(turn_words(*deg));
            done += legs[k].length_m();
            k += 1;
        }
        match legs.get(k) {
            Some(Leg::Straight {
                length_m,
                rise_m,
                floor: f,
                ..
            }) => {
                let mut run = *length_m;
                let mut rise = *rise_m;
                floor = *f;
                k += 1;
                // Runs straight on (no turn between) are one.
                while let Some(Leg::Straight {
                    length_m,
                    rise_m,
                    stairs: false,
                    floor: f,
                }) = legs.get(k)
                {
                    run += length_m;
                    rise += rise_m;
                    floor = *f;
                    k += 1;
                }
                done += run;
                let ramp = if rise.abs() > 0.0 {
                    format!(
                        ", a ramp {} {:.1} m",
                        if rise > 0.0 { "up" } else { "down" },
                        rise.abs()
                    )
                } else {
                    String::new()
                };
                words.push(format!("{run:.0} m straight{ramp}"));
            }
            Some(Leg::Lift { floor: f, rise_m }) => {
                let what = if *f != floor {
                    floors_words(floor, *f)
                } else {
                    format!(
                        "{} {:.1} m",
                        if *rise_m > 0.0 { "up" } else { "down" },
                        rise_m.abs()
                    )
                };
                words.push(format!("the lift {what}"));
                floor = *f;
                k += 1;
            }
            _ => {}
        }
        if !words.is_empty() {
            out.push(format!(
                "{} ({done:.0} m, {:.0} m left)",
                words.join(", then "),
                (total - done).max(0.0)
            ));
        }
    }
    out
}

/// The next instruction, as a walker reads it on the move: "turn left 90 deg in 4 m",
/// "turn around now, then 12 m", "stairs down 2 floors in 3 m", "12 m to the entry".
pub fn next_words(legs: &[Leg], start_floor: i32) -> String {
    let floor_of = |k: usize| {
        legs[k..].iter().find_map(|l| match l {
            Leg::Straight {
                stairs: true,
                floor,
                ..
            } => Some(*floor),
            Leg::Lift { floor, .. } => Some(*floor),
            _ => None,
        })
    };
    let climb = |k: usize, what: &str| {
        let to = floor_of(k).unwrap_or(start_floor);
        if to == start_floor {
            what.to_string()
        } else {
            format!("{what} {}", floors_words(start_floor, to))
        }
    };
    match legs {
        [] => "at the entry".into(),
        [Leg::Turn { deg, .. }, rest @ ..] => match rest.first() {
            Some(Leg::Straight {
                length_m,
                stairs: false,
                ..
            }) => format!("{} now, then {length_m:.0} m", turn_words(*deg)),
            _ => format!("{} now", turn_words(*deg)),
        },
        [Leg::Straight { stairs: true, .. }, ..] => format!("{} now", climb(0, "stairs")),
        [Leg::Lift { .. }, ..] => format!("{} now", climb(0, "the lift")),
        [Leg::Straight { length_m, .. }, rest @ ..] => match rest.first() {
            Some(Leg::Turn { deg, .. }) => match rest.get(1) {
                Some(Leg::Straight { stairs: true, .. }) => {
                    format!("{} in {length_m:.0} m", climb(1, "stairs"))
                }
                _ => format!("{} in {length_m:.0} m", turn_words(*deg)),
            },
            Some(Leg::Straight { stairs: true, .. }) => {
                format!("{} in {length_m:.0} m", climb(1, "stairs"))
            }
            Some(Leg::Lift { .. }) => format!("{} in {length_m:.0} m", climb(1, "the lift")),
            _ => format!("{length_m:.0} m to the entry"),
        },
    }
}
