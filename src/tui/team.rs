//! The command post's screen: every walker's track on one canvas (its own colour and
//! letter, the start shared), a table of walker, steps, distance, drift word, motion,
//! age of the last message and queued backlog, and the alarms in red.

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

/// The letter a walker's marker shows: A, B, ... in the table's order.
fn letter(i: usize) -> char {
    (b'A' + (i % 26) as u8) as char
}

/// Draws the post's state.
pub fn draw(f: &mut Frame, st: &PostState, now_s: f64, cfg: &TeamConfig) {
    let rows = super::render::title_body_footer(f.area());
    let b = &st.board;
    let table = b.table(now_s, cfg);
    let alarms: Vec<String> = table
        .iter()
        .filter(|r| !r[7].is_empty())
        .map(|r| format!("{} {}", r[0], r[7].trim_start_matches("ALARM ")))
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
        Span::styled(link.0, Style::default().fg(link.1)),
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
    let body = Layout::default()
        .direction(Direction::Horizontal)
        .constraints([Constraint::Percentage(50), Constraint::Percentage(50)])
        .split(rows[1]);
    draw_tracks(f, st, body[0]);
    let header = Row::new(
        [
            "", "walker", "steps", "dist m", "drift", "motion", "age s", "queued",
        ]
        .map(|h| Cell::from(h).style(Style::default().add_modifier(Modifier::BOLD))),
    );
    let trs: Vec<Row> = table
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let alarm = !r[7].is_empty();
            let style = if alarm {
                Style::default().fg(Color::Red).add_modifier(Modifier::BOLD)
            } else {
                Style::default()
            };
            let drift = if alarm { r[7].clone() } else { r[3].clone() };
            Row::new(vec![
                Cell::from(letter(i).to_string())
                    .style(Style::default().fg(COLOURS[i % COLOURS.len()])),
                Cell::from(r[0].clone()),
                Cell::from(r[1].clone()),
                Cell::from(r[2].clone()),
                Cell::from(drift),
                Cell::from(r[4].clone()),
                Cell::from(r[5].clone()),
                Cell::from(r[6].clone()),
            ])
            .style(style)
        })
        .collect();
    let t = Table::new(
        trs,
        [
            Constraint::Length(1),
            Constraint::Length(10),
            Constraint::Length(6),
            Constraint::Length(8),
            Constraint::Min(12),
            Constraint::Length(7),
            Constraint::Length(6),
            Constraint::Length(6),
        ],
    )
    .header(header)
    .block(Block::default().borders(Borders::ALL).title(" walkers "));
    f.render_widget(t, body[1]);
    let footer = match &st.record_error {
        Some(e) => Span::styled(
            format!(" RECORDING FAILED: {e}"),
            Style::default().fg(Color::Red),
        ),
        None => Span::raw(format!(
            " q quit   {} messages, {} repeated (left out)",
            b.received, b.duplicates
        )),
    };
    f.render_widget(Paragraph::new(Line::from(footer)), rows[2]);
}

/// A walker on the canvas: its track, colour, last position and letter.
type WalkerTrack = (Vec<(f64, f64)>, Color, (f64, f64), char);

fn draw_tracks(f: &mut Frame, st: &PostState, r: Rect) {
    let b = &st.board;
    let (mut x0, mut x1, mut y0, mut y1) = (-5.0f64, 5.0f64, -5.0f64, 5.0f64);
    for w in b.walkers.values() {
        for (x, y) in &w.track {
            x0 = x0.min(*x);
            x1 = x1.max(*x);
            y0 = y0.min(*y);
            y1 = y1.max(*y);
        }
    }
    // Equal metres both ways: a cell is about twice as tall as wide.
    let (cols, rows) = (
        r.width.saturating_sub(2).max(1) as f64,
        r.height.saturating_sub(2).max(1) as f64,
    );
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let per_col = ((x1 - x0) / cols).max((y1 - y0) / (rows * 2.0)) * 1.1;
    let (hw, hh) = (per_col * cols / 2.0, per_col * rows);
    let tracks: Vec<WalkerTrack> = b
        .walkers
        .values()
        .enumerate()
        .map(|(i, w)| {
            (
                w.track.clone(),
                COLOURS[i % COLOURS.len()],
                w.track.last().copied().unwrap_or((0.0, 0.0)),
                letter(i),
            )
        })
        .collect();
    let canvas = Canvas::default()
        .block(
            Block::default()
                .borders(Borders::ALL)
                .title(" tracks (m from the shared start) "),
        )
        .x_bounds([cx - hw, cx + hw])
        .y_bounds([cy - hh, cy + hh])
        .paint(move |ctx| {
            for (pts, c, _, _) in &tracks {
                ctx.draw(&Points {
                    coords: pts,
                    color: *c,
                });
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
                        l.to_string(),
                        Style::default().fg(*c).add_modifier(Modifier::BOLD),
                    ),
                );
            }
        });
    f.render_widget(canvas, r);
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
    let r = (|| -> std::io::Result<()> {
        loop {
            {
                let g = post.lock();
                let now = post.now_s();
                terminal
                    .draw(|f| draw(f, &g, now, cfg))
                    .map_err(|e| std::io::Error::other(e.to_string()))?;
            }
            if stop.load(Ordering::Relaxed)
                || duration.is_some_and(|d| start.elapsed().as_secs_f64() >= d)
            {
                return Ok(());
            }
            if event::poll(Duration::from_millis(250))?
                && let Event::Key(k) = event::read()?
                && k.kind == KeyEventKind::Press
                && matches!(k.code, KeyCode::Char('q') | KeyCode::Esc)
            {
                return Ok(());
            }
        }
    })();
    ratatui::try_restore()?;
    r
}

#[cfg(test)]
mod tests {
    use super::*;
    use ratatui::Terminal;
    use ratatui::backend::TestBackend;

    fn screen(term: &Terminal<TestBackend>) -> String {
        term.backend()
            .buffer()
            .content()
            .iter()
            .map(|c| c.symbol())
            .collect()
    }

    #[test]
    fn the_post_shows_every_walker_and_the_alarms() {
        let mut st = PostState::default();
        st.board.team = "t".into();
        st.link = PostLink::Subscribed;
        for (w, drift) in [("w1", "DRIFT OK"), ("w2", "TRACK UNRELIABLE: no footfall")] {
            for seq in 1..=3u64 {
                let m = serde_json::json!({
                    "walker": w, "team": "t", "session": "s", "seq": seq, "kind": "footfall",
                    "t_utc": "2026-12-16T12:00:00.000Z", "t_s": seq as f64, "steps": seq,
                    "distance_m": seq as f64, "x_m": seq as f64, "y_m": 1.0, "z_m": 0.0,
                    "heading_deg": 0.0, "pos_sigma_m": 0.1, "drift": drift, "motion": "walk",
                    "link": "ok", "queued": 0
                });
                st.board.on_message(
                    &format!("pdr/v1/t/{w}/state"),
                    m.to_string().as_bytes(),
                    0.0,
                );
            }
        }
        let mut term = Terminal::new(TestBackend::new(120, 30)).unwrap();
        term.draw(|f| draw(f, &st, 1.0, &TeamConfig::default()))
            .unwrap();
        let text = screen(&term);
        assert!(text.contains("w1") && text.contains("w2"), "{text}");
        assert!(text.contains("ALARM: w2 TRACK UNRELIABLE"), "{text}");
        // Silent: no message for longer than silent_after_s.
        term.draw(|f| draw(f, &st, 60.0, &TeamConfig::default()))
            .unwrap();
        let text = screen(&term);
        assert!(text.contains("w1 SILENT 60 s"), "{text}");
    }
}
