//! The log-log plot (Allan deviations): lines of points on decades.

use super::*;

const PALETTE: [Rgb; 6] = [
    Rgb(200, 30, 30),
    Rgb(0, 140, 60),
    Rgb(20, 90, 200),
    Rgb(230, 120, 0),
    Rgb(120, 40, 160),
    Rgb(0, 150, 160),
];

/// A decade's tick label: 0.01, 0.1, 1, 10, 100, else 1e-5 style.
fn decade(d: f64) -> String {
    match d.round() as i32 {
        k @ -2..=3 => format!("{}", 10f64.powi(k)),
        k => format!("1e{k}"),
    }
}

/// A log-log plot with decade grid lines (Allan deviation curves).
pub fn plot_loglog(
    series: &[Series],
    title: &str,
    x_label: &str,
    y_label: &str,
    path: &Path,
) -> Result<(), WalkError> {
    let all: Vec<(f64, f64)> = series
        .iter()
        .flat_map(|s| s.points.iter().copied())
        .filter(|(x, y)| *x > 0.0 && *y > 0.0 && x.is_finite() && y.is_finite())
        .collect();
    let lx = |v: f64| v.log10();
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for (x, y) in &all {
        x0 = x0.min(lx(*x));
        x1 = x1.max(lx(*x));
        y0 = y0.min(lx(*y));
        y1 = y1.max(lx(*y));
    }
    if all.is_empty() {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    let (x0, x1, y0, y1) = (
        x0.floor(),
        x1.ceil().max(x0.floor() + 1.0),
        y0.floor(),
        y1.ceil().max(y0.floor() + 1.0),
    );
    let (l, r, t, b) = (90.0, W - 180.0, 70.0, H - 70.0);
    let px = move |x: f64, y: f64| {
        (
            l + (lx(x) - x0) / (x1 - x0) * (r - l),
            b - (lx(y) - y0) / (y1 - y0) * (b - t),
        )
    };
    let mut v = Vec::new();
    let mut d = x0;
    while d <= x1 + 1e-9 {
        let x = 10f64.powf(d);
        v.push(Prim::Line(
            vec![px(x, 10f64.powf(y0)), px(x, 10f64.powf(y1))],
            GRID,
            1.0,
        ));
        let (gx, _) = px(x, 1.0);
        v.push(Prim::Text((gx - 14.0, b + 22.0), decade(d), 12.0, INK));
        d += 1.0;
    }
    let mut d = y0;
    while d <= y1 + 1e-9 {
        let y = 10f64.powf(d);
        v.push(Prim::Line(
            vec![px(10f64.powf(x0), y), px(10f64.powf(x1), y)],
            GRID,
            1.0,
        ));
        let (_, gy) = px(1.0, y);
        v.push(Prim::Text((30.0, gy + 5.0), decade(d), 12.0, INK));
        d += 1.0;
    }
    for (k, s) in series.iter().enumerate() {
        let c = PALETTE[s.color % PALETTE.len()];
        let pts: Vec<(f64, f64)> = s
            .points
            .iter()
            .filter(|(x, y)| *x > 0.0 && *y > 0.0)
            .map(|(x, y)| px(*x, *y))
            .collect();
        for p in &pts {
            v.push(Prim::Dot(*p, 2.5, c));
        }
        v.push(Prim::Line(pts, c, 2.0));
        let ly = t + 20.0 * k as f64;
        v.push(Prim::Line(vec![(r + 15.0, ly), (r + 40.0, ly)], c, 3.0));
        v.push(Prim::Text((r + 48.0, ly + 5.0), s.label.clone(), 12.0, c));
    }
    v.push(Prim::Text((l, 35.0), title.to_string(), 16.0, INK));
    v.push(Prim::Text(
        ((l + r) / 2.0 - 60.0, H - 20.0),
        x_label.to_string(),
        14.0,
        INK,
    ));
    v.push(Prim::Text((10.0, t - 20.0), y_label.to_string(), 14.0, INK));
    write_by_extension(v, path)
}
