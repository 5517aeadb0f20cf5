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
    term.draw(|f| draw(f, &st, 1.0, &TeamConfig::default(), &PostView::default()))
        .unwrap();
    let text = screen(&term);
    assert!(text.contains("w1") && text.contains("w2"), "{text}");
    assert!(text.contains("ALARM: w2 TRACK UNRELIABLE"), "{text}");
    // Silent: no message for longer than silent_after_s.
    term.draw(|f| draw(f, &st, 60.0, &TeamConfig::default(), &PostView::default()))
        .unwrap();
    let text = screen(&term);
    assert!(text.contains("w1 SILENT 60 s"), "{text}");
}

fn state_msg(w: &str, seq: u64, x: f64, y: f64) -> Vec<u8> {
    serde_json::json!({
        "walker": w, "team": "t", "session": "s", "seq": seq, "kind": "footfall",
        "t_utc": "2026-12-16T12:00:00.000Z", "t_s": seq as f64, "steps": seq,
        "distance_m": seq as f64, "x_m": x, "y_m": y, "z_m": 0.0,
        "heading_deg": 0.0, "pos_sigma_m": 0.1, "drift": "DRIFT OK", "motion": "walk",
        "link": "ok", "queued": 0
    })
    .to_string()
    .into_bytes()
}

#[test]
fn marks_are_unique_for_any_number_of_walkers() {
    assert_eq!(
        (mark(0), mark(25), mark(26), mark(27), mark(701), mark(702)),
        (
            "A".into(),
            "Z".into(),
            "AA".into(),
            "AB".into(),
            "ZZ".into(),
            "AAA".into()
        )
    );
    let all: std::collections::HashSet<String> = (0..5000).map(mark).collect();
    assert_eq!(all.len(), 5000);
}

#[test]
fn an_outlier_does_not_blank_the_map_and_the_table_scrolls() {
    let mut st = PostState::default();
    st.board.team = "t".into();
    for k in 0..40u64 {
        let w = format!("w{k:02}");
        for seq in 1..=5 {
            st.board.on_message(
                &format!("pdr/v1/t/{w}/state"),
                &state_msg(&w, seq, seq as f64, k as f64 * 0.1),
                0.0,
            );
        }
    }
    // One walker a thousand kilometres away.
    st.board.on_message(
        "pdr/v1/t/far/state",
        &state_msg("far", 1, 999_000.0, 0.0),
        0.0,
    );
    let mut term = Terminal::new(TestBackend::new(120, 30)).unwrap();
    let mut view = PostView::default();
    term.draw(|f| draw(f, &st, 1.0, &TeamConfig::default(), &view))
        .unwrap();
    let text = screen(&term);
    assert!(text.contains("1 off the map"), "{text}");
    // The team is drawn (Braille dots), not squeezed into one cell.
    let dots = text
        .chars()
        .filter(|c| ('\u{2801}'..='\u{28ff}').contains(c))
        .count();
    assert!(dots > 10, "{dots} dots: {text}");
    assert!(text.contains("walkers 1-"), "{text}");
    assert!(!text.contains("w39"), "{text}");
    // Scrolled to the end: the last walkers show, with their two-letter marks
    // never needed here but the table's own.
    for _ in 0..50 {
        view.on_key(KeyCode::Char('j'), 41, 10.0);
    }
    term.draw(|f| draw(f, &st, 1.0, &TeamConfig::default(), &view))
        .unwrap();
    let text = screen(&term);
    assert!(text.contains("AO w39"), "{text}");
    // Zoom and fit.
    assert!(view.on_key(KeyCode::Char('+'), 41, 10.0));
    assert!(view.zoom > 1.0);
    view.on_key(KeyCode::Left, 41, 10.0);
    view.on_key(KeyCode::Char('f'), 41, 10.0);
    assert_eq!((view.zoom, view.pan_m), (1.0, (0.0, 0.0)));
    assert!(!view.on_key(KeyCode::Char('q'), 41, 10.0));
}

#[test]
fn the_missing_count_is_not_cut() {
    let mut st = PostState::default();
    st.board.team = "t".into();
    st.board
        .on_message("pdr/v1/t/w1/state", &state_msg("w1", 1, 0.0, 0.0), 0.0);
    st.board
        .on_message("pdr/v1/t/w1/state", &state_msg("w1", 100, 1.0, 0.0), 0.0);
    let mut term = Terminal::new(TestBackend::new(120, 20)).unwrap();
    term.draw(|f| draw(f, &st, 1.0, &TeamConfig::default(), &PostView::default()))
        .unwrap();
    let text = screen(&term);
    assert!(text.contains("0 (98 missing)"), "{text}");
}
