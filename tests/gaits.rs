//! Every gait a responder uses, on simulated and synthetic walks whose truth is known:
//! running with stances that never reach the plain stance threshold, a stance lost to
//! a blow to the foot (the next one must recover), setting off without a standstill, a
//! foot dragged along the floor at constant speed (it passes the stance test), and a
//! span with no stance at all (the track must say at once that it is unreliable).

use std::path::Path;

use nalgebra::Vector3;
use pdr::nav::{
    ImuSample, MotionClass, NavConfig, NavEvent, Pipeline, STANDARD_GRAVITY, Unreliable,
};
use pdr::sim::{Scenario, SimWalk};
use pdr::walk::navigate as run_walk;

const TAU: f64 = std::f64::consts::TAU;

/// A closed rectangle at `speed_mps`, 200 Hz, a low-noise IMU that does not clip.
fn rectangle(speed_mps: f64, start_still_s: f64, loop_still_s: f64) -> SimWalk {
    rectangle_with(speed_mps, start_still_s, loop_still_s, "")
}

/// The same with `sensor` appended to the scenario's `[sensor]` table.
fn rectangle_with(speed_mps: f64, start_still_s: f64, loop_still_s: f64, sensor: &str) -> SimWalk {
    let text = format!(
        r#"
rate_hz = 200
loops = 2
speed_mps = {speed_mps}
start_still_s = {start_still_s}
loop_still_s = {loop_still_s}
[path]
shape = "rectangle"
width_m = 30
height_m = 15
[sensor]
profile = "siimu01"
{sensor}
"#
    );
    Scenario::parse(&text, Path::new("gaits.toml"))
        .expect("scenario")
        .simulate(Some(3))
}

/// A real running stance never holds still: the foot rolls and the shoe rings. A
/// zero-mean 25 Hz rocking of 1.2 rad/s (about 0.4 degrees of angle) from the end of
/// the start standstill on keeps the stance statistic between 1 and 5 times its plain
/// threshold, as on the real runs. (Fed this with one stance wiped out, the engine
/// before this test existed counted 23 of 80 strides and ended 201 m off.)
fn rock(samples: &mut [ImuSample], from_s: f64) {
    for s in samples.iter_mut().filter(|s| s.t_s >= from_s) {
        s.gyro_rps.y += 1.2 * (TAU * 25.0 * s.t_s).sin();
    }
}

fn return_error_pct(samples: &[ImuSample]) -> (u64, f64, f64) {
    let r = run_walk(samples, &NavConfig::default(), 200.0);
    assert!(r.unaligned_reason.is_none(), "{:?}", r.unaligned_reason);
    let fs = &r.final_state;
    let start = r.track.first().map_or(Vector3::zeros(), |p| p.1);
    let e = (fs.position_n - start).xy().norm();
    (fs.steps, 100.0 * e / fs.distance_m, fs.distance_m)
}

#[test]
fn running_with_stances_that_never_hold_still_keeps_every_stride() {
    let mut walk = rectangle(3.2, 3.0, 0.0);
    let strides = walk.motion.strides().len() as u64;
    rock(&mut walk.samples, 3.0);
    let (steps, pct, dist) = return_error_pct(&walk.samples);
    eprintln!("run: {steps} of {strides} strides, {dist:.1} m, return error {pct:.2} %");
    assert!(steps.abs_diff(strides) <= 1, "{steps} of {strides}");
    assert!(pct < 1.0, "return error {pct} %");
    let r = run_walk(&walk.samples, &NavConfig::default(), 200.0);
    let run = r
        .motion_fractions()
        .get(&MotionClass::Run)
        .copied()
        .unwrap_or(0.0);
    assert!(run > 0.8, "run share {run}");
}

/// One stance wiped out (the foot kicked, a burst of rotation through the whole
/// stance): it costs that stride, not the walk.
#[test]
fn a_missed_stance_costs_one_stride() {
    let mut walk = rectangle(3.2, 3.0, 0.0);
    rock(&mut walk.samples, 3.0);
    let clean = return_error_pct(&walk.samples);
    let st = walk.motion.strides();
    let k = st.len() / 3;
    let (from, to) = (st[k].land_s - 0.05, st[k + 1].lift_s + 0.05);
    for s in walk.samples.iter_mut() {
        if s.t_s >= from && s.t_s <= to {
            s.gyro_rps.x += 5.0 * (TAU * 12.0 * (s.t_s - from)).sin();
        }
    }
    let r = run_walk(&walk.samples, &NavConfig::default(), 200.0);
    let after = r.footfalls.iter().filter(|f| f.t_s > to).count();
    let true_after = st.iter().filter(|s| s.land_s > to).count();
    let (steps, pct, _) = return_error_pct(&walk.samples);
    eprintln!(
        "missed stance: {steps} steps (clean {}), {after} of {true_after} after it, return error {pct:.2} % (clean {:.2} %)",
        clean.0, clean.1
    );
    assert!(
        steps + 2 >= clean.0 && steps < clean.0,
        "{steps} vs {}",
        clean.0
    );
    assert!(
        after + 1 >= true_after,
        "{after} of {true_after} after the miss"
    );
    assert!(pct < 2.0, "return error {pct} %");
}

#[test]
fn setting_off_without_a_standstill() {
    let walk = rectangle(1.3, 0.0, 4.0);
    let strides = walk.motion.strides().len() as u64;
    let mut p = Pipeline::new(NavConfig::default(), 200.0);
    let mut aligned = None;
    let mut moving_start_seen = false;
    for s in &walk.samples {
        for e in p.push(s) {
            if let NavEvent::Aligned { t_s, moving, .. } = e {
                aligned = Some((t_s, moving));
            }
        }
        if p.aligned() && !moving_start_seen {
            moving_start_seen = p.snapshot().moving_start;
        }
    }
    p.finish();
    let (t, moving) = aligned.expect("navigation started");
    assert!(moving, "aligned as if standing still");
    assert!(t < 2.0, "aligned only at {t} s");
    assert!(
        moving_start_seen,
        "the screen was never told to ask for a standstill"
    );
    // The standstill after the first loop measured the bias: the prompt is gone.
    assert!(!p.snapshot().moving_start);
    let (steps, pct, _) = return_error_pct(&walk.samples);
    eprintln!("moving start at {t:.2} s: {steps} of {strides} strides, {pct:.2} %");
    assert!(steps + 1 >= strides, "{steps} of {strides}");
    assert!(pct < 1.0, "return error {pct} %");
}

/// A level foot dragged along the floor: at rest, then 12 drags of 0.28 m, each a
/// 0.1 s push to 0.8 m/s, a 0.25 s glide at that speed (no rotation, no acceleration:
/// it passes any stance test) and a 0.1 s stop.
fn drags() -> (Vec<ImuSample>, f64) {
    let rate = 200.0;
    let (rest, ramp, glide, v) = (0.6, 0.1, 0.25, 0.8);
    let cycle = rest + 2.0 * ramp + glide;
    let n = 12;
    let accel = |tc: f64| -> f64 {
        // Half-cosine ramps: a = v * pi / (2 ramp) * sin(pi * t / ramp).
        let a = v * std::f64::consts::PI / (2.0 * ramp);
        if tc < rest {
            0.0
        } else if tc < rest + ramp {
            a * (std::f64::consts::PI * (tc - rest) / ramp).sin()
        } else if tc < rest + ramp + glide {
            0.0
        } else if tc < cycle {
            -a * (std::f64::consts::PI * (tc - rest - ramp - glide) / ramp).sin()
        } else {
            0.0
        }
    };
    let total = n as f64 * cycle + 2.0;
    let samples = (0..(total * rate) as usize)
        .map(|k| {
            let t = k as f64 / rate;
            let tc = if t < n as f64 * cycle { t % cycle } else { 0.0 };
            ImuSample::new(
                t,
                Vector3::zeros(),
                Vector3::new(accel(tc), 0.0, STANDARD_GRAVITY),
            )
        })
        .collect();
    (samples, n as f64 * v * (ramp + glide))
}

#[test]
fn a_dragged_foot_gets_no_zero_velocity_update_and_the_floor_stays_flat() {
    let (samples, truth_m) = drags();
    let r = run_walk(&samples, &NavConfig::default(), 200.0);
    let fs = &r.final_state;
    let x = fs.position_n.x.abs();
    eprintln!(
        "drags: {:.2} m along, truth {truth_m:.2} m, z {:.3} m, {} steps, gated {}",
        x, fs.position_n.z, fs.steps, fs.counters.gated_stance
    );
    assert!((x - truth_m).abs() < 0.1 * truth_m, "{x} m of {truth_m} m");
    assert!(fs.position_n.z.abs() < 0.05, "height {}", fs.position_n.z);
    assert!(fs.counters.gated_stance > 0);
    let crawl = r
        .motion_fractions()
        .get(&MotionClass::Crawl)
        .copied()
        .unwrap_or(0.0);
    assert!(crawl > 0.5, "crawl share {crawl}");
}

/// Kneeling: the foot lifted 0.3 m straight up, slowly (a 0.1 s push to 0.35 m/s, a
/// glide longer than the slide gate lasts, a 0.1 s stop), held, and set down quickly
/// (0.8 m/s), 15 times. The slow glide passes the stance test once the gate has lapsed,
/// which without the floor hold ratchets the height; no stair is steeper than 45
/// degrees, so the height stays on the floor.
#[test]
fn kneeling_lifts_do_not_ratchet_the_height() {
    let rate = 200.0;
    let (ramp, rise) = (0.1, 0.3);
    // One move of `rise` up (sign 1) or down (-1) at speed v, as the vertical
    // acceleration at time u into the move, and its duration.
    let dur = |v: f64| 2.0 * ramp + (rise / v - ramp);
    let mv = |u: f64, sign: f64, v: f64| -> f64 {
        let glide = rise / v - ramp;
        let a = v * std::f64::consts::PI / (2.0 * ramp);
        if u < ramp {
            sign * a * (std::f64::consts::PI * u / ramp).sin()
        } else if u < ramp + glide {
            0.0
        } else if u < 2.0 * ramp + glide {
            -sign * a * (std::f64::consts::PI * (u - ramp - glide) / ramp).sin()
        } else {
            0.0
        }
    };
    let (up, down) = (0.35, 0.8);
    let (rest, hold) = (0.8, 0.4);
    let cycle = rest + dur(up) + hold + dur(down);
    let n = 15;
    let samples: Vec<ImuSample> = (0..((n as f64 * cycle + 2.0) * rate) as usize)
        .map(|k| {
            let t = k as f64 / rate;
            let tc = if t < n as f64 * cycle { t % cycle } else { 0.0 };
            let az = if tc < rest {
                0.0
            } else if tc < rest + dur(up) {
                mv(tc - rest, 1.0, up)
            } else if tc < rest + dur(up) + hold {
                0.0
            } else {
                mv(tc - rest - dur(up) - hold, -1.0, down)
            };
            ImuSample::new(
                t,
                Vector3::zeros(),
                Vector3::new(0.0, 0.0, STANDARD_GRAVITY + az),
            )
        })
        .collect();
    let r = run_walk(&samples, &NavConfig::default(), rate);
    let p = r.final_state.position_n;
    let top = r
        .footfalls
        .iter()
        .map(|f| f.position_n.z.abs())
        .fold(0.0, f64::max);
    eprintln!(
        "kneeling: end z {:.3} m, highest footfall {top:.3} m, xy {:.3} m, {} steps",
        p.z,
        p.xy().norm(),
        r.final_state.steps
    );
    assert!(p.z.abs() < 0.1, "height {} m after {n} lifts", p.z);
    assert!(top < 0.1, "a footfall {top} m off the floor");
    assert!(p.xy().norm() < 0.1);
}

/// Five seconds of a foot that never rests (shaken, turning at 4 rad/s about an axis
/// that goes round three times a second, so there is no instant of rest in it): the
/// drift status says so at once, with the reason, and the position uncertainty grows;
/// the next stances clear it.
#[test]
fn no_stance_while_moving_makes_the_track_unreliable_at_once() {
    let mut walk = rectangle(1.3, 3.0, 0.0);
    let (from, to) = (20.0, 25.0);
    for s in walk.samples.iter_mut() {
        if s.t_s >= from && s.t_s <= to {
            s.gyro_rps.x += 4.0 * (TAU * 3.0 * (s.t_s - from)).sin();
            s.gyro_rps.z += 4.0 * (TAU * 3.0 * (s.t_s - from)).cos();
        }
    }
    let mut p = Pipeline::new(NavConfig::default(), 200.0);
    let mut before = None;
    let mut flagged_at = None;
    let mut during = None;
    let mut cleared = false;
    for s in &walk.samples {
        p.push(s);
        if !p.aligned() {
            continue;
        }
        let t = p.time_s();
        let sn = p.snapshot();
        if t < from && sn.drift.unreliable.is_none() {
            before = Some(sn.drift.position_sigma_m);
        }
        if t > from
            && t < to
            && flagged_at.is_none()
            && matches!(sn.drift.unreliable, Some(Unreliable::NoFootfall { .. }))
        {
            flagged_at = Some(t);
        }
        if (to - 0.5..to).contains(&t) {
            during = Some((sn.drift.position_sigma_m, sn.drift.unreliable));
        }
        if t > to + 5.0 && sn.drift.unreliable.is_none() {
            cleared = true;
        }
    }
    let flagged_at = flagged_at.expect("never flagged");
    let (sigma, why) = during.expect("snapshots in the span");
    let before = before.expect("a healthy walk before");
    eprintln!(
        "flagged {:.1} s into the span; sigma {before:.2} -> {sigma:.2} m; {}",
        flagged_at - from,
        why.map_or(String::new(), |u| u.to_string())
    );
    assert!(
        flagged_at - from < 2.5,
        "flagged only after {} s",
        flagged_at - from
    );
    assert!(
        matches!(why, Some(Unreliable::NoFootfall { for_s }) if for_s > 3.0),
        "{why:?}"
    );
    assert!(sigma > before + 2.0, "sigma {before} -> {sigma}");
    assert!(
        cleared,
        "the flag never cleared after the stances came back"
    );
}

/// A runner's foot turns faster than many gyros measure (the real GX3 runs clip near
/// 9.2 rad/s). The simulated run's swing peaks at 17.5 rad/s; with the range at 770 and
/// 650 deg/s the tops are clipped at 0.77 and 0.65 of it. Integrated as read, the
/// clipped swings ended 0.85 % and 2.05 % from the start (distance 0.7 % and 2.0 %
/// long); with the tops rebuilt 0.12 % and 0.30 %, against 0.04 % without clipping.
#[test]
fn a_gyro_that_clips_in_the_swing_costs_little() {
    for (range, bar) in [(770.0, 0.3), (650.0, 0.6)] {
        let walk = rectangle_with(
            3.2,
            3.0,
            0.0,
            &format!("[sensor.gyro]\nrange_deg_s = {range}"),
        );
        let strides = walk.motion.strides().len() as u64;
        let truth = walk.motion.path_length_m();
        let (steps, pct, dist) = return_error_pct(&walk.samples);
        eprintln!(
            "range {range} deg/s: {steps} of {strides} strides, {dist:.1} of {truth:.1} m, return error {pct:.3} %"
        );
        assert_eq!(steps, strides);
        assert!(pct < bar, "range {range}: return error {pct} %");
        assert!(
            (dist / truth - 1.0).abs() < 0.01,
            "range {range}: {dist} of {truth} m"
        );
    }
}
