//! Values from outside that pdr used to take (hardening, second round): configuration
//! values past what any sensor or place can mean, characters that break XML or reorder
//! a terminal's row, an origin's altitude, a baud rate of 0, and a team export asked to
//! write over the post's own record. Each is refused with a message naming the place.

mod common;

use std::path::Path;
use std::process::{Command, Output};

use common::broker::{repo, tmp};

fn pdr(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pdr"))
        .args(args)
        .current_dir(repo())
        .env_remove("PDR_CONFIG")
        .env("XDG_CONFIG_HOME", "/nonexistent")
        .output()
        .unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The command fails, saying `want`, and panics on nothing.
fn fails_with(o: &Output, want: &str) -> String {
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(!o.status.success(), "succeeded: {err}");
    assert!(err.contains(want), "{want:?} not in {err}");
    assert!(!err.contains("panicked"), "{err}");
    err
}

#[test]
fn config_values_no_sensor_or_name_can_have_are_refused_by_key() {
    let d = tmp("outside-config");
    for (text, key) in [
        ("[nav.heading]\nreference_deg = nan\n", "reference_deg"),
        ("[nav.heading]\nreference_deg = 1e308\n", "reference_deg"),
        (
            "[nav.compensation.gyro]\nscale_rate = [[1e308, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]\n",
            "scale_rate",
        ),
        (
            "[nav.compensation.accel]\nbias_mps2 = [1e300, 0.0, 0.0]\n",
            "bias_mps2",
        ),
        ("[cot]\ncallsign = \"w\\uFFFFx\"\n", "callsign"),
        ("[cot]\ncallsign = \"w\\uFFFEx\"\n", "callsign"),
        ("[cot]\ncallsign = \"w\\u202Ex\"\n", "callsign"),
        ("[cot]\ncallsign = \"w\\u2066x\"\n", "callsign"),
    ] {
        let f = d.join("pdr.toml");
        std::fs::write(&f, text).unwrap();
        fails_with(&pdr(&["config", "--config", s(&f)]), key);
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn an_origin_off_the_earth_and_a_baud_rate_of_zero_are_refused() {
    let d = tmp("outside-origin");
    let out = d.join("walk.gpx");
    for origin in [
        "42.29,-83.71,1e308,30",
        "42.29,-83.71,-5000,30",
        "42.29,-83.71,200,1e9",
    ] {
        fails_with(
            &pdr(&[
                "export",
                "assets/demo/walk.csv",
                "-f",
                "gpx",
                "-o",
                s(&out),
                "--origin",
                origin,
            ]),
            "--origin",
        );
        assert!(!out.exists());
    }
    fails_with(
        &pdr(&["live", "--no-tui", "--baud", "0", "--duration", "1"]),
        "live.baud",
    );
    fails_with(
        &pdr(&[
            "feed",
            "assets/demo/walk.csv",
            "--port",
            "/dev/null",
            "--protocol",
            "csv",
            "--baud",
            "0",
        ]),
        "--baud 0",
    );
    let _ = std::fs::remove_dir_all(&d);
}

/// A state message as the post records it.
fn record_line(walker: &str, seq: u64, drift: &str) -> String {
    serde_json::json!({
        "received_utc": "2026-12-16T12:00:00.000Z",
        "topic": format!("pdr/v1/t/{walker}/state"),
        "message": {
            "walker": walker, "team": "t", "session": "s1", "seq": seq, "kind": "footfall",
            "t_utc": format!("2026-12-16T12:00:{:02}.000Z", seq),
            "t_s": seq as f64, "steps": seq, "distance_m": seq as f64 * 1.4,
            "x_m": seq as f64, "y_m": 0.0, "z_m": 0.0, "heading_deg": 0.0,
            "pos_sigma_m": 0.1, "drift": drift, "motion": "walk", "link": "ok", "queued": 0
        }
    })
    .to_string()
}

#[test]
fn a_record_with_unsafe_characters_exports_clean_and_is_never_overwritten() {
    let d = tmp("outside-record");
    let rec = d.join("team-t.jsonl");
    let lines = [
        record_line("w1", 1, "DRIFT OK"),
        record_line("w1", 2, "DRIFT OK"),
        record_line("w1", 3, "DRIFT \u{FFFF}OK"),
        record_line("w1", 4, "DRIFT \u{202E}KO"),
        record_line("w1", 5, "DRIFT OK"),
    ];
    std::fs::write(&rec, lines.join("\n") + "\n").unwrap();
    let before = std::fs::read(&rec).unwrap();
    let kml = d.join("team.kml");
    let o = pdr(&[
        "team",
        "export",
        s(&d),
        "-f",
        "kml",
        "-o",
        s(&kml),
        "--origin",
        "42.29,-83.71,200,0",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    let text = std::fs::read_to_string(&kml).unwrap();
    assert!(
        !text.contains('\u{FFFF}') && !text.contains('\u{202E}'),
        "{text}"
    );
    // The two lines with them were passed over, and said.
    assert!(err.contains("passed over 2"), "{err}");
    // The post's record is an input: no export writes over it.
    for f in ["gpx", "kml"] {
        fails_with(
            &pdr(&[
                "team",
                "export",
                s(&d),
                "-f",
                f,
                "-o",
                s(&rec),
                "--origin",
                "42.29,-83.71,200,0",
            ]),
            "would destroy it",
        );
    }
    assert_eq!(std::fs::read(&rec).unwrap(), before);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_write_that_fails_says_write_and_a_walk_of_no_distance_says_no_nan() {
    let d = tmp("outside-write");
    common::still_vendor_recording(&d, "m.toml", "still", "still.csv", 1000);
    // The output folder is a file.
    let file = d.join("a-file");
    std::fs::write(&file, "x").unwrap();
    let e = fails_with(
        &pdr(&["import", s(&d.join("m.toml")), "-o", s(&file)]),
        "cannot write",
    );
    assert!(!e.contains("cannot read"), "{e}");
    // Imported properly, the standstill replays with no distance and no NaN.
    let out = d.join("out");
    let o = pdr(&["import", s(&d.join("m.toml")), "-o", s(&out)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = pdr(&["replay", "--no-tui", s(&out.join("still.csv"))]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(text.contains("done: 0 steps"), "{text}");
    assert!(!text.contains("NaN"), "{text}");
    let _ = std::fs::remove_dir_all(&d);
}
