//! The accuracy bars of the navigation core, measured by `pdr eval` on the real walks
//! in ../shared/datasets (read in place, never copied into the repo).

use std::path::PathBuf;
use std::process::Command;

mod common;

fn manifest() -> Option<PathBuf> {
    common::shared_dataset("manifest.toml", "accuracy bars on ../shared/datasets")
}

fn gaits_manifest() -> Option<PathBuf> {
    common::shared_dataset(
        "gaits/manifest.toml",
        "accuracy bars on ../shared/datasets/gaits",
    )
}

fn eval_json(args: &[&str]) -> serde_json::Value {
    let out = Command::new(env!("CARGO_BIN_EXE_pdr"))
        .args(args)
        .output()
        .expect("run pdr");
    assert!(
        out.status.success(),
        "pdr eval failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).expect("utf-8");
    // Exactly one JSON object on stdout.
    assert_eq!(text.trim().lines().count(), 1, "one line of JSON expected");
    serde_json::from_str(&text).expect("valid JSON")
}

#[test]
fn accuracy_bars_on_the_shared_datasets() {
    let Some(m) = manifest() else { return };
    let v = eval_json(&["eval", m.to_str().unwrap(), "--json"]);
    let recs = v["recordings"].as_array().unwrap();
    assert_eq!(recs.len(), 4);
    let mut closed = Vec::new();
    for r in recs {
        for key in ["name", "samples", "duration_s", "steps", "distance_m"] {
            assert!(r.get(key).is_some(), "missing {key} in {r}");
        }
        let name = r["name"].as_str().unwrap();
        if let Some(pct) = r.get("return_error_pct") {
            let pct = pct.as_f64().unwrap();
            eprintln!("{name}: return error {pct:.3}%");
            // The second accuracy round's bar: each closed loop within 0.2 %.
            assert!(pct <= 0.2, "{name}: return error {pct}% > 0.2%");
            assert!(r.get("return_error_m").is_some() && r.get("return_error_3d_m").is_some());
            closed.push(pct);
        }
        if let Some(rmse) = r.get("waypoint_rmse_m") {
            let rmse = rmse.as_f64().unwrap();
            let d = r["distance_m"].as_f64().unwrap();
            let truth = r["truth_path_m"].as_f64().unwrap();
            let derr = 100.0 * (d - truth).abs() / truth;
            eprintln!(
                "{name}: waypoint RMSE {rmse:.3} m, distance {d:.2} of {truth:.2} m ({derr:.2}%)"
            );
            assert!(rmse <= 0.5, "{name}: waypoint RMSE {rmse} m > 0.5 m");
            if name == "gait-driven-exp34" {
                // The second accuracy round's bar for the surveyed walk.
                assert!(rmse <= 0.45, "{name}: waypoint RMSE {rmse} m > 0.45 m");
            }
            assert!(derr <= 3.0, "{name}: distance off by {derr}%");
            for key in ["waypoint_max_m", "final_error_m", "rmse_pct"] {
                assert!(r.get(key).is_some(), "missing {key}");
            }
        }
    }
    assert_eq!(closed.len(), 3);
    let s = &v["summary"];
    let median = s["closed_loop_median_pct"].as_f64().unwrap();
    assert!(median <= 0.2, "closed-loop median {median}% > 0.2%");
    assert!(s["closed_loop_max_pct"].as_f64().unwrap() <= 0.2);
    assert!(s.get("waypoint_median_rmse_pct").is_some());
    assert!(s.get("waypoint_max_rmse_pct").is_some());
    // No distance truth in this manifest: its summary keys are absent.
    assert!(s.get("distance_median_abs_error_pct").is_none());
}

/// Every gait (runs, crawls, shuffles, fast walks, setting off at once), one default
/// configuration: no recording fails, median RMSE <= 0.4 % of the path, worst <= 2 %.
#[test]
fn accuracy_bars_on_every_gait() {
    let Some(m) = gaits_manifest() else { return };
    let v = eval_json(&["eval", m.to_str().unwrap(), "--json"]);
    let recs = v["recordings"].as_array().unwrap();
    assert_eq!(recs.len(), 13);
    let mut pcts = Vec::new();
    let mut classes = std::collections::BTreeSet::new();
    for r in recs {
        let name = r["name"].as_str().unwrap();
        assert!(r.get("error").is_none(), "{name}: {}", r["error"]);
        let pct = r["rmse_pct"].as_f64().unwrap();
        let motion = r["motion"].as_object().expect("motion fractions");
        let total: f64 = motion.values().map(|x| x.as_f64().unwrap()).sum();
        assert!(
            (total - 1.0).abs() < 1e-6,
            "{name}: motion fractions sum to {total}"
        );
        for (k, x) in motion {
            if x.as_f64().unwrap() > 0.3 {
                classes.insert(k.clone());
            }
        }
        eprintln!(
            "{name}: RMSE {:.3} m = {pct:.2} % of {:.1} m, {} steps, motion {:?}",
            r["waypoint_rmse_m"], r["truth_path_m"], r["steps"], motion
        );
        assert!(pct <= 10.0, "{name}: RMSE {pct} % of the path");
        // PyShoe's metric, to hold each trial against its oracle.
        let armse = r["armse_m"]
            .as_f64()
            .unwrap_or_else(|| panic!("{name}: no armse_m"));
        assert!(armse.is_finite() && armse > 0.0, "{name}: armse_m {armse}");
        pcts.push(pct);
    }
    pcts.sort_by(f64::total_cmp);
    let median = pcts[6];
    let worst = pcts[12];
    eprintln!("median {median:.3} %, worst {worst:.3} %");
    // At most 0.4 % (0.53 % while the runs' clipped gyro tops were integrated as read).
    assert!(median <= 0.4, "median RMSE {median} % > 0.4 %");
    // No trial over 2 % of its path (the kneeling one was 4.8 % while its slow
    // motions passed as stances).
    assert!(worst <= 2.0, "worst RMSE {worst} % > 2 %");
    let s = &v["summary"];
    assert_eq!(s["failed"], 0);
    assert_eq!(s["scored"], 13);
    assert!((s["waypoint_median_rmse_pct"].as_f64().unwrap() - median).abs() < 1e-9);
    // The set holds walks, runs and crawls: each is recognised somewhere.
    for c in ["walk", "run", "crawl"] {
        assert!(
            classes.contains(c),
            "no recording is mostly {c}: {classes:?}"
        );
    }
}

/// Issue 19: with the magnetometer on and its gates wide open, the aid acts on both
/// OpenShoe loops (their IMU has a magnetometer) and changes their result; the
/// default (aid off) is untouched.
#[test]
fn the_magnetometer_aid_acts_on_real_data() {
    let Some(m) = manifest() else { return };
    let m = m.to_str().expect("utf-8 path");
    let dir = std::env::temp_dir().join(format!("pdr-mag-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("mag.toml");
    std::fs::write(
        &cfg,
        "[nav.heading]\nmagnetometer = true\nmag_magnitude_tol = 0.5\nmag_dip_tol_deg = 45.0\nmin_heading_sigma_deg = 0.01\n",
    )
    .unwrap();
    let off = eval_json(&["eval", m, "--json", "--filter", "^openshoe"]);
    let on = eval_json(&[
        "eval",
        m,
        "--json",
        "--filter",
        "^openshoe",
        "--config",
        cfg.to_str().unwrap(),
    ]);
    for (a, b) in off["recordings"]
        .as_array()
        .unwrap()
        .iter()
        .zip(on["recordings"].as_array().unwrap())
    {
        let name = b["name"].as_str().unwrap();
        let h = &b["heading_aids"];
        let (e_off, e_on) = (
            a["return_error_m"].as_f64().unwrap(),
            b["return_error_m"].as_f64().unwrap(),
        );
        eprintln!("{name}: aid {h}; return error {e_off:.3} m off, {e_on:.3} m on");
        assert!(h["mag_updates"].as_u64().unwrap() > 0, "{name}: {h}");
        assert_eq!(h["mag_no_reference"], 0, "{name}: {h}");
        assert!(
            (e_off - e_on).abs() > 1e-6,
            "{name}: the aid changed nothing"
        );
        assert_eq!(a["heading_aids"]["mag_updates"], 0);
        assert!(a["input"]["mag_missing"].as_u64().unwrap() > 0);
    }
}

#[test]
fn filter_selects_recordings() {
    let Some(m) = manifest() else { return };
    let v = eval_json(&[
        "eval",
        m.to_str().unwrap(),
        "--json",
        "--filter",
        "^openshoe",
    ]);
    let names: Vec<&str> = v["recordings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["openshoe-loop-36", "openshoe-loop-44"]);
    assert!(v["summary"].get("waypoint_median_rmse_pct").is_none());
}

/// Issue 8's bar: with HDE on, every closed loop within 0.3 %, and no recording worse
/// than with it off.
#[test]
fn hde_on_the_real_walks() {
    let Some(m) = manifest() else { return };
    let m = m.to_str().expect("utf-8 path");
    let off = eval_json(&["eval", m, "--json"]);
    let on = eval_json(&["eval", m, "--json", "--building"]);
    let score = |r: &serde_json::Value| {
        r["return_error_pct"]
            .as_f64()
            .or_else(|| r["waypoint_rmse_m"].as_f64())
            .expect("a closed-loop or waypoint score")
    };
    let recs_off = off["recordings"].as_array().expect("recordings");
    let recs_on = on["recordings"].as_array().expect("recordings");
    assert_eq!(recs_off.len(), recs_on.len());
    for (a, b) in recs_off.iter().zip(recs_on) {
        let (s_off, s_on) = (score(a), score(b));
        eprintln!("{}: HDE off {s_off:.4}, on {s_on:.4}", b["name"]);
        assert!(
            s_on <= s_off + 1e-9,
            "{}: worse with HDE ({s_on} vs {s_off})",
            b["name"]
        );
        if let Some(pct) = b["return_error_pct"].as_f64() {
            assert!(
                pct <= 0.3,
                "{}: closed loop {pct} % > 0.3 % with HDE",
                b["name"]
            );
        }
    }
}
