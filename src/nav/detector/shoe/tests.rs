use super::*;

fn prepared(seq: u64, f: Vector3<f64>, w: Vector3<f64>) -> Prepared {
    Prepared {
        seq,
        t_s: seq as f64 / 400.0,
        dt_s: 1.0 / 400.0,
        gyro_rps: w,
        accel_mps2: f,
        mag_ut: None,
        gap: false,
        clipped: false,
        zupt: false,
        decided: false,
        slow: false,
        still: false,
        still_decided: true,
    }
}

/// Runs the detector on a stream whose statistic, sample by sample, is `stat(t)`
/// (the accelerometer reads gravity exactly, the gyro carries it all) at 200 Hz;
/// returns each sample's (time, zero-velocity, slow motion) flags.
fn flags(stat: impl Fn(f64) -> f64, secs: f64) -> Vec<(f64, bool, bool)> {
    let cfg = ShoeConfig::default();
    let g = 9.81;
    let mut det = ShoeDetector::new(&cfg, 200.0, g);
    let mut d = VecDeque::new();
    let mut flags = Vec::new();
    let n = (secs * 200.0) as u64;
    let mut pop = |d: &mut VecDeque<Prepared>, all: bool| {
        while d.front().is_some_and(|p: &Prepared| p.decided || all) {
            if let Some(p) = d.pop_front() {
                flags.push((p.t_s, p.zupt, p.slow));
            }
        }
    };
    for k in 0..n {
        let t = k as f64 / 200.0;
        let w = cfg.gyro_tol_rps * stat(t).sqrt();
        let mut p = prepared(k, Vector3::new(0.0, 0.0, g), Vector3::new(w, 0.0, 0.0));
        p.t_s = t;
        d.push_back(p);
        det.on_push(&mut d);
        pop(&mut d, false);
    }
    det.flush(&mut d);
    pop(&mut d, true);
    flags
}

/// The stances `flags` finds, as (first, last) zero-velocity times.
fn stances(stat: impl Fn(f64) -> f64, secs: f64) -> Vec<(f64, f64)> {
    let mut out: Vec<(f64, f64)> = Vec::new();
    let mut prev = false;
    for (t, z, _) in flags(stat, secs) {
        match (prev, z) {
            (false, true) => out.push((t, t)),
            (true, true) => {
                if let Some(last) = out.last_mut() {
                    last.1 = t;
                }
            }
            _ => {}
        }
        prev = z;
    }
    out
}

/// A stride of `period` s: a stance of `stance` s at statistic `quiet`, then a
/// swing at `swing` (the stream starts in a swing).
fn gait(period: f64, stance: f64, quiet: f64, swing: f64) -> impl Fn(f64) -> f64 {
    phases(period, vec![(stance, quiet)], swing)
}

/// A stride of `period` s: the `parts` (duration s, statistic) one after another,
/// then a swing at `swing` for the rest (the stream starts 0.2 s before the stride).
fn phases(period: f64, parts: Vec<(f64, f64)>, swing: f64) -> impl Fn(f64) -> f64 {
    move |t: f64| {
        let mut phase = (t + period - 0.2) % period;
        for &(len, stat) in &parts {
            if phase < len {
                return stat;
            }
            phase -= len;
        }
        swing
    }
}

/// The fastest runners' stances never get under the rescue's ceiling, nor even
/// under the valley threshold, yet they are valleys two orders of magnitude
/// quieter than the swings around them: each is a stance.
#[test]
fn a_shallow_valley_between_violent_swings_is_a_stance() {
    let found = stances(gait(0.7, 0.08, 12.0, 2000.0), 10.0);
    assert!(
        found.len() >= 13,
        "{} of 14 stances: {found:?}",
        found.len()
    );
    // Each inside its valley, one per stride.
    for w in found.windows(2) {
        let gap = w[1].0 - w[0].0;
        assert!((gap - 0.7).abs() < 0.05, "{found:?}");
    }
}

/// The same valley between swings only a few times louder is a lull of a slow,
/// stiff motion, not a stance.
#[test]
fn a_shallow_valley_between_mild_swings_is_not_a_stance() {
    let found = stances(gait(0.7, 0.08, 12.0, 150.0), 10.0);
    assert!(found.is_empty(), "{found:?}");
    // And a quiet valley there is an ordinary stance, as before.
    let found = stances(gait(0.7, 0.08, 0.5, 150.0), 10.0);
    assert!(found.len() >= 13, "{found:?}");
}

/// A "swing" that spans a missed stance is two swings and a stance: it does not
/// raise the typical swing, so the next real stances do not read as lulls. Three in
/// a row are the gait slowing down.
#[test]
fn a_swing_spanning_a_missed_stance_is_not_the_typical_swing() {
    let mut det = ShoeDetector::new(&ShoeConfig::default(), 200.0, 9.81);
    for _ in 0..5 {
        det.measure_swing(0.6);
    }
    det.measure_swing(1.4);
    det.measure_swing(1.35);
    assert_eq!(det.typical_swing_s(), Some(0.6));
    det.measure_swing(0.62);
    det.measure_swing(1.4);
    det.measure_swing(1.3);
    assert_eq!(det.typical_swing_s(), Some(0.6));
    det.measure_swing(1.2);
    assert_eq!(det.typical_swing_s(), Some(1.3));
}

/// The running sums give the statistic the window summed afresh gives, on a long
/// stream of large and small values (rounding does not pile up between resums).
#[test]
fn running_sums_match_the_windowed_statistic() {
    let mut det = ShoeDetector::new(&ShoeConfig::default(), 400.0, 9.81);
    let mut d = VecDeque::new();
    let mut rng = crate::nav::testing::Lcg::new(0x9e3779b97f4a7c15);
    let mut rnd = || rng.uniform() - 0.5;
    let mut worst: f64 = 0.0;
    for k in 0..50_000u64 {
        // Stance-like quiet stretches between violent swings.
        let big: f64 = if (k / 150) % 2 == 0 { 0.01 } else { 80.0 };
        let f = Vector3::new(rnd(), rnd(), 9.81 + rnd()) * big.max(1.0)
            + Vector3::new(rnd(), rnd(), rnd()) * big;
        let w = Vector3::new(rnd(), rnd(), rnd()) * big;
        d.push_back(prepared(k, f, w));
        det.on_push(&mut d);
        let r = det.ring.len();
        let running = det.statistics_of(det.sums, r);
        let windowed = det.statistics(0, r);
        for (a, b) in [(running.0, windowed.0), (running.1, windowed.1)] {
            worst = worst.max((a - b).abs() / b.abs().max(1.0));
        }
        while d.len() > 4 * det.w {
            d.pop_front();
        }
    }
    assert!(worst < 1e-9, "worst relative difference {worst:e}");
}

/// A foot lowered or rolled onto the ground turns too fast to be at rest though its
/// statistic is under the threshold: the updates are where it then rests (the core),
/// not over the roll.
#[test]
fn the_updates_are_on_the_stance_core() {
    // Per 1 s stride: 0.15 s rolling at 24 deg/s (statistic 0.5), 0.25 s at rest
    // (3 deg/s, statistic 0.01), then the swing.
    let found = stances(phases(1.0, vec![(0.15, 0.5), (0.25, 0.01)], 200.0), 12.0);
    assert!(found.len() >= 10, "{found:?}");
    for (a, b) in &found[1..found.len() - 1] {
        // The rest begins 0.35 s into each second and lasts 0.25 s; the window's half
        // width (0.02 s) either side is the core's uncertainty.
        let start = (a + 0.8) % 1.0;
        assert!((0.13..=0.175).contains(&start), "{a} {b}: starts {start}");
        assert!((b - a - 0.25).abs() <= 0.05, "{a} {b}");
    }
}

/// A stance with no sample at rest (a runner's foot rolls through it) keeps its
/// updates where the statistic is under the threshold.
#[test]
fn a_stance_with_no_core_keeps_its_updates() {
    let found = stances(gait(0.8, 0.3, 0.5, 200.0), 12.0);
    assert!(found.len() >= 12, "{found:?}");
    for (a, b) in &found[1..found.len() - 1] {
        assert!((b - a - 0.3).abs() <= 0.05, "{a} {b}");
    }
}

/// A foot moving slowly for seconds with no rest (dragged, lifted, lowered: crawling,
/// kneeling) is no stance, though its statistic is under the threshold: a stance
/// with no core is one rolled through, and that is over in well under a second.
#[test]
fn a_slow_motion_with_no_rest_is_no_stance() {
    // 2.5 s at 0.5 (24 deg/s, no core) between swings: no updates, a slow motion.
    let found = stances(gait(3.0, 2.5, 0.5, 200.0), 12.0);
    assert!(found.is_empty(), "{found:?}");
    let f = flags(gait(3.0, 2.5, 0.5, 200.0), 12.0);
    let slow = f.iter().filter(|x| x.2).count();
    assert!(slow >= 4 * 490, "{slow} slow samples of 4 x 500");
    // A runner's stance rolled through is no slow motion.
    let f = flags(gait(0.8, 0.3, 0.5, 200.0), 12.0);
    assert!(f.iter().all(|x| !x.2));
    // The foot at rest for 1 s, then moving slowly in the same valley for 1.5 s:
    // updates on the rest only (and the window's half width beside it).
    let rest_then_drag = phases(3.0, vec![(1.0, 0.01), (1.5, 0.5)], 200.0);
    let found = stances(rest_then_drag, 12.0);
    assert!(found.len() >= 3, "{found:?}");
    for (a, b) in &found {
        assert!(b - a <= 1.05, "{a} {b}");
    }
}

/// A valley that stays over the threshold for longer than `max_valley_s` is a foot
/// moving slowly, not a stance rolled through: the rescue is for short ones.
#[test]
fn a_long_valley_over_the_threshold_is_not_rescued() {
    // 0.15 s at 2 (under the rescue's 5) between violent swings: a stance each stride.
    let found = stances(gait(0.7, 0.15, 2.0, 2000.0), 10.0);
    assert!(found.len() >= 12, "{found:?}");
    // The same valley lasting 2 s: none; a slow motion.
    let found = stances(gait(3.0, 2.0, 2.0, 2000.0), 12.0);
    assert!(found.is_empty(), "{found:?}");
    let f = flags(gait(3.0, 2.0, 2.0, 2000.0), 12.0);
    assert!(f.iter().filter(|x| x.2).count() >= 4 * 300);
}
