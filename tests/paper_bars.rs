//! The simulator issue's accuracy bars, asserted on `pdr paper --json` (the real
//! binary, the committed scenario files).

use std::process::Command;

use serde_json::Value;

fn paper(args: &[&str]) -> Value {
    let out = Command::new(env!("CARGO_BIN_EXE_pdr"))
        .arg("paper")
        .arg("--json")
        .args(args)
        .output()
        .expect("run pdr paper");
    assert!(
        out.status.success(),
        "pdr paper failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("one JSON object")
}

fn tables(v: &Value) -> Vec<(String, Vec<f64>, f64)> {
    v["tables"]
        .as_array()
        .expect("tables")
        .iter()
        .map(|t| {
            let walks: Vec<f64> = t["walks"]
                .as_array()
                .expect("walks")
                .iter()
                .map(|w| {
                    for k in ["x_e_m", "y_e_m", "d_m", "e_a_m"] {
                        assert!(w[k].is_number(), "{k} missing");
                    }
                    w["e_r_pct"].as_f64().expect("e_r_pct")
                })
                .collect();
            let avg = t["average_e_r_pct"].as_f64().expect("average_e_r_pct");
            (t["name"].as_str().unwrap_or("").to_string(), walks, avg)
        })
        .collect()
}

fn average_of(t: &[(String, Vec<f64>, f64)], names: &[&str]) -> f64 {
    let all: Vec<f64> = t
        .iter()
        .filter(|(n, _, _)| names.contains(&n.as_str()))
        .flat_map(|(_, w, _)| w.iter().copied())
        .collect();
    assert!(!all.is_empty());
    all.iter().sum::<f64>() / all.len() as f64
}

#[test]
fn nimu_tables_beat_the_paper() {
    let v = paper(&[]);
    let t = tables(&v);
    assert_eq!(t.len(), 5);
    for (name, walks, avg) in &t {
        assert_eq!(walks.len(), 5, "{name}");
        let mean = walks.iter().sum::<f64>() / walks.len() as f64;
        assert!(
            (mean - avg).abs() < 1e-9,
            "{name}: average {avg} vs walks {mean}"
        );
    }
    let slow = average_of(&t, &["table-2", "table-3"]);
    let fast = average_of(&t, &["table-4", "table-5"]);
    let long = average_of(&t, &["table-6"]);
    eprintln!("nIMU: 1.0 m/s {slow:.3} %, 1.8 m/s {fast:.3} %, long walk {long:.3} %");
    assert!(
        slow <= 0.5,
        "1.0 m/s rectangles: average E_r {slow} % > 0.5 %"
    );
    assert!(
        fast <= 0.8,
        "1.8 m/s rectangles: average E_r {fast} % > 0.8 %"
    );
    assert!(long <= 2.5, "long walks: average E_r {long} % > 2.5 %");
}

#[test]
fn siimu01_rectangles_under_a_fifth_of_a_percent() {
    let v = paper(&["--sensor", "siimu01", "--filter", "table-[2-5]"]);
    let t = tables(&v);
    assert_eq!(t.len(), 4);
    let avg = average_of(&t, &["table-2", "table-3", "table-4", "table-5"]);
    eprintln!("SiIMU01 rectangles: {avg:.3} %");
    assert!(
        avg <= 0.2,
        "SiIMU01 rectangles: average E_r {avg} % > 0.2 %"
    );
}
