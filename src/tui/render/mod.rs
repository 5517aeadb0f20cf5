//! Drawing: one function of the app state and the latest published state.

use ratatui::Frame;
use ratatui::layout::{Constraint, Direction, Layout, Rect};
use ratatui::style::{Color, Modifier};
use ratatui::text::{Line, Span};
use ratatui::widgets::Paragraph;

mod overlays;
mod panel;
mod theme;
mod track;

use overlays::*;
use panel::*;
pub use theme::big;
use theme::*;
use track::*;
pub use track::{track_bounds, track_points, view_bounds, view_center};

use super::{App, Confirm, Level, level};
use crate::live::{LinkState, LiveState};

/// Most track segments drawn (older parts of a long walk are thinned).
const MAX_SEGMENTS: usize = 1500;

pub use crate::walk::geometry::grid_step;

fn clock(t: f64) -> String {
    let s = t.max(0.0) as u64;
    format!("{:02}:{:02}:{:02}", s / 3600, (s / 60) % 60, s % 60)
}

/// The smallest terminal the screen is laid out for.
pub const MIN_SIZE: (u16, u16) = (80, 24);

/// A screen's rows: a title line, the body, a footer line (the walker's screen and the
/// command post's).
pub fn title_body_footer(area: Rect) -> [Rect; 3] {
    let rows = Layout::default()
        .direction(Direction::Vertical)
        .constraints([
            Constraint::Length(1),
            Constraint::Min(5),
            Constraint::Length(1),
        ])
        .split(area);
    [rows[0], rows[1], rows[2]]
}

pub fn draw(f: &mut Frame, app: &App, st: &LiveState) {
    let area = f.area();
    if area.width < MIN_SIZE.0 || area.height < MIN_SIZE.1 {
        draw_too_small(f, app, st, area);
        return;
    }
    let rows = title_body_footer(area);
    draw_title(f, app, st, rows[0]);
    let left_w = if area.width >= 110 { 40 } else { 34 }.min(area.width / 2);
    let body = Layout::default()
        .direction(Direction::Horizontal)
        .constraints([Constraint::Length(left_w), Constraint::Min(10)])
        .split(rows[1]);
    // The way (to a walker, or back) is planned once a frame, for the panel and the map.
    let way = app.shown_way(st);
    draw_panel(f, app, st, way.as_ref(), body[0]);
    draw_track(f, app, st, way.as_ref().map(|w| &w.way), body[1]);
    draw_footer(f, app, st.link.source == "serial", rows[2]);
    if app.show_loops && !app.loops.is_empty() {
        draw_loops(f, app, area);
    }
    if app.help {
        draw_help(f, area);
    }
    overlays::draw_alarm(f, app, &st.alarm, area);
    overlays::draw_orders(f, app, st, area);
    if let Some(c) = app.confirm {
        draw_confirm(f, app, c, area);
    }
}

fn draw_title(f: &mut Frame, app: &App, st: &LiveState, r: Rect) {
    let l = &st.link;
    let src = if l.source == "replay" {
        format!("REPLAY {}", short_name(&l.port))
    } else {
        format!("LIVE {}", l.port)
    };
    let mut spans = vec![
        Span::styled(" pdr ", bold().add_modifier(Modifier::REVERSED)),
        Span::raw(" "),
        Span::styled(src, bold()),
        Span::raw("  "),
        // A live session's clock is the wall clock's (it runs while no data comes); a
        // replay's is the recording's.
        Span::raw(clock(if l.source == "serial" {
            l.session_s
        } else {
            st.snapshot.t_s - st.snapshot.start_t_s.min(st.snapshot.t_s)
        })),
    ];
    if app.paused {
        spans.push(Span::styled("  PAUSED", level_style(app, Level::Warn)));
    } else if l.state == LinkState::Stopped && l.source == "replay" {
        spans.push(Span::styled("  END", bold()));
    }
    if l.recording.is_some() {
        spans.push(Span::styled(
            "  ● REC",
            fg(app, Color::Red).add_modifier(Modifier::BOLD),
        ));
    }
    spans.push(Span::raw("   ? help"));
    f.render_widget(Paragraph::new(Line::from(spans)), r);
}

/// The keys of this mode, as many as the width holds (`? help` always); `e` only
/// where there is a recording to export.
fn key_bar(live: bool, can_export: bool, width: usize) -> String {
    let mut keys: Vec<&str> = vec!["q quit"];
    if !live {
        keys.push("space pause");
    }
    keys.extend(["m mark", "l loops"]);
    if can_export {
        keys.push("e export");
    }
    keys.extend(["+/- zoom", "arrows pan", "f fit", "c centre", "r origin"]);
    let mut s = String::new();
    for k in keys {
        if s.chars().count() + k.len() + 2 + "  ? help".len() > width {
            break;
        }
        if !s.is_empty() {
            s.push_str("  ");
        }
        s.push_str(k);
    }
    s.push_str("  ? help");
    s
}

/// Below the smallest size: what the terminal needs, and the two figures.
fn draw_too_small(f: &mut Frame, app: &App, st: &LiveState, r: Rect) {
    let w = r.width as usize;
    let lines: Vec<Line<'static>> = vec![
        Line::from(Span::styled(
            format!(
                "terminal {}x{}: pdr needs {}x{}",
                r.width, r.height, MIN_SIZE.0, MIN_SIZE.1
            ),
            level_style(app, Level::Warn),
        )),
        Line::from(Span::styled(
            format!(
                "{} steps  {:.1} m",
                st.snapshot.steps, st.snapshot.distance_m
            ),
            bold(),
        )),
        Line::from("q quit"),
    ];
    f.render_widget(Paragraph::new(fit_lines(lines, w)), r);
}

fn draw_footer(f: &mut Frame, app: &App, live: bool, r: Rect) {
    let text = match &app.message {
        Some(m) => m.clone(),
        None => key_bar(live, app.recording.is_some(), r.width as usize),
    };
    f.render_widget(
        Paragraph::new(Line::from(Span::styled(text, fg(app, Color::Gray)))),
        r,
    );
}
