//! `pdr simulate`, `pdr replay` and the bundled demo walk, through the real binary.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn pdr_in(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pdr"))
        .current_dir(dir)
        .args(args)
        .output()
        .expect("run pdr")
}

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pdr-sim-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

const LINE: &str = r#"
seed = 5
rate_hz = 100
speed_mps = 1.3
start_still_s = 3
loop_still_s = 3
[path]
shape = "line"
length_m = 30
rise_m = 1.0
[sensor]
profile = "nimu"
"#;

#[test]
fn simulate_then_eval_the_written_folder() {
    let d = tmp("line");
    std::fs::write(d.join("line.toml"), LINE).unwrap();
    let o = pdr_in(&d, &["simulate", "line.toml", "-o", "out"]);
    assert!(o.status.success(), "{}", stderr(&o));
    for f in ["walk.csv", "manifest.toml", "footprints.csv", "truth.csv"] {
        assert!(d.join("out").join(f).is_file(), "{f}");
    }
    // An open path is scored on its footprints.
    let m = std::fs::read_to_string(d.join("out/manifest.toml")).unwrap();
    assert!(
        m.contains("waypoints") && m.contains("footprints.csv"),
        "{m}"
    );
    let o = pdr_in(&d, &["eval", "out/manifest.toml", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    let r = &v["recordings"][0];
    let rmse = r["waypoint_rmse_m"].as_f64().unwrap();
    assert!(rmse < 0.3, "{r}");
    // The same seed writes the same bytes; another seed does not.
    let o = pdr_in(&d, &["simulate", "line.toml", "-o", "again"]);
    assert!(o.status.success());
    let o = pdr_in(&d, &["simulate", "line.toml", "-o", "other", "--seed", "6"]);
    assert!(o.status.success());
    let a = std::fs::read(d.join("out/walk.csv")).unwrap();
    assert_eq!(a, std::fs::read(d.join("again/walk.csv")).unwrap());
    assert_ne!(a, std::fs::read(d.join("other/walk.csv")).unwrap());
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn bad_scenario_names_file_and_key() {
    let d = tmp("bad");
    for (text, key) in [
        (LINE.replace("length_m = 30", "lenght_m = 30"), "lenght_m"),
        (LINE.replace("\"nimu\"", "\"mpu9250\""), "sensor.profile"),
        (
            LINE.replace("speed_mps = 1.3", "speed_mps = \"fast\""),
            "speed_mps",
        ),
    ] {
        std::fs::write(d.join("s.toml"), text).unwrap();
        let o = pdr_in(&d, &["simulate", "s.toml", "-o", "out"]);
        assert!(!o.status.success());
        let e = stderr(&o);
        assert!(e.contains("s.toml") && e.contains(key), "{key}: {e}");
        assert!(!e.contains("panicked"), "{e}");
    }
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn replay_survives_a_recording_cut_mid_line() {
    let d = tmp("cut");
    std::fs::write(d.join("line.toml"), LINE).unwrap();
    assert!(
        pdr_in(&d, &["simulate", "line.toml", "-o", "out"])
            .status
            .success()
    );
    let full = std::fs::read(d.join("out/walk.csv")).unwrap();
    // A crash mid-write: the file ends inside a row.
    std::fs::write(d.join("cut.csv"), &full[..full.len() * 2 / 3 + 7]).unwrap();
    let o = pdr_in(&d, &["replay", "cut.csv"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(
        out.contains("1 cut rows skipped") && out.contains("done:"),
        "{out}"
    );
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn bundled_demo_walk_is_what_its_scenario_makes() {
    // Regenerate with: pdr simulate config/scenarios/demo.toml -o assets/demo
    let d = tmp("demo");
    let o = pdr_in(
        &repo(),
        &[
            "simulate",
            "config/scenarios/demo.toml",
            "-o",
            d.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let made = std::fs::read(d.join("walk.csv")).unwrap();
    let committed = std::fs::read(repo().join("assets/demo/walk.csv")).unwrap();
    assert!(
        made == committed,
        "assets/demo is stale: run `pdr simulate config/scenarios/demo.toml -o assets/demo`"
    );
    assert!(committed.len() < 2_000_000, "{} bytes", committed.len());
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn pdr_without_arguments_plays_the_demo_walk() {
    let o = pdr_in(&std::env::temp_dir(), &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(
        out.contains("bundled walk") && out.contains("standing still"),
        "{out}"
    );
    let last = out.lines().last().unwrap_or("");
    assert!(last.starts_with("done: 88 steps"), "{last}");
}
