//! The accuracy yardstick: run recordings through the pipeline and score them against
//! their ground truth (the metrics: the README, "Manifest schema").

use std::path::{Path, PathBuf};

use nalgebra::{Vector2, Vector3};
use serde::Serialize;
use thiserror::Error;

use crate::imu::{ImportError, Manifest, Prefetch, RecordingSpec, Truth, open_recording};
use crate::nav::{InputCounters, MotionClass, NavConfig};
use crate::walk::{TrackKeep, Walk, navigate_stream};

/// Track points a second an evaluation keeps (its metrics use the exact positions at
/// the truth's times, the start and the end; the rest is for plots of the walk).
const EVAL_TRACK_RATE_HZ: f64 = 1.0;

#[derive(Debug, Error)]
pub enum EvalError {
    #[error(transparent)]
    Import(#[from] ImportError),
    #[error(transparent)]
    Manifest(#[from] crate::error::FileError),
    #[error("{path}:{line}: {message}")]
    Waypoints {
        path: PathBuf,
        line: usize,
        message: String,
    },
    #[error("{path}: {message}")]
    Truth { path: PathBuf, message: String },
    #[error("{path}: navigation never started: {reason}")]
    NotAligned { path: PathBuf, reason: String },
    #[error(transparent)]
    Gnss(#[from] crate::imu::gnss_log::GnssLogError),
}

#[derive(Debug, Clone, Serialize, PartialEq)]
#[serde(untagged)]
pub enum TruthMetrics {
    ClosedLoop {
        return_error_m: f64,
        return_error_3d_m: f64,
        return_error_pct: f64,
    },
    Waypoints {
        waypoint_rmse_m: f64,
        waypoint_max_m: f64,
        final_error_m: f64,
        truth_path_m: f64,
        rmse_pct: f64,
        waypoints: usize,
        /// PyShoe's metric, for the per-trial oracle (see [`armse`]).
        armse_m: f64,
        /// The share of waypoints (after the first) inside the stated 95 % circle.
        ce95_coverage: f64,
        /// Of how many.
        ce95_inside: usize,
        /// The median stated 95 % radius, m.
        ce95_median_m: f64,
        /// The median horizontal error at the waypoints, m.
        error_median_m: f64,
    },
    Distance {
        measured_distance_m: f64,
        distance_error_pct: f64,
        #[serde(skip_serializing_if = "Option::is_none")]
        step_error: Option<i64>,
    },
    None {},
}

#[derive(Debug, Clone, Serialize)]
pub struct RecordingReport {
    pub name: String,
    /// Why the recording could not be navigated (it is then counted as failed and has
    /// no truth metrics).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    pub samples: usize,
    pub duration_s: f64,
    pub steps: u64,
    pub distance_m: f64,
    #[serde(flatten)]
    pub truth: TruthMetrics,
    pub distance_3d_m: f64,
    pub final_position_m: [f64; 3],
    pub heading_sigma_deg: f64,
    pub position_sigma_m: f64,
    /// When navigation started (alignment), s after the first sample.
    pub aligned_at_s: f64,
    /// Share of the time in each motion class (still, walk, run, shuffle, crawl).
    pub motion: std::collections::BTreeMap<MotionClass, f64>,
    /// What the heading aids did (HDE and magnetometer updates, rejections and why).
    pub heading_aids: crate::nav::HeadingAidStatus,
    /// Why the track was unreliable at the end, if it was.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub unreliable: Option<String>,
    pub truncated_rows: usize,
    pub input: InputCounters,
    /// What the GNSS fixes beside the recording did (absent without a fixes file).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gnss: Option<GnssReport>,
    /// With `--check-ins`: how many truth waypoints were check-ins (not scored).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub check_ins: Option<usize>,
}

/// GNSS in the eval report.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct GnssReport {
    pub fixes: u64,
    pub used: u64,
    pub refused: u64,
    pub refused_by: crate::nav::gnss::Refusals,
    pub corrections: u64,
    /// "local frame only" or "placed to +-X m, heading +-Y deg".
    pub geo: String,
    /// The fitted origin, `LAT,LON,ALT_M,HEADING_DEG`, and its 1-sigmas.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub origin: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub origin_sigma_m: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub heading_sigma_deg: Option<f64>,
}

impl GnssReport {
    pub fn of(g: &crate::nav::GnssStatus) -> Option<Self> {
        (g.received > 0).then(|| Self {
            fixes: g.received,
            used: g.used,
            refused: g.refused.total(),
            refused_by: g.refused,
            corrections: g.corrections,
            geo: g.geo_word(),
            origin: g.georef.map(|r| r.origin.to_arg()),
            origin_sigma_m: g.georef.map(|r| r.position_sigma_m),
            heading_sigma_deg: g.georef.map(|r| r.heading_sigma_deg),
        })
    }
}

#[derive(Debug, Clone, Serialize, Default)]
pub struct Summary {
    /// Recordings scored against their truth.
    pub scored: usize,
    /// Recordings that could not be navigated (each has an `error`).
    pub failed: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub closed_loop_median_pct: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub closed_loop_max_pct: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub waypoint_median_rmse_pct: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub waypoint_max_rmse_pct: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub distance_median_abs_error_pct: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub step_exact_fraction: Option<f64>,
    /// All waypoints pooled: the share inside their stated 95 % circle.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ce95_coverage: Option<f64>,
    /// The same by the recording's main motion (walk, run, shuffle, crawl).
    #[serde(skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub ce95_coverage_by_motion: std::collections::BTreeMap<String, f64>,
    /// The median of the recordings' median 95 % radii, m.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ce95_median_m: Option<f64>,
    /// The median of the recordings' median horizontal errors, m.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error_median_m: Option<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct EvalReport {
    pub recordings: Vec<RecordingReport>,
    pub summary: Summary,
}

pub fn median(v: &[f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    Some(if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    })
}

fn max(v: &[f64]) -> Option<f64> {
    v.iter().copied().reduce(f64::max)
}

/// Reads a waypoint CSV `time_s,x_m,y_m` (a header line is allowed).
pub fn load_waypoints(path: &Path) -> Result<Vec<(f64, Vector2<f64>)>, EvalError> {
    let text = crate::files::read_settings(path).map_err(|source| {
        EvalError::Import(ImportError::Io {
            path: path.to_path_buf(),
            source,
        })
    })?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        let nums: Option<Vec<f64>> = f
            .iter()
            .map(|x| x.parse::<f64>().ok().filter(|v| v.is_finite()))
            .collect();
        match nums {
            Some(n) if n.len() >= 3 => {
                if let Some(&(prev, _)) = out.last()
                    && n[0] < prev
                {
                    return Err(EvalError::Waypoints {
                        path: path.to_path_buf(),
                        line: i + 1,
                        message: format!(
                            "time {} s comes before the waypoint above ({prev} s)",
                            n[0]
                        ),
                    });
                }
                out.push((n[0], Vector2::new(n[1], n[2])))
            }
            _ if i == 0 => continue, // header
            _ => {
                return Err(EvalError::Waypoints {
                    path: path.to_path_buf(),
                    line: i + 1,
                    message: format!(
                        "expected time_s,x_m,y_m finite numbers, got {}",
                        crate::files::quote(line)
                    ),
                });
            }
        }
    }
    if out.len() < 2 {
        return Err(EvalError::Truth {
            path: path.to_path_buf(),
            message: "at least two waypoints are needed".into(),
        });
    }
    Ok(out)
}

/// PyShoe's error (its `align_plots` then `compute_error(..., '2d')`), over the
/// waypoints: both tracks from the first waypoint, the estimate rotated about it by the
/// one angle that puts its first point at least `ALIGN_M` from the start onto the
/// truth's point at that time (no fit, no scale), then the mean of
/// sqrt((dx^2 + dy^2) / 2). An estimate that never gets that far is aligned on the
/// pair `fallback` instead, as PyShoe does (its sample 300, 1.5 s in at 200 Hz). NaN
/// when even that point is at the start.
pub fn armse(pairs: &[(Vector2<f64>, Vector2<f64>)], fallback: usize) -> f64 {
    const ALIGN_M: f64 = 0.8;
    let Some((e, t)) = pairs
        .iter()
        .find(|(e, _)| e.norm() >= ALIGN_M)
        .or_else(|| pairs.get(fallback))
    else {
        return f64::NAN;
    };
    if e.norm() == 0.0 || t.norm() == 0.0 {
        return f64::NAN;
    }
    let th = t.y.atan2(t.x) - e.y.atan2(e.x);
    let (s, c) = th.sin_cos();
    let sum: f64 = pairs
        .iter()
        .map(|(e, t)| {
            let r = Vector2::new(c * e.x - s * e.y, s * e.x + c * e.y);
            ((r - t).norm_squared() / 2.0).sqrt()
        })
        .sum();
    sum / pairs.len() as f64
}

/// PyShoe aligns a track that never gets 0.8 m from the start on its sample 300: this
/// long after the start at its 200 Hz.
const ARMSE_FALLBACK_S: f64 = 1.5;

/// Waypoint metrics: both tracks relative to the first waypoint, the estimate rotated
/// by the single best-fitting rotation (no reflection, no scale).
pub fn waypoint_metrics(walk: &Walk, wps: &[(f64, Vector2<f64>)]) -> TruthMetrics {
    let (pairs, th) = aligned_pairs(walk, wps);
    let (s, c) = th.sin_cos();
    let mut sq = 0.0;
    let mut mx: f64 = 0.0;
    let mut last = 0.0;
    let mut errors = Vec::with_capacity(pairs.len());
    for (e, t) in &pairs {
        let r = Vector2::new(c * e.x - s * e.y, s * e.x + c * e.y);
        let d = (r - t).norm();
        sq += d * d;
        mx = mx.max(d);
        last = d;
        errors.push(d);
    }
    let times: Vec<f64> = wps.iter().map(|(t, _)| *t).collect();
    let cov = coverage(walk, &times, &errors);
    let rmse = (sq / pairs.len() as f64).sqrt();
    let path: f64 = wps.windows(2).map(|w| (w[1].1 - w[0].1).norm()).sum();
    TruthMetrics::Waypoints {
        armse_m: armse(
            &pairs,
            wps.partition_point(|(t, _)| *t < wps[0].0 + ARMSE_FALLBACK_S),
        ),
        waypoint_rmse_m: rmse,
        waypoint_max_m: mx,
        final_error_m: last,
        truth_path_m: path,
        rmse_pct: if path > 0.0 {
            100.0 * rmse / path
        } else {
            f64::NAN
        },
        waypoints: pairs.len(),
        ce95_coverage: cov.share(),
        ce95_inside: cov.inside,
        ce95_median_m: median(&cov.radii_m).unwrap_or(f64::NAN),
        error_median_m: median(&cov.errors_m).unwrap_or(f64::NAN),
    }
}

pub fn closed_loop_metrics(walk: &Walk) -> TruthMetrics {
    let end = walk.final_state.position_n;
    let start = walk.track.first().map_or(Vector3::zeros(), |(_, p)| *p);
    let d = end - start;
    let dist = walk.final_state.distance_m;
    let e = d.xy().norm();
    TruthMetrics::ClosedLoop {
        return_error_m: e,
        return_error_3d_m: d.norm(),
        return_error_pct: if dist > 0.0 {
            100.0 * e / dist
        } else {
            f64::NAN
        },
    }
}

pub fn distance_metrics(
    walk: &Walk,
    meters: f64,
    from_s: f64,
    to_s: f64,
    steps: Option<u64>,
) -> TruthMetrics {
    let measured = walk.distance_at(to_s) - walk.distance_at(from_s);
    let n = walk
        .footfalls
        .iter()
        .filter(|f| f.t_s > from_s && f.t_s <= to_s)
        .count() as i64;
    TruthMetrics::Distance {
        measured_distance_m: measured,
        distance_error_pct: 100.0 * (measured - meters) / meters,
        step_error: steps.map(|s| n - s as i64),
    }
}

/// Scores one recording; with `check_in_every_m`, a recording with waypoint truth is
/// navigated again with check-ins (see [`checkins`]) and scored on the other waypoints.
pub fn evaluate_recording(
    spec: &RecordingSpec,
    manifest: &Manifest,
    cfg: &NavConfig,
    check_in_every_m: Option<f64>,
) -> Result<(RecordingReport, Walk), EvalError> {
    manifest.resolve(&spec.file)?;
    let waypoints = match &spec.truth {
        Some(Truth::Waypoints { file, .. }) => Some(load_waypoints(&manifest.resolve(file)?)?),
        _ => None,
    };
    // Streamed: the track is kept thinned, with the waypoints' positions exact.
    let keep = TrackKeep::thinned(EVAL_TRACK_RATE_HZ)
        .with_times(waypoints.iter().flatten().map(|(t, _)| *t));
    let reader = open_recording(spec, &manifest.dir)?;
    let path = reader.path().to_path_buf();
    let fixes = crate::imu::gnss_log::read_fixes_beside(&path)?.unwrap_or_default();
    let mut samples = Prefetch::start(reader);
    let walk = navigate_stream(
        &mut samples,
        &fixes,
        cfg,
        spec.rate_hz,
        &keep,
        &mut |_, _| {},
    );
    let stats = samples.finish()?;
    let mut check_ins = None;
    let (walk, waypoints) = match (check_in_every_m, waypoints) {
        (Some(every), Some(wps)) if walk.unaligned_reason.is_none() && wps.len() > 2 => {
            let plan = checkins::plan(&walk, &wps, every);
            let mut samples = Prefetch::start(open_recording(spec, &manifest.dir)?);
            let w = crate::walk::navigate_checked(
                &mut samples,
                &fixes,
                &plan.check_ins,
                cfg,
                spec.rate_hz,
                &keep,
                &mut |_, _| {},
            );
            samples.finish()?;
            let others: Vec<(f64, Vector2<f64>)> = wps
                .iter()
                .enumerate()
                .filter(|(i, _)| !plan.used.contains(i))
                .map(|(_, w)| *w)
                .collect();
            check_ins = Some(plan.check_ins.len());
            (w, Some(others))
        }
        (_, wps) => (walk, wps),
    };
    let error = walk.unaligned_reason.as_ref().map(|reason| {
        EvalError::NotAligned {
            path: path.clone(),
            reason: reason.clone(),
        }
        .to_string()
    });
    let truth = match &spec.truth {
        _ if error.is_some() => TruthMetrics::None {},
        Some(Truth::ClosedLoop { .. }) => closed_loop_metrics(&walk),
        Some(Truth::Waypoints { .. }) => match &waypoints {
            Some(wps) => waypoint_metrics(&walk, wps),
            None => TruthMetrics::None {},
        },
        Some(Truth::Distance {
            meters,
            from_s,
            to_s,
            steps,
            ..
        }) => distance_metrics(&walk, *meters, *from_s, *to_s, *steps),
        None => TruthMetrics::None {},
    };
    let fs = &walk.final_state;
    let report = RecordingReport {
        name: spec.name.clone(),
        error,
        samples: walk.samples,
        duration_s: walk.duration_s,
        steps: fs.steps,
        distance_m: fs.distance_m,
        truth,
        distance_3d_m: fs.distance_3d_m,
        final_position_m: fs.position_n.into(),
        heading_sigma_deg: fs.drift.heading_sigma_rad.to_degrees(),
        position_sigma_m: fs.drift.position_sigma_m,
        aligned_at_s: fs.start_t_s - walk.first_sample_t_s,
        motion: walk.motion_fractions(),
        heading_aids: fs.drift.heading_aids,
        unreliable: fs.drift.unreliable.map(|u| u.to_string()),
        truncated_rows: stats.truncated,
        input: fs.counters,
        gnss: GnssReport::of(&fs.gnss),
        check_ins,
    };
    Ok((report, walk))
}

pub fn summarise(recs: &[RecordingReport]) -> Summary {
    let mut cl = Vec::new();
    let mut wp = Vec::new();
    let mut dist = Vec::new();
    let mut steps = Vec::new();
    let mut cover: std::collections::BTreeMap<Option<String>, (usize, usize)> = Default::default();
    let (mut radii, mut errs) = (Vec::new(), Vec::new());
    let failed = recs.iter().filter(|r| r.error.is_some()).count();
    for r in recs {
        match &r.truth {
            TruthMetrics::ClosedLoop {
                return_error_pct, ..
            } => cl.push(*return_error_pct),
            TruthMetrics::Waypoints {
                rmse_pct,
                waypoints,
                ce95_inside,
                ce95_median_m,
                error_median_m,
                ..
            } => {
                wp.push(*rmse_pct);
                let scored = waypoints.saturating_sub(1);
                let class = table::main_motion(&r.motion).to_string();
                for key in [None, Some(class)] {
                    let e = cover.entry(key).or_insert((0, 0));
                    e.0 += ce95_inside;
                    e.1 += scored;
                }
                if ce95_median_m.is_finite() {
                    radii.push(*ce95_median_m);
                    errs.push(*error_median_m);
                }
            }
            TruthMetrics::Distance {
                distance_error_pct,
                step_error,
                ..
            } => {
                dist.push(distance_error_pct.abs());
                if let Some(e) = step_error {
                    steps.push(*e == 0);
                }
            }
            TruthMetrics::None {} => {}
        }
    }
    Summary {
        scored: recs.len() - failed,
        failed,
        closed_loop_median_pct: median(&cl),
        closed_loop_max_pct: max(&cl),
        waypoint_median_rmse_pct: median(&wp),
        waypoint_max_rmse_pct: max(&wp),
        distance_median_abs_error_pct: median(&dist),
        step_exact_fraction: (!steps.is_empty())
            .then(|| steps.iter().filter(|b| **b).count() as f64 / steps.len() as f64),
        ce95_coverage: cover
            .get(&None)
            .filter(|c| c.1 > 0)
            .map(|c| c.0 as f64 / c.1 as f64),
        ce95_coverage_by_motion: cover
            .iter()
            .filter(|(_, c)| c.1 > 0)
            .filter_map(|(k, c)| Some((k.clone()?, c.0 as f64 / c.1 as f64)))
            .collect(),
        ce95_median_m: median(&radii),
        error_median_m: median(&errs),
    }
}

/// Scores every recording of a manifest whose name matches `filter`.
pub fn evaluate_manifest(
    manifest: &Manifest,
    cfg: &NavConfig,
    filter: Option<&regex::Regex>,
    check_in_every_m: Option<f64>,
) -> Result<EvalReport, EvalError> {
    let mut recs = Vec::new();
    for spec in &manifest.recordings {
        if filter.is_some_and(|re| !re.is_match(&spec.name)) {
            continue;
        }
        let (r, _) = evaluate_recording(spec, manifest, cfg, check_in_every_m)?;
        recs.push(r);
    }
    let summary = summarise(&recs);
    Ok(EvalReport {
        recordings: recs,
        summary,
    })
}

pub mod checkins;
mod coverage;
mod table;

pub use coverage::{Coverage, aligned_pairs, coverage};
pub use table::format_table;

#[cfg(test)]
mod tests;
