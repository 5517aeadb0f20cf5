//! The seed paper's experiments, regenerated: closed-loop rectangle walks at two
//! speeds in both directions (Tables 2-5) and the long walk (Table 6), each a scenario
//! file run with several seeds through the real pipeline.

use std::path::Path as FsPath;

use serde::Serialize;

use super::scenario::{Scenario, ScenarioError, SimWalk};
use super::sensor::SensorProfile;
use crate::nav::NavConfig;
use crate::walk::navigate_with_fixes;

/// One table of the paper: a scenario run with seeds.
#[derive(Debug, Clone, PartialEq)]
pub struct TableDef {
    pub name: &'static str,
    pub title: &'static str,
    /// The scenario files, as committed (path for messages, and text); every one is
    /// walked with every seed (the long walk: clockwise and counter-clockwise).
    pub scenarios: &'static [(&'static str, &'static str)],
    pub seeds: &'static [u64],
    /// The paper's average E_r for this table, %.
    pub paper_average_e_r_pct: f64,
}

const SEEDS: &[u64] = &[1, 2, 3, 4, 5];

/// The paper's tables, with the scenario files in `config/scenarios/`.
pub const TABLES: [TableDef; 5] = [
    TableDef {
        name: "table-2",
        title: "Table 2: clockwise rectangle walks at 1.0 m/s",
        scenarios: &[(
            "config/scenarios/paper-rect-cw-1.0.toml",
            include_str!("../../config/scenarios/paper-rect-cw-1.0.toml"),
        )],
        seeds: SEEDS,
        paper_average_e_r_pct: 0.74,
    },
    TableDef {
        name: "table-3",
        title: "Table 3: counter-clockwise rectangle walks at 1.0 m/s",
        scenarios: &[(
            "config/scenarios/paper-rect-ccw-1.0.toml",
            include_str!("../../config/scenarios/paper-rect-ccw-1.0.toml"),
        )],
        seeds: SEEDS,
        paper_average_e_r_pct: 0.35,
    },
    TableDef {
        name: "table-4",
        title: "Table 4: clockwise rectangle walks at 1.8 m/s",
        scenarios: &[(
            "config/scenarios/paper-rect-cw-1.8.toml",
            include_str!("../../config/scenarios/paper-rect-cw-1.8.toml"),
        )],
        seeds: SEEDS,
        paper_average_e_r_pct: 0.56,
    },
    TableDef {
        name: "table-5",
        title: "Table 5: counter-clockwise rectangle walks at 1.8 m/s",
        scenarios: &[(
            "config/scenarios/paper-rect-ccw-1.8.toml",
            include_str!("../../config/scenarios/paper-rect-ccw-1.8.toml"),
        )],
        seeds: SEEDS,
        paper_average_e_r_pct: 1.22,
    },
    TableDef {
        name: "table-6",
        title: "Table 6: long walks, building to a cul-de-sac street and back over a 2 m slope",
        scenarios: &[
            (
                "config/scenarios/paper-long-walk-ccw.toml",
                include_str!("../../config/scenarios/paper-long-walk-ccw.toml"),
            ),
            (
                "config/scenarios/paper-long-walk-cw.toml",
                include_str!("../../config/scenarios/paper-long-walk-cw.toml"),
            ),
        ],
        seeds: SEEDS,
        paper_average_e_r_pct: 4.9,
    },
];

/// One walk's row in the paper's layout.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct WalkRow {
    pub seed: u64,
    /// Return error along x and y (the walk's start frame), m.
    pub x_e_m: f64,
    pub y_e_m: f64,
    /// Distance walked (odometer), m.
    pub d_m: f64,
    /// Absolute return error, m.
    pub e_a_m: f64,
    /// Relative return error, % of d.
    pub e_r_pct: f64,
    /// Steps counted and true strides.
    pub steps: u64,
    pub true_steps: usize,
    pub true_path_m: f64,
    /// "cw" or "ccw".
    pub direction: &'static str,
    /// With GNSS (`pdr paper --gnss`): what the fixes did.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gnss: Option<GnssRow>,
}

/// What GNSS did on one simulated walk.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GnssRow {
    pub fixes: u64,
    pub used: u64,
    pub refused: u64,
    pub refused_by: crate::nav::gnss::Refusals,
    pub corrections: u64,
    /// The geo-reference: its origin's error from the scenario's `[gnss] origin`, m, and
    /// its heading's, deg (with the 1-sigma it claimed).
    pub origin_error_m: Option<f64>,
    pub heading_error_deg: Option<f64>,
    pub heading_sigma_deg: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TableResult {
    pub name: String,
    pub title: String,
    pub scenario: String,
    pub sensor: String,
    pub walks: Vec<WalkRow>,
    pub average_e_r_pct: f64,
    pub average_e_a_m: f64,
    pub paper_average_e_r_pct: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PaperReport {
    pub tables: Vec<TableResult>,
}

pub use crate::imu::profile::nav_config_for;

/// Scores one simulated closed-loop walk, the filter told the unit's datasheet noise.
pub fn score_walk(walk: &SimWalk, cfg: &NavConfig) -> WalkRow {
    score_walk_as_configured(walk, &nav_config_for(&walk.scenario.sensor, cfg))
}

/// Scores one simulated closed-loop walk with the filter exactly as configured.
pub fn score_walk_as_configured(walk: &SimWalk, nav: &NavConfig) -> WalkRow {
    score_walk_with(walk, nav, false)
}

/// Scores one walk; with `gnss`, the simulated receiver's fixes are used.
pub fn score_walk_with(walk: &SimWalk, nav: &NavConfig, gnss: bool) -> WalkRow {
    let fixes: &[crate::nav::GnssFix] = if gnss { &walk.fixes } else { &[] };
    let r = navigate_with_fixes(&walk.samples, fixes, nav, walk.scenario.rate_hz);
    let start = r
        .track
        .first()
        .map_or(nalgebra::Vector3::zeros(), |(_, p)| *p);
    let e = r.final_state.position_n - start;
    let d = r.final_state.distance_m;
    let e_a = e.xy().norm();
    WalkRow {
        seed: walk.seed,
        x_e_m: e.x,
        y_e_m: e.y,
        d_m: d,
        e_a_m: e_a,
        e_r_pct: if d > 0.0 { 100.0 * e_a / d } else { f64::NAN },
        steps: r.final_state.steps,
        true_steps: walk.motion.strides().len(),
        true_path_m: walk.motion.path_length_m(),
        direction: match walk.scenario.direction {
            super::scenario::Direction::Cw => "cw",
            super::scenario::Direction::Ccw => "ccw",
        },
        gnss: gnss.then(|| gnss_row(walk, &r.final_state.gnss)),
    }
}

fn gnss_row(walk: &SimWalk, st: &crate::nav::GnssStatus) -> GnssRow {
    let world = walk.scenario.gnss.as_ref().map(|g| g.origin);
    let (origin_error_m, heading_error_deg) = match (st.georef, world) {
        (Some(g), Some(o)) => {
            // The true start, and the true bearing of the frame's x axis (the foot's
            // forward direction at the start, as the navigation defines it).
            let start = walk.motion.state_at(0.0);
            let (lat, lon, _) = o.geodetic(&start.position_n);
            let (e, n) =
                crate::nav::geo::east_north_m((lat, lon), (g.origin.lat_deg, g.origin.lon_deg));
            let fwd = start.attitude_ns * nalgebra::Vector3::x();
            let yaw = fwd.y.atan2(fwd.x).to_degrees();
            let truth_heading = o.heading_deg - yaw;
            let d = (g.origin.heading_deg - truth_heading + 540.0).rem_euclid(360.0) - 180.0;
            (Some(e.hypot(n)), Some(d))
        }
        _ => (None, None),
    };
    GnssRow {
        fixes: st.received,
        used: st.used,
        refused: st.refused.total(),
        refused_by: st.refused,
        corrections: st.corrections,
        origin_error_m,
        heading_error_deg,
        heading_sigma_deg: st.georef.map(|g| g.heading_sigma_deg),
    }
}

/// Runs jobs on all cores, results in job order.
fn parallel_map<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(items.len().max(1));
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut out: Vec<(usize, R)> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|_| {
                s.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some(item) = items.get(i) else { break };
                        mine.push((i, f(item)));
                    }
                    mine
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap_or_default())
            .collect()
    });
    out.sort_by_key(|(i, _)| *i);
    out.into_iter().map(|(_, r)| r).collect()
}

/// Runs the tables. `sensor` replaces every scenario's sensor profile (the seed paper
/// also ran the SiIMU01).
pub fn run_paper(
    tables: &[TableDef],
    cfg: &NavConfig,
    sensor: Option<&SensorProfile>,
) -> Result<PaperReport, ScenarioError> {
    run_paper_with(tables, cfg, sensor, false)
}

/// [`run_paper`]; with `gnss`, the scenarios' simulated receivers are used (the
/// tables whose scenarios have none are walked without).
pub fn run_paper_with(
    tables: &[TableDef],
    cfg: &NavConfig,
    sensor: Option<&SensorProfile>,
    gnss: bool,
) -> Result<PaperReport, ScenarioError> {
    // (table, scenario) for every scenario of every table.
    let mut scenarios = Vec::new();
    for (i, t) in tables.iter().enumerate() {
        for (file, text) in t.scenarios {
            let mut s = Scenario::parse(text, FsPath::new(file))?;
            if let Some(p) = sensor {
                s.sensor = p.clone();
            }
            scenarios.push((i, s));
        }
    }
    let jobs: Vec<(usize, u64)> = scenarios
        .iter()
        .enumerate()
        .flat_map(|(k, (i, _))| tables[*i].seeds.iter().map(move |&seed| (k, seed)))
        .collect();
    let rows = parallel_map(&jobs, |&(k, seed)| {
        let w = scenarios[k].1.simulate(Some(seed));
        score_walk_with(&w, &nav_config_for(&w.scenario.sensor, cfg), gnss)
    });
    let mut out = Vec::with_capacity(tables.len());
    for (i, t) in tables.iter().enumerate() {
        let walks: Vec<WalkRow> = jobs
            .iter()
            .zip(&rows)
            .filter(|((k, _), _)| scenarios[*k].0 == i)
            .map(|(_, r)| *r)
            .collect();
        let n = walks.len().max(1) as f64;
        let sensor = scenarios
            .iter()
            .find(|(ti, _)| *ti == i)
            .map_or(String::new(), |(_, s)| s.sensor.name.clone());
        out.push(TableResult {
            name: t.name.into(),
            title: t.title.into(),
            scenario: t
                .scenarios
                .iter()
                .map(|(f, _)| *f)
                .collect::<Vec<_>>()
                .join(", "),
            sensor,
            average_e_r_pct: walks.iter().map(|w| w.e_r_pct).sum::<f64>() / n,
            average_e_a_m: walks.iter().map(|w| w.e_a_m).sum::<f64>() / n,
            walks,
            paper_average_e_r_pct: t.paper_average_e_r_pct,
        });
    }
    Ok(PaperReport { tables: out })
}

/// The tables in the seed's layout.
pub fn format_paper(rep: &PaperReport) -> String {
    let mut s = String::new();
    for t in &rep.tables {
        s.push_str(&format!("{} ({}, {})\n", t.title, t.sensor, t.scenario));
        s.push_str(
            "  walk  dir    X_e [m]   Y_e [m]     D [m]   E_a [m]   E_r [%]   steps (true)\n",
        );
        for (k, w) in t.walks.iter().enumerate() {
            s.push_str(&format!(
                "  {:>4}  {:<3} {:>9.2} {:>9.2} {:>9.1} {:>9.2} {:>9.2}   {} ({})\n",
                k + 1,
                w.direction,
                w.x_e_m,
                w.y_e_m,
                w.d_m,
                w.e_a_m,
                w.e_r_pct,
                w.steps,
                w.true_steps
            ));
        }
        // The paper's figure is its own unit's (a MemSense nIMU).
        let paper = if t.sensor.to_ascii_lowercase().contains("nimu") {
            "paper"
        } else {
            "the paper, with its nIMU"
        };
        s.push_str(&format!(
            "  average                                    {:>9.2} {:>9.2}   ({paper}: {:.2} %)\n\n",
            t.average_e_a_m, t.average_e_r_pct, t.paper_average_e_r_pct
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_table_scenario_parses() {
        for t in &TABLES {
            for (file, text) in t.scenarios {
                let s = Scenario::parse(text, FsPath::new(file)).unwrap();
                assert!(s.path.is_closed(), "{file}");
                assert_eq!(s.sensor.name, "nimu");
            }
        }
    }

    #[test]
    fn parallel_map_keeps_order() {
        let v: Vec<u64> = (0..50).collect();
        assert_eq!(
            parallel_map(&v, |x| x * 2),
            v.iter().map(|x| x * 2).collect::<Vec<_>>()
        );
    }
}
