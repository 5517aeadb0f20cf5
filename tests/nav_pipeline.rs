//! Pipeline properties: consistency with exactly known motion, detectors on synthetic
//! gait, causality, and robustness against arbitrary input streams.

use nalgebra::Vector3;
use pdr::nav::{DetectorKind, ImuSample, NavConfig, NavEvent, Pipeline};
mod common;

use common::gait::PlanarGait;
use pdr::sim::Xorshift64;
use proptest::prelude::*;

fn run(cfg: &NavConfig, samples: &[ImuSample], rate: f64) -> (Pipeline, Vec<NavEvent>) {
    let mut p = Pipeline::new(cfg.clone(), rate);
    let mut ev = Vec::new();
    for s in samples {
        ev.extend(p.push(s));
    }
    ev.extend(p.finish());
    (p, ev)
}

fn footfalls(ev: &[NavEvent]) -> Vec<pdr::nav::Footfall> {
    ev.iter()
        .filter_map(|e| match e {
            NavEvent::Footfall(f) => Some(*f),
            _ => None,
        })
        .collect()
}

/// Deterministic small uniform noise.
fn noisy(samples: &mut [ImuSample], gyro: f64, accel: f64, seed: u64) {
    let mut r = Xorshift64::new(seed);
    for s in samples {
        s.gyro_rps += Vector3::new(r.centered(), r.centered(), r.centered()) * gyro;
        s.accel_mps2 += Vector3::new(r.centered(), r.centered(), r.centered()) * accel;
    }
}

/// A gyro bias that appears at `t_on` (a warm-up, a rate that settles).
fn gyro_bias_after(samples: &mut [ImuSample], t_on: f64, bias: Vector3<f64>) {
    for s in samples.iter_mut().filter(|s| s.t_s > t_on) {
        s.gyro_rps += bias;
    }
}

#[test]
fn ideal_walk_is_reproduced_closely() {
    let gait = PlanarGait {
        strides: 30,
        heading_rad: 0.7,
        ..PlanarGait::default()
    };
    let truth = gait.samples();
    let imu: Vec<ImuSample> = truth.iter().map(|g| g.imu).collect();
    let (p, ev) = run(&NavConfig::default(), &imu, gait.rate_hz);
    // Heading 0 is the initial forward direction, so the truth rotated by -heading.
    let end = truth.last().unwrap().position_n;
    let end = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), -gait.heading_rad) * end;
    let err = (p.position_n() - end).norm();
    assert!(err < 0.01, "final position error {err} m");
    let f = footfalls(&ev);
    assert_eq!(f.len(), gait.strides, "one footfall per stride");
    let snap = p.snapshot();
    let dist = gait.strides as f64 * gait.stride_m;
    assert!(
        (snap.distance_m - dist).abs() < 0.01 * dist,
        "odometer {}",
        snap.distance_m
    );
    // Heading 0 along the forward axis: the walk goes along x of the navigation frame.
    let dir = p.position_n().xy().normalize();
    assert!(dir.x > 0.999, "walk direction {dir}");
}

#[test]
fn shoe_footfalls_fall_in_true_stances() {
    let gait = PlanarGait::default();
    let truth = gait.samples();
    let mut imu: Vec<ImuSample> = truth.iter().map(|g| g.imu).collect();
    noisy(&mut imu, 0.02, 0.05, 7);
    let (_, ev) = run(&NavConfig::default(), &imu, gait.rate_hz);
    let f = footfalls(&ev);
    assert_eq!(f.len(), gait.strides);
    let dt = 1.0 / gait.rate_hz;
    for fall in &f {
        let k = (fall.t_s * gait.rate_hz).round() as usize;
        assert!(
            truth[k].stance,
            "footfall at {} is not in a stance",
            fall.t_s
        );
        // The detected stance begins within a few samples of the true touchdown.
        let mut j = k;
        while j > 0 && truth[j - 1].stance {
            j -= 1;
        }
        let lag = (k - j) as f64 * dt;
        assert!(lag < 0.05, "stance detected {lag} s after touchdown");
    }
}

#[test]
fn segment_detector_rejects_mid_air_minima() {
    let gait = PlanarGait::default();
    let truth = gait.samples();
    let mut imu: Vec<ImuSample> = truth.iter().map(|g| g.imu).collect();
    noisy(&mut imu, 0.02, 0.05, 11);
    let cfg = NavConfig {
        detector: DetectorKind::Segment,
        ..NavConfig::default()
    };
    let (_, ev) = run(&cfg, &imu, gait.rate_hz);
    assert_eq!(footfalls(&ev).len(), gait.strides, "clean gait");
    // A mid-air lull: in the middle of every swing the rate drops to zero for a few
    // samples while the foot still accelerates (the seed paper's false footfalls).
    let period = gait.swing_s + gait.stance_s;
    for s in &mut imu {
        let tt = s.t_s - gait.start_still_s;
        if tt > 0.0 && tt < gait.strides as f64 * period {
            let r = tt % period;
            if (r - 0.5 * gait.swing_s).abs() < 0.01 {
                s.gyro_rps = Vector3::zeros();
            }
        }
    }
    let in_stance = |ev: &[NavEvent]| {
        footfalls(ev)
            .iter()
            .all(|f| truth[(f.t_s * gait.rate_hz).round() as usize].stance)
    };
    let (_, ev) = run(&cfg, &imu, gait.rate_hz);
    assert!(
        in_stance(&ev),
        "with accelerometer confirmation no footfall is mid-air"
    );
    let cfg = NavConfig {
        segment: pdr::nav::SegmentConfig {
            accel_confirm: false,
            ..cfg.segment.clone()
        },
        ..cfg
    };
    let (_, ev) = run(&cfg, &imu, gait.rate_hz);
    assert!(
        !in_stance(&ev),
        "without it the lulls are taken for footfalls"
    );
}

#[test]
fn standstill_reestimates_gyro_bias() {
    let gait = PlanarGait {
        strides: 40,
        end_still_s: 8.0,
        ..PlanarGait::default()
    };
    let mut imu = gait.imu_samples();
    // A bias that appears after the start (warm-up, 0.1 deg/s): only the final
    // standstill sees it.
    let bias = Vector3::new(0.001, -0.001, 0.0012);
    gyro_bias_after(&mut imu, gait.start_still_s + 1.0, bias);
    let (p, ev) = run(&NavConfig::default(), &imu, gait.rate_hz);
    assert!(
        ev.iter()
            .any(|e| matches!(e, NavEvent::StandstillStart { .. }))
    );
    let snap = p.snapshot();
    let est = Vector3::from(snap.drift.gyro_bias_rps);
    assert!(
        (est - bias).norm() < 0.2 * bias.norm(),
        "bias estimate {est} vs {bias}"
    );
    assert!(snap.standstill);
    assert!(snap.drift.since_bias_update_s < 0.5);
}

/// A walker who sets off a second after the alignment: the standstill they aligned on
/// is one from the alignment on, so those samples re-estimate the bias (before, a
/// standstill began only `min_standstill_s` after the first still sample, and this
/// walker never had one).
#[test]
fn the_start_standstill_goes_on_from_the_alignment() {
    let gait = PlanarGait {
        strides: 10,
        start_still_s: 1.9,
        ..PlanarGait::default()
    };
    let mut imu = gait.imu_samples();
    // A rate that settles after the alignment window (0.3 deg/s on z from 1.1 s).
    let bias = Vector3::new(0.0, 0.0, 0.3_f64.to_radians());
    gyro_bias_after(&mut imu, 1.1, bias);
    let (_, ev) = run(&NavConfig::default(), &imu, gait.rate_hz);
    let aligned = ev.iter().find_map(|e| match e {
        NavEvent::Aligned { t_s, moving, .. } => Some((*t_s, *moving)),
        _ => None,
    });
    let (t_aligned, moving) = aligned.expect("aligned");
    assert!(!moving);
    let starts: Vec<f64> = ev
        .iter()
        .filter_map(|e| match e {
            NavEvent::StandstillStart { t_s } => Some(*t_s),
            _ => None,
        })
        .collect();
    assert_eq!(
        starts.first(),
        Some(&t_aligned),
        "{starts:?}: from the alignment"
    );
    assert!(t_aligned < 1.5, "aligned at {t_aligned} s");
    // The bias as the walker sets off (the walk's end standstill re-estimates it again).
    let ended = ev.iter().find_map(|e| match e {
        NavEvent::StandstillEnd {
            t_s, gyro_bias_rps, ..
        } => Some((*t_s, *gyro_bias_rps)),
        _ => None,
    });
    let (t_end, est) = ended.expect("the start standstill ends");
    assert!(t_end < gait.start_still_s + 0.3, "ended at {t_end} s");
    assert!(
        // 0.8 s of rate updates at `zaru_sigma_deg_s` against the alignment's mean (which
        // saw the bias for 0.02 s of its second): about 0.11 deg/s.
        est.z > 0.3 * bias.z && est.z < 1.2 * bias.z,
        "bias estimate {} deg/s vs 0.3",
        est.z.to_degrees()
    );
}

#[test]
fn any_rate_from_50_to_1000_hz() {
    for rate in [50.0, 100.0, 250.0, 1000.0] {
        let gait = PlanarGait {
            rate_hz: rate,
            strides: 10,
            ..PlanarGait::default()
        };
        let truth = gait.samples();
        let imu: Vec<ImuSample> = truth.iter().map(|g| g.imu).collect();
        let (p, ev) = run(&NavConfig::default(), &imu, rate);
        let err = (p.position_n() - truth.last().unwrap().position_n).norm();
        // 14 m walked; at 50 Hz a swing has only 30 samples.
        let tol = if rate < 100.0 { 0.1 } else { 0.03 };
        assert!(err < tol, "{rate} Hz: error {err}");
        assert_eq!(footfalls(&ev).len(), 10, "{rate} Hz");
    }
}

#[test]
fn duplicates_gaps_and_bad_values_are_counted() {
    let gait = PlanarGait {
        strides: 4,
        ..PlanarGait::default()
    };
    let mut imu = gait.imu_samples();
    imu[2000].gyro_rps.x = f64::NAN;
    let dup = imu[1500];
    imu.insert(1501, dup);
    imu.drain(3000..3004);
    let (p, _) = run(&NavConfig::default(), &imu, gait.rate_hz);
    let c = p.counters();
    assert_eq!(c.non_finite, 1);
    assert_eq!(c.duplicates, 1);
    // The dropped NaN sample leaves a double step, the removed samples a longer one.
    assert_eq!(c.gaps, 2);
    assert!((c.gap_time_s - 7.0 / 400.0).abs() < 1e-9);
    assert_eq!(c.received, c.accepted + c.duplicates + c.non_finite);
}

#[test]
fn wrong_accelerometer_unit_is_explained() {
    let gait = PlanarGait::default();
    let mut imu = gait.imu_samples();
    for s in &mut imu {
        s.accel_mps2 /= 9.80665; // g declared as m/s^2
    }
    let (p, _) = run(&NavConfig::default(), &imu, gait.rate_hz);
    assert!(!p.aligned());
    let why = p.unaligned_reason().unwrap();
    assert!(why.contains("unit"), "{why}");
}

/// Feeding a recording cut at time T gives exactly the outputs of the full recording
/// up to T: nothing the pipeline emits depends on samples it has not been given.
#[test]
fn causality() {
    let gait = PlanarGait {
        strides: 8,
        ..PlanarGait::default()
    };
    let mut imu = gait.imu_samples();
    noisy(&mut imu, 0.03, 0.08, 3);
    for cfg in [
        NavConfig::default(),
        NavConfig {
            detector: DetectorKind::Segment,
            ..NavConfig::default()
        },
    ] {
        let record = |n: usize| {
            let mut p = Pipeline::new(cfg.clone(), gait.rate_hz);
            let mut out = Vec::new();
            for s in &imu[..n] {
                let ev = p.push(s);
                out.push((ev, p.snapshot()));
            }
            out
        };
        let full = record(imu.len());
        for cut in [1, 500, 1234, 2900, 4321] {
            let part = record(cut);
            assert_eq!(part.len(), cut);
            assert!(
                part == full[..cut],
                "outputs differ when cut at sample {cut}"
            );
        }
    }
}

fn arb_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -20.0f64..20.0,
        1 => any::<f64>(),
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(0.0),
        1 => -1e12f64..1e12,
    ]
}

fn arb_sample() -> impl Strategy<Value = (f64, [f64; 6], bool)> {
    (
        prop_oneof![4 => 0.0f64..0.02, 1 => -1.0f64..1.0, 1 => any::<f64>(), 1 => Just(0.0)],
        [
            arb_f64(),
            arb_f64(),
            arb_f64(),
            arb_f64(),
            arb_f64(),
            arb_f64(),
        ],
        any::<bool>(),
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    /// Arbitrary streams (NaN, zero or negative time steps, huge values) never panic,
    /// and the counters account for every sample.
    #[test]
    fn arbitrary_streams_never_panic(
        steps in prop::collection::vec(arb_sample(), 0..600),
        still in 0usize..800,
    ) {
        for det in [DetectorKind::Shoe, DetectorKind::Segment] {
            let cfg = NavConfig { detector: det, ..NavConfig::default() };
            let mut p = Pipeline::new(cfg, 200.0);
            // A standstill first, so that the navigation really runs on the garbage.
            let mut t = 0.0;
            for _ in 0..still {
                t += 0.005;
                p.push(&ImuSample::new(t, Vector3::zeros(), Vector3::new(0.0, 0.0, 9.80665)));
            }
            for (dt, v, plausible) in &steps {
                t += dt;
                let mut s = ImuSample::new(t, Vector3::new(v[0], v[1], v[2]), Vector3::new(v[3], v[4], v[5]));
                if *plausible {
                    s.accel_mps2.z += 9.8;
                }
                p.push(&s);
                let _ = p.snapshot();
            }
            p.finish();
            let snap = p.snapshot();
            let c = snap.counters;
            prop_assert_eq!(c.received, c.accepted + c.duplicates + c.non_finite);
        }
    }
}

/// Seeded Monte-Carlo consistency: with sensor noise at the configured levels, the
/// filter's own 1-sigma bounds must cover its actual errors (catches sign errors and
/// wrong Jacobians, which make a filter confidently wrong).
#[test]
fn monte_carlo_errors_inside_the_filter_sigma() {
    let cfg = NavConfig::default();
    let gait = PlanarGait {
        strides: 25,
        ..PlanarGait::default()
    };
    let truth = gait.samples();
    let end = truth.last().unwrap().position_n;
    let dt = 1.0 / gait.rate_hz;
    let deg = std::f64::consts::PI / 180.0;
    let sw = cfg.imu.gyro_arw_deg_per_sqrt_h * deg / 60.0 / dt.sqrt();
    let sa = cfg.imu.accel_vrw_mps_per_sqrt_h / 60.0 / dt.sqrt();
    let runs = 24;
    let (mut nees_pos, mut nees_head) = (0.0, 0.0);
    for seed in 0..runs {
        let mut r = Xorshift64::new(seed);
        let mut gauss = || r.gauss();
        let bias = Vector3::new(gauss(), gauss(), gauss()) * 0.2 * deg;
        let imu: Vec<ImuSample> = truth
            .iter()
            .map(|g| {
                let mut s = g.imu;
                s.gyro_rps += bias + Vector3::new(gauss(), gauss(), gauss()) * sw;
                s.accel_mps2 += Vector3::new(gauss(), gauss(), gauss()) * sa;
                s
            })
            .collect();
        let (p, _) = run(&cfg, &imu, gait.rate_hz);
        let snap = p.snapshot();
        let e = (snap.position_n - end).xy();
        let [xx, xy, yy] = snap.drift.position_cov_xy;
        let det = xx * yy - xy * xy;
        nees_pos += (yy * e.x * e.x - 2.0 * xy * e.x * e.y + xx * e.y * e.y) / det;
        let he = snap.heading_rad; // truth heading is 0 along the walk
        nees_head += (he / snap.drift.heading_sigma_rad).powi(2);
    }
    let (np, nh) = (nees_pos / runs as f64, nees_head / runs as f64);
    eprintln!("mean NEES: position {np:.2} (2 expected), heading {nh:.2} (1 expected)");
    assert!(
        np < 6.0,
        "position errors exceed the filter's covariance: NEES {np}"
    );
    assert!(
        nh < 3.0,
        "heading errors exceed the filter's sigma: NEES {nh}"
    );
}

#[test]
fn the_planar_gait_at_rest_reads_gravity() {
    let g = PlanarGait::default();
    let s = g.sample(1.0);
    assert!(s.stance);
    assert!((s.imu.accel_mps2 - Vector3::new(0.0, 0.0, pdr::nav::STANDARD_GRAVITY)).norm() < 1e-6);
    assert!(s.imu.gyro_rps.norm() < 1e-9);
}

#[test]
fn the_planar_gait_stride_ends_one_stride_ahead() {
    let g = PlanarGait::default();
    let t = g.start_still_s + g.swing_s + 0.1;
    let s = g.sample(t);
    assert!(s.stance);
    assert!((s.position_n.x - g.stride_m).abs() < 1e-12);
}
