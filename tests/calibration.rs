//! Sensor characterisation: Allan estimates on simulated static data with known noise,
//! calibration fits recovering known coefficients, and a characterised filter beating
//! a wrongly characterised one on simulated walks.

use std::path::Path;
use std::process::Command;

use nalgebra::{UnitQuaternion, Vector3};
use pdr::calib::fit::{SweepRow, find_poses, fit_poses, fit_sweep, parse_sweep, sweep_toml};
use pdr::imu::recording::RecordingHeader;
use pdr::nav::{ImuSample, NavConfig, STANDARD_GRAVITY};
use pdr::sim::walk::TruthState;
use pdr::sim::{Scenario, SensorModel, SensorProfile, paper};

fn at_rest(t: f64, q: UnitQuaternion<f64>) -> TruthState {
    TruthState {
        t_s: t,
        position_n: Vector3::zeros(),
        velocity_n: Vector3::zeros(),
        attitude_ns: q,
        gyro_rps: Vector3::zeros(),
        accel_mps2: q.inverse() * Vector3::new(0.0, 0.0, STANDARD_GRAVITY),
        stance: true,
    }
}

fn static_record(p: &SensorProfile, hours: f64, rate: f64, seed: u64) -> Vec<ImuSample> {
    let mut m = SensorModel::new(p, rate, seed);
    let q = UnitQuaternion::identity();
    (0..(hours * 3600.0 * rate) as usize)
        .map(|k| m.measure(&at_rest(k as f64 / rate, q)))
        .collect()
}

fn within(got: f64, want: f64, tol: f64, what: &str) {
    assert!(
        (got / want - 1.0).abs() <= tol,
        "{what}: {got} vs {want} (> {:.0} %)",
        tol * 100.0
    );
}

#[test]
fn allan_estimates_within_ten_percent() {
    let p = SensorProfile::nimu();
    let s = static_record(&p, 6.0, 20.0, 2);
    let r = pdr::calib::characterise(&s, 20.0).unwrap();
    for g in &r.gyro {
        within(
            g.arw_deg_per_sqrt_h,
            4.4,
            0.10,
            &format!("gyro {} ARW", g.axis),
        );
        within(
            g.bias_instability_deg_per_h,
            80.0,
            0.10,
            &format!("gyro {} BI", g.axis),
        );
    }
    for a in &r.accel {
        within(
            a.vrw_mps_per_sqrt_h,
            0.3,
            0.10,
            &format!("accel {} VRW", a.axis),
        );
        within(
            a.bias_instability_mg,
            0.5,
            0.10,
            &format!("accel {} BI", a.axis),
        );
    }
    // The snippet is valid config, and the filter reads it.
    let snippet = pdr::calib::report_toml(&r);
    let cfg = pdr::config::AppConfig::parse(&snippet, Path::new("snippet.toml")).unwrap();
    within(
        cfg.nav.imu.gyro_arw_deg_per_sqrt_h,
        4.4,
        0.10,
        "snippet ARW",
    );
}

#[test]
fn pdr_allan_on_a_recording() {
    let d = std::env::temp_dir().join(format!("pdr-allan-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    let p = SensorProfile::siimu01();
    let s = static_record(&p, 0.25, 50.0, 1);
    let mut h = RecordingHeader::new(50.0, "siimu01", "test");
    h.has_temp = true;
    let f = d.join("static.csv");
    pdr::imu::write_recording(&f, &h, &s).unwrap();
    let svg = d.join("allan.svg");
    let out = Command::new(env!("CARGO_BIN_EXE_pdr"))
        .args([
            "allan",
            f.to_str().unwrap(),
            "--json",
            "--plot",
            svg.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for k in ["axis", "arw_deg_per_sqrt_h", "bias_instability_deg_per_h"] {
        assert!(!v["gyro"][2][k].is_null(), "{k}: {v}");
    }
    for k in ["axis", "vrw_mps_per_sqrt_h", "bias_instability_mg"] {
        assert!(!v["accel"][0][k].is_null(), "{k}: {v}");
    }
    within(
        v["gyro"][0]["arw_deg_per_sqrt_h"].as_f64().unwrap(),
        1.0,
        0.15,
        "siimu01 ARW",
    );
    assert!(std::fs::read_to_string(&svg).unwrap().contains("<polyline"));
    // Too short a recording is an error that says why.
    let short = d.join("short.csv");
    pdr::imu::write_recording(&short, &h, &s[..1000]).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_pdr"))
        .args(["allan", short.to_str().unwrap()])
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && e.contains("short.csv") && e.contains("minutes"),
        "{e}"
    );
    std::fs::remove_dir_all(&d).unwrap();
}

/// Ten poses (each face up and down, and four tilted), held 30 s, turned in 2 s.
fn pose_record(p: &SensorProfile, seed: u64) -> (Vec<ImuSample>, SensorModel) {
    let rate = 100.0;
    let mut m = SensorModel::new(p, rate, seed);
    let turns = [
        (0.0, 0.0, 0.0),
        (180.0, 0.0, 0.0),
        (90.0, 0.0, 0.0),
        (-90.0, 0.0, 0.0),
        (0.0, 90.0, 0.0),
        (0.0, -90.0, 0.0),
        (45.0, 30.0, 10.0),
        (-40.0, 120.0, 0.0),
        (135.0, -45.0, 60.0),
        (20.0, -160.0, 30.0),
    ];
    let qs: Vec<UnitQuaternion<f64>> = turns
        .iter()
        .map(|(r, p, y): &(f64, f64, f64)| {
            UnitQuaternion::from_euler_angles(r.to_radians(), p.to_radians(), y.to_radians())
        })
        .collect();
    let mut out = Vec::new();
    let mut t = 0.0;
    for (k, q) in qs.iter().enumerate() {
        for _ in 0..(30.0 * rate) as usize {
            out.push(m.measure(&at_rest(t, *q)));
            t += 1.0 / rate;
        }
        if let Some(next) = qs.get(k + 1) {
            // A constant-rate turn to the next pose.
            let rot = (q.inverse() * next).scaled_axis();
            let n = (2.0 * rate) as usize;
            for i in 0..n {
                let qi = q * UnitQuaternion::from_scaled_axis(rot * (i as f64 / n as f64));
                let mut st = at_rest(t, qi);
                st.gyro_rps = rot / 2.0;
                out.push(m.measure(&st));
                t += 1.0 / rate;
            }
        }
    }
    (out, m)
}

#[test]
fn pose_fit_recovers_accelerometer_and_g_sensitivity() {
    let mut p = SensorProfile::nimu();
    p.accel.misalignment_deg = 0.0; // the fit is bias and scale per axis
    p.accel.bias_instability_mg = 0.0; // its slow part would look like bias
    p.accel.turn_on_bias_mg = 20.0;
    p.accel.scale_factor_ppm = 3000.0;
    p.gyro.arw_deg_per_sqrt_h = 0.5;
    p.gyro.bias_instability_deg_per_h = 0.0;
    p.gyro.g_sensitivity_deg_s_per_g = 0.05; // the seed's B_gx class of effect
    p.gyro.bits = 0;
    p.accel.bits = 0;
    p.temperature.end_c = p.temperature.start_c; // no warm-up during the poses
    let (s, m) = pose_record(&p, 5);
    let truth = m.unit_errors();
    let poses = find_poses(&s, 100.0, 3.0);
    assert_eq!(poses.len(), 10, "{poses:?}");
    let f = fit_poses(&poses, STANDARD_GRAVITY).unwrap();
    // Temperature offsets the constant scale: the sim's scale at the held temperature.
    let dt = p.temperature.start_c - 25.0;
    let st = p.accel.scale_temp_ppm;
    let temp_scale = (st[0] * dt + st[1] * dt * dt + st[2] * dt * dt * dt) * 1e-6;
    for i in 0..3 {
        assert!(
            (f.accel_bias_mps2[i] - truth.accel_bias_mps2[i]).abs() < 2e-3,
            "bias {i}: {f:?} {truth:?}"
        );
        let want = truth.accel_scale[i] + temp_scale;
        assert!(
            (f.accel_scale[i] - want).abs() < 2e-4,
            "scale {i}: {} vs {want}",
            f.accel_scale[i]
        );
    }
    let g = truth.gyro_g_sensitivity;
    let worst = (0..3)
        .flat_map(|r| (0..3).map(move |c| (r, c)))
        .map(|(r, c)| (f.gyro_g_sensitivity[r][c] - g[(r, c)]).abs())
        .fold(0.0, f64::max);
    assert!(
        worst < 0.1 * g.abs().max(),
        "g-sensitivity off by {worst} (truth {g})"
    );
    // Too few poses: an error that says what to do.
    let e = fit_poses(&poses[..4], STANDARD_GRAVITY).unwrap_err();
    assert!(e.contains("at least 6"), "{e}");
    // The command writes a config snippet the filter reads.
    let d = std::env::temp_dir().join(format!("pdr-poses-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    let file = d.join("poses.csv");
    let mut h = RecordingHeader::new(100.0, "nimu", "test");
    h.has_mag = true;
    h.has_temp = true;
    pdr::imu::write_recording(&file, &h, &s).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_pdr"))
        .args(["calibrate", "poses", file.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let cfg =
        pdr::config::AppConfig::parse(&String::from_utf8_lossy(&out.stdout), Path::new("p.toml"))
            .unwrap();
    let fb = cfg.nav.compensation.accel.bias_mps2;
    assert!((fb[1] - truth.accel_bias_mps2[1]).abs() < 2e-3, "{fb:?}");
    assert!(
        (cfg.nav.compensation.gyro.g_sensitivity[2][2] - g[(2, 2)]).abs() < 0.1 * g.abs().max()
    );
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn sweep_fit_recovers_the_cubic_and_the_snippet_compensates() {
    let mut p = SensorProfile::ideal();
    p.gyro.scale_factor_ppm = 2000.0;
    p.gyro.scale_temp_ppm = [150.0, 4.0, 0.3];
    p.gyro.arw_deg_per_sqrt_h = 0.3;
    p.gyro.turn_on_bias_deg_s = 0.2;
    let rate = 100.0;
    let mut m = SensorModel::new(&p, rate, 8);
    let truth = m.unit_errors();
    let mut rows = Vec::new();
    let mut text = String::from("axis,reference_dps,measured_dps,temp_c\n");
    let mut t = 0.0;
    for axis in 0..3 {
        for temp in [-10.0, 5.0, 20.0, 35.0, 50.0] {
            for rate_dps in [-300.0, -100.0, 100.0, 300.0] {
                let mut st = at_rest(t, UnitQuaternion::identity());
                st.gyro_rps[axis] = f64::to_radians(rate_dps);
                let mean = (0..100)
                    .map(|_| {
                        t += 0.01;
                        st.t_s = t;
                        m.measure_at(&st, temp).gyro_rps[axis].to_degrees()
                    })
                    .sum::<f64>()
                    / 100.0;
                rows.push(SweepRow {
                    axis,
                    reference_dps: rate_dps,
                    measured_dps: mean,
                    temp_c: temp,
                });
                text.push_str(&format!(
                    "{},{rate_dps},{mean:.6},{temp}\n",
                    ["x", "y", "z"][axis]
                ));
            }
        }
    }
    assert_eq!(
        parse_sweep(&text).unwrap(),
        rows.iter()
            .map(|r| SweepRow {
                measured_dps: (r.measured_dps * 1e6).round() / 1e6,
                ..*r
            })
            .collect::<Vec<_>>()
    );
    let f = fit_sweep(&rows, 25.0).unwrap();
    for a in &f.axes {
        let i = ["x", "y", "z"].iter().position(|x| *x == a.axis).unwrap();
        assert!((a.k0 - (1.0 + truth.gyro_scale[i])).abs() < 2e-5, "{a:?}");
        for j in 0..3 {
            let want = p.gyro.scale_temp_ppm[j] * 1e-6;
            assert!(
                (a.k[j] - want).abs() < 0.05 * want,
                "axis {} k{}: {} vs {want}",
                a.axis,
                j + 1,
                a.k[j]
            );
        }
    }
    // The snippet is config; with it, the compensation takes the scale factor out.
    let cfg = pdr::config::AppConfig::parse(&sweep_toml(&f), Path::new("sweep.toml")).unwrap();
    let comp = pdr::nav::Compensation::new(&cfg.nav.compensation);
    for temp in [0.0, 42.0] {
        let mut st = at_rest(0.0, UnitQuaternion::identity());
        st.gyro_rps = Vector3::new(3.0, -2.0, 4.0);
        let y = m.measure_at(&st, temp);
        // The snippet carries the sweep's bias too: the raw reading goes in.
        let (w, _) = comp.apply(&y.gyro_rps, &y.accel_mps2, Some(temp));
        assert!(
            (w - st.gyro_rps).norm() < 2e-3,
            "{temp}: {w} vs {}",
            st.gyro_rps
        );
    }
    let e = fit_sweep(&rows[..5], 25.0).unwrap_err();
    assert!(e.contains("at least 8 rows"), "{e}");
    // A header that is not the sweep's columns is an error naming the line.
    let e = parse_sweep(&text.replacen("axis,", "axle,", 1)).unwrap_err();
    assert!(e.contains("line 1") && e.contains("reference_dps"), "{e}");
}

#[test]
fn a_characterised_imu_beats_a_wrongly_characterised_one() {
    // Characterise the unit from a static recording, then walk with it.
    let r = pdr::calib::characterise(&static_record(&SensorProfile::nimu(), 3.0, 20.0, 9), 20.0)
        .unwrap();
    let cfg =
        pdr::config::AppConfig::parse(&pdr::calib::report_toml(&r), Path::new("c.toml")).unwrap();
    let text = r#"
rate_hz = 200
loops = 3
speed_mps = 1.2
start_still_s = 20
loop_still_s = 20
[path]
shape = "rectangle"
width_m = 20
height_m = 12
[sensor]
profile = "nimu"
"#;
    let sc = Scenario::parse(text, Path::new("walk.toml")).unwrap();
    let walks: Vec<_> = (1..=5).map(|s| sc.simulate(Some(s))).collect();
    let score = |nav: &NavConfig| {
        walks
            .iter()
            .map(|w| paper::score_walk_as_configured(w, nav).e_r_pct)
            .sum::<f64>()
            / walks.len() as f64
    };
    let good = score(&cfg.nav);
    // The same unit taken for a tactical-grade IMU (the filter trusts its gyro 40x too much).
    let mut wrong = NavConfig::default();
    wrong.imu.gyro_arw_deg_per_sqrt_h = 0.1;
    wrong.imu.gyro_bias_instability_deg_per_h = 1.0;
    wrong.imu.accel_vrw_mps_per_sqrt_h = 0.05;
    wrong.imu.accel_bias_instability_mg = 0.05;
    let bad = score(&wrong);
    eprintln!("characterised {good:.3} %, wrong {bad:.3} %");
    assert!(good < 0.5 * bad, "characterised {good} % vs wrong {bad} %");
}

#[test]
fn allan_refuses_a_recording_that_moved_and_reports_outliers() {
    let p = SensorProfile::nimu();
    let mut s = static_record(&p, 0.1, 20.0, 4);
    let clean = pdr::calib::characterise(&s, 20.0).unwrap();
    assert_eq!(clean.outliers, 0);
    // Two knocks: single samples far outside the noise, replaced and counted; the
    // estimates hardly move.
    s[1000].gyro_rps.x += 3.0;
    s[4000].accel_mps2.z += 30.0;
    let r = pdr::calib::characterise(&s, 20.0).unwrap();
    assert_eq!(r.outliers, 2);
    within(
        r.gyro[0].arw_deg_per_sqrt_h,
        clean.gyro[0].arw_deg_per_sqrt_h,
        0.02,
        "ARW with knocks",
    );
    assert!(pdr::calib::format_report(&r).contains("2 outlying samples"));
    // Picked up and turned for three seconds at 200 s: refused, saying where.
    for x in s.iter_mut().skip(4000).take(60) {
        x.gyro_rps.z += 0.5;
    }
    let e = pdr::calib::characterise(&s, 20.0).unwrap_err();
    assert!(e.contains("moved at 200"), "{e}");
    // A slow tilt (under the outlier level) is caught by the one-second means.
    let mut s = static_record(&p, 0.1, 20.0, 5);
    for x in s.iter_mut().skip(6000) {
        x.accel_mps2.x += 1.0;
    }
    let e = pdr::calib::characterise(&s, 20.0).unwrap_err();
    assert!(e.contains("moved at"), "{e}");
}
