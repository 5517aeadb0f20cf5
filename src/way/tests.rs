use super::*;
use nalgebra::Vector2;

fn pt(t: f64, x: f64, y: f64, z: f64, floor: i32) -> TrailPoint {
    TrailPoint {
        t_s: t,
        p: Vector3::new(x, y, z),
        floor,
    }
}

/// Walks the legs from `here` as the simulator does: where they end (x, y, z).
fn follow(here: &Here, legs: &[Leg]) -> Vector3<f64> {
    let (mut p, mut psi, mut z) = (here.p.xy(), here.heading_rad, here.p.z);
    for l in legs {
        match *l {
            Leg::Straight {
                length_m, rise_m, ..
            } => {
                p += length_m * Vector2::new(psi.cos(), psi.sin());
                z += rise_m;
            }
            Leg::Turn { deg, radius_m } => {
                let (th, sg) = (deg.to_radians(), deg.signum());
                let c = p + sg * radius_m * Vector2::new(-psi.sin(), psi.cos());
                let h = psi + th;
                p = c + sg * radius_m * Vector2::new(h.sin(), -h.cos());
                psi = h;
            }
            Leg::Lift { rise_m, .. } => z += rise_m,
        }
    }
    Vector3::new(p.x, p.y, z)
}

/// Along x for 10 m, a 4 m square loop to the left and back onto the line, then 10 m
/// more: a footfall every metre.
fn loop_walk() -> Vec<TrailPoint> {
    let mut pts = Vec::new();
    let mut t = 0.0;
    let mut push = |x: f64, y: f64| {
        pts.push(pt(t, x, y, 0.0, 0));
        t += 1.0;
    };
    for k in 0..=10 {
        push(k as f64, 0.0);
    }
    for k in 1..=4 {
        push(10.0, k as f64);
    }
    for k in 1..=4 {
        push(10.0 - k as f64, 4.0);
    }
    for k in 1..=4 {
        push(6.0, 4.0 - k as f64);
    }
    for k in 1..=14 {
        push(6.0 + k as f64, 0.0);
    }
    pts
}

#[test]
fn the_way_back_leaves_the_loop_out() {
    let trail = loop_walk();
    let back = without_loops(&trail);
    // From (20, 0) straight back along the line: no point of the loop (y > 1).
    assert!(back.iter().all(|p| p.p.y.abs() < 1e-9), "{back:?}");
    assert_eq!(back.first().unwrap().p, Vector3::new(20.0, 0.0, 0.0));
    assert_eq!(back.last().unwrap().p, Vector3::zeros());
    let here = Here {
        t_s: 40.0,
        p: Vector3::new(20.0, 0.0, 0.0),
        heading_rad: 0.0,
        floor: 0,
        ce95_m: 1.0,
    };
    let way = way_along(here, &back, 0.0);
    // One turn around and one run of 20 m (less the turn's own offset).
    assert_eq!(way.points.len(), 2, "{:?}", way.points);
    assert!(matches!(way.legs[0], Leg::Turn { deg, .. } if deg.abs() > 170.0));
    let end = follow(&here, &way.legs);
    assert!(end.norm() < 1e-6, "{end:?} {:?}", way.legs);
    let words = way.directions();
    assert_eq!(words.len(), 1, "{words:?}");
    assert!(words[0].starts_with("turn around"), "{words:?}");
    assert!(words[0].contains("m straight"), "{words:?}");
}

#[test]
fn the_legs_lead_to_the_entry_up_stairs_and_by_lift() {
    // Back from the second floor: a corridor, a switchback stair down (two flights
    // and a landing), a corridor, a lift down a floor, a corridor to the entry.
    let back = vec![
        pt(9.0, 30.0, 10.0, 6.0, 2),
        pt(8.0, 20.0, 10.0, 6.0, 2),
        pt(7.0, 17.5, 10.0, 4.5, 2),
        pt(6.0, 17.5, 11.2, 4.5, 2),
        pt(5.0, 20.0, 11.2, 3.0, 1),
        pt(4.0, 20.0, 20.0, 3.0, 1),
        pt(3.0, 20.0, 20.1, 0.0, 0),
        pt(2.0, 0.0, 20.0, 0.0, 0),
        pt(1.0, 0.0, 0.0, 0.0, 0),
    ];
    let here = Here {
        t_s: 9.0,
        p: back[0].p,
        heading_rad: 0.3,
        floor: 2,
        ce95_m: 2.0,
    };
    let way = way_along(here, &back, 0.0);
    let end = follow(&here, &way.legs);
    assert!((end - back[8].p).norm() < 1e-6, "{end:?} {:?}", way.legs);
    let stairs = way
        .legs
        .iter()
        .filter(|l| matches!(l, Leg::Straight { stairs: true, .. }))
        .count();
    assert_eq!(stairs, 2, "{:?}", way.legs);
    assert!(
        way.legs
            .iter()
            .any(|l| matches!(l, Leg::Lift { rise_m, floor: 0 } if (*rise_m + 3.0).abs() < 1e-9))
    );
    let words = way.directions().join("\n");
    assert!(
        words.contains("stairs down 1 floor, to floor 1 (2 flights"),
        "{words}"
    );
    assert!(
        words.contains("the lift down 1 floor, to floor 0"),
        "{words}"
    );
    // Every leg as the simulator reads it.
    for l in &way.legs {
        let s = l.scenario();
        assert!(s.starts_with("{ ") && s.ends_with(" }"), "{s}");
    }
    // Off the trail and what is left: beside the first corridor's end, 2 m off it;
    // the way goes there first, and is shorter than the whole way back.
    let beside = Here {
        p: Vector3::new(20.0, 12.0, 6.0),
        ..here
    };
    let rescue = way_to_entry(&back.iter().rev().copied().collect::<Vec<_>>(), beside);
    assert!(
        (rescue.off_trail_m - 2.0).abs() < 1e-9,
        "{}",
        rescue.off_trail_m
    );
    let left = rescue.length_m;
    assert!(
        left > 5.0 && left < way.length_m,
        "{left} of {}",
        way.length_m
    );
}

#[test]
fn the_way_to_a_walker_joins_its_trail_nearest_the_rescuer_and_leaves_its_loop_out() {
    // The downed walker went along x, round a loop, and on to (20, 0); the rescuer
    // stands 2 m beside the line at x = 6, facing along it.
    let to = WayTo {
        order_id: "p-1".into(),
        walker: "w1".into(),
        trail: loop_walk(),
        end_ce95_m: 3.0,
        shared_start: false,
    };
    let here = Here {
        t_s: 0.0,
        p: Vector3::new(6.0, -2.0, 0.0),
        heading_rad: 0.0,
        floor: 0,
        ce95_m: 1.0,
    };
    let way = way_to_walker(&to, here);
    assert!((way.off_trail_m - 2.0).abs() < 1e-9, "{}", way.off_trail_m);
    assert_eq!(way.entry.p, Vector3::new(20.0, 0.0, 0.0));
    // Along the line only: the loop (y > 1) is not walked.
    assert!(way.points.iter().all(|p| p.p.y < 1.0), "{:?}", way.points);
    let end = follow(&here, &way.legs);
    assert!((end - way.entry.p).norm() < 1e-6, "{end:?}");
    assert!(way.length_m < 18.0, "{}", way.length_m);
    assert!(
        way.line_to("w1").contains("m to w1"),
        "{}",
        way.line_to("w1")
    );
}
