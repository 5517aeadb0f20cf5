//! The figures panel: steps and distance as large as the layout allows, motion,
//! drift and integrity, the heading aids, the link.

use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::style::{Color, Modifier};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Paragraph};

use super::*;

/// Splits `text` into lines of at most `w` characters, at spaces where it can.
pub(super) fn wrap_words(text: &str, w: usize) -> Vec<String> {
    let mut out = Vec::new();
    let mut line = String::new();
    for word in text.split(' ') {
        let mut word = word.to_string();
        while word.chars().count() > w {
            if !line.is_empty() {
                out.push(std::mem::take(&mut line));
            }
            let head: String = word.chars().take(w).collect();
            word = word.chars().skip(w).collect();
            out.push(head);
        }
        let need = line.chars().count() + usize::from(!line.is_empty()) + word.chars().count();
        if need > w && !line.is_empty() {
            out.push(std::mem::take(&mut line));
        }
        if !line.is_empty() {
            line.push(' ');
        }
        line.push_str(&word);
    }
    if !line.is_empty() || out.is_empty() {
        out.push(line);
    }
    out
}

pub(super) fn short_name(p: &str) -> String {
    std::path::Path::new(p)
        .file_name()
        .map_or_else(|| p.to_string(), |n| n.to_string_lossy().into_owned())
}

pub(super) fn draw_panel(
    f: &mut Frame,
    app: &App,
    st: &LiveState,
    way: Option<&super::super::ShownWay>,
    r: Rect,
) {
    let sn = &st.snapshot;
    let c = &app.cfg;
    let inner_w = r.width.saturating_sub(2) as usize;
    let mut lines: Vec<Line> = Vec::new();
    // The figures as large as the panel allows: 5-row digits when it is tall enough
    // for both figures and the status below them, else 3-row ones.
    let tall = r.height >= 36;
    // Figures side by side when they fit on the panel together, else one under the
    // other; each as large as it fits.
    let figures = |figs: &[(&str, String)], lines: &mut Vec<Line>| {
        const GAP: usize = 3;
        let rows_of = |v: &str| -> Vec<String> {
            if tall && tall_width(v) <= inner_w {
                tall_digits(v).to_vec()
            } else if big_width(v) <= inner_w {
                big(v).to_vec()
            } else {
                vec![v.to_string()]
            }
        };
        // Several figures: side by side in the largest digits they all fit in.
        let fit = |w: fn(&str) -> usize| {
            figs.iter()
                .map(|(l, v)| w(v).max(l.chars().count()))
                .sum::<usize>()
                + GAP * figs.len().saturating_sub(1)
                <= inner_w
        };
        let side: Option<Vec<Vec<String>>> = if figs.len() < 2 {
            None
        } else if tall && fit(tall_width) {
            Some(figs.iter().map(|(_, v)| tall_digits(v).to_vec()).collect())
        } else if fit(big_width) {
            Some(figs.iter().map(|(_, v)| big(v).to_vec()).collect())
        } else {
            None
        };
        match side {
            Some(glyphs) => {
                let widths: Vec<usize> = figs
                    .iter()
                    .zip(&glyphs)
                    .map(|((l, _), g)| g[0].chars().count().max(l.chars().count()) + GAP)
                    .collect();
                let head: String = figs
                    .iter()
                    .zip(&widths)
                    .map(|((l, _), w)| format!("{l:<w$}"))
                    .collect();
                lines.push(Line::from(Span::styled(
                    head.trim_end().to_string(),
                    fg(app, Color::Cyan),
                )));
                for r in 0..glyphs[0].len() {
                    let row: String = glyphs
                        .iter()
                        .zip(&widths)
                        .map(|(g, w)| format!("{:<w$}", g[r]))
                        .collect();
                    lines.push(Line::from(Span::styled(row.trim_end().to_string(), bold())));
                }
            }
            None => {
                for (label, value) in figs {
                    lines.push(Line::from(Span::styled(
                        label.to_string(),
                        fg(app, Color::Cyan),
                    )));
                    for row in rows_of(value) {
                        lines.push(Line::from(Span::styled(row, bold())));
                    }
                }
            }
        }
    };
    let steps_label = if sn.aligned {
        format!("STEPS  {}", sn.motion.name().to_uppercase())
    } else {
        "STEPS".to_string()
    };
    figures(
        &[
            (steps_label.as_str(), format!("{}", sn.steps)),
            ("FLOOR", format!("{}", sn.floor)),
        ],
        &mut lines,
    );
    figures(
        &[("DISTANCE m", format!("{:.1}", sn.distance_m))],
        &mut lines,
    );
    lines.push(Line::from(format!(
        "speed {:.1} m/s  cadence {:.0}/min",
        sn.speed_mps, sn.cadence_spm
    )));
    let p = sn.position_n - app.origin;
    lines.push(Line::from(format!(
        "at x {:.1} y {:.1} z {:.1} m",
        p.x, p.y, p.z
    )));
    // Drift.
    let h_sig = sn.drift.heading_sigma_rad.to_degrees();
    let p_sig = sn.drift.position_sigma_m;
    let age = sn.drift.since_bias_update_s;
    let th = c.drift();
    let [lh, lp, la] = crate::nav::drift::drift_levels(sn, &th);
    let (word, worst) = crate::nav::drift::drift_word(sn, &st.link.heard(), &th);
    // The word never runs off the panel: a long reason goes on as many lines as it
    // needs.
    for chunk in wrap_words(&word, inner_w.max(1)) {
        lines.push(Line::from(Span::styled(
            format!("{chunk:<w$}", w = inner_w),
            level_style(app, worst).add_modifier(Modifier::REVERSED),
        )));
    }
    // The tablet is transmitting: the walker sees it, and how the uplink stands.
    if let Some(u) = &st.link.uplink {
        let lvl = if u.alarming() {
            Level::Alarm
        } else if u.queued > 0 || !matches!(u.state, crate::uplink::UplinkState::Connected) {
            Level::Warn
        } else {
            Level::Ok
        };
        for chunk in wrap_words(&u.line(), inner_w.max(1)) {
            lines.push(Line::from(Span::styled(chunk, level_style(app, lvl))));
        }
    }
    // On the TAK map: how the CoT link stands.
    if let Some(c) = &st.link.cot {
        let lvl = if c.alarming() {
            Level::Alarm
        } else if !matches!(c.state, crate::uplink::cot::CotState::Connected) {
            Level::Warn
        } else {
            Level::Ok
        };
        for chunk in wrap_words(&c.line(), inner_w.max(1)) {
            lines.push(Line::from(Span::styled(chunk, level_style(app, lvl))));
        }
    }
    // GNSS: the receiver (live), what the fixes did, and where the walk is on the earth.
    let gnss_text = match &st.link.gnss {
        Some(v) => Some(v.line(&sn.gnss)),
        None if sn.gnss.received > 0 => Some(format!(
            "GNSS {}; GEO {}",
            crate::session::gnss::fixes_word(&sn.gnss),
            sn.gnss.geo_word()
        )),
        None => None,
    };
    if let Some(text) = gnss_text {
        let lvl = match &st.link.gnss {
            Some(v) if !v.connected => Level::Warn,
            _ => Level::Ok,
        };
        for chunk in wrap_words(&text, inner_w.max(1)) {
            lines.push(Line::from(Span::styled(chunk, level_style(app, lvl))));
        }
    }
    if sn.moving_start {
        for chunk in wrap_words("MOVING START: stand still 2 s", inner_w.max(1)) {
            lines.push(Line::from(Span::styled(
                chunk,
                level_style(app, Level::Warn),
            )));
        }
    }
    lines.push(Line::from(vec![
        Span::raw("heading "),
        Span::styled(format!("±{h_sig:.1}°"), level_style(app, lh)),
        Span::raw("  pos "),
        Span::styled(format!("±{p_sig:.1} m"), level_style(app, lp)),
    ]));
    // The honest confidence: the 95 % radius (on the earth with an origin, as the
    // team and the TAK map get it) and its level.
    let u = crate::nav::uncertainty::on_earth(
        &sn.drift.uncertainty,
        app.export
            .origin()
            .map(|_| app.nav.uncertainty.typed_origin_error()),
        sn.gnss.georef.as_ref(),
    );
    let conf = crate::nav::uncertainty::Confidence::of(u.ce95_m());
    let conf_level = match conf {
        crate::nav::uncertainty::Confidence::High => Level::Ok,
        crate::nav::uncertainty::Confidence::Medium => Level::Warn,
        _ => Level::Alarm,
    };
    if sn.aligned {
        lines.push(Line::from(vec![
            Span::raw("confidence "),
            Span::styled(
                format!("{} ±{:.1} m (95%)", conf.name(), u.ce95_m()),
                level_style(app, conf_level),
            ),
        ]));
    }
    if let Some(way) = way {
        lines.push(Line::from(vec![
            Span::styled(
                format!("{} ", way.title),
                bold().add_modifier(Modifier::REVERSED),
            ),
            Span::styled(way.way.line_to(&way.end), bold()),
        ]));
    }
    let b = sn.drift.gyro_bias_rps;
    lines.push(Line::from(format!(
        "bias {:+.3} {:+.3} {:+.3}°/s",
        b[0].to_degrees(),
        b[1].to_degrees(),
        b[2].to_degrees()
    )));
    lines.push(Line::from(vec![
        Span::raw("bias update "),
        Span::styled(format!("{age:.0} s ago"), level_style(app, la)),
        if sn.standstill {
            Span::styled("  STILL", bold().add_modifier(Modifier::REVERSED))
        } else {
            Span::raw("")
        },
    ]));
    let ha = sn.drift.heading_aids;
    if ha.hde_on || ha.mag_on {
        let mut parts = Vec::new();
        if ha.hde_on {
            parts.push(match ha.hde_last_t_s {
                Some(t) => format!("HDE {} upd, {:.0} s ago", ha.hde_updates, sn.t_s - t),
                None => "HDE on, no update yet".to_string(),
            });
        }
        if ha.mag_on {
            let n = ha.mag_updates + ha.mag_rejected;
            parts.push(format!(
                "MAG rej {:.0}%",
                if n > 0 {
                    100.0 * ha.mag_rejected as f64 / n as f64
                } else {
                    0.0
                }
            ));
        }
        lines.push(Line::from(parts.join("  ")));
    }
    // Link.
    let l = &st.link;
    let ll = match l.state {
        LinkState::Connected | LinkState::Stopped => Level::Ok,
        LinkState::Connecting | LinkState::NoData => Level::Warn,
        LinkState::Lost => Level::Alarm,
    };
    let state = if l.source == "replay" && l.state == LinkState::Stopped {
        "end".to_string()
    } else {
        l.state.label().to_string()
    };
    // No samples arriving: no rate, whatever the last second's was.
    let rate = if matches!(
        l.state,
        LinkState::Lost | LinkState::NoData | LinkState::Connecting
    ) {
        0.0
    } else {
        l.rate_hz
    };
    lines.push(Line::from(vec![
        Span::styled(format!("LINK {state}"), level_style(app, ll)),
        Span::raw(format!("  {rate:.0}/s  n {}", l.samples)),
    ]));
    let errs = l.bad_checksums + l.dropped_packets + l.garbled_lines;
    lines.push(Line::from(vec![Span::styled(
        format!(
            "chk {}  drop {}  text {}  sat {}",
            l.bad_checksums, l.dropped_packets, l.garbled_lines, l.saturated
        ),
        level_style(app, if errs > 0 { Level::Warn } else { Level::Ok }),
    )]));
    // What must be seen: before the extras that a short screen cuts.
    for a in l.alerts() {
        lines.push(Line::from(Span::styled(
            a.to_string(),
            level_style(app, Level::Alarm),
        )));
    }
    if l.source == "serial" {
        lines.push(Line::from(vec![Span::styled(
            if l.clock.restarts + l.clock.bad_times > 0 {
                format!(
                    "last {}  reconn {}  reset {}  badt {}",
                    age_text(l.last_sample_age_s),
                    l.reconnects,
                    l.clock.restarts,
                    l.clock.bad_times
                )
            } else {
                format!(
                    "last {}  reconn {}",
                    age_text(l.last_sample_age_s),
                    l.reconnects
                )
            },
            level_style(app, ll),
        )]));
        if let Some(e) = l.last_error.as_ref().filter(|_| ll != Level::Ok) {
            lines.push(Line::from(Span::styled(e.clone(), level_style(app, ll))));
        }
    }
    if let Some(p) = &l.recording {
        lines.push(Line::from(format!(
            "REC {} ({} rows)",
            short_name(&p.display().to_string()),
            l.recorded_rows
        )));
    }
    // Extras, for taller screens.
    lines.push(Line::from(format!(
        "stride {:.2} m  3-D {:.1} m",
        sn.stride_length_m, sn.distance_3d_m
    )));
    if !app.marks.is_empty() {
        lines.push(Line::from(format!("marks {}", app.marks.len())));
    }
    let block = Block::default().borders(Borders::ALL).title(" pdr ");
    f.render_widget(Paragraph::new(fit_lines(lines, inner_w)).block(block), r);
}

/// "12.3 s ago", "never".
fn age_text(age_s: f64) -> String {
    if age_s.is_finite() {
        format!("{age_s:.1} s ago")
    } else {
        "never".into()
    }
}

/// No line is ever cut: a line wider than the panel goes on as many lines as it needs
/// (between its spans where it can, inside a span at spaces where it must).
pub(super) fn fit_lines(lines: Vec<Line<'static>>, w: usize) -> Vec<Line<'static>> {
    let w = w.max(1);
    let mut out = Vec::new();
    for line in lines {
        if line.width() <= w {
            out.push(line);
            continue;
        }
        let mut cur: Vec<Span<'static>> = Vec::new();
        let mut cur_w = 0;
        for span in line.spans {
            let sw = span.width();
            if cur_w + sw <= w {
                cur_w += sw;
                cur.push(span);
                continue;
            }
            if !cur.is_empty() {
                out.push(Line::from(std::mem::take(&mut cur)));
            }
            let text = span.content.trim_start().to_string();
            if text.chars().count() <= w {
                cur_w = text.chars().count();
                cur.push(Span::styled(text, span.style));
            } else {
                let mut parts = wrap_words(&text, w);
                let last = parts.pop().unwrap_or_default();
                for p in parts {
                    out.push(Line::from(Span::styled(p, span.style)));
                }
                cur_w = last.chars().count();
                cur.push(Span::styled(last, span.style));
            }
        }
        if !cur.is_empty() {
            out.push(Line::from(cur));
        }
    }
    out
}
