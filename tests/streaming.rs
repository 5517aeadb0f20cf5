//! Streaming: a walk read from its file as it is navigated gives what the whole walk in
//! memory gave, today's figures are kept on every shared recording, and memory does
//! not grow with the length of the walk.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use pdr::imu::recording::{parse_pdr_recording, write_recording};
use pdr::nav::NavConfig;
use pdr::walk::{Mark, Walk, append_mark, marks_path, navigate};

const DEMO: &str = include_str!("../assets/demo/walk.csv");

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pdr-stream-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn a_streamed_walk_is_the_walk_in_memory() {
    let d = tmp("same");
    let (h, rec) = parse_pdr_recording(DEMO, Path::new("demo.csv")).unwrap();
    let file = d.join("walk.csv");
    write_recording(&file, &h, &rec.samples).unwrap();
    let marks = [12.345, 40.0, 77.7, 1e6];
    for t in marks {
        append_mark(
            &marks_path(&file),
            &Mark {
                t_s: t,
                label: "m".into(),
            },
        )
        .unwrap();
    }
    let cfg = NavConfig::default();
    let (_, back) = pdr::imu::read_recording(&file).unwrap();
    let whole = navigate(&back.samples, &cfg, h.rate_hz);
    for rate in [None, Some(10.0), Some(1.0)] {
        let w = Walk::load(&file, &cfg, rate).unwrap();
        assert_eq!(w.final_state, whole.final_state, "{rate:?}");
        assert_eq!(w.footfalls, whole.footfalls);
        assert_eq!(w.samples, whole.samples);
        assert_eq!(w.track.first(), whole.track.first());
        assert_eq!(w.track.last(), whole.track.last());
        for t in marks {
            assert_eq!(w.position_at(t), whole.position_at(t), "mark at {t}");
        }
        if let Some(r) = rate {
            assert_eq!(w.thinned(r), whole.thinned(r));
            assert!(w.track.len() <= (whole.duration_s * r) as usize + 2);
        } else {
            assert_eq!(w.track, whole.track);
        }
    }
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn a_bad_row_in_a_streamed_walk_names_its_line() {
    let d = tmp("bad");
    let mut text = DEMO.to_string();
    let at = text.match_indices('\n').nth(500).unwrap().0 + 1;
    text.insert_str(at, "1.0,x,0,0,0,0,9.8,20.0\n");
    let file = d.join("walk.csv");
    std::fs::write(&file, text).unwrap();
    let e = Walk::load(&file, &NavConfig::default(), Some(10.0))
        .unwrap_err()
        .to_string();
    assert!(e.contains("walk.csv:502") && e.contains("gyro x"), "{e}");
    std::fs::remove_dir_all(&d).unwrap();
}

fn eval_json(manifest: &Path) -> serde_json::Value {
    let o = Command::new(env!("CARGO_BIN_EXE_pdr"))
        .args(["eval", "--json"])
        .arg(manifest)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

/// Every shared recording ends where it ended before the streaming readers and the
/// faster pipeline (`tests/golden/final-positions.json`, written by the in-memory
/// reader): the test says, per recording, whether the position is bit-identical or
/// how far it moved (at most 1e-9 m).
#[test]
fn todays_figures_on_every_shared_recording() {
    let golden: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/final-positions.json"),
        )
        .unwrap(),
    )
    .unwrap();
    let mut seen = 0;
    for set in ["manifest.toml", "gaits/manifest.toml"] {
        let Some(m) = common::shared_dataset(set, "todays_figures_on_every_shared_recording")
        else {
            return;
        };
        let v = eval_json(&m);
        for r in v["recordings"].as_array().unwrap() {
            let name = r["name"].as_str().unwrap();
            let g = &golden[name];
            assert!(!g.is_null(), "{name} has no golden figure");
            let p: Vec<f64> = serde_json::from_value(r["final_position_m"].clone()).unwrap();
            let q: Vec<f64> = serde_json::from_value(g["final_position_m"].clone()).unwrap();
            let d = p
                .iter()
                .zip(&q)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                .sqrt();
            assert_eq!(r["steps"], g["steps"], "{name}");
            assert!(d <= 1e-9, "{name}: the end moved {d:e} m");
            eprintln!(
                "{name}: {}",
                if d == 0.0 {
                    "bit-identical".to_string()
                } else {
                    format!("within {d:.1e} m")
                }
            );
            seen += 1;
        }
    }
    assert_eq!(seen, golden.as_object().unwrap().len());
}

/// Peak resident memory of a command, KB, as the kernel counted it.
fn peak_kb(dir: &Path, args: &[&str]) -> f64 {
    let o = Command::new(env!("CARGO_BIN_EXE_pdr"))
        .current_dir(dir)
        .args(args)
        .env(common::peak::PEAK_ENV, "1")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{args:?}: {err}");
    common::peak::peak_kb(&err).unwrap_or_else(|| panic!("no peak memory line: {err}"))
}

fn scenario(loops: u32) -> String {
    format!(
        "name = \"rect\"\nseed = 4\nrate_hz = 400\nloops = {loops}\nspeed_mps = 1.3\n\
         start_still_s = 10\nloop_still_s = 5\n[path]\nshape = \"rectangle\"\n\
         width_m = 40\nheight_m = 20\n"
    )
}

/// Two walks at 400 Hz, one four times the other: what memory grows by from the
/// shorter to the longer, scaled to a 4-hour walk, stays under 64 MB for the replay,
/// the GPX export and the evaluation.
#[test]
fn memory_does_not_grow_with_the_walk() {
    let d = tmp("mem");
    let mut walks = Vec::new();
    for loops in [3, 12] {
        let dir = format!("w{loops}");
        std::fs::write(d.join(format!("{dir}.toml")), scenario(loops)).unwrap();
        let o = Command::new(env!("CARGO_BIN_EXE_pdr"))
            .current_dir(&d)
            .args(["simulate", &format!("{dir}.toml"), "-o", &dir])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let (h, rec) = pdr::imu::read_recording(&d.join(&dir).join("walk.csv")).unwrap();
        walks.push((dir, rec.duration_s(), h.rate_hz));
    }
    let (short, long) = (&walks[0], &walks[1]);
    let four_hours = 4.0 * 3600.0;
    for (what, args) in [
        (
            "replay --no-tui",
            vec!["replay", "--no-tui", "WALK/walk.csv"],
        ),
        (
            "export -f gpx",
            vec![
                "export",
                "-f",
                "gpx",
                "--origin",
                "45,7,300,0",
                "WALK/walk.csv",
                "-o",
                "WALK/walk.gpx",
            ],
        ),
        ("eval", vec!["eval", "WALK/manifest.toml"]),
    ] {
        let run = |w: &str| {
            let a: Vec<String> = args.iter().map(|s| s.replace("WALK", w)).collect();
            let a: Vec<&str> = a.iter().map(String::as_str).collect();
            peak_kb(&d, &a)
        };
        let (p1, p2) = (run(&short.0), run(&long.0));
        let per_s = ((p2 - p1) / (long.1 - short.1)).max(0.0);
        let at_4h = p2 + per_s * (four_hours - long.1);
        eprintln!(
            "{what}: {:.0} s walk {:.1} MB, {:.0} s walk {:.1} MB: growth {:.1} KB per minute, a 4-hour walk {:.1} MB",
            short.1,
            p1 / 1024.0,
            long.1,
            p2 / 1024.0,
            per_s * 60.0,
            at_4h / 1024.0
        );
        assert!(at_4h <= 64.0 * 1024.0, "{what}: {at_4h:.0} KB at 4 hours");
    }
    std::fs::remove_dir_all(&d).unwrap();
}
