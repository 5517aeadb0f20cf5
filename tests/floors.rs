//! Floors: simulated buildings (the shipped six-storey switchback stair with its ramp,
//! the shipped lifts-and-stairs building, and one of 3.5 m storeys written here) walked
//! and exported; every footfall's `floor` column against the true storey, and the
//! floor carried by the other exports.

mod common;

use std::path::Path;
use std::process::Command;

use common::broker::{repo, tmp};
use common::{pdr_bin as pdr, run};

/// Simulates `scenario` into `dir` (with `seed`, else the scenario's).
fn simulate(scenario: &Path, dir: &Path, seed: Option<u64>) {
    let mut cmd = pdr();
    cmd.arg("simulate").arg(scenario).arg("-o").arg(dir);
    if let Some(seed) = seed {
        cmd.args(["--seed", &seed.to_string()]);
    }
    run(&mut cmd);
}

/// The footfall CSV of `walk` (with `config`, else the defaults): the columns `cols` of
/// every row.
fn footfall_columns(walk: &Path, config: Option<&Path>, cols: &[&str]) -> Vec<Vec<f64>> {
    let mut cmd = pdr();
    cmd.arg("export").arg(walk).args(["-f", "csv", "-o", "-"]);
    if let Some(c) = config {
        cmd.arg("--config").arg(c);
    }
    let csv = run(&mut cmd);
    let mut lines = csv.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let ks: Vec<usize> = cols
        .iter()
        .map(|k| head.iter().position(|h| h == k).unwrap())
        .collect();
    lines
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            ks.iter().map(|k| c[*k].parse().unwrap()).collect()
        })
        .collect()
}

/// A building of 3.5 m storeys: a stair up one (the storey is learned from it), a lift
/// up two, the stair down one, a 0.6 m ramp, the lift down two.
fn building_35() -> String {
    let flight = |r: f64| {
        format!(
            "{{ straight_m = 2.8, rise_m = {r}, stairs = true }},\n{{ turn_deg = 180, radius_m = 0.6 }},\n\
             {{ straight_m = 2.8, rise_m = {r}, stairs = true }},\n{{ turn_deg = 180, radius_m = 0.6 }},\n"
        )
    };
    format!(
        "name = \"storeys-3.5\"\nseed = 9\nrate_hz = 200\nspeed_mps = 1.0\nstart_still_s = 15\nloop_still_s = 0\n\
         [path]\nshape = \"legs\"\nturn_radius_m = 0.5\nlegs = [\n{{ straight_m = 15 }},\n{}\
         {{ straight_m = 10 }},\n{{ turn_deg = 90, radius_m = 1 }},\n{{ straight_m = 5 }},\n{{ lift_m = 7 }},\n\
         {{ straight_m = 12 }},\n{{ turn_deg = 90, radius_m = 1 }},\n{{ straight_m = 6 }},\n{}\
         {{ straight_m = 8 }},\n{{ straight_m = 7.2, rise_m = 0.6 }},\n{{ straight_m = 8 }},\n{{ lift_m = -7 }},\n\
         {{ straight_m = 10 }},\n]\n[sensor]\nprofile = \"nimu\"\n",
        flight(1.75),
        flight(-1.75)
    )
}

/// The true height (relative to the start) at each of `times`, from `truth.csv`.
fn true_heights(dir: &Path, times: &[f64]) -> Vec<f64> {
    let text = std::fs::read_to_string(dir.join("truth.csv")).unwrap();
    let rows: Vec<(f64, f64)> = text
        .lines()
        .skip(1)
        .map(|l| {
            let c: Vec<f64> = l.split(',').map(|v| v.parse().unwrap()).collect();
            (c[0], c[3])
        })
        .collect();
    let z0 = rows[0].1;
    times
        .iter()
        .map(|t| {
            let i = rows.partition_point(|r| r.0 < *t).min(rows.len() - 1);
            rows[i].1 - z0
        })
        .collect()
}

struct Scored {
    footfalls: usize,
    right: usize,
    worst_off: i64,
    /// Per true storey: footfalls, and the largest height error, m.
    per_storey: std::collections::BTreeMap<i64, (usize, f64)>,
}

/// Simulates `scenario` with `seed`, exports its footfalls, and scores their floors
/// against the truth: the true storey is the true height in storeys, rounded.
fn walk_building(
    scenario: &Path,
    seed: u64,
    storey_m: f64,
    config: Option<&Path>,
    dir: &Path,
) -> Scored {
    simulate(scenario, dir, Some(seed));
    let rows: Vec<(f64, f64, i64)> =
        footfall_columns(&dir.join("walk.csv"), config, &["t_s", "z_m", "floor"])
            .into_iter()
            .map(|r| (r[0], r[1], r[2] as i64))
            .collect();
    assert!(rows.len() > 50, "{} footfalls", rows.len());
    let truth = true_heights(dir, &rows.iter().map(|r| r.0).collect::<Vec<_>>());
    let mut s = Scored {
        footfalls: rows.len(),
        right: 0,
        worst_off: 0,
        per_storey: Default::default(),
    };
    for ((_, z, floor), zt) in rows.iter().zip(&truth) {
        let true_floor = (zt / storey_m).round() as i64;
        s.right += usize::from(*floor == true_floor);
        s.worst_off = s.worst_off.max((floor - true_floor).abs());
        let e = s.per_storey.entry(true_floor).or_default();
        e.0 += 1;
        e.1 = e.1.max((z - zt).abs());
    }
    s
}

#[test]
fn every_footfall_is_on_its_storey() {
    let base = tmp("floors");
    let own = base.join("storeys-3.5.toml");
    std::fs::write(&own, building_35()).unwrap();
    // The 3.5 m building's walker says its storey height (until the first flight ends,
    // the floors of its footfalls are counted in the storey assumed).
    let own_cfg = base.join("pdr.toml");
    std::fs::write(&own_cfg, "[nav.floors]\nstorey_m = 3.5\n").unwrap();
    let scenarios = [
        (
            repo().join("config/scenarios/building-stairs.toml"),
            3.0,
            21,
            None,
        ),
        (
            repo().join("config/scenarios/building-lift.toml"),
            3.0,
            22,
            None,
        ),
        (own, 3.5, 23, Some(own_cfg.as_path())),
    ];
    for (k, (sc, storey, seed, cfg)) in scenarios.iter().enumerate() {
        let s = walk_building(sc, *seed, *storey, *cfg, &base.join(format!("walk{k}")));
        let pct = 100.0 * s.right as f64 / s.footfalls as f64;
        eprintln!(
            "{}: {} of {} footfalls on the true storey ({pct:.2} %), worst off by {}",
            sc.display(),
            s.right,
            s.footfalls,
            s.worst_off
        );
        for (f, (n, e)) in &s.per_storey {
            eprintln!("  storey {f}: {n} footfalls, height error at most {e:.3} m");
        }
        assert!(pct >= 99.0, "{}: {pct:.2} %", sc.display());
        assert!(s.worst_off <= 1, "{}: off by {}", sc.display(), s.worst_off);
        // Heights held to their floors: within half a metre on every storey.
        for (f, (_, e)) in &s.per_storey {
            assert!(
                *e < 0.5,
                "{}: storey {f}, height off {e:.3} m",
                sc.display()
            );
        }
    }
    std::fs::remove_dir_all(&base).ok();
}

#[test]
fn the_floor_is_in_every_export() {
    let base = tmp("floors-exports");
    let dir = base.join("walk");
    simulate(
        &repo().join("config/scenarios/building-lift.toml"),
        &dir,
        None,
    );
    let walk = dir.join("walk.csv");
    let export = |f: &str, extra: &[&str]| {
        run(pdr()
            .arg("export")
            .arg(&walk)
            .args(["-f", f, "-o", "-"])
            .args(extra))
    };
    let origin = ["--origin", "42.2936,-83.7166,260,30"];
    let gpx = export("gpx", &origin);
    assert!(
        gpx.contains(" floor=\"4\""),
        "GPX extension without floor 4"
    );
    let geojson: serde_json::Value = serde_json::from_str(&export("geojson", &origin)).unwrap();
    let floors: Vec<i64> = geojson["features"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|f| f["properties"]["kind"] == "footfall")
        .map(|f| f["properties"]["floor"].as_i64().unwrap())
        .collect();
    assert_eq!(floors.first(), Some(&0));
    assert!(floors.contains(&2) && floors.contains(&4), "{floors:?}");
    let local = export("local", &[]);
    assert!(local.contains(" floor=\"2\""));
    if let Some(xmllint) = common::broker::tool("xmllint") {
        let f = base.join("walk.xml");
        std::fs::write(&f, &local).unwrap();
        run(Command::new(xmllint)
            .args(["--noout", "--schema"])
            .arg(repo().join("assets/schema/pdr-local-1.xsd"))
            .arg(&f));
    } else {
        common::skipped("the_floor_is_in_every_export: xmllint", "the schema check");
    }
    // The replay's end says the floor the walk ended on.
    let text = run(pdr().arg("replay").arg(&walk));
    assert!(text.contains("floor 0"), "{text}");
    std::fs::remove_dir_all(&base).ok();
}

/// A state message as a walker sends it, with `floor` when given.
fn state(walker: &str, seq: u64, floor: Option<i64>) -> Vec<u8> {
    let mut m = serde_json::json!({
        "walker": walker, "team": "t", "session": "s1", "seq": seq, "kind": "footfall",
        "t_utc": "2026-12-20T12:00:00.000Z", "t_s": seq as f64, "steps": seq,
        "distance_m": 1.4 * seq as f64, "x_m": seq as f64, "y_m": 0.0, "z_m": 3.0,
        "heading_deg": 0.0, "pos_sigma_m": 0.1, "drift": "DRIFT OK", "motion": "walk",
        "link": "ok", "queued": 0
    });
    if let Some(f) = floor {
        m["floor"] = f.into();
    }
    serde_json::to_vec(&m).unwrap()
}

#[test]
fn the_post_believes_a_floor_in_range_and_shows_it() {
    use pdr::uplink::team::{Received, TeamBoard, TeamConfig};
    let mut b = TeamBoard::new("t");
    let topic = "pdr/v1/t/w1/state";
    assert!(matches!(
        b.on_message(topic, &state("w1", 1, Some(100_000)), 0.0),
        Received::Refused(_)
    ));
    assert_eq!(
        b.on_message(topic, &state("w1", 2, Some(-2)), 0.1),
        Received::State("w1".into())
    );
    // An older walker's message, without a floor: shown as unknown.
    b.on_message("pdr/v1/t/w2/state", &state("w2", 1, None), 0.1);
    let rows = b.table(0.2, &TeamConfig::default());
    assert_eq!((rows[0][3].as_str(), rows[1][3].as_str()), ("-2", "-"));
}

#[test]
fn the_start_floor_is_set_in_floors_or_nav_floors() {
    let base = tmp("floors-start");
    let dir = base.join("walk");
    simulate(
        &repo().join("config/scenarios/building-lift.toml"),
        &dir,
        None,
    );
    let first_floors = |cfg: &str| {
        let c = base.join("pdr.toml");
        std::fs::write(&c, cfg).unwrap();
        let floors: Vec<i64> = footfall_columns(&dir.join("walk.csv"), Some(&c), &["floor"])
            .iter()
            .map(|r| r[0] as i64)
            .collect();
        (floors[0], *floors.iter().max().unwrap())
    };
    // The lift goes up four storeys from the ground floor at most.
    assert_eq!(first_floors("[floors]\nstart_floor = 2\n"), (2, 6));
    assert_eq!(first_floors("[nav.floors]\nstart_floor = -1\n"), (-1, 3));
    // Both at once is an error that says so.
    let c = base.join("both.toml");
    std::fs::write(
        &c,
        "[floors]\nstart_floor = 1\n[nav.floors]\nstart_floor = 1\n",
    )
    .unwrap();
    let o = pdr()
        .arg("export")
        .arg(dir.join("walk.csv"))
        .args(["-f", "csv", "-o", "-", "--config"])
        .arg(&c)
        .output()
        .unwrap();
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("both.toml") && e.contains("set twice"), "{e}");
    // A bad value is named where the file put it.
    std::fs::write(&c, "[floors]\nstorey_m = 40\n").unwrap();
    let o = pdr()
        .arg("export")
        .arg(dir.join("walk.csv"))
        .args(["-f", "csv", "-o", "-", "--config"])
        .arg(&c)
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && e.contains("`floors.storey_m`"),
        "{e}"
    );
    std::fs::remove_dir_all(&base).ok();
}
