//! The no-motion alarm on real walks: no recording in the shared datasets (walks, runs,
//! crawls, kneels, standstills of up to about 15 s) nor the bundled demo pre-alarms; a
//! simulated walk with a 40 s lie-down pre-alarms 20 s into it and alarms at 30 s.

mod common;

use std::path::Path;

use pdr::alarm::{AlarmConfig, AlarmLevel, NoMotionAlarm};

/// Every sample of `path` (a recording, or `MANIFEST#NAME`) through the alarm: its
/// events, and the longest time the boot did not move, s.
fn alarm_over(path: &Path) -> (Vec<pdr::alarm::AlarmEvent>, f64) {
    let (_, reader) = pdr::imu::open_any(path).unwrap();
    let mut a = NoMotionAlarm::new(AlarmConfig::default());
    let mut longest = 0.0f64;
    let mut events = Vec::new();
    for s in reader {
        a.push(&s);
        longest = longest.max(a.state().still_s);
        events.extend(a.take_events());
    }
    (events, longest)
}

fn names(manifest: &Path) -> Vec<String> {
    let m = pdr::imu::manifest::Manifest::load(manifest).unwrap();
    m.recordings.iter().map(|r| r.name.clone()).collect()
}

#[test]
fn no_recording_of_the_shared_sets_nor_the_demo_pre_alarms() {
    let (ev, longest) = alarm_over(&common::broker::repo().join("assets/demo/walk.csv"));
    assert!(ev.is_empty(), "the demo: {ev:?}");
    eprintln!("alarm: the demo walk: longest still {longest:.1} s");
    for set in ["manifest.toml", "gaits/manifest.toml"] {
        let Some(m) = common::shared_dataset(
            set,
            "no_recording_of_the_shared_sets_nor_the_demo_pre_alarms",
        ) else {
            return;
        };
        for name in names(&m) {
            let p = std::path::PathBuf::from(format!("{}#{name}", m.display()));
            let (ev, longest) = alarm_over(&p);
            eprintln!("alarm: {set} {name}: longest still {longest:.1} s");
            assert!(ev.is_empty(), "{name}: {ev:?}");
        }
    }
}

#[test]
fn a_forty_second_lie_down_pre_alarms_at_twenty_and_alarms_at_thirty() {
    let sc = pdr::sim::Scenario::parse(
        r#"
seed = 3
rate_hz = 200
start_still_s = 5
[path]
shape = "legs"
legs = [{ straight_m = 20 }, { stand_s = 40 }, { straight_m = 10 }]
[sensor]
profile = "nimu"
"#,
        Path::new("lie-down.toml"),
    )
    .unwrap();
    let walk = sc.simulate(None);
    let mut a = NoMotionAlarm::new(AlarmConfig::default());
    let mut events = Vec::new();
    let mut still_from = None;
    for s in &walk.samples {
        a.push(s);
        let st = a.state();
        if st.still_s > 5.0 && still_from.is_none() && s.t_s > 10.0 {
            still_from = Some(s.t_s - st.still_s);
        }
        events.extend(a.take_events());
    }
    let t0 = still_from.expect("the stand");
    assert_eq!(events.len(), 2, "{events:?}");
    assert_eq!(events[0].level, AlarmLevel::PreAlarm);
    assert_eq!(events[1].level, AlarmLevel::Alarm);
    let (pre, full) = (events[0].t_s - t0, events[1].t_s - t0);
    assert!(
        (pre - 20.0).abs() <= 1.0 && (full - 30.0).abs() <= 1.0,
        "{pre} {full}"
    );
}

/// `pdr` with arguments, in the repository; its output.
fn pdr(args: &[&std::ffi::OsStr]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_pdr"))
        .args(args)
        .current_dir(common::broker::repo())
        .env_remove("PDR_CONFIG")
        .env("XDG_CONFIG_HOME", "/nonexistent")
        .stdin(std::process::Stdio::null())
        .output()
        .unwrap()
}

/// The time of the first status line that says `what`.
fn said_at(text: &str, what: &str) -> Option<f64> {
    text.lines()
        .find(|l| l.contains(what))
        .and_then(|l| l.split_whitespace().next()?.parse().ok())
}

#[test]
fn a_replay_of_a_lie_down_says_the_pre_alarm_and_the_alarm_at_their_times() {
    let d = common::broker::tmp("alarm-replay");
    let sc = d.join("lie-down.toml");
    std::fs::write(
        &sc,
        "seed = 3\nrate_hz = 200\nstart_still_s = 5\n[path]\nshape = \"legs\"\n\
         legs = [{ straight_m = 20 }, { stand_s = 40 }, { straight_m = 10 }]\n\
         [sensor]\nprofile = \"nimu\"\n",
    )
    .unwrap();
    let out = d.join("sim");
    let o = pdr(&[
        "simulate".as_ref(),
        sc.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rec = out.join("walk.csv");
    // The samples' clock: at 20 times real time the events come at the walk's times.
    let o = pdr(&[
        "replay".as_ref(),
        "--no-tui".as_ref(),
        "--speed".as_ref(),
        "20".as_ref(),
        rec.as_os_str(),
    ]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{text}");
    let (_, r) = pdr::imu::read_recording(&rec).unwrap();
    let mut a = NoMotionAlarm::new(AlarmConfig::default());
    let mut stand_from = None;
    for s in &r.samples {
        a.push(s);
        if a.state().still_s > 5.0 && stand_from.is_none() && s.t_s > 10.0 {
            stand_from = Some(s.t_s - a.state().still_s);
        }
    }
    let t0 = stand_from.unwrap();
    let pre = said_at(&text, "PRE-ALARM: no motion").unwrap_or_else(|| panic!("{text}"));
    let full = said_at(&text, "ALARM: no motion (latched").unwrap_or_else(|| panic!("{text}"));
    assert!(
        ((pre - t0) - 20.0).abs() <= 1.0,
        "pre-alarm at {pre}, still from {t0}"
    );
    assert!(
        ((full - t0) - 30.0).abs() <= 1.0,
        "alarm at {full}, still from {t0}"
    );
    // The walk goes on afterwards: the alarm stays (latched) in the status lines.
    assert!(text.contains("          ALARM since "), "{text}");
    let _ = std::fs::remove_dir_all(&d);
}
