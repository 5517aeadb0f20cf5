//! Bad input gets a clear message naming the place, and a non-zero exit.

use std::path::Path;
use std::process::Command;

fn pdr(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_pdr"))
        .args(args)
        .output()
        .expect("run pdr");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn tmp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("pdr-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

const MANIFEST: &str = r#"
[[recording]]
name = "walk"
file = "walk.csv"
rate_hz = 100.0
skip_lines = 1
time = { column = 0, unit = "s" }
gyro = { columns = [1, 2, 3], unit = "rad/s" }
accel = { columns = [4, 5, 6], unit = "m/s^2" }
truth = { kind = "closed-loop" }
"#;

/// 3 s of a sensor lying level at 100 Hz, with `az` as its z reading.
fn rest_rows(az: &str) -> Vec<String> {
    (0..300)
        .map(|k| format!("{},0,0,0,0,0,{az}", k as f64 / 100.0))
        .collect()
}

fn write_walk(dir: &Path, rows: &[String]) {
    let mut text = String::from("t,gx,gy,gz,ax,ay,az\n");
    for r in rows {
        text.push_str(r);
        text.push('\n');
    }
    std::fs::write(dir.join("walk.csv"), text).unwrap();
    std::fs::write(dir.join("manifest.toml"), MANIFEST).unwrap();
}

#[test]
fn unreadable_row_names_file_and_line() {
    let d = tmp("row");
    let mut rows = rest_rows("9.8");
    rows[41] = "0.41,0,zero,0,0,0,9.8".into();
    write_walk(&d, &rows);
    let (ok, err) = pdr(&["eval", d.join("manifest.toml").to_str().unwrap()]);
    assert!(!ok);
    assert!(err.contains("walk.csv:43"), "{err}");
}

#[test]
fn missing_recording_file() {
    let d = tmp("missing");
    std::fs::write(d.join("manifest.toml"), MANIFEST).unwrap();
    let (ok, err) = pdr(&["eval", d.join("manifest.toml").to_str().unwrap()]);
    assert!(!ok);
    assert!(err.contains("walk.csv"), "{err}");
}

/// An accelerometer unit that cannot be right (gravity written in g while the manifest
/// says m/s^2) is refused when the recording is read, naming the file and the unit.
#[test]
fn wrong_unit_is_reported() {
    let d = tmp("unit");
    let rows = rest_rows("1.0");
    write_walk(&d, &rows);
    let m = d.join("manifest.toml");
    let (ok, err) = pdr(&["eval", m.to_str().unwrap()]);
    assert!(!ok, "{err}");
    assert!(
        err.contains("walk.csv")
            && err.contains("0.10 g")
            && err.contains("unit g rather than m/s^2"),
        "{err}"
    );
}

#[test]
fn bad_config_key_names_file_and_key() {
    let d = tmp("cfg");
    let rows = rest_rows("9.8");
    write_walk(&d, &rows);
    std::fs::write(d.join("bad.toml"), "[nav]\ndetektor = \"shoe\"\n").unwrap();
    let (ok, err) = pdr(&[
        "eval",
        d.join("manifest.toml").to_str().unwrap(),
        "--config",
        d.join("bad.toml").to_str().unwrap(),
    ]);
    assert!(!ok);
    assert!(
        err.contains("bad.toml") && err.contains("detektor"),
        "{err}"
    );
}

#[test]
fn bad_manifest_key() {
    let d = tmp("manifest");
    std::fs::write(d.join("manifest.toml"), MANIFEST.replace("rate_hz", "rate")).unwrap();
    let (ok, err) = pdr(&["eval", d.join("manifest.toml").to_str().unwrap()]);
    assert!(!ok);
    assert!(
        err.contains("manifest.toml") && err.contains("rate"),
        "{err}"
    );
}

#[test]
fn live_on_a_port_that_cannot_open_is_an_error_listing_the_ports() {
    let d = tmp("ports");
    let file = d.join("plain.txt");
    std::fs::write(&file, "not a tty").unwrap();
    for port in [
        "/nonexistent/ttyIMU",
        file.to_str().unwrap(),
        d.to_str().unwrap(),
        "/dev/null",
    ] {
        let t0 = std::time::Instant::now();
        let (ok, err) = pdr(&[
            "live",
            "--port",
            port,
            "--no-record",
            "--no-tui",
            "--duration",
            "30",
        ]);
        assert!(!ok, "{port}: {err}");
        assert!(
            err.contains(port) && err.contains("serial ports here"),
            "{port}: {err}"
        );
        assert!(t0.elapsed().as_secs_f64() < 10.0, "{port}: fails at once");
    }
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn live_settings_are_checked() {
    let (ok, err) = pdr(&[
        "live",
        "--protocol",
        "nmea",
        "--no-record",
        "--duration",
        "0.1",
    ]);
    assert!(!ok && err.contains("nmea"), "{err}");
    let d = tmp("live-config");
    let cfg = d.join("pdr.toml");
    std::fs::write(&cfg, "[live]\naxes = [\"x\", \"x\", \"z\"]\n").unwrap();
    let (ok, err) = pdr(&[
        "live",
        "--config",
        cfg.to_str().unwrap(),
        "--duration",
        "0.1",
    ]);
    assert!(
        !ok && err.contains("live.axes") && err.contains("pdr.toml"),
        "{err}"
    );
    std::fs::write(&cfg, "[live.csv]\ncolumns = [\"t\", \"gx\"]\n").unwrap();
    let (ok, err) = pdr(&[
        "live",
        "--config",
        cfg.to_str().unwrap(),
        "--duration",
        "0.1",
    ]);
    assert!(!ok && err.contains("live.csv.columns"), "{err}");
    std::fs::remove_dir_all(&d).unwrap();
}
