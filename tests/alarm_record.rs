//! A walker's own recording keeps what happened to them: the mayday called and
//! cancelled, the post's roll call as it arrived and the walker's answer are in the
//! events file beside the recording, come out of every `pdr export` at their times,
//! and a replay presses the walker's keys again at the same moments of the walk.
//!
//! The live session runs the real binary on a pseudo-terminal, publishing to a real
//! Mosquitto on loopback, with a real post (`pdr team`) calling the roll.

mod common;

use std::io::Write;
use std::process::Stdio;
use std::time::{Duration, Instant};

use common::broker::{Broker, mosquitto, pdr, tmp};
use common::live::{demo_lines, lines_of, live_on, recording_in, wait_for};

/// The time (the first word) of the first line of `text` containing `what`.
fn time_of(text: &str, what: &str) -> f64 {
    text.lines()
        .find(|l| l.contains(what))
        .and_then(|l| l.split_whitespace().next()?.parse().ok())
        .unwrap_or_else(|| panic!("no {what:?} in\n{text}"))
}

#[test]
fn a_walkers_mayday_orders_and_answers_are_recorded_exported_and_replayed() {
    let Some(bin) =
        mosquitto("a_walkers_mayday_orders_and_answers_are_recorded_exported_and_replayed")
    else {
        return;
    };
    let d = tmp("alarm-record");
    let b = Broker::start(bin, &d, "");
    common::broker::share_order_key(&d);
    let rec = d.join("post");
    let (mut post, mut post_in, post_rx) = common::broker::talking_post(
        &d,
        &b.url(false),
        40.0,
        &["--record", rec.to_str().unwrap()],
    );

    // The demo walk's first 30 s, as a CSV board sends it, on a pty at 200 Hz.
    let lines = demo_lines(6000);
    let (mut master, pty) = common::live::pty();
    let rec_dir = d.join("walker");
    let mut live = live_on(&d, &pty, &rec_dir, 34)
        .args(["--publish", &b.url(false), "--team", "t", "--walker", "w1"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut live_in = live.stdin.take().unwrap();
    let live_rx = lines_of(live.stdout.take().unwrap());
    std::thread::sleep(Duration::from_millis(800));
    let feeder = std::thread::spawn(move || {
        let start = Instant::now();
        for (k, l) in lines.iter().enumerate() {
            let due = Duration::from_secs_f64(k as f64 / 200.0);
            if let Some(w) = due.checked_sub(start.elapsed()) {
                std::thread::sleep(w);
            }
            if master.write_all(l.as_bytes()).is_err() {
                break;
            }
        }
        // The pty stays open until the session's end.
        std::thread::sleep(Duration::from_secs(6));
    });

    let (mut live_text, mut post_text) = (String::new(), String::new());
    assert!(
        wait_for(&post_rx, "1 walkers", 12.0, &mut post_text).is_some() || post_text.contains("w1"),
        "{post_text}"
    );
    // The walker calls a mayday and, seen by the post, cancels it.
    writeln!(live_in, "mayday").unwrap();
    assert!(
        wait_for(&live_rx, "MAYDAY called", 5.0, &mut live_text).is_some(),
        "{live_text}"
    );
    assert!(
        wait_for(&post_rx, "MAYDAY w1", 5.0, &mut post_text).is_some(),
        "{post_text}"
    );
    writeln!(live_in, "cancel").unwrap();
    assert!(
        wait_for(&live_rx, "alarm cancelled", 5.0, &mut live_text).is_some(),
        "{live_text}"
    );
    // The post calls the roll; the walker answers.
    writeln!(post_in, "roll-call").unwrap();
    assert!(
        wait_for(
            &live_rx,
            "ORDER from the post: ROLL CALL",
            5.0,
            &mut live_text
        )
        .is_some(),
        "{live_text}"
    );
    writeln!(live_in, "par").unwrap();
    assert!(
        wait_for(
            &live_rx,
            "answered the post's roll-call",
            5.0,
            &mut live_text
        )
        .is_some()
            || wait_for(&post_rx, "not yet none", 5.0, &mut post_text).is_some(),
        "{live_text}\n{post_text}"
    );
    drop(live_in);
    let out = live.wait_with_output().unwrap();
    live_text.push_str(&String::from_utf8_lossy(&out.stdout));
    while let Ok(l) = live_rx.try_recv() {
        live_text.push_str(&l);
        live_text.push('\n');
    }
    let _ = feeder.join();
    let _ = post.kill();
    let _ = post.wait();

    // The events file beside the recording.
    let rec = recording_in(&rec_dir);
    let events = pdr::imu::events_log::read_events_beside(&rec).unwrap();
    let kinds: Vec<(&str, &str)> = events
        .iter()
        .map(|e| (e.kind.name(), e.what.as_str()))
        .collect();
    for want in [
        ("key", "mayday"),
        ("alarm", "MAYDAY"),
        ("key", "cancel"),
        ("alarm", "quiet"),
        ("order", "roll-call"),
        ("key", "answer"),
        ("answer", "roll-call"),
    ] {
        assert!(kinds.contains(&want), "{want:?} not in {kinds:?}");
    }
    let called = events
        .iter()
        .find(|e| e.what == "MAYDAY")
        .map(|e| e.t_s)
        .unwrap();
    assert!(
        (called - time_of(&live_text, "MAYDAY called")).abs() < 0.06,
        "{events:?}\n{live_text}"
    );

    // Every export has them at their times.
    let origin = ["--origin", "42.29,-83.71,250,30"];
    let export = |format: &str| -> String {
        let o_path = d.join(format!("walk.{format}"));
        let o = pdr(&d)
            .args(["export"])
            .arg(&rec)
            .args(["-f", format])
            .args(origin)
            .arg("-o")
            .arg(&o_path)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        std::fs::read_to_string(&o_path).unwrap()
    };
    let gpx = export("gpx");
    assert!(gpx.contains("<name>MAYDAY called</name>"), "{gpx}");
    assert!(gpx.contains("<name>alarm cancelled by the walker</name>"));
    assert!(gpx.contains("<name>ORDER "), "{gpx}");
    assert!(gpx.contains("<name>answered roll-call "), "{gpx}");
    let at = format!("t_s=\"{called:.3}\"");
    assert!(gpx.contains(&at), "no waypoint at {at}");
    let kml = export("kml");
    assert!(kml.contains("<name>MAYDAY called</name>"), "{kml}");
    let geo: serde_json::Value = serde_json::from_str(&export("geojson")).unwrap();
    let feats = geo["features"].as_array().unwrap();
    assert!(
        feats
            .iter()
            .any(|f| f["properties"]["kind"] == "answer" && f["properties"]["time_utc"].is_string()),
        "{geo}"
    );
    let csv = export("csv");
    let head = csv.lines().next().unwrap();
    assert!(head.ends_with(",event"), "{head}");
    let row = csv
        .lines()
        .find(|l| l.ends_with(",MAYDAY called"))
        .unwrap_or_else(|| panic!("{csv}"));
    assert_eq!(row.split(',').count(), head.split(',').count(), "{row}");
    assert!(row.starts_with(&format!(",{called:.3},")), "{row}");

    // A replay presses the keys again at the same moments.
    let o = pdr(&d)
        .args(["replay", "--no-tui"])
        .arg(&rec)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let replayed = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(o.status.success(), "{replayed}");
    for what in ["MAYDAY called", "alarm cancelled by the walker"] {
        let (a, b) = (time_of(&live_text, what), time_of(&replayed, what));
        assert!(
            (a - b).abs() < 0.06,
            "{what}: live {a}, replay {b}\n{replayed}"
        );
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// A walker whose link is down when it calls a mayday raises it as soon as the link is
/// back (the disk queue), and a post started after that sees it (the retained alert).
#[test]
fn a_mayday_called_offline_reaches_a_post_started_later() {
    let Some(bin) = mosquitto("a_mayday_called_offline_reaches_a_post_started_later") else {
        return;
    };
    let d = tmp("alarm-offline");
    let port = common::broker::free_port();
    let url = format!("mqtt://127.0.0.1:{port}");
    // No broker yet: the walker calls the mayday with its link down.
    let mut walker = common::broker::walker(&d, &url, "w1", "4", &[])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut walker_in = walker.stdin.take().unwrap();
    let walker_rx = lines_of(walker.stdout.take().unwrap());
    writeln!(walker_in, "mayday").unwrap();
    let mut walker_text = String::new();
    assert!(
        wait_for(&walker_rx, "MAYDAY called", 10.0, &mut walker_text).is_some(),
        "{walker_text}"
    );
    std::thread::sleep(Duration::from_secs(2));
    // The broker comes up; the walker's queue drains into it.
    let _b = Broker::start_on(bin, &d, "", port);
    std::thread::sleep(Duration::from_secs(6));
    // A post started now sees the walker in MAYDAY at once.
    let mut post = pdr(&d)
        .args(["team", "--broker", &url, "--team", "t", "--no-tui"])
        .args(["--duration", "8"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let post_rx = lines_of(post.stdout.take().unwrap());
    let mut post_text = String::new();
    let seen = wait_for(&post_rx, "MAYDAY w1", 8.0, &mut post_text);
    let _ = post.kill();
    let _ = post.wait();
    let _ = walker.kill();
    let _ = walker.wait();
    let line = seen.unwrap_or_else(|| panic!("no MAYDAY at the late post:\n{post_text}"));
    assert!(line.contains("MAYDAY w1 (called) at ("), "{line}");
    let _ = std::fs::remove_dir_all(&d);
}
