//! The readable table of `pdr eval`.

use super::*;

/// The class that took most of the time, "-" when none was seen.
pub(super) fn main_motion(m: &std::collections::BTreeMap<MotionClass, f64>) -> &'static str {
    m.iter()
        .filter(|(c, _)| **c != MotionClass::Still)
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map_or("-", |(c, _)| c.name())
}

/// The readable table of `pdr eval`.
pub fn format_table(rep: &EvalReport) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let name_w = rep
        .recordings
        .iter()
        .map(|r| r.name.chars().count())
        .max()
        .unwrap_or(0)
        .max(24);
    let _ = writeln!(
        s,
        "{:<name_w$} {:>8} {:>8} {:>6} {:>9}  {:<8} result",
        "recording", "samples", "time s", "steps", "dist m", "motion"
    );
    for r in &rep.recordings {
        let res = match &r.truth {
            TruthMetrics::ClosedLoop {
                return_error_m,
                return_error_pct,
                ..
            } => format!("return error {return_error_m:.3} m = {return_error_pct:.2}%"),
            TruthMetrics::Waypoints {
                waypoint_rmse_m,
                waypoint_max_m,
                truth_path_m,
                rmse_pct,
                armse_m,
                ce95_coverage,
                ce95_median_m,
                ..
            } => format!(
                "waypoint RMSE {waypoint_rmse_m:.3} m ({rmse_pct:.2}%), max {waypoint_max_m:.3} m, truth path {truth_path_m:.1} m, ARMSE {armse_m:.3} m, within 95 % circle {:.0}% (median {ce95_median_m:.2} m)",
                100.0 * ce95_coverage
            ),
            TruthMetrics::Distance {
                measured_distance_m,
                distance_error_pct,
                step_error,
            } => format!(
                "distance {measured_distance_m:.2} m ({distance_error_pct:+.2}%){}",
                step_error.map_or(String::new(), |e| format!(", step error {e:+}"))
            ),
            TruthMetrics::None {} => match &r.error {
                Some(e) => format!("FAILED: {e}"),
                None => "no truth".into(),
            },
        };
        let _ = writeln!(
            s,
            "{:<w$} {:>8} {:>8.1} {:>6} {:>9.2}  {:<8} {}",
            r.name,
            r.samples,
            r.duration_s,
            r.steps,
            r.distance_m,
            main_motion(&r.motion),
            res,
            w = name_w
        );
    }
    let sm = &rep.summary;
    let mut line = |k: &str, v: Option<f64>, unit: &str| {
        if let Some(v) = v {
            let _ = writeln!(s, "{k:<32} {v:.3}{unit}");
        }
    };
    line("closed-loop median", sm.closed_loop_median_pct, " %");
    line("closed-loop max", sm.closed_loop_max_pct, " %");
    line("waypoint median RMSE", sm.waypoint_median_rmse_pct, " %");
    line("waypoint max RMSE", sm.waypoint_max_rmse_pct, " %");
    line(
        "distance median |error|",
        sm.distance_median_abs_error_pct,
        " %",
    );
    line("step count exact", sm.step_exact_fraction, "");
    line("ce95 coverage (pooled)", sm.ce95_coverage, "");
    for (class, c) in &sm.ce95_coverage_by_motion {
        line(&format!("ce95 coverage ({class})"), Some(*c), "");
    }
    line("ce95 median radius", sm.ce95_median_m, " m");
    line("median horizontal error", sm.error_median_m, " m");
    let _ = writeln!(
        s,
        "{:<32} {} scored, {} failed",
        "recordings", sm.scored, sm.failed
    );
    s
}
