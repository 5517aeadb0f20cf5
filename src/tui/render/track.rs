//! The track canvas: equal metres per dot both ways, the grid, marks, the position
//! and its 1-sigma circle.

use nalgebra::Vector2;
use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::style::Color;
use ratatui::symbols::Marker;
use ratatui::widgets::canvas::{Canvas, Circle, Context, Line as CLine, Points};
use ratatui::widgets::{Block, Borders};

use super::*;

/// Track points (start, footfalls, now) relative to the app's origin, thinned.
pub fn track_points(app: &App, st: &LiveState) -> Vec<Vector2<f64>> {
    let o = app.origin.xy();
    let n = st.footfalls.len();
    let every = n.div_ceil(MAX_SEGMENTS).max(1);
    let mut v = Vec::with_capacity(n / every + 3);
    if st.snapshot.aligned {
        v.push(-o);
    }
    for (k, f) in st.footfalls.iter().enumerate() {
        if k % every == 0 || k + 1 == n {
            v.push(f.position_n.xy() - o);
        }
    }
    if st.snapshot.aligned {
        v.push(st.snapshot.position_n.xy() - o);
    }
    v
}

/// Bounding box of what is drawn, at least 10 m across.
pub fn track_bounds(app: &App, st: &LiveState) -> (Vector2<f64>, Vector2<f64>) {
    let mut pts = track_points(app, st);
    pts.extend(app.marks.iter().map(|m| (m.position_n - app.origin).xy()));
    pts.push(-app.origin.xy());
    let mut lo = Vector2::new(f64::INFINITY, f64::INFINITY);
    let mut hi = -lo;
    for p in &pts {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    let c = (lo + hi) / 2.0;
    let half = ((hi - lo) / 2.0).map(|h| h.max(5.0));
    (c - half, c + half)
}

pub fn view_center(app: &App, st: &LiveState) -> Vector2<f64> {
    if app.follow {
        return (st.snapshot.position_n - app.origin).xy();
    }
    app.center.unwrap_or_else(|| {
        let (lo, hi) = track_bounds(app, st);
        (lo + hi) / 2.0
    })
}

/// x and y bounds for a canvas of `cols` x `rows` cells with square Braille dots
/// (2 x 4 per cell, a cell twice as tall as wide): equal metres per dot both ways.
pub fn view_bounds(app: &App, st: &LiveState, cols: u16, rows: u16) -> ([f64; 2], [f64; 2]) {
    let (lo, hi) = track_bounds(app, st);
    let (dx, dy) = (f64::from(cols.max(1)) * 2.0, f64::from(rows.max(1)) * 4.0);
    let span = (hi - lo) * 1.1;
    let m_per_dot = (span.x / dx).max(span.y / dy) / app.zoom;
    let c = view_center(app, st);
    let (hx, hy) = (m_per_dot * dx / 2.0, m_per_dot * dy / 2.0);
    ([c.x - hx, c.x + hx], [c.y - hy, c.y + hy])
}

pub(super) fn draw_track(
    f: &mut Frame,
    app: &App,
    st: &LiveState,
    way: Option<&crate::way::Way>,
    r: Rect,
) {
    let inner = (r.width.saturating_sub(2), r.height.saturating_sub(2));
    let (xb, yb) = view_bounds(app, st, inner.0, inner.1);
    let step = grid_step(xb[1] - xb[0]);
    let pts = track_points(app, st);
    let sn = st.snapshot;
    let here = (sn.position_n - app.origin).xy();
    let heading = sn.heading_rad;
    let sigma = sn.drift.position_sigma_m;
    let arrow = (xb[1] - xb[0]) * 0.04;
    let grid_c = if app.color {
        Color::DarkGray
    } else {
        Color::Reset
    };
    let track_c = if app.color { Color::Cyan } else { Color::Reset };
    let sigma_c = if app.color {
        match level(
            sigma,
            app.cfg.position_sigma_warn_m,
            app.cfg.position_sigma_alarm_m,
        ) {
            Level::Ok => Color::Green,
            Level::Warn => Color::Yellow,
            Level::Alarm => Color::Red,
        }
    } else {
        Color::Reset
    };
    let title = format!(
        " track  grid {} m  zoom {:.1}x{} ",
        step,
        app.zoom,
        if app.follow { "  following" } else { "" }
    );
    let aligned = sn.aligned;
    let marks: Vec<Vector2<f64>> = app
        .marks
        .iter()
        .map(|m| (m.position_n - app.origin).xy())
        .collect();
    let start = -app.origin.xy();
    // The way back, when it is on (`w`): the way's points, drawn over the track.
    let way: Vec<Vector2<f64>> = way
        .map(|w| {
            w.points
                .iter()
                .map(|p| p.p.xy() - app.origin.xy())
                .collect()
        })
        .unwrap_or_default();
    let way_c = if app.color {
        Color::Yellow
    } else {
        Color::Reset
    };
    let canvas = Canvas::default()
        .block(Block::default().borders(Borders::ALL).title(title))
        .marker(Marker::Braille)
        .x_bounds(xb)
        .y_bounds(yb)
        .paint(move |ctx: &mut Context| {
            // Metre grid: dotted, so the track stands out on any terminal.
            let dot = (xb[1] - xb[0]) / (f64::from(inner.0.max(1)) * 2.0) * 3.0;
            let mut grid = Vec::new();
            let mut x = (xb[0] / step).ceil() * step;
            while x <= xb[1] {
                let mut y = yb[0];
                while y <= yb[1] {
                    grid.push((x, y));
                    y += dot;
                }
                x += step;
            }
            let mut y = (yb[0] / step).ceil() * step;
            while y <= yb[1] {
                let mut x = xb[0];
                while x <= xb[1] {
                    grid.push((x, y));
                    x += dot;
                }
                y += step;
            }
            ctx.draw(&Points {
                coords: &grid,
                color: grid_c,
            });
            ctx.layer();
            for w in pts.windows(2) {
                ctx.draw(&CLine::new(w[0].x, w[0].y, w[1].x, w[1].y, track_c));
            }
            if aligned {
                if sigma > 0.0 {
                    ctx.draw(&Circle::new(here.x, here.y, sigma, sigma_c));
                }
                ctx.draw(&CLine::new(
                    here.x,
                    here.y,
                    here.x + arrow * heading.cos(),
                    here.y + arrow * heading.sin(),
                    Color::Reset,
                ));
            }
            if !way.is_empty() {
                ctx.layer();
                for w in way.windows(2) {
                    ctx.draw(&CLine::new(w[0].x, w[0].y, w[1].x, w[1].y, way_c));
                }
            }
            ctx.layer();
            // Scale bar, bottom left.
            let (bx, by) = (
                xb[0] + (xb[1] - xb[0]) * 0.04,
                yb[0] + (yb[1] - yb[0]) * 0.06,
            );
            ctx.draw(&CLine::new(bx, by, bx + step, by, Color::Reset));
            ctx.print(bx, by + (yb[1] - yb[0]) * 0.04, format!("{step} m"));
            ctx.print(start.x, start.y, "S");
            // Mark labels sit above their point, clear of the position marker.
            let up = (yb[1] - yb[0]) * 0.05;
            for (k, m) in marks.iter().enumerate() {
                ctx.print(m.x, m.y + up, format!("M{}", k + 1));
            }
            if aligned {
                ctx.print(here.x, here.y, "●");
            }
        });
    f.render_widget(canvas, r);
}
