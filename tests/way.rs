//! The way back (`pdr way`): a simulated walker who walks a building and then follows
//! the legs `pdr way RECORDING --legs` gives ends where it entered, on its floor; the
//! directions name the floors the way changes; a loop is not walked again.

mod common;

use std::path::{Path, PathBuf};

use common::broker::{repo, tmp};
use common::{pdr_bin as pdr, run};

/// The scenario `text` with `more` (the lines inside a `legs = [...]`) after its legs.
fn with_legs(text: &str, more: &str) -> String {
    let at = text.find("legs = [").expect("a legs scenario");
    let end = at
        + text[at..]
            .find("\n]")
            .expect("legs end on a line of their own");
    format!(
        "{},\n{}{}",
        text[..end].trim_end().trim_end_matches(','),
        more,
        &text[end..]
    )
}

/// The legs of `pdr way RECORDING --legs --building`: the lines inside its array.
fn way_legs(walk: &Path) -> String {
    let out = run(pdr().arg("way").arg(walk).args(["--legs", "--building"]));
    let at = out.find("legs = [\n").expect("legs");
    let body = &out[at + "legs = [\n".len()..];
    body[..body.rfind(']').unwrap()].to_string()
}

/// The first and last rows (x, y, z) of a simulation's truth.
fn truth_ends(dir: &Path) -> ([f64; 3], [f64; 3]) {
    let t = std::fs::read_to_string(dir.join("truth.csv")).unwrap();
    let row = |l: &str| {
        let c: Vec<f64> = l.split(',').map(|v| v.parse().unwrap()).collect();
        [c[1], c[2], c[3]]
    };
    let mut lines = t.lines().skip(1);
    let first = row(lines.next().unwrap());
    (first, row(t.lines().last().unwrap()))
}

/// Simulates `scenario` (text) as `name` under `d`: the output folder.
fn simulate(d: &Path, name: &str, scenario: &str) -> PathBuf {
    let file = d.join(format!("{name}.toml"));
    std::fs::write(&file, scenario).unwrap();
    let out = d.join(name);
    run(pdr().arg("simulate").arg(&file).arg("-o").arg(&out));
    out
}

/// Walks `scenario`, then the way back it gives: how far from the entry the walker
/// ends (horizontal, height), and the way's directions.
fn walk_and_follow(d: &Path, name: &str, scenario: &str) -> (f64, f64, String) {
    let walked = simulate(d, name, scenario);
    let legs = way_legs(&walked.join("walk.csv"));
    let back = simulate(d, &format!("{name}-back"), &with_legs(scenario, &legs));
    let (a, b) = truth_ends(&back);
    let words = run(pdr()
        .arg("way")
        .arg(walked.join("walk.csv"))
        .arg("--building"));
    ((b[0] - a[0]).hypot(b[1] - a[1]), b[2] - a[2], words)
}

/// A building of 3.5 m storeys, not shipped: a stair up one storey (two half flights),
/// a room walked round on that floor, a lift up two more, and along the top floor.
const HELD_OUT: &str = r#"legs = [
  { straight_m = 15 },
  { turn_deg = 90, radius_m = 1 },
  { straight_m = 3.36, rise_m = 1.75, stairs = true },
  { turn_deg = 180, radius_m = 0.6 },
  { straight_m = 3.36, rise_m = 1.75, stairs = true },
  { turn_deg = 180, radius_m = 0.6 },
  { straight_m = 10 },
  { turn_deg = -90, radius_m = 1 },
  { straight_m = 6 },
  { turn_deg = 90, radius_m = 1 },
  { straight_m = 6 },
  { turn_deg = 90, radius_m = 1 },
  { straight_m = 6 },
  { turn_deg = 90, radius_m = 1 },
  { straight_m = 6 },
  { turn_deg = 90, radius_m = 1 },
  { straight_m = 8 },
  { lift_m = 7 },
  { straight_m = 12 },
]
"#;

/// A scenario of `legs` (a `legs = [...]` array), walked at 1.2 m/s by the NIMU
/// profile's sensor after 20 s still.
fn scenario(name: &str, seed: u64, legs: &str) -> String {
    format!(
        "name = \"{name}\"\nseed = {seed}\nrate_hz = 200\nspeed_mps = 1.2\nstart_still_s = 20\n\
         loop_still_s = 0\n\n[path]\nshape = \"legs\"\nturn_radius_m = 0.5\n{legs}\n\
         [sensor]\nprofile = \"nimu\"\n"
    )
}

#[test]
fn a_walker_who_follows_the_way_back_ends_at_the_entry_on_its_floor() {
    let d = tmp("way-buildings");
    std::fs::create_dir_all(&d).unwrap();
    let shipped =
        |f: &str| std::fs::read_to_string(repo().join("config/scenarios").join(f)).unwrap();
    let cases = [
        ("stairs", shipped("building-stairs.toml")),
        ("lift", shipped("building-lift.toml")),
        ("held-out", scenario("held-out", 7, HELD_OUT)),
    ];
    let mut held_out = String::new();
    for (name, scenario) in cases {
        let (off, dz, words) = walk_and_follow(&d, name, &scenario);
        if name == "held-out" {
            held_out.clone_from(&words);
        }
        eprintln!("{name}: {off:.2} m from the entry, {dz:+.2} m in height\n{words}");
        assert!(off <= 2.0, "{name}: {off} m from the entry\n{words}");
        // On the entry's floor (3 m storeys and more): within a quarter storey.
        assert!(dz.abs() < 0.75, "{name}: {dz} m above the entry\n{words}");
        // The way ends at the entry; each of its floor changes is named.
        assert!(
            words.contains("to the entry (the start, floor 0)"),
            "{words}"
        );
        for line in words
            .lines()
            .filter(|l| l.contains("stairs") || l.contains("lift"))
        {
            assert!(
                line.contains("floor"),
                "{name}: a climb without its floor: {line}"
            );
        }
    }
    // The held-out building's way goes down by the lift and the stair it came up by,
    // and not round the room.
    let words = held_out;
    assert!(
        words.contains("the lift down 2 floors, to floor 1"),
        "{words}"
    );
    assert!(words.contains("stairs down 1 floor, to floor 0"), "{words}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn the_way_back_of_a_walk_with_a_loop_does_not_repeat_it() {
    let d = tmp("way-loop");
    std::fs::create_dir_all(&d).unwrap();
    // 30 m out, once round a 6 m square to the left, 20 m on.
    let legs = r#"legs = [
  { straight_m = 30 },
  { turn_deg = 90, radius_m = 0.5 },
  { straight_m = 6 },
  { turn_deg = 90, radius_m = 0.5 },
  { straight_m = 6 },
  { turn_deg = 90, radius_m = 0.5 },
  { straight_m = 6 },
  { turn_deg = 90, radius_m = 0.5 },
  { straight_m = 6 },
  { straight_m = 20 },
]
"#;
    let (off, _, words) = walk_and_follow(&d, "loop", &scenario("loop", 9, legs));
    eprintln!("{off:.2} m from the entry\n{words}");
    assert!(off <= 2.0, "{off} m from the entry\n{words}");
    // Turn round and walk the 50 m straight back: no four turns of the square.
    let turns = words.matches("turn left").count() + words.matches("turn right").count();
    assert!(turns == 0, "the loop again: {words}");
    let total: f64 = words
        .lines()
        .next()
        .and_then(|l| l.rsplit(": ").next())
        .and_then(|m| m.trim_end_matches(" m").parse().ok())
        .unwrap();
    assert!((45.0..58.0).contains(&total), "{total} m: {words}");
    // A time outside the walk is an error naming the walk's span.
    let out = pdr()
        .arg("way")
        .arg(d.join("loop/walk.csv"))
        .args(["--at", "9999"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("the walk runs from"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&d);
}

/// The demo walk's recording, and the walker's state `t_s` into it.
fn demo_at(
    t_s: f64,
) -> (
    pdr::imu::recording::RecordingHeader,
    pdr::imu::Recording,
    pdr::live::LiveState,
) {
    use pdr::nav::{NavConfig, NavEvent, Pipeline};
    let text = std::fs::read_to_string(repo().join("assets/demo/walk.csv")).unwrap();
    let (h, rec) = pdr::imu::recording::parse_pdr_recording(&text, Path::new("demo.csv")).unwrap();
    let mut p = Pipeline::new(NavConfig::default(), h.rate_hz);
    let mut footfalls = Vec::new();
    for s in rec.samples.iter().filter(|s| s.t_s <= t_s) {
        for e in p.push(s) {
            if let NavEvent::Footfall(f) = e {
                footfalls.push(f);
            }
        }
    }
    let st = pdr::live::LiveState {
        snapshot: p.snapshot(),
        footfalls,
        ..Default::default()
    };
    (h, rec, st)
}

/// The post's way to a walker comes on by itself on the rescuer's screen, ends at that
/// walker, and `w` goes on to the way back, then off, then back to it.
#[test]
fn the_screen_shows_the_way_to_a_walker_the_post_sent() {
    use pdr::tui::{App, TuiConfig};
    use ratatui::Terminal;
    use ratatui::backend::TestBackend;
    use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};

    // 40 s into the demo; the downed walker went 20 m along y from the start, then 6 m
    // along x.
    let (_, _, mut st) = demo_at(40.0);
    let trail: Vec<pdr::way::TrailPoint> = (0..=26)
        .map(|k| {
            let (x, y) = if k <= 20 {
                (0.0, k as f64)
            } else {
                ((k - 20) as f64, 20.0)
            };
            pdr::way::TrailPoint {
                t_s: k as f64,
                p: nalgebra::Vector3::new(x, y, 0.0),
                floor: 0,
            }
        })
        .collect();
    st.way_to = Some(pdr::way::WayTo {
        order_id: "p-7".into(),
        walker: "w1".into(),
        trail,
        end_ce95_m: 4.0,
        shared_start: true,
    });
    let mut app = App::new(TuiConfig::default(), true);
    let shown = app.shown_way(&st).unwrap();
    assert_eq!(shown.title, "WAY TO w1 +-4 m, shared start");
    assert_eq!(shown.way.entry.p, nalgebra::Vector3::new(6.0, 20.0, 0.0));
    let draw = |app: &App| {
        let mut t = Terminal::new(TestBackend::new(140, 40)).unwrap();
        t.draw(|f| pdr::tui::render::draw(f, app, &st)).unwrap();
        t.backend().to_string()
    };
    let frame = draw(&app);
    assert!(frame.contains("WAY TO w1 +-4 m, shared start"), "{frame}");
    assert!(frame.contains("m to w1"), "{frame}");
    let src = pdr::live::ReplaySession::start(
        Vec::new(),
        200.0,
        pdr::nav::NavConfig::default(),
        0.0,
        "none",
        pdr::live::ReplayWith::default(),
    )
    .unwrap();
    let key = |app: &mut App| {
        let k = KeyEvent::new(KeyCode::Char('w'), KeyModifiers::NONE);
        let _ = app.on_key(k, &st, &src);
        app.shown_way(&st).map(|w| w.title)
    };
    assert_eq!(key(&mut app).as_deref(), Some("WAY BACK"));
    assert_eq!(key(&mut app), None);
    assert_eq!(
        key(&mut app).as_deref(),
        Some("WAY TO w1 +-4 m, shared start")
    );
}

/// On the walker's screen, `w` shows the way back: the next instruction, the distance
/// to the entry and how well the position is known, and draws it on the map.
#[test]
fn the_screen_shows_the_way_back_on_w() {
    use pdr::live::{ReplaySession, StateSource};
    use pdr::nav::NavConfig;
    use pdr::tui::run::{ScriptedEvents, run};
    use pdr::tui::{App, TuiConfig};
    use ratatui::Terminal;
    use ratatui::backend::TestBackend;
    use ratatui::crossterm::event::{Event, KeyCode, KeyEvent, KeyModifiers};

    let (h, rec, st) = demo_at(40.0);
    let mut app = App::new(TuiConfig::default(), true);
    app.way_from = Some(st.footfalls.len());
    let way = app.way_back(&st).unwrap();
    assert!(way.length_m > 8.0 && way.off_trail_m < 0.5, "{way:?}");
    let mut t = Terminal::new(TestBackend::new(140, 40)).unwrap();
    t.draw(|f| pdr::tui::render::draw(f, &app, &st)).unwrap();
    let frame = t.backend().to_string();
    assert!(frame.contains("WAY BACK"), "{frame}");
    assert!(frame.contains("m to the entry"), "{frame}");

    // The key itself, on a replay's screen: on, then off.
    let src = ReplaySession::start(
        rec.samples,
        h.rate_hz,
        NavConfig::default(),
        0.0,
        "demo",
        pdr::live::ReplayWith::default(),
    )
    .unwrap();
    while src.state().link.state != pdr::live::LinkState::Stopped {
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let mut app = App::new(TuiConfig::default(), true);
    let mut term = Terminal::new(TestBackend::new(140, 40)).unwrap();
    let mut press = |app: &mut App, c: char| {
        let k = Event::Key(KeyEvent::new(KeyCode::Char(c), KeyModifiers::NONE));
        let stop = std::sync::atomic::AtomicBool::new(false);
        let mut ev = ScriptedEvents(std::collections::VecDeque::from(vec![Some(k), None]));
        run(
            &mut term,
            app,
            &src as &dyn StateSource,
            &mut ev,
            &stop,
            Some(2),
        )
        .unwrap();
        term.backend().to_string()
    };
    let on = press(&mut app, 'w');
    assert!(app.way_from.is_some() && on.contains("WAY BACK"), "{on}");
    let off = press(&mut app, 'w');
    assert!(
        app.way_from.is_none() && !off.contains("WAY BACK "),
        "{off}"
    );
}
