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
        ("!", "MAYDAY: call for help (! again to confirm)"),
        ("x", "cancel an alarm or a mayday (asks)"),
        ("p", "answer the post's roll call (PAR)"),
        ("k", "acknowledge the post's orders"),
        ("i", "check in at a known point (then its number)"),
        (
            "w",
            "the way: to the walker the post sent it for, back to the start, off",
        ),
        ("any", "in a pre-alarm: you are fine"),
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
        Confirm::Mayday => "MAYDAY: call for help? (! again or y)",
        Confirm::CancelAlarm => "Cancel the alarm: you are fine?",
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

/// The alarm, across the top of the body where it cannot be missed: amber for the
/// pre-alarm, red for the alarm and the mayday, with what ends it.
pub(super) fn draw_alarm(f: &mut Frame, app: &App, a: &crate::alarm::AlarmState, area: Rect) {
    use crate::alarm::AlarmLevel;
    let (text, level) = match a.level {
        AlarmLevel::Quiet => return,
        AlarmLevel::PreAlarm => (
            format!(
                "PRE-ALARM: no motion for {:.0} s. Move, or press any key if you are fine.",
                a.still_s
            ),
            Level::Warn,
        ),
        AlarmLevel::Alarm => (
            format!(
                "ALARM since {:.0} s into the walk{}. x cancels it when you are fine.",
                a.since_t_s.unwrap_or(a.t_s),
                if a.still_s >= 1.0 {
                    format!(": no motion for {:.0} s", a.still_s)
                } else {
                    ", moving again".to_string()
                }
            ),
            Level::Alarm,
        ),
        AlarmLevel::Mayday => (
            "MAYDAY called. x cancels it when you are safe.".to_string(),
            Level::Alarm,
        ),
    };
    let r = Rect::new(
        area.x,
        area.y + 1,
        area.width,
        3.min(area.height.saturating_sub(1)),
    );
    f.render_widget(Clear, r);
    f.render_widget(
        Paragraph::new(Line::from(Span::styled(
            text,
            level_style(app, level).add_modifier(Modifier::BOLD | Modifier::REVERSED),
        )))
        .block(
            Block::default()
                .borders(Borders::ALL)
                .title(" ALARM (not a certified PASS device) ")
                .style(level_style(app, level)),
        ),
        r,
    );
}

/// The post's orders still open, below the alarm's place: what the post asks and the key
/// that answers it.
pub(super) fn draw_orders(f: &mut Frame, app: &App, st: &crate::live::LiveState, area: Rect) {
    let open = st.open_orders();
    if open.is_empty() || area.height < 8 {
        return;
    }
    let lines: Vec<Line> = open
        .iter()
        .take(3)
        .map(|o| {
            let key = match o.order.as_str() {
                "roll-call" => "  p answers",
                "evacuate" => "  k acknowledges",
                _ => "  k clears",
            };
            Line::from(Span::styled(
                format!("{}{key}", crate::files::printable(&o.words())),
                level_style(app, Level::Warn).add_modifier(Modifier::BOLD),
            ))
        })
        .collect();
    let top = if st.alarm.level == crate::alarm::AlarmLevel::Quiet {
        1
    } else {
        4
    };
    let h = (lines.len() as u16 + 2).min(area.height.saturating_sub(top + 1));
    let r = Rect::new(area.x, area.y + top, area.width, h);
    f.render_widget(Clear, r);
    f.render_widget(
        Paragraph::new(lines).block(
            Block::default()
                .borders(Borders::ALL)
                .title(" from the command post ")
                .style(level_style(app, Level::Warn)),
        ),
        r,
    );
}
