//! The screen: snapshots of the dashboard in fixed states at 80x24 and 120x40, colours
//! by threshold, and a scripted session (keys in, frames out).

use std::collections::VecDeque;
use std::sync::atomic::AtomicBool;

use pdr::imu::recording::parse_pdr_recording;
use pdr::live::{LinkState, LinkStatus, LiveState, Protocol, ReplaySession, StateSource};
use pdr::nav::{NavConfig, NavEvent, NavSnapshot, Pipeline};
use pdr::tui::run::{ScriptedEvents, run};
use pdr::tui::{App, TuiConfig};
use ratatui::Terminal;
use ratatui::backend::TestBackend;
use ratatui::crossterm::event::{Event, KeyCode, KeyEvent, KeyModifiers};
use ratatui::style::Color;

const DEMO: &str = include_str!("../assets/demo/walk.csv");

fn link(source: &str, state: LinkState) -> LinkStatus {
    LinkStatus {
        state,
        source: source.into(),
        port: if source == "replay" {
            "assets/demo/walk.csv".into()
        } else {
            "/dev/ttyUSB0".into()
        },
        protocol: Protocol::Memsense,
        samples: 12000,
        rate_hz: 200.0,
        bytes: 456000,
        bad_checksums: 0,
        resyncs: 0,
        dropped_packets: 0,
        saturated: 0,
        garbled_lines: 0,
        reconnects: 0,
        clock: Default::default(),
        last_sample_age_s: 0.01,
        last_error: None,
        recording: None,
        recorded_rows: 12000,
        recording_error: None,
        frames: 12000,
        session_s: 61.0,
        rate_mismatch: None,
        uplink: None,
        cot: None,
        gnss: None,
    }
}

/// The demo walk navigated up to `t_s`.
fn walked(t_s: f64) -> LiveState {
    let (h, rec) = parse_pdr_recording(DEMO, std::path::Path::new("demo.csv")).unwrap();
    let mut p = Pipeline::new(NavConfig::default(), h.rate_hz);
    let mut footfalls = Vec::new();
    for s in rec.samples.iter().filter(|s| s.t_s <= t_s) {
        for e in p.push(s) {
            if let NavEvent::Footfall(f) = e {
                footfalls.push(f);
            }
        }
    }
    LiveState {
        snapshot: p.snapshot(),
        link: link("replay", LinkState::Connected),
        footfalls,
        ..LiveState::default()
    }
}

fn start() -> LiveState {
    LiveState {
        snapshot: NavSnapshot::default(),
        link: LinkStatus {
            samples: 0,
            rate_hz: 0.0,
            last_sample_age_s: f64::INFINITY,
            ..link("serial", LinkState::Connecting)
        },
        ..LiveState::default()
    }
}

/// Connected to a port that has sent nothing (yet), 5 s into the session.
fn waiting() -> LiveState {
    let mut st = start();
    st.link.state = LinkState::NoData;
    st.link.session_s = 5.0;
    st
}

/// Aligned and standing still, replaying (the screen's REPLAY mode).
fn replaying() -> LiveState {
    let mut st = walked(30.0);
    st.link = link("replay", LinkState::Connected);
    st
}

fn lost() -> LiveState {
    let mut st = walked(70.0);
    st.link = LinkStatus {
        last_error: Some("/dev/ttyUSB0: Broken pipe".into()),
        last_sample_age_s: 4.2,
        reconnects: 1,
        bad_checksums: 3,
        recording: Some("/data/pdr-20261214-120000.csv".into()),
        ..link("serial", LinkState::Lost)
    };
    st
}

fn drifting() -> LiveState {
    let mut st = walked(100.0);
    st.snapshot.drift.heading_sigma_rad = 12f64.to_radians();
    st.snapshot.drift.position_sigma_m = 2.5;
    st.snapshot.drift.since_bias_update_s = 420.0;
    st
}

/// The track lost mid-walk (no stance for 4 s while moving), after a moving start.
fn unreliable() -> LiveState {
    let mut st = walked(60.0);
    st.snapshot.moving_start = true;
    st.snapshot.drift.unreliable = Some(pdr::nav::Unreliable::NoFootfall { for_s: 4.0 });
    st
}

fn render(st: &LiveState, w: u16, h: u16, color: bool) -> Terminal<TestBackend> {
    let mut t = Terminal::new(TestBackend::new(w, h)).unwrap();
    let app = App::new(TuiConfig::default(), color);
    t.draw(|f| pdr::tui::render::draw(f, &app, st)).unwrap();
    t
}

#[test]
fn dashboard_snapshots() {
    for (name, st) in [
        ("start", start()),
        ("mid_walk", walked(60.0)),
        ("link_lost", lost()),
        ("drift_warning", drifting()),
        ("track_unreliable", unreliable()),
        ("waiting_for_data", waiting()),
        ("replaying", replaying()),
    ] {
        for (w, h) in [(80, 24), (120, 40), (160, 50)] {
            let t = render(&st, w, h, true);
            insta::assert_snapshot!(format!("{name}_{w}x{h}"), t.backend());
        }
    }
}

fn text(t: &Terminal<TestBackend>) -> String {
    t.backend().to_string()
}

/// DRIFT OK never stands beside a lost track: the reason is shown in red instead,
/// whole, at every size, and the motion is beside the step count.
#[test]
fn unreliable_track_is_red_with_its_reason() {
    let st = unreliable();
    for (w, h) in [(80, 24), (120, 40), (160, 50)] {
        let t = render(&st, w, h, true);
        let s = text(&t);
        assert!(!s.contains("DRIFT OK"), "{s}");
        assert!(s.contains("TRACK UNRELIABLE"), "{s}");
        // The reason is whole (wrapped at 80 columns, never cut).
        assert!(s.contains("no footfall") && s.contains("for 4 s"), "{s}");
        assert!(s.contains("MOVING START"), "{s}");
        let motion = st.snapshot.motion.name().to_uppercase();
        assert!(s.contains(&format!("STEPS  {motion}")), "{s}");
        assert!(
            cell_colors(&t, "TRACK UNRELIABLE")
                .iter()
                .all(|c| *c == Color::Red),
            "{s}"
        );
    }
    // A healthy walk at the same moment says DRIFT OK.
    let s = text(&render(&walked(60.0), 120, 40, true));
    assert!(s.contains("DRIFT OK") && !s.contains("UNRELIABLE"), "{s}");
}

fn cell_colors(t: &Terminal<TestBackend>, needle: &str) -> Vec<Color> {
    let buf = t.backend().buffer();
    let area = buf.area;
    let mut out = Vec::new();
    for y in 0..area.height {
        let row: String = (0..area.width)
            .map(|x| buf[(x, y)].symbol().to_string())
            .collect();
        if let Some(i) = row.find(needle) {
            let col = row[..i].chars().count() as u16;
            out.push(buf[(col, y)].fg);
        }
    }
    out
}

/// The screen never looks healthy when it is not: no sample yet is WAITING FOR DATA
/// (not ALIGNING); a lost link ages its last sample, shows no rate, marks the drift
/// word stale and keeps the clock running; no line is cut; each mode its keys; a
/// terminal under 80x24 says so.
#[test]
fn link_states_never_contradict_the_figures() {
    for (w, h) in [(80, 24), (120, 40), (160, 50)] {
        let s = text(&render(&waiting(), w, h, true));
        assert!(
            s.contains("WAITING FOR DATA") && !s.contains("ALIGNING"),
            "{s}"
        );
        assert!(s.contains("00:00:05"), "the clock runs: {s}");
        let lost_now = lost();
        let mut later = lost();
        later.link.last_sample_age_s = 9.7;
        later.link.session_s = 70.0;
        let (a, b) = (
            text(&render(&lost_now, w, h, true)),
            text(&render(&later, w, h, true)),
        );
        assert!(a.contains("4.2 s ago") && b.contains("9.7 s ago"), "{b}");
        assert!(
            b.contains("00:01:10") && b.contains("LINK LOST  0/s"),
            "{b}"
        );
        assert!(b.contains("STALE: DRIFT OK"), "{b}");
        // Whole lines: the error, the recording, the units.
        assert!(
            b.contains("Broken pipe") && b.contains("pdr-20261214-120000.csv"),
            "{b}"
        );
        assert!(b.contains("°/s") && b.contains("reconn 1"), "{b}");
        // Each mode its keys.
        assert!(!b.contains("space pause") && b.contains("m mark"), "{b}");
        let r = text(&render(&replaying(), w, h, true));
        assert!(r.contains("space pause"), "{r}");
    }
    let tiny = text(&render(&lost(), 60, 20, true));
    assert!(tiny.contains("terminal 60x20: pdr needs 80x24"), "{tiny}");
    // On a tall screen the figures are the tall digits.
    let tall = text(&render(&walked(60.0), 160, 50, true));
    assert!(tall.contains("██████"), "{tall}");
}

#[test]
fn drift_colours_follow_the_thresholds_and_no_color() {
    let t = render(&drifting(), 80, 24, true);
    let s = text(&t);
    assert!(s.contains("DRIFT: POOR"), "{s}");
    assert_eq!(cell_colors(&t, "±12.0°"), vec![Color::Red]);
    assert_eq!(cell_colors(&t, "±2.5 m"), vec![Color::Yellow]);
    let ok = render(&walked(60.0), 80, 24, true);
    assert!(text(&ok).contains("DRIFT OK"));
    assert_eq!(cell_colors(&ok, "DRIFT OK"), vec![Color::Green]);
    let plain = render(&drifting(), 80, 24, false);
    assert_eq!(cell_colors(&plain, "±12.0°"), vec![Color::Reset]);
    assert!(text(&render(&lost(), 80, 24, true)).contains("LINK LOST"));
}

fn key(c: char) -> Option<Event> {
    Some(Event::Key(KeyEvent::new(
        KeyCode::Char(c),
        KeyModifiers::NONE,
    )))
}

/// Runs one key (or none), then draws: returns the frame.
fn step(
    term: &mut Terminal<TestBackend>,
    app: &mut App,
    src: &dyn StateSource,
    k: Option<Event>,
) -> String {
    let stop = AtomicBool::new(false);
    let mut ev = ScriptedEvents(VecDeque::from(vec![k, None]));
    run(term, app, src, &mut ev, &stop, Some(2)).unwrap();
    text(term)
}

#[test]
fn scripted_session_keys_in_frames_out() {
    let (h, rec) = parse_pdr_recording(DEMO, std::path::Path::new("demo.csv")).unwrap();
    let src = ReplaySession::start(
        rec.samples,
        h.rate_hz,
        NavConfig::default(),
        0.0,
        "demo",
        pdr::live::ReplayWith::default(),
    )
    .unwrap();
    // Let the replay finish (as fast as possible) so the frames are deterministic.
    let end = loop {
        let st = src.state();
        if st.link.state == LinkState::Stopped {
            break st;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    };
    assert_eq!(end.snapshot.steps, 88);
    let mut term = Terminal::new(TestBackend::new(100, 30)).unwrap();
    let mut app = App::new(TuiConfig::default(), true);
    let f = step(&mut term, &mut app, &src, None);
    assert!(
        f.contains("STEPS") && f.contains("END") && f.contains("zoom 1.0x"),
        "{f}"
    );
    let f = step(&mut term, &mut app, &src, key('?'));
    assert!(
        f.contains("keys") && f.contains("reset the origin here"),
        "{f}"
    );
    let f = step(&mut term, &mut app, &src, key('x'));
    assert!(
        !f.contains("reset the origin here"),
        "any key closes the help"
    );
    let f = step(&mut term, &mut app, &src, key('+'));
    assert!(f.contains("zoom 1.5x"), "{f}");
    let f = step(&mut term, &mut app, &src, key('c'));
    assert!(f.contains("following"), "{f}");
    let f = step(&mut term, &mut app, &src, key('f'));
    assert!(f.contains("zoom 1.0x") && !f.contains("following"), "{f}");
    let f = step(&mut term, &mut app, &src, key('m'));
    assert!(
        f.contains("mark 1: loop start") && app.marks.len() == 1,
        "{f}"
    );
    let f = step(&mut term, &mut app, &src, key('r'));
    assert!(f.contains("Reset the origin"), "{f}");
    let f = step(&mut term, &mut app, &src, key('y'));
    assert!(
        f.contains("origin reset") && f.contains("at x 0.0 y 0.0"),
        "{f}"
    );
    let f = step(
        &mut term,
        &mut app,
        &src,
        Some(Event::Key(KeyEvent::new(KeyCode::Left, KeyModifiers::NONE))),
    );
    assert!(app.center.is_some(), "{f}");
    step(&mut term, &mut app, &src, key(' '));
    assert!(app.paused);
    let f = step(&mut term, &mut app, &src, key(' '));
    assert!(!app.paused && !f.contains("PAUSED"));
    step(&mut term, &mut app, &src, key('q'));
    assert!(app.quit, "a replay quits without asking");
}

#[test]
fn quitting_while_recording_asks_first() {
    struct Recording(LiveState);
    impl StateSource for Recording {
        fn refresh(&self, st: &mut LiveState) {
            *st = self.0.clone();
        }
        fn recording(&self) -> bool {
            true
        }
    }
    let src = Recording(lost());
    let mut term = Terminal::new(TestBackend::new(80, 24)).unwrap();
    let mut app = App::new(TuiConfig::default(), false);
    let f = step(&mut term, &mut app, &src, key('q'));
    assert!(
        !app.quit && f.contains("Quit and close the recording"),
        "{f}"
    );
    step(&mut term, &mut app, &src, key('n'));
    assert!(!app.quit);
    step(&mut term, &mut app, &src, key('q'));
    step(&mut term, &mut app, &src, key('y'));
    assert!(app.quit);
    let f = step(&mut term, &mut app, &src, key(' '));
    assert!(f.contains("cannot be paused") || app.quit);
}

#[test]
fn any_terminal_size_draws_without_panicking() {
    let mut app = App::new(TuiConfig::default(), true);
    app.help = true;
    for st in [start(), lost(), drifting()] {
        for (w, h) in [(1, 1), (10, 3), (20, 5), (40, 10), (79, 23), (300, 100)] {
            let mut t = Terminal::new(TestBackend::new(w, h)).unwrap();
            t.draw(|f| pdr::tui::render::draw(f, &app, &st)).unwrap();
        }
    }
}

#[test]
fn marking_a_loop_and_exporting_from_the_screen() {
    let dir = std::env::temp_dir().join(format!("pdr-tui-loop-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let rec = dir.join("walk.csv");
    std::fs::write(&rec, DEMO).unwrap();
    let mut term = Terminal::new(TestBackend::new(100, 30)).unwrap();
    let mut app = App::new(TuiConfig::default(), true);
    app.recording = Some(rec.clone());
    // Mark at the start standstill, then back at the start after the walk.
    let at_start = walked(5.0);
    let back = walked(123.0);
    let fixed = |st: LiveState| {
        struct Fixed(LiveState);
        impl StateSource for Fixed {
            fn refresh(&self, st: &mut LiveState) {
                *st = self.0.clone();
            }
        }
        Fixed(st)
    };
    let f = step(&mut term, &mut app, &fixed(at_start), key('m'));
    assert!(f.contains("loop start"), "{f}");
    let f = step(&mut term, &mut app, &fixed(back.clone()), key('m'));
    assert!(f.contains("loop 1 closed") && f.contains(" loops "), "{f}");
    assert_eq!(app.loops.len(), 1);
    let l = &app.loops[0];
    assert!(l.e_a_m < 0.5 && (l.d_m - 125.0).abs() < 3.0, "{l:?}");
    let table = std::fs::read_to_string(pdr::walk::loops_path(&rec)).unwrap();
    assert_eq!(table.lines().count(), 2, "{table}");
    let marks = pdr::walk::load_marks(&pdr::walk::marks_path(&rec)).unwrap();
    assert_eq!(marks.len(), 2);
    // The export runs off the render thread: the frame says it started, its outcome
    // comes back as the message.
    let f = step(&mut term, &mut app, &fixed(back.clone()), key('e'));
    assert!(f.contains("exporting to"), "{f}");
    let m = app.message.clone().unwrap_or_default();
    assert!(m.contains("exported to"), "{m}");
    let xml = std::fs::read_to_string(dir.join("walk-local.xml")).unwrap();
    assert!(xml.contains("<pdrtrack") && xml.matches("<wpt ").count() == 2);
    // `e` follows [export]: a tenth of the track rate gives about a tenth of the points.
    let dense = xml.matches("<trkpt ").count();
    app.export.track_rate_hz = 1.0;
    step(&mut term, &mut app, &fixed(back.clone()), key('e'));
    let xml = std::fs::read_to_string(dir.join("walk-local.xml")).unwrap();
    let sparse = xml.matches("<trkpt ").count();
    assert!(
        sparse * 5 < dense && sparse > 50,
        "{sparse} points at 1 Hz, {dense} at 10 Hz"
    );
    // A mark pressed in the same frame as the quit is written before the screen closes.
    let stop = AtomicBool::new(false);
    let mut ev = ScriptedEvents(VecDeque::from(vec![key('m'), key('q'), None]));
    run(&mut term, &mut app, &fixed(back), &mut ev, &stop, Some(5)).unwrap();
    assert!(app.quit);
    let marks = pdr::walk::load_marks(&pdr::walk::marks_path(&rec)).unwrap();
    assert_eq!(marks.len(), 3, "the third mark is on disk");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A transmitting tablet says so: the uplink's state on the panel, a refusal and a
/// full queue in red, a backlog in amber.
#[test]
fn the_uplink_is_shown_when_the_tablet_transmits() {
    use pdr::uplink::{UplinkState, UplinkView};
    let with = |state: UplinkState, queued: u64, dropped: u64| {
        let mut st = walked(60.0);
        st.link.uplink = Some(UplinkView {
            broker: "10.0.0.1:8883".into(),
            topic: "pdr/v1/t/w1/state".into(),
            state,
            queued,
            delivered: 40,
            dropped,
            ..UplinkView::default()
        });
        st
    };
    let s = text(&render(&walked(60.0), 120, 40, true));
    assert!(!s.contains("UPLINK"), "no uplink, nothing said: {s}");
    let t = render(&with(UplinkState::Connected, 0, 0), 120, 40, true);
    // Wrapped between words on the panel, never cut.
    let s = text(&t);
    assert!(
        s.contains("UPLINK ok: transmitting") && s.contains("10.0.0.1:8883"),
        "{s}"
    );
    assert!(
        cell_colors(&t, "UPLINK ok")
            .iter()
            .all(|c| *c == Color::Green)
    );
    let t = render(
        &with(
            UplinkState::Down("broker unreachable: refused".into()),
            42,
            0,
        ),
        120,
        40,
        true,
    );
    assert!(text(&t).contains("UPLINK queued 42"), "{}", text(&t));
    assert!(
        cell_colors(&t, "UPLINK queued")
            .iter()
            .all(|c| *c == Color::Yellow)
    );
    let t = render(
        &with(
            UplinkState::Refused("the broker refused the login".into()),
            3,
            0,
        ),
        80,
        24,
        true,
    );
    assert!(text(&t).contains("UPLINK REFUSED"), "{}", text(&t));
    assert!(
        cell_colors(&t, "UPLINK REFUSED")
            .iter()
            .all(|c| *c == Color::Red)
    );
    let t = render(&with(UplinkState::Connected, 100, 7), 120, 40, true);
    assert!(text(&t).contains("queue full: 7 oldest"), "{}", text(&t));
    // A queue the disk refused is said, in red, with what is held in memory only.
    let mut st = with(UplinkState::Connected, 5, 0);
    if let Some(u) = st.link.uplink.as_mut() {
        u.disk_error = Some("No space left on device".into());
        u.memory_only = 5;
    }
    let t = render(&st, 120, 40, true);
    let s = text(&t);
    assert!(
        s.contains("QUEUE NOT ON DISK") && s.contains("5 in memory"),
        "{s}"
    );
    assert!(
        cell_colors(&t, "UPLINK sending")
            .iter()
            .all(|c| *c == Color::Red)
    );
}

/// A state source that keeps the alarm keys it is given.
struct KeySink(std::sync::Mutex<Vec<pdr::live::AlarmKey>>, LiveState);

impl StateSource for KeySink {
    fn refresh(&self, st: &mut LiveState) {
        *st = self.1.clone();
    }
    fn alarm_key(&self, k: pdr::live::AlarmKey) {
        self.0.lock().unwrap().push(k);
    }
}

#[test]
fn the_alarm_keys_are_deliberate_and_the_banner_cannot_be_missed() {
    use pdr::alarm::{AlarmLevel, AlarmState};
    use pdr::live::AlarmKey;
    let press = |c: char| KeyEvent::new(KeyCode::Char(c), KeyModifiers::NONE);
    let with = |level: AlarmLevel| {
        let mut st = start();
        st.alarm = AlarmState {
            level,
            still_s: 22.0,
            since_t_s: Some(40.0),
            t_s: 42.0,
        };
        KeySink(std::sync::Mutex::new(Vec::new()), st)
    };
    // A pre-alarm: any key says "fine", and does nothing else.
    let src = with(AlarmLevel::PreAlarm);
    let mut app = App::new(TuiConfig::default(), false);
    app.on_key(press('m'), &src.1, &src);
    assert_eq!(*src.0.lock().unwrap(), [AlarmKey::Fine]);
    // A mayday takes `!` twice; one stray press and another key calls nothing.
    let src = with(AlarmLevel::Quiet);
    let mut app = App::new(TuiConfig::default(), false);
    app.on_key(press('!'), &src.1, &src);
    app.on_key(press('n'), &src.1, &src);
    assert!(src.0.lock().unwrap().is_empty());
    app.on_key(press('!'), &src.1, &src);
    app.on_key(press('!'), &src.1, &src);
    assert_eq!(*src.0.lock().unwrap(), [AlarmKey::Mayday]);
    // An alarm is cancelled with `x`, confirmed.
    let src = with(AlarmLevel::Alarm);
    let mut app = App::new(TuiConfig::default(), false);
    app.on_key(press('x'), &src.1, &src);
    app.on_key(press('y'), &src.1, &src);
    assert_eq!(*src.0.lock().unwrap(), [AlarmKey::Cancel]);
    // The banner, on any screen size the dashboard draws.
    let mut t = Terminal::new(TestBackend::new(100, 30)).unwrap();
    t.draw(|f| pdr::tui::render::draw(f, &app, &src.1)).unwrap();
    let screen: String = t
        .backend()
        .buffer()
        .content()
        .iter()
        .map(|c| c.symbol())
        .collect();
    assert!(screen.contains("ALARM since 40 s"), "{screen}");
    assert!(screen.contains("not a certified PASS device"));
}
