//! Closed-loop calibration walks (the seed's section 4): start at a marked point, walk
//! a loop, come back to it; the return error is the system's error. X_e and Y_e are the
//! return error's components, D the distance walked, E_a = sqrt(X_e^2 + Y_e^2) and
//! E_r = 100 E_a / D (the seed's eqs. 8-9); the direction comes from the loop's signed
//! area.

use nalgebra::{Vector2, Vector3};
use serde::Serialize;

use super::Walk;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Turn {
    Cw,
    Ccw,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LoopResult {
    pub from_s: f64,
    pub to_s: f64,
    pub x_e_m: f64,
    pub y_e_m: f64,
    pub d_m: f64,
    pub e_a_m: f64,
    pub e_r_pct: f64,
    pub direction: Turn,
    /// Signed area enclosed, m^2 (positive counter-clockwise).
    pub area_m2: f64,
}

/// Shoelace area of a closed polygon (positive counter-clockwise).
pub fn signed_area(pts: &[Vector2<f64>]) -> f64 {
    let n = pts.len();
    if n < 3 {
        return 0.0;
    }
    (0..n)
        .map(|i| {
            let (a, b) = (pts[i], pts[(i + 1) % n]);
            a.x * b.y - b.x * a.y
        })
        .sum::<f64>()
        / 2.0
}

/// The loop between two positions and the points walked in between.
pub fn loop_result(
    from_s: f64,
    to_s: f64,
    start: Vector3<f64>,
    end: Vector3<f64>,
    path: &[Vector2<f64>],
    d_m: f64,
) -> LoopResult {
    let e = end - start;
    let e_a = e.xy().norm();
    let area = signed_area(path);
    LoopResult {
        from_s,
        to_s,
        x_e_m: e.x,
        y_e_m: e.y,
        d_m,
        e_a_m: e_a,
        e_r_pct: if d_m > 0.0 {
            100.0 * e_a / d_m
        } else {
            f64::NAN
        },
        direction: if area >= 0.0 { Turn::Ccw } else { Turn::Cw },
        area_m2: area,
    }
}

/// A walk's closed loops, and what did not make one.
#[derive(Debug, Clone, PartialEq)]
pub struct WalkLoops {
    pub loops: Vec<LoopResult>,
    /// The time of a last mark without a partner (a stray press): ignored.
    pub unpaired_mark_s: Option<f64>,
    /// How far the walk ends from where it started, m (horizontal).
    pub end_gap_m: f64,
    /// The largest end gap that still closes the walk as a loop, m.
    pub closure_m: f64,
}

impl WalkLoops {
    /// Why there is no loop, in words (for a walk with none).
    pub fn why_none(&self, marks: usize) -> String {
        let marks = match (marks, self.unpaired_mark_s) {
            (0, _) => "no marks".to_string(),
            (1, Some(t)) => format!("one mark, at {t:.1} s, unpaired"),
            (n, _) => format!("{n} marks, none closing a loop"),
        };
        format!(
            "{marks}, and the walk ends {:.2} m from where it started (a closed loop ends within {:.2} m)",
            self.end_gap_m, self.closure_m
        )
    }
}

/// The closed loops of a walk: each pair of marks (start, end) in order; a last mark
/// without a partner is reported and ignored. Without a pair, the whole walk is one
/// loop if it ends within `closure_m` (or 5 % of its distance) of where it started.
pub fn walk_loops(w: &Walk, closure_m: f64) -> WalkLoops {
    let mut spans: Vec<(f64, f64)> = w
        .marks
        .chunks_exact(2)
        .map(|p| (p[0].t_s, p[1].t_s))
        .filter(|(a, b)| b > a)
        .collect();
    let unpaired_mark_s = (w.marks.len() % 2 == 1).then(|| w.marks[w.marks.len() - 1].t_s);
    let d = w.final_state.distance_m;
    let closure = closure_m.max(0.05 * d);
    let end_gap_m = match (w.track.first(), w.track.last()) {
        (Some(first), Some(last)) => (last.1 - first.1).xy().norm(),
        _ => f64::INFINITY,
    };
    if spans.is_empty()
        && d > 0.0
        && end_gap_m <= closure
        && let (Some(first), Some(last)) = (w.track.first(), w.track.last())
    {
        spans.push((first.0, last.0));
    }
    let loops = spans
        .into_iter()
        .map(|(a, b)| {
            let path: Vec<Vector2<f64>> = w
                .footfalls
                .iter()
                .filter(|f| f.t_s >= a && f.t_s <= b)
                .map(|f| f.position_n.xy())
                .collect();
            loop_result(
                a,
                b,
                w.position_at(a),
                w.position_at(b),
                &path,
                w.distance_at(b) - w.distance_at(a),
            )
        })
        .collect();
    WalkLoops {
        loops,
        unpaired_mark_s,
        end_gap_m,
        closure_m: closure,
    }
}

/// Averages of E_a and E_r.
pub fn averages(loops: &[LoopResult]) -> (f64, f64) {
    let n = loops.len().max(1) as f64;
    (
        loops.iter().map(|l| l.e_a_m).sum::<f64>() / n,
        loops.iter().map(|l| l.e_r_pct).sum::<f64>() / n,
    )
}

/// The CSV table saved beside a recording.
pub fn loops_csv(loops: &[LoopResult]) -> String {
    let mut s = String::from("loop,from_s,to_s,direction,x_e_m,y_e_m,d_m,e_a_m,e_r_pct\n");
    for (k, l) in loops.iter().enumerate() {
        s.push_str(&format!(
            "{},{:.3},{:.3},{},{:.3},{:.3},{:.2},{:.3},{:.3}\n",
            k + 1,
            l.from_s,
            l.to_s,
            match l.direction {
                Turn::Cw => "cw",
                Turn::Ccw => "ccw",
            },
            l.x_e_m,
            l.y_e_m,
            l.d_m,
            l.e_a_m,
            l.e_r_pct
        ));
    }
    s
}

/// The seed's table layout.
pub fn format_loops(rows: &[(String, LoopResult)]) -> String {
    let mut s = String::from(
        "walk                              dir    X_e [m]   Y_e [m]     D [m]   E_a [m]   E_r [%]\n",
    );
    for (name, l) in rows {
        s.push_str(&format!(
            "{:<32}  {:<4} {:>9.2} {:>9.2} {:>9.1} {:>9.2} {:>9.2}\n",
            name,
            match l.direction {
                Turn::Cw => "CW",
                Turn::Ccw => "CCW",
            },
            l.x_e_m,
            l.y_e_m,
            l.d_m,
            l.e_a_m,
            l.e_r_pct
        ));
    }
    let loops: Vec<LoopResult> = rows.iter().map(|(_, l)| l.clone()).collect();
    let (ea, er) = averages(&loops);
    let label = if loops.len() == 1 {
        "average (1 loop)".to_string()
    } else {
        format!("average ({} loops)", loops.len())
    };
    // Under the E_a and E_r columns.
    s.push_str(&format!("{label:<69}{ea:>9.2} {er:>9.2}\n"));
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn area_sign_gives_the_direction() {
        let sq = [
            Vector2::new(0.0, 0.0),
            Vector2::new(10.0, 0.0),
            Vector2::new(10.0, 5.0),
            Vector2::new(0.0, 5.0),
        ];
        assert!((signed_area(&sq) - 50.0).abs() < 1e-12);
        let rev: Vec<_> = sq.iter().rev().copied().collect();
        let l = loop_result(
            0.0,
            1.0,
            Vector3::zeros(),
            Vector3::new(0.3, -0.4, 0.0),
            &rev,
            30.0,
        );
        assert_eq!(l.direction, Turn::Cw);
        assert!((l.e_a_m - 0.5).abs() < 1e-12 && (l.e_r_pct - 100.0 * 0.5 / 30.0).abs() < 1e-12);
    }

    #[test]
    fn the_average_sits_under_its_columns() {
        let l = loop_result(
            0.0,
            1.0,
            Vector3::zeros(),
            Vector3::new(0.3, -0.4, 0.0),
            &[
                Vector2::new(0.0, 0.0),
                Vector2::new(10.0, 0.0),
                Vector2::new(10.0, 5.0),
            ],
            30.0,
        );
        let t = format_loops(&[("a".into(), l.clone()), ("b".into(), l)]);
        let lines: Vec<&str> = t.lines().collect();
        let end = |s: &str, w: &str| s.find(w).map(|i| i + w.len()).unwrap();
        // The header's E_a and E_r end where the average's numbers end.
        let avg = lines[3];
        let last_end = avg.trim_end().len();
        assert_eq!(end(lines[0], "E_r [%]"), last_end, "{t}");
        let ea_end = avg[..last_end]
            .trim_end_matches(|c: char| !c.is_whitespace())
            .trim_end()
            .len();
        assert_eq!(end(lines[0], "E_a [m]"), ea_end, "{t}");
        assert_eq!(end(lines[1], &format!("{:.2}", 0.5)), ea_end, "{t}");
    }
}
