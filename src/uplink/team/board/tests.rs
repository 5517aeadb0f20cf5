use super::*;

fn msg(walker: &str, seq: u64, steps: u64) -> StateMessage {
    StateMessage {
        walker: walker.into(),
        team: "t".into(),
        session: "s1".into(),
        seq,
        kind: "footfall".into(),
        t_utc: "2026-12-16T12:00:00.000Z".into(),
        t_s: seq as f64,
        steps,
        distance_m: steps as f64 * 1.4,
        x_m: seq as f64,
        y_m: 0.0,
        z_m: 0.0,
        heading_deg: 0.0,
        pos_sigma_m: 0.1,
        z_sigma_m: None,
        ce95_m: None,
        le95_m: None,
        replay: false,
        drift: "DRIFT OK".into(),
        motion: "walk".into(),
        link: "ok".into(),
        queued: 0,
        lat: None,
        lon: None,
        alt_m: None,
        how: None,
        floor: None,
        alarm: None,
        answer: None,
    }
}

#[test]
fn duplicates_and_foreign_messages_are_left_out() {
    let mut b = TeamBoard::new("t");
    let j = |m: &StateMessage| serde_json::to_vec(m).unwrap();
    let topic = "pdr/v1/t/w1/state";
    assert_eq!(
        b.on_message(topic, &j(&msg("w1", 1, 1)), 0.0),
        Received::State("w1".into())
    );
    assert_eq!(
        b.on_message(topic, &j(&msg("w1", 1, 1)), 0.1),
        Received::Duplicate
    );
    assert_eq!(
        b.on_message(topic, &j(&msg("w1", 2, 2)), 0.2),
        Received::State("w1".into())
    );
    // Another walker's message under w1's topic, another team, garbage.
    assert!(matches!(
        b.on_message(topic, &j(&msg("w2", 3, 3)), 0.3),
        Received::Refused(_)
    ));
    assert!(matches!(
        b.on_message("pdr/v1/u/w1/state", &j(&msg("w1", 3, 3)), 0.3),
        Received::Refused(_)
    ));
    assert!(matches!(
        b.on_message(topic, b"{", 0.3),
        Received::Refused(_)
    ));
    let w = &b.walkers["w1"];
    assert_eq!((w.messages, w.last.steps, w.track.len()), (2, 2, 2));
    assert_eq!(w.missing(), 0);
    // A gap is counted, and filled when the message comes late.
    b.on_message(topic, &j(&msg("w1", 5, 5)), 0.4);
    assert_eq!(b.walkers["w1"].missing(), 2);
    b.on_message(topic, &j(&msg("w1", 4, 4)), 0.5);
    assert_eq!(b.walkers["w1"].missing(), 1);
    let w = &b.walkers["w1"];
    assert_eq!(b.duplicates, 1);
    let cfg = TeamConfig::default();
    assert_eq!(b.alarm(w, 1.0, &cfg), None);
    assert_eq!(b.alarm(w, 10.0, &cfg), Some(Alarm::Silent(9.5)));
}

fn j(m: &StateMessage) -> Vec<u8> {
    serde_json::to_vec(m).unwrap()
}

#[test]
fn the_newest_state_wins_and_late_ones_stay_off_the_map() {
    let mut b = TeamBoard::new("t");
    let topic = "pdr/v1/t/w1/state";
    b.on_message(topic, &j(&msg("w1", 10, 10)), 0.0);
    b.on_message(topic, &j(&msg("w1", 5, 5)), 0.1);
    let w = &b.walkers["w1"];
    assert_eq!(
        (w.last.seq, w.last.steps, w.late, w.track.len()),
        (10, 10, 1, 1)
    );
    // Joined at seq 10: 1-9 were before the post, 5 came late; 6-9 are not missing.
    assert_eq!(w.missing(), 0);
    b.on_message(topic, &j(&msg("w1", 13, 13)), 0.2);
    assert_eq!(b.walkers["w1"].missing(), 2);
}

#[test]
fn seqs_at_the_end_of_the_range_and_beyond_belief_are_refused() {
    let mut b = TeamBoard::new("t");
    let topic = "pdr/v1/t/w1/state";
    for seq in [u64::MAX, u64::MAX - 1, 0] {
        assert!(matches!(
            b.on_message(topic, &j(&msg("w1", seq, 1)), 0.0),
            Received::Refused(Refusal::Invalid(_))
        ));
    }
    b.on_message(topic, &j(&msg("w1", 1, 1)), 0.0);
    assert!(matches!(
        b.on_message(topic, &j(&msg("w1", 1 << 40, 1)), 0.0),
        Received::Refused(_)
    ));
    assert_eq!(b.walkers["w1"].missing(), 0);
    assert_eq!(b.refused["invalid"], 4);
}

#[test]
fn what_a_message_says_is_checked_before_it_is_stored() {
    let mut b = TeamBoard::new("t");
    let topic = "pdr/v1/t/w1/state";
    let mut bad = Vec::new();
    let mut m = msg("w1", 1, 1);
    m.drift = "\u{1b}[2J\u{7}".into();
    bad.push(m);
    let mut m = msg("w1", 1, 1);
    m.x_m = 1e308;
    bad.push(m);
    let mut m = msg("w1", 1, 1);
    m.lat = Some(1000.0);
    m.lon = Some(0.0);
    bad.push(m);
    let mut m = msg("w1", 1, 1);
    m.t_utc = "yesterday <b>".into();
    bad.push(m);
    let mut m = msg("w1", 1, 1);
    m.session = "s".repeat(500_000);
    bad.push(m);
    for m in &bad {
        assert!(
            matches!(b.on_message(topic, &j(m), 0.0), Received::Refused(_)),
            "{m:?}"
        );
    }
    // Claims to be w1 on evil's topic; w1 on another team's.
    let r = b.on_message("pdr/v1/t/evil/state", &j(&msg("w1", 1, 1)), 0.0);
    assert!(matches!(r, Received::Refused(Refusal::Forged(_))), "{r:?}");
    let mut m = msg("w1", 1, 1);
    m.team = "u".into();
    assert!(matches!(
        b.on_message(topic, &j(&m), 0.0),
        Received::Refused(Refusal::Forged(_))
    ));
    // A control character in the topic's walker name.
    assert!(matches!(
        b.on_message("pdr/v1/t/w\u{1b}1/state", &j(&msg("w\u{1b}1", 1, 1)), 0.0),
        Received::Refused(Refusal::Topic(_))
    ));
    assert!(matches!(
        b.on_message(topic, &vec![b' '; 2 << 20], 0.0),
        Received::Refused(Refusal::Oversized(_))
    ));
    assert!(b.walkers.is_empty());
    assert_eq!(b.refused_total(), 9);
}

#[test]
fn memory_stays_bounded_whatever_is_sent() {
    let mut b = TeamBoard::new("t");
    let topic = "pdr/v1/t/w1/state";
    // Many sessions: only the last few are kept.
    for k in 0..200 {
        let mut m = msg("w1", 1, 1);
        m.session = format!("s{k:062}");
        b.on_message(topic, &j(&m), k as f64);
    }
    assert!(b.walkers["w1"].sessions.len() <= SESSIONS_KEPT);
    // A long session: the seq window and the track stay bounded, duplicates still
    // caught within the window.
    let mut b = TeamBoard::new("t");
    for seq in 1..=50_000 {
        b.on_message(topic, &j(&msg("w1", seq, seq)), 0.0);
    }
    b.on_message(topic, &j(&msg("w1", 49_000, 1)), 0.0);
    let w = &b.walkers["w1"];
    assert_eq!(b.duplicates, 1);
    assert!(w.sessions["s1"].seen.len() <= SEQ_WINDOW);
    assert!(w.track.len() <= TRACK_KEPT);
    assert_eq!((w.missing(), w.last.seq), (0, 50_000));
}
fn state_of(b: &TeamBoard) -> (String, u64) {
    let w = &b.walkers["w1"];
    (w.last.session.clone(), w.last.seq)
}

#[test]
fn a_forged_seq_jump_never_pins_the_walker() {
    let mut b = TeamBoard::new("t");
    let topic = "pdr/v1/t/w1/state";
    for seq in 1..=10 {
        b.on_message(topic, &j(&msg("w1", seq, seq)), seq as f64);
    }
    let mut forged = msg("w1", 1_000_009, 999_999);
    forged.x_m = 5000.0;
    assert!(matches!(
        b.on_message(topic, &j(&forged), 10.5),
        Received::Late(_)
    ));
    assert_eq!(state_of(&b), ("s1".into(), 10));
    for seq in 11..=13 {
        assert_eq!(
            b.on_message(topic, &j(&msg("w1", seq, seq)), seq as f64),
            Received::State("w1".into())
        );
    }
    let w = &b.walkers["w1"];
    assert_eq!((w.last.seq, w.last.steps, w.missing()), (13, 13, 0));
    assert_eq!(w.jumps, 1);
    assert!(
        w.flag.as_ref().unwrap().contains("left out"),
        "{:?}",
        w.flag
    );
    assert!(w.track.iter().all(|p| p.0 < 100.0));
    let row = &b.table(13.0, &TeamConfig::default())[0];
    assert!(row[8].contains("FLAG"), "{row:?}");
    // A real jump (messages lost on the way) is taken at its second message.
    b.on_message(topic, &j(&msg("w1", 5013, 20)), 14.0);
    assert_eq!(state_of(&b).1, 13);
    b.on_message(topic, &j(&msg("w1", 5014, 21)), 15.0);
    assert_eq!(state_of(&b).1, 5014);
    assert_eq!(b.walkers["w1"].missing(), 0);
}

#[test]
fn a_forged_session_dated_9999_never_replaces_the_walk_nor_hides_later_ones() {
    let mut b = TeamBoard::new("t");
    let topic = "pdr/v1/t/w1/state";
    for seq in 1..=5 {
        b.on_message(topic, &j(&msg("w1", seq, seq)), seq as f64);
    }
    let mut evil = msg("w1", 1, 77);
    evil.session = "evil".into();
    evil.t_utc = "9999-12-31T23:59:59.000Z".into();
    b.on_message(topic, &j(&evil), 5.5);
    for seq in 6..=8 {
        b.on_message(topic, &j(&msg("w1", seq, seq)), seq as f64);
    }
    assert_eq!(state_of(&b), ("s1".into(), 8));
    // A tablet whose clock was once ahead: its old session is dated 2030, the new
    // one today. The new one shows from its second message.
    let mut b = TeamBoard::new("t");
    let mut ahead = msg("w1", 1, 1);
    ahead.t_utc = "2030-01-01T00:00:00.000Z".into();
    b.on_message(topic, &j(&ahead), 0.0);
    for seq in 1..=2 {
        let mut m = msg("w1", seq, seq);
        m.session = "s2".into();
        b.on_message(topic, &j(&m), seq as f64);
    }
    assert_eq!(state_of(&b), ("s2".into(), 2));
    assert_eq!(b.walkers["w1"].jumps, 1);
}

fn status(state: &str) -> Vec<u8> {
    serde_json::to_vec(&serde_json::json!({
        "walker": "w1", "team": "t", "session": "s1", "state": state,
        "started_utc": "2026-12-16T12:00:00.000Z"
    }))
    .unwrap()
}

#[test]
fn a_forged_sign_off_does_not_hide_a_walker_whose_states_keep_coming() {
    let cfg = TeamConfig::default();
    for state in ["signed-off", "offline"] {
        let mut b = TeamBoard::new("t");
        let topic = "pdr/v1/t/w1/state";
        b.on_message(topic, &j(&msg("w1", 1, 1)), 0.0);
        let r = b.on_message("pdr/v1/t/w1/status", &status(state), 0.5);
        assert!(matches!(r, Received::Status(_)), "{r:?}");
        assert!(b.alarm(&b.walkers["w1"], 100.0, &cfg) != Some(Alarm::Silent(100.0)));
        // A retained state of the session (older than the status) does not revive.
        b.on_message_at(topic, &j(&msg("w1", 2, 2)), 1.0, Some(1.7e9));
        assert!(b.walkers["w1"].online != Some(true), "{state}");
        // Live states keep coming: the walker is live, its alarms shown, flagged.
        let mut m = msg("w1", 3, 3);
        m.drift = "DRIFT UNRELIABLE".into();
        b.on_message(topic, &j(&m), 2.0);
        let w = &b.walkers["w1"];
        assert_eq!((w.online, w.signed_off), (Some(true), false));
        assert!(w.flag.as_ref().unwrap().contains(state), "{:?}", w.flag);
        assert!(matches!(b.alarm(w, 2.5, &cfg), Some(Alarm::Unreliable(_))));
        assert_eq!(b.alarm(w, 20.0, &cfg), Some(Alarm::Silent(18.0)));
    }
}

#[test]
fn retained_ghosts_never_crowd_out_a_walker_whose_messages_are_fresh() {
    let mut b = TeamBoard::new("t");
    // 3000 retained ghosts, an hour old.
    for k in 0..3000 {
        let name = format!("ghost{k:04}");
        let topic = format!("pdr/v1/t/{name}/state");
        let m = msg(&name, 1, 1);
        b.on_message_at(&topic, &j(&m), 0.0, Some(m.epoch_s() + 3600.0));
    }
    assert_eq!(b.walkers.len(), MAX_WALKERS);
    // A real walker starts later: it has a place, and keeps it.
    for seq in 1..=3 {
        let r = b.on_message("pdr/v1/t/w1/state", &j(&msg("w1", seq, seq)), 1.0);
        assert!(matches!(r, Received::State(_)), "{r:?}");
    }
    assert!(b.walkers.contains_key("w1"));
    assert_eq!(b.walkers.len(), MAX_WALKERS);
    // Ghosts as stale as those on the board take no one's place; the walker took
    // the stalest one's.
    assert_eq!(b.evicted, 1);
    assert_eq!(b.refused["invalid"], 2000);
}

#[test]
fn one_ghost_at_the_pole_sets_neither_the_shape_nor_the_fit_of_the_map() {
    let mut b = TeamBoard::new("t");
    // A retained ghost at lat 89.999, stale.
    let mut g = msg("ghost", 1, 1);
    g.lat = Some(89.999);
    g.lon = Some(0.0);
    b.on_message_at(
        "pdr/v1/t/ghost/state",
        &j(&g),
        0.0,
        Some(g.epoch_s() + 600.0),
    );
    // A 21 m figure-eight at Ann Arbor.
    let (lat0, lon0) = (42.29f64, -83.71f64);
    let m_per_deg_lat = 111_132.0;
    let m_per_deg_lon = 111_320.0 * lat0.to_radians().cos();
    for k in 0..=100u64 {
        let a = k as f64 / 100.0 * std::f64::consts::TAU;
        let (x, y) = (10.5 * a.sin(), 5.0 * (2.0 * a).sin());
        let mut m = msg("w1", k + 1, k + 1);
        m.lat = Some(lat0 + y / m_per_deg_lat);
        m.lon = Some(lon0 + x / m_per_deg_lon);
        b.on_message("pdr/v1/t/w1/state", &j(&m), 1.0 + k as f64 * 0.1);
    }
    let t = b.shared_track(&b.walkers["w1"]);
    let span = |f: fn(&(f64, f64)) -> f64| {
        let v: Vec<f64> = t.iter().map(f).collect();
        v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min)
    };
    assert!((span(|p| p.0) - 21.0).abs() < 0.2, "{}", span(|p| p.0));
    assert!((span(|p| p.1) - 10.0).abs() < 0.2, "{}", span(|p| p.1));
    let fit = b.fit_walkers();
    assert!(fit.contains("w1") && !fit.contains("ghost"), "{fit:?}");
}
