//! The command post's screen: every walker's track on one canvas (its own colour and
//! mark, the start shared), a table of walker, steps, distance, drift word, motion,
//! age of the last message and queued backlog, and the alarms in red.
//!
//! The map fits the bulk of the team (a position far from everyone else does not
//! shrink the rest to a dot: it is drawn at the map's edge and counted), zooms and
//! pans; the table scrolls. Every walker has a mark of its own however many there
//! are (A..Z, then AA, AB, ...); colours repeat, marks never.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use ratatui::Frame;
use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind};
use ratatui::layout::{Constraint, Direction, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::canvas::{Canvas, Points};
use ratatui::widgets::{Block, Borders, Cell, Paragraph, Row, Table};

use crate::uplink::team::{CommandPost, PostLink, PostState, TeamConfig};

const COLOURS: [Color; 8] = [
    Color::Cyan,
    Color::Yellow,
    Color::Magenta,
    Color::Green,
    Color::LightBlue,
    Color::LightRed,
    Color::White,
    Color::LightGreen,
];

/// The mark a walker shows, in the table's order: A..Z, AA..AZ, BA, ... (unique).
pub fn mark(i: usize) -> String {
    let mut n = i + 1;
    let mut out = Vec::new();
    while n > 0 {
        n -= 1;
        out.push(b'A' + (n % 26) as u8);
        n /= 26;
    }
    out.reverse();
    String::from_utf8(out).unwrap_or_default()
}

/// What the operator has done to the screen: the map's zoom and pan, the table's
/// scroll.
#[derive(Debug, Clone, PartialEq)]
pub struct PostView {
    /// 1: fitted to the team; 2: twice as close.
    pub zoom: f64,
    /// The map's centre moved by this, m (east, north).
    pub pan_m: (f64, f64),
    /// The first table row shown.
    pub scroll: usize,
    /// What the last order key did (sent, or why not), on the footer.
    pub said: Option<String>,
}

impl Default for PostView {
    fn default() -> Self {
        Self {
            zoom: 1.0,
            pan_m: (0.0, 0.0),
            scroll: 0,
            said: None,
        }
    }
}

impl PostView {
    /// A key; false when it asks to leave.
    pub fn on_key(&mut self, code: KeyCode, walkers: usize, span_m: f64) -> bool {
        let step = span_m / self.zoom / 8.0;
        match code {
            KeyCode::Char('q') | KeyCode::Esc => return false,
            KeyCode::Char('+') | KeyCode::Char('=') => self.zoom = (self.zoom * 1.5).min(1e4),
            KeyCode::Char('-') => self.zoom = (self.zoom / 1.5).max(1e-3),
            KeyCode::Char('f') | KeyCode::Char('0') => {
                self.zoom = 1.0;
                self.pan_m = (0.0, 0.0);
            }
            KeyCode::Left => self.pan_m.0 -= step,
            KeyCode::Right => self.pan_m.0 += step,
            KeyCode::Up => self.pan_m.1 += step,
            KeyCode::Down => self.pan_m.1 -= step,
            KeyCode::Char('j') => self.scroll = (self.scroll + 1).min(walkers.saturating_sub(1)),
            KeyCode::Char('k') => self.scroll = self.scroll.saturating_sub(1),
            KeyCode::PageDown => self.scroll = (self.scroll + 10).min(walkers.saturating_sub(1)),
            KeyCode::PageUp => self.scroll = self.scroll.saturating_sub(10),
            KeyCode::Home => self.scroll = 0,
            KeyCode::End => self.scroll = walkers.saturating_sub(1),
            _ => {}
        }
        true
    }
}

/// The bounds that fit the bulk of the points: each axis from its 2nd to its 98th
/// percentile (all of them when there are few), widened to at least 10 m.
pub fn fit_bounds(points: &[(f64, f64)]) -> (f64, f64, f64, f64) {
    let mut xs: Vec<f64> = points
        .iter()
        .map(|p| p.0)
        .filter(|v| v.is_finite())
        .collect();
    let mut ys: Vec<f64> = points
        .iter()
        .map(|p| p.1)
        .filter(|v| v.is_finite())
        .collect();
    let range = |v: &mut Vec<f64>| -> (f64, f64) {
        if v.is_empty() {
            return (-5.0, 5.0);
        }
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let cut = if n >= 50 { n / 50 } else { 0 };
        let (lo, hi) = (v[cut], v[n - 1 - cut]);
        let c = (lo + hi) / 2.0;
        let half = ((hi - lo) / 2.0).max(5.0);
        (c - half, c + half)
    };
    let (x0, x1) = range(&mut xs);
    let (y0, y1) = range(&mut ys);
    (x0, x1, y0, y1)
}

/// Draws the post's state.
pub fn draw(f: &mut Frame, st: &PostState, now_s: f64, cfg: &TeamConfig, view: &PostView) {
    let rows = super::render::title_body_footer(f.area());
    let b = &st.board;
    let table = b.table(now_s, cfg);
    let alarms: Vec<String> = table
        .iter()
        .filter(|r| !r[8].is_empty())
        .map(|r| format!("{} {}", r[0], r[8].trim_start_matches("ALARM ")))
        .collect();
    let link = match &st.link {
        PostLink::Connecting => ("connecting".to_string(), Color::Yellow),
        PostLink::Subscribed => ("subscribed".to_string(), Color::Green),
        PostLink::Down(w) => (format!("BROKER DOWN: {w}"), Color::Red),
        PostLink::Refused(w) => (format!("REFUSED: {w}"), Color::Red),
    };
    let mut title = vec![
        Span::styled(
            format!(" pdr team {} ", b.team),
            Style::default().add_modifier(Modifier::BOLD | Modifier::REVERSED),
        ),
        Span::raw(format!("  {} walkers  ", b.walkers.len())),
        Span::styled(
            crate::files::printable(&link.0).into_owned(),
            Style::default().fg(link.1),
        ),
    ];
    if !alarms.is_empty() {
        title.push(Span::styled(
            format!("  ALARM: {}", alarms.join("; ")),
            Style::default()
                .fg(Color::Red)
                .add_modifier(Modifier::BOLD | Modifier::REVERSED),
        ));
    }
    f.render_widget(Paragraph::new(Line::from(title)), rows[0]);
    // A walker's distress first, in red, until acknowledged here and cleared by the
    // walker.
    let mut alerts: Vec<String> = b
        .alerts()
        .iter()
        .filter_map(|w| crate::uplink::team::TeamBoard::alert_line(w))
        .map(|l| crate::files::printable(&l).into_owned())
        .collect();
    alerts.extend(
        b.order_lines()
            .iter()
            .map(|l| crate::files::printable(l).into_owned()),
    );
    let mut body_area = rows[1];
    if !alerts.is_empty() {
        let h = (alerts.len() as u16 + 2).min(6).min(body_area.height / 2);
        let split = Layout::default()
            .direction(Direction::Vertical)
            .constraints([Constraint::Length(h), Constraint::Min(3)])
            .split(body_area);
        let red = Style::default().fg(Color::Red).add_modifier(Modifier::BOLD);
        f.render_widget(
            Paragraph::new(
                alerts
                    .iter()
                    .map(|l| {
                        Line::from(Span::styled(
                            l.clone(),
                            red.add_modifier(Modifier::REVERSED),
                        ))
                    })
                    .collect::<Vec<_>>(),
            )
            .block(
                Block::default()
                    .borders(Borders::ALL)
                    .title(" MAYDAY and orders: a acknowledges the oldest MAYDAY, g sends the nearest walker the way to it, E evacuates all, R calls the roll ")
                    .style(red),
            ),
            split[0],
        );
        body_area = split[1];
    }
    let body = Layout::default()
        .direction(Direction::Horizontal)
        .constraints([Constraint::Percentage(50), Constraint::Percentage(50)])
        .split(body_area);
    draw_tracks(f, st, body[0], view);
    draw_table(f, &table, body[1], view);
    let mut foot = vec![Span::raw(format!(
        " q quit  +/- zoom  f fit  arrows pan  j/k PgUp/PgDn scroll   {} messages, {} repeated",
        b.received, b.duplicates
    ))];
    if b.refused_total() > 0 {
        foot.push(Span::styled(
            format!(", {} refused", b.refused_total()),
            Style::default().fg(Color::Yellow),
        ));
    }
    if let Some(m) = &view.said {
        foot.push(Span::styled(
            format!("  {}", crate::files::printable(m)),
            Style::default().add_modifier(Modifier::BOLD),
        ));
    }
    if let Some(c) = &st.cot {
        let colour = match c.state {
            crate::uplink::cot::CotState::Connected => Color::Green,
            crate::uplink::cot::CotState::Refused(_) => Color::Red,
            _ => Color::Yellow,
        };
        foot.push(Span::styled(
            format!("  {}", crate::files::printable(&c.line())),
            Style::default().fg(colour),
        ));
    }
    if let Some(e) = &st.record_error {
        foot.push(Span::styled(
            format!(
                "  RECORDING FAILED: {} ({} not recorded)",
                crate::files::printable(e),
                st.record_failed
            ),
            Style::default().fg(Color::Red),
        ));
    }
    f.render_widget(Paragraph::new(Line::from(foot)), rows[2]);
}

fn draw_table(f: &mut Frame, table: &[[String; 9]], r: Rect, view: &PostView) {
    let head = [
        "", "walker", "steps", "dist m", "floor", "drift", "motion", "age s", "queued",
    ];
    let visible = r.height.saturating_sub(3) as usize;
    let first = view.scroll.min(table.len().saturating_sub(visible.max(1)));
    let shown: Vec<(usize, &[String; 9])> =
        table.iter().enumerate().skip(first).take(visible).collect();
    // Columns as wide as what they show (the drift word takes the rest).
    let width = |k: usize, h: &str| -> u16 {
        let w = shown
            .iter()
            .map(|(_, row)| row[k].chars().count())
            .max()
            .unwrap_or(0);
        w.max(h.chars().count()).min(40) as u16
    };
    let mark_w = shown.iter().map(|(i, _)| mark(*i).len()).max().unwrap_or(1) as u16;
    let widths = [
        Constraint::Length(mark_w),
        Constraint::Length(width(0, head[1])),
        Constraint::Length(width(1, head[2])),
        Constraint::Length(width(2, head[3])),
        Constraint::Length(width(3, head[4])),
        // The drift word gives way first: every count stays whole.
        Constraint::Fill(1),
        Constraint::Length(width(5, head[6])),
        Constraint::Length(width(6, head[7])),
        Constraint::Length(width(7, head[8])),
    ];
    let header =
        Row::new(head.map(|h| Cell::from(h).style(Style::default().add_modifier(Modifier::BOLD))));
    let trs: Vec<Row> = shown
        .iter()
        .map(|(i, r)| {
            let alarm = !r[8].is_empty();
            let style = if alarm {
                Style::default().fg(Color::Red).add_modifier(Modifier::BOLD)
            } else {
                Style::default()
            };
            let drift = if alarm { &r[8] } else { &r[4] };
            let cell = |s: &str| Cell::from(crate::files::printable(s).into_owned());
            Row::new(vec![
                Cell::from(mark(*i)).style(Style::default().fg(COLOURS[i % COLOURS.len()])),
                cell(&r[0]),
                cell(&r[1]),
                cell(&r[2]),
                cell(&r[3]),
                cell(drift),
                cell(&r[5]),
                cell(&r[6]),
                cell(&r[7]),
            ])
            .style(style)
        })
        .collect();
    let title = if table.len() > shown.len() {
        format!(
            " walkers {}-{} of {} ",
            first + 1,
            first + shown.len(),
            table.len()
        )
    } else {
        " walkers ".to_string()
    };
    let t = Table::new(trs, widths)
        .header(header)
        .block(Block::default().borders(Borders::ALL).title(title));
    f.render_widget(t, r);
}

/// A walker on the canvas: its track, colour, last position and mark.
type WalkerTrack = (Vec<(f64, f64)>, Color, (f64, f64), String);

/// The span of the fitted map, m (what a pan step is a part of).
fn fitted(st: &PostState) -> (f64, f64, f64, f64) {
    let kept = st.board.fit_walkers();
    let pts: Vec<(f64, f64)> = st
        .board
        .walkers
        .values()
        .filter(|w| kept.contains(&w.name))
        .flat_map(|w| st.board.shared_track(w))
        .collect();
    fit_bounds(&pts)
}

fn draw_tracks(f: &mut Frame, st: &PostState, r: Rect, view: &PostView) {
    let b = &st.board;
    let (x0, x1, y0, y1) = fitted(st);
    // Equal metres both ways: a cell is about twice as tall as wide.
    let (cols, rows) = (
        r.width.saturating_sub(2).max(1) as f64,
        r.height.saturating_sub(2).max(1) as f64,
    );
    let (cx, cy) = (
        (x0 + x1) / 2.0 + view.pan_m.0,
        (y0 + y1) / 2.0 + view.pan_m.1,
    );
    let per_col = ((x1 - x0) / cols).max((y1 - y0) / (rows * 2.0)) * 1.1 / view.zoom;
    let (hw, hh) = (per_col * cols / 2.0, per_col * rows);
    let (bx, by) = ((cx - hw, cx + hw), (cy - hh, cy + hh));
    let inside = |p: &(f64, f64)| (bx.0..=bx.1).contains(&p.0) && (by.0..=by.1).contains(&p.1);
    let mut off_map = 0;
    let tracks: Vec<WalkerTrack> = b
        .walkers
        .values()
        .enumerate()
        .map(|(i, w)| {
            let track = b.shared_track(w);
            let last = track.last().copied().unwrap_or((0.0, 0.0));
            if !inside(&last) {
                off_map += 1;
            }
            // A walker off the map is drawn at its edge, toward where it is.
            let at = (last.0.clamp(bx.0, bx.1), last.1.clamp(by.0, by.1));
            (
                track.into_iter().filter(inside).collect(),
                COLOURS[i % COLOURS.len()],
                at,
                mark(i),
            )
        })
        .collect();
    // The way the post sent last, from the rescuer to the walker it leads to.
    let way = b.way_on_map();
    let way_note = way.as_ref().map_or(String::new(), |w| {
        format!(
            "· WAY TO {} for {} (yellow) ",
            crate::files::printable(&w.walker),
            crate::files::printable(&w.rescuer)
        )
    });
    let way: Vec<(f64, f64)> = way.map(|w| w.line).unwrap_or_default();
    let title = if off_map > 0 {
        format!(" tracks (m from the shared start), {off_map} off the map at its edge {way_note}")
    } else {
        format!(
            " tracks (m from the shared start), {:.0} m across {way_note}",
            2.0 * hw
        )
    };
    let canvas = Canvas::default()
        .block(Block::default().borders(Borders::ALL).title(title))
        .x_bounds([bx.0, bx.1])
        .y_bounds([by.0, by.1])
        .paint(move |ctx| {
            for (pts, c, _, _) in &tracks {
                ctx.draw(&Points {
                    coords: pts,
                    color: *c,
                });
            }
            for w in way.windows(2) {
                ctx.draw(&ratatui::widgets::canvas::Line::new(
                    w[0].0,
                    w[0].1,
                    w[1].0,
                    w[1].1,
                    Color::Yellow,
                ));
            }
            ctx.layer();
            ctx.print(
                0.0,
                0.0,
                Span::styled("+", Style::default().fg(Color::Gray)),
            );
            for (_, c, (x, y), l) in &tracks {
                ctx.print(
                    *x,
                    *y,
                    Span::styled(
                        l.clone(),
                        Style::default().fg(*c).add_modifier(Modifier::BOLD),
                    ),
                );
            }
        });
    f.render_widget(canvas, r);
}

/// `g`: the walker nearest to the one in distress is sent the way to it. What was
/// done, or why not.
fn send_nearest_the_way(post: &CommandPost) -> String {
    let pair = {
        let g = post.lock();
        g.board.downed_walker("").and_then(|d| {
            let r = g
                .board
                .nearest_rescuer(&d)
                .ok_or_else(|| format!("no walker can be sent to {d}"))?;
            Ok((r, d))
        })
    };
    match pair.and_then(|(r, d)| post.send_way(&r, Some(&d)).map(|_| (r, d))) {
        Ok((r, d)) => format!("sent {r} the way to {d}"),
        Err(e) => format!("no way sent: {e}"),
    }
}

/// Runs the post's screen until q, Esc, `stop` (a signal) or `duration`.
pub fn run_terminal(
    post: &CommandPost,
    cfg: &TeamConfig,
    stop: &AtomicBool,
    duration: Option<f64>,
) -> std::io::Result<()> {
    let mut terminal = ratatui::try_init()?;
    let start = Instant::now();
    let mut view = PostView::default();
    let mut alerts_shown = 0;
    let r = (|| -> std::io::Result<()> {
        loop {
            let (walkers, span) = {
                let g = post.lock();
                // The bell when a distress comes.
                let n = g.board.alerts().len();
                if n > alerts_shown {
                    use std::io::Write as _;
                    let _ = std::io::stdout().write_all(b"\x07");
                }
                alerts_shown = n;
                let now = post.now_s();
                terminal
                    .draw(|f| draw(f, &g, now, cfg, &view))
                    .map_err(|e| std::io::Error::other(e.to_string()))?;
                let (x0, x1, y0, y1) = fitted(&g);
                (g.board.walkers.len(), (x1 - x0).max(y1 - y0))
            };
            if stop.load(Ordering::Relaxed)
                || duration.is_some_and(|d| start.elapsed().as_secs_f64() >= d)
            {
                return Ok(());
            }
            if event::poll(Duration::from_millis(250))?
                && let Event::Key(k) = event::read()?
                && k.kind == KeyEventKind::Press
            {
                if k.code == KeyCode::Char('a') {
                    let _ = post.acknowledge(None);
                } else if k.code == KeyCode::Char('g') {
                    view.said = Some(send_nearest_the_way(post));
                } else if k.code == KeyCode::Char('E') {
                    let _ = post.order("evacuate", Vec::new(), "");
                } else if k.code == KeyCode::Char('R') {
                    let _ = post.order("roll-call", Vec::new(), "");
                } else if !view.on_key(k.code, walkers, span) {
                    return Ok(());
                }
            }
        }
    })();
    ratatui::try_restore()?;
    r
}

#[cfg(test)]
mod tests;
