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

/// Lines of a child's standard output as they come, each with when it came.
fn stamped_lines(
    out: std::process::ChildStdout,
) -> std::sync::mpsc::Receiver<(std::time::Instant, String)> {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        use std::io::BufRead;
        for l in std::io::BufReader::new(out).lines() {
            let Ok(l) = l else { return };
            if tx.send((std::time::Instant::now(), l)).is_err() {
                return;
            }
        }
    });
    rx
}

/// The bar: a walk with a lie-down replayed at 1x with `--publish` and `--cot`: the
/// walker alarms at 30 s of stillness; within 1 s the post's `--no-tui` output says
/// MAYDAY for it (real Mosquitto on loopback) and a CoT listener has ATAK's
/// `b-a-o-tbl` 911 alert for it.
#[test]
fn a_walker_down_is_a_mayday_at_the_post_and_on_tak_within_a_second() {
    use std::io::Read;
    use std::process::Stdio;
    use std::time::{Duration, Instant};
    let Some(bin) = common::broker::mosquitto(
        "a_walker_down_is_a_mayday_at_the_post_and_on_tak_within_a_second",
    ) else {
        return;
    };
    let d = common::broker::tmp("alarm-mayday");
    let b = common::broker::Broker::start(bin, &d, "");
    let sc = d.join("down.toml");
    std::fs::write(
        &sc,
        "seed = 4\nrate_hz = 200\nstart_still_s = 3\n[path]\nshape = \"legs\"\n\
         legs = [{ straight_m = 6 }, { stand_s = 33 }, { straight_m = 3 }]\n\
         [sensor]\nprofile = \"nimu\"\n",
    )
    .unwrap();
    let sim = d.join("sim");
    let o = pdr(&[
        "simulate".as_ref(),
        sc.as_os_str(),
        "-o".as_ref(),
        sim.as_os_str(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // A TAK server's streaming input: every byte it gets, stamped.
    let tak = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let tak_port = tak.local_addr().unwrap().port();
    let (tak_tx, tak_rx) = std::sync::mpsc::channel::<(Instant, String)>();
    std::thread::spawn(move || {
        let Ok((mut s, _)) = tak.accept() else { return };
        let mut buf = [0u8; 65536];
        while let Ok(n) = s.read(&mut buf) {
            if n == 0
                || tak_tx
                    .send((
                        Instant::now(),
                        String::from_utf8_lossy(&buf[..n]).into_owned(),
                    ))
                    .is_err()
            {
                return;
            }
        }
    });
    let mut post = common::broker::pdr(&d)
        .args([
            "team",
            "--broker",
            &b.url(false),
            "--team",
            "t",
            "--no-tui",
            "--duration",
            "60",
        ])
        .arg("--record")
        .arg(d.join("rec"))
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let post_lines = stamped_lines(post.stdout.take().unwrap());
    std::thread::sleep(Duration::from_millis(800));
    let mut walker = common::broker::pdr(&d)
        .args([
            "replay",
            "--no-tui",
            "--speed",
            "1",
            "--publish",
            &b.url(false),
        ])
        .args([
            "--team",
            "t",
            "--walker",
            "w1",
            "--cot",
            &format!("tcp://127.0.0.1:{tak_port}"),
        ])
        .args(["--origin", "42.29,-83.71,250,30"])
        .arg(sim.join("walk.csv"))
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let walker_lines = stamped_lines(walker.stdout.take().unwrap());
    let deadline = Instant::now() + Duration::from_secs(70);
    let mut alarm_at = None;
    let mut walker_text = String::new();
    while alarm_at.is_none() && Instant::now() < deadline {
        if let Ok((t, l)) = walker_lines.recv_timeout(Duration::from_millis(200)) {
            walker_text.push_str(&l);
            walker_text.push('\n');
            if l.contains(" s  ALARM: no motion") {
                alarm_at = Some(t);
            }
        }
    }
    let alarm_at = alarm_at.unwrap_or_else(|| panic!("the walker never alarmed:\n{walker_text}"));
    let mut mayday_at = None;
    let mut post_text = String::new();
    while mayday_at.is_none() && Instant::now() < alarm_at + Duration::from_secs(5) {
        if let Ok((t, l)) = post_lines.recv_timeout(Duration::from_millis(100)) {
            if l.contains("MAYDAY w1") && mayday_at.is_none() {
                mayday_at = Some(t);
            }
            post_text.push_str(&l);
            post_text.push('\n');
        }
    }
    let mut tbl_at = None;
    let mut tak_text = String::new();
    while tbl_at.is_none() && Instant::now() < alarm_at + Duration::from_secs(5) {
        if let Ok((t, chunk)) = tak_rx.recv_timeout(Duration::from_millis(100)) {
            tak_text.push_str(&chunk);
            if tak_text.contains("type=\"b-a-o-tbl\"") {
                tbl_at = Some(t);
            }
        }
    }
    let _ = walker.kill();
    let _ = post.kill();
    let _ = walker.wait();
    let _ = post.wait();
    let late =
        |at: Option<Instant>| at.map(|t| t.saturating_duration_since(alarm_at).as_secs_f64());
    let post_late =
        late(mayday_at).unwrap_or_else(|| panic!("no MAYDAY at the post:\n{post_text}"));
    assert!(
        post_late <= 1.0,
        "the post said MAYDAY {post_late:.2} s after the alarm"
    );
    let tak_late = late(tbl_at).unwrap_or_else(|| panic!("no b-a-o-tbl on TAK:\n{tak_text}"));
    assert!(
        tak_late <= 1.0,
        "TAK had the 911 alert {tak_late:.2} s after the alarm"
    );
    // (A replay's own uid: never the live unit's.)
    assert!(
        tak_text.contains("uid=\"pdr-t-w1-replay-9-1-1\""),
        "{tak_text}"
    );
    assert!(post_text.contains("(no motion)"), "{post_text}");
    // The debrief has the MAYDAY at its time and place.
    let gpx = d.join("team.gpx");
    let o = pdr(&[
        "team".as_ref(),
        "export".as_ref(),
        d.join("rec").as_os_str(),
        "-f".as_ref(),
        "gpx".as_ref(),
        "-o".as_ref(),
        gpx.as_os_str(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let g = std::fs::read_to_string(&gpx).unwrap();
    assert!(g.contains("<name>w1 MAYDAY (no motion)</name>"), "{g}");
    assert!(g.contains("<type>alert</type>"), "{g}");
    let _ = std::fs::remove_dir_all(&d);
}
