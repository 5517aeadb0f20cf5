//! Every recording pdr can read, every command can use: `pdr import` converts what a
//! manifest describes into the project's format with the same `pdr eval` figures, and
//! `MANIFEST#NAME` works wherever a recording is asked for. On the shared datasets,
//! read in place.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod common;

const PDR: &str = env!("CARGO_BIN_EXE_pdr");

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pdr-import-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(args: &[&str]) -> Output {
    let o = Command::new(PDR)
        .args(args)
        .env_remove("PDR_CONFIG")
        .env("XDG_CONFIG_HOME", "/nonexistent")
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "pdr {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

fn eval(manifest: &Path) -> serde_json::Value {
    let o = run(&["eval", manifest.to_str().unwrap(), "--json"]);
    serde_json::from_slice(&o.stdout).unwrap()
}

/// Every metric of every recording of `a` and `b` (the same names), each pair within
/// `tol` (relative to the value, at least an absolute `tol`).
fn same_figures(a: &serde_json::Value, b: &serde_json::Value, tol: f64) -> Vec<String> {
    let by_name = |v: &serde_json::Value| -> std::collections::BTreeMap<String, serde_json::Value> {
        v["recordings"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| (r["name"].as_str().unwrap().to_string(), r.clone()))
            .collect()
    };
    let (a, b) = (by_name(a), by_name(b));
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    let mut bad = Vec::new();
    for (name, ra) in &a {
        let rb = &b[name];
        for key in [
            "steps",
            "distance_m",
            "waypoint_rmse_m",
            "armse_m",
            "return_error_pct",
            "final_error_m",
        ] {
            match (
                ra.get(key).and_then(|v| v.as_f64()),
                rb.get(key).and_then(|v| v.as_f64()),
            ) {
                (Some(x), Some(y)) if (x - y).abs() > tol.max(tol * x.abs()) => bad.push(format!(
                    "{name} {key}: {x} through the manifest, {y} converted"
                )),
                (Some(_), None) | (None, Some(_)) => {
                    bad.push(format!("{name} {key}: only one has it"))
                }
                _ => {}
            }
        }
    }
    bad
}

/// The bar: gait-driven-exp40 imported, then evaluated through the converted
/// recording's manifest, gives the same waypoint RMSE (within 1 mm).
#[test]
fn an_imported_recording_scores_as_the_original() {
    let Some(m) = common::shared_dataset("gaits/manifest.toml", "pdr import of exp40") else {
        return;
    };
    let d = tmp("exp40");
    let out = d.join("conv");
    run(&[
        "import",
        m.to_str().unwrap(),
        "--name",
        "gait-driven-exp40",
        "-o",
        out.to_str().unwrap(),
    ]);
    let conv = eval(&out.join("manifest.toml"));
    let orig = {
        let o = run(&[
            "eval",
            m.to_str().unwrap(),
            "--json",
            "--filter",
            "^gait-driven-exp40$",
        ]);
        serde_json::from_slice::<serde_json::Value>(&o.stdout).unwrap()
    };
    let rmse = |v: &serde_json::Value| v["recordings"][0]["waypoint_rmse_m"].as_f64().unwrap();
    eprintln!(
        "exp40 waypoint RMSE: {} through the manifest, {} converted",
        rmse(&orig),
        rmse(&conv)
    );
    assert!((rmse(&orig) - rmse(&conv)).abs() <= 0.001);
    let _ = std::fs::remove_dir_all(&d);
}

/// Every shared recording, imported: the same `pdr eval` figures through the converted
/// files as through the manifests.
#[test]
fn every_shared_recording_imports_with_the_same_figures() {
    for rel in ["manifest.toml", "gaits/manifest.toml"] {
        let Some(m) = common::shared_dataset(rel, "pdr import of the shared sets") else {
            return;
        };
        let d = tmp(&rel.replace('/', "-"));
        let out = d.join("conv");
        run(&["import", m.to_str().unwrap(), "-o", out.to_str().unwrap()]);
        let bad = same_figures(&eval(&m), &eval(&out.join("manifest.toml")), 1e-9);
        assert!(bad.is_empty(), "{rel}: {bad:#?}");
        let _ = std::fs::remove_dir_all(&d);
    }
}

/// The bar: `pdr export MANIFEST#NAME -f csv -o -` prints the walk's footfalls; and the
/// other commands take the same reference.
#[test]
fn every_command_takes_a_manifest_reference() {
    let Some(m) = common::shared_dataset("manifest.toml", "MANIFEST#NAME") else {
        return;
    };
    let r = format!("{}#xio-short-walk", m.display());
    let o = run(&["export", &r, "-f", "csv", "-o", "-"]);
    let csv = String::from_utf8(o.stdout).unwrap();
    let rows = csv.lines().skip(1).filter(|l| !l.is_empty()).count();
    let steps = eval(&m)["recordings"]
        .as_array()
        .unwrap()
        .iter()
        .find(|v| v["name"] == "xio-short-walk")
        .unwrap()["steps"]
        .as_u64()
        .unwrap();
    assert_eq!(rows as u64, steps, "{csv}");
    let o = run(&["replay", &r, "--no-tui", "--speed", "0"]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains(&format!("steps {steps}")) || text.contains(&format!("{steps} steps")),
        "{text}"
    );
    let d = tmp("plot");
    run(&["plot", &r, "-o", d.join("walk.svg").to_str().unwrap()]);
    assert!(d.join("walk.svg").exists());
    run(&["loops", &r]);
    // A name the manifest lacks is an error that lists what it has.
    let o = Command::new(PDR)
        .args([
            "export",
            &format!("{}#nope", m.display()),
            "-f",
            "csv",
            "-o",
            "-",
        ])
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success()
            && e.contains("no recording named \"nope\"")
            && e.contains("xio-short-walk"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&d);
}
