//! Every number a user can give, through 0, negatives, tiny, huge, NaN and infinity:
//! a clear error naming the key, or a correct result; never a panic.

use std::path::Path;

use pdr::config::AppConfig;

const DEMO: &str = include_str!("../assets/demo/walk.csv");

/// Every numeric leaf of the default config, as a dotted key.
fn numeric_keys(t: &toml::Table, prefix: &str, out: &mut Vec<(String, bool)>) {
    for (k, v) in t {
        let key = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            toml::Value::Table(sub) => numeric_keys(sub, &key, out),
            toml::Value::Float(_) => out.push((key, false)),
            toml::Value::Integer(_) => out.push((key, true)),
            _ => {}
        }
    }
}

/// A TOML document setting `key` to `value`.
fn doc(key: &str, value: &str) -> String {
    let (section, leaf) = key.rsplit_once('.').unwrap_or(("", key));
    if section.is_empty() {
        format!("{leaf} = {value}\n")
    } else {
        format!("[{section}]\n{leaf} = {value}\n")
    }
}

#[test]
fn every_config_number_is_checked_or_works() {
    let defaults = toml::Table::try_from(AppConfig::default()).unwrap();
    let mut keys = Vec::new();
    numeric_keys(&defaults, "", &mut keys);
    assert!(keys.len() > 60, "{} numeric keys", keys.len());
    let (h, rec) = pdr::imu::recording::parse_pdr_recording(DEMO, Path::new("demo.csv")).unwrap();
    // The first 20 s: alignment, a standstill and the first strides.
    let samples: Vec<_> = rec.samples.iter().copied().take(4000).collect();
    let floats = ["0.0", "-1.0", "1e-300", "1e300", "nan", "inf", "-inf"];
    let ints = ["0", "-1", "9223372036854775807"];
    let (mut refused, mut accepted) = (0, 0);
    for (key, int) in &keys {
        for v in if *int { &ints[..] } else { &floats[..] } {
            let text = doc(key, v);
            match AppConfig::parse(&text, Path::new("bad.toml")) {
                Err(e) => {
                    let e = e.to_string();
                    assert!(e.contains("bad.toml"), "{key} = {v}: {e}");
                    // The key is named (serde's own messages name the leaf).
                    let leaf = key.rsplit('.').next().unwrap_or(key);
                    assert!(e.contains(leaf), "{key} = {v}: {e}");
                    refused += 1;
                }
                Ok(cfg) => {
                    accepted += 1;
                    // Accepted: it must navigate without a panic.
                    let w = pdr::walk::navigate(&samples, &cfg.nav, h.rate_hz);
                    assert!(w.footfalls.len() < 100, "{key} = {v}");
                }
            }
        }
    }
    eprintln!(
        "{} keys: {refused} values refused, {accepted} accepted and navigated",
        keys.len()
    );
    assert!(refused > accepted, "{refused} refused, {accepted} accepted");
}

/// The command line's numbers.
#[test]
fn every_command_line_number_is_checked() {
    let bin = env!("CARGO_BIN_EXE_pdr");
    let demo = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/demo/walk.csv");
    let demo = demo.to_str().unwrap();
    for v in ["-1", "nan", "inf", "1e-300", "1e300", "abc"] {
        let speed = format!("--speed={v}");
        let duration = format!("--duration={v}");
        let temp = format!("--temp-ref={v}");
        for args in [
            vec!["replay", demo, "--no-tui", &speed],
            vec!["demo", "--no-tui", &speed],
            vec![
                "feed",
                "--port",
                "/dev/null",
                "--protocol",
                "csv",
                &speed,
                demo,
            ],
            vec!["live", "--no-tui", "--no-record", &duration],
            vec!["calibrate", "sweep", demo, &temp],
        ] {
            if args[0] == "calibrate" && (v == "-1" || v == "1e-300") {
                continue; // a fine temperature
            }
            let out = std::process::Command::new(bin)
                .args(&args)
                .output()
                .expect("run pdr");
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
            assert!(err.contains("invalid value"), "{args:?}: {err}");
        }
    }
}
