//! Windows over the screen: help, the loop table, confirmations.

use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Clear, Paragraph};

use super::*;

pub(super) fn centered(area: Rect, w: u16, h: u16) -> Rect {
    let w = w.min(area.width);
    let h = h.min(area.height);
    Rect::new(
        area.x + (area.width - w) / 2,
        area.y + (area.height - h) / 2,
        w,
        h,
    )
}

pub(super) fn draw_help(f: &mut Frame, area: Rect) {
    let keys = [
        ("q", "quit (asks while recording)"),
        ("space", "pause / resume a replay"),
        ("+ -", "zoom in / out"),
        ("arrows", "pan"),
        ("f", "fit the whole track"),
        ("c", "centre on the current position"),
        ("m", "mark: a loop's start, then its end"),
        ("l", "the loop table (show / hide)"),
        ("e", "export the recording (local frame)"),
        ("r", "reset the origin here (asks)"),
        ("?", "this help; any key closes it"),
    ];
    let lines: Vec<Line> = keys
        .iter()
        .map(|(k, d)| {
            Line::from(vec![
                Span::styled(format!(" {k:<7}"), bold()),
                Span::raw(*d),
            ])
        })
        .collect();
    let r = centered(area, 48, keys.len() as u16 + 2);
    f.render_widget(Clear, r);
    f.render_widget(
        Paragraph::new(lines).block(Block::default().borders(Borders::ALL).title(" keys ")),
        r,
    );
}

pub(super) fn draw_loops(f: &mut Frame, app: &App, area: Rect) {
    let mut lines = vec![Line::from(Span::styled(
        " #  dir   X_e m  Y_e m    D m   E_a m  E_r %",
        bold(),
    ))];
    let shown = app.loops.len().saturating_sub(8);
    for (k, l) in app.loops.iter().enumerate().skip(shown) {
        lines.push(Line::from(format!(
            "{:>2}  {:<4}{:>6.2} {:>6.2} {:>6.1} {:>6.2} {:>6.2}",
            k + 1,
            match l.direction {
                crate::walk::loops::Turn::Cw => "CW",
                crate::walk::loops::Turn::Ccw => "CCW",
            },
            l.x_e_m,
            l.y_e_m,
            l.d_m,
            l.e_a_m,
            l.e_r_pct
        )));
    }
    let (ea, er) = crate::walk::loops::averages(&app.loops);
    lines.push(Line::from(Span::styled(
        // Under the E_a and E_r columns, whatever the count's width.
        format!(
            "{:<29}{ea:>6.2} {er:>6.2}",
            format!("average ({})", app.loops.len())
        ),
        bold(),
    )));
    let h = lines.len() as u16 + 2;
    // Inside the track's border: clear of the right edge and of the key bar.
    let r = Rect::new(
        area.x + area.width.saturating_sub(52),
        area.y + area.height.saturating_sub(h + 2),
        50.min(area.width.saturating_sub(2)),
        h.min(area.height.saturating_sub(3)),
    );
    f.render_widget(Clear, r);
    f.render_widget(
        Paragraph::new(lines).block(Block::default().borders(Borders::ALL).title(" loops ")),
        r,
    );
}

pub(super) fn draw_confirm(f: &mut Frame, app: &App, c: Confirm, area: Rect) {
    let q = match c {
        Confirm::Quit => "Recording. Quit and close the recording?",
        Confirm::ResetOrigin => "Reset the origin to the current position?",
    };
    let r = centered(area, 46, 4);
    f.render_widget(Clear, r);
    f.render_widget(
        Paragraph::new(vec![
            Line::from(q),
            Line::from(Span::styled("y = yes, any other key = no", bold())),
        ])
        .block(
            Block::default()
                .borders(Borders::ALL)
                .title(" confirm ")
                .style(level_style(app, Level::Warn)),
        ),
        r,
    );
}
