//! The team channel tried as a hostile walker and a careless operator would, with a
//! real Mosquitto on loopback: oversized, forged, out-of-range and out-of-order
//! messages, escape sequences, a post that joins late, a queue line no broker takes
//! and a queue on a full disk. Each test starts its own broker and stops it.

mod common;

use std::io::Write;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::broker::*;

/// `mosquitto_pub` of one message (from a file, so any size and any byte goes).
fn publish(b: &Broker, dir: &Path, topic: &str, payload: &[u8], retain: bool) {
    let f = dir.join(format!("pub-{}.bin", payload.len()));
    std::fs::write(&f, payload).unwrap();
    let mut c = Command::new(tool("mosquitto_pub").expect("mosquitto_pub"));
    c.args([
        "-h",
        "127.0.0.1",
        "-p",
        &b.port.to_string(),
        "-q",
        "1",
        "-t",
        topic,
        "-f",
    ])
    .arg(&f);
    if retain {
        c.arg("-r");
    }
    let o = c.output().unwrap();
    assert!(o.status.success(), "mosquitto_pub: {}", out(&o));
}

/// A state message as pdr sends it.
fn state(walker: &str, session: &str, seq: u64, steps: u64, x: f64) -> serde_json::Value {
    serde_json::json!({
        "walker": walker, "team": "t", "session": session, "seq": seq, "kind": "footfall",
        "t_utc": "2026-12-17T12:00:00.000Z", "t_s": seq as f64, "steps": steps,
        "distance_m": steps as f64 * 0.7, "x_m": x, "y_m": 0.0, "z_m": 0.0,
        "heading_deg": 0.0, "pos_sigma_m": 0.1, "drift": "DRIFT OK", "motion": "walk",
        "link": "ok", "queued": 0
    })
}

/// The last table a `pdr team --no-tui` printed: its rows by walker.
fn last_rows(text: &str) -> Vec<String> {
    let mut rows = Vec::new();
    for l in text.lines() {
        if l.contains(" s  team t:") {
            rows.clear();
        } else if l.starts_with("  ") && l.contains(" steps ") {
            rows.push(l.trim().to_string());
        }
    }
    rows
}

fn row<'a>(rows: &'a [String], walker: &str) -> Option<&'a String> {
    rows.iter()
        .find(|r| r.split_whitespace().next() == Some(walker))
}

/// The bar: a retained 2 MB message on a walker's topic, and a post of the team still
/// lists a real walker replayed after it (a fresh post, and one that was running).
#[test]
fn a_retained_oversized_message_does_not_stop_the_post() {
    let Some(bin) = mosquitto("a_retained_oversized_message_does_not_stop_the_post") else {
        return;
    };
    let d = tmp("oversized");
    let b = Broker::start(bin, &d, "");
    let mut big = state("evil", "s", 1, 1, 0.0);
    big["drift"] = serde_json::Value::String("x".repeat(2 << 20));
    publish(
        &b,
        &d,
        "pdr/v1/t/evil/state",
        big.to_string().as_bytes(),
        true,
    );
    let p = post(&d, &b.url(false), 14.0, &[]);
    std::thread::sleep(Duration::from_millis(800));
    let w = walker(&d, &b.url(false), "w1", "20", &[]).output().unwrap();
    assert!(w.status.success(), "{}", out(&w));
    let text = wait_out(p);
    let rows = last_rows(&text);
    let r = row(&rows, "w1").unwrap_or_else(|| panic!("no w1: {text}"));
    assert!(r.contains(&format!("steps {:>5}", DEMO_STEPS)), "{r}");
    assert!(text.contains("oversized"), "the refusal is counted: {text}");
    assert!(
        !text.contains("BROKER DOWN") && !text.contains("unreachable"),
        "{text}"
    );
    // A post started afresh gets the retained 2 MB first, and lists w1 all the same
    // (w1's retained status names it; its state comes from its own new replay).
    let p2 = other_post(&d, &b.url(false), 10.0, "post-two");
    std::thread::sleep(Duration::from_millis(800));
    let w = walker(&d, &b.url(false), "w1", "20", &[]).output().unwrap();
    assert!(w.status.success(), "{}", out(&w));
    let text = wait_out(p2);
    let rows = last_rows(&text);
    let r = row(&rows, "w1").unwrap_or_else(|| panic!("no w1 on a fresh post: {text}"));
    assert!(r.contains(&format!("steps {:>5}", DEMO_STEPS)), "{r}");
    // The record keeps the refusal, not the 2 MB.
    let rec = std::fs::metadata(d.join("rec/team-t.jsonl")).unwrap().len();
    assert!(rec < 1 << 20, "the record holds {rec} bytes");
    let _ = std::fs::remove_dir_all(&d);
}

/// The bar: messages on evil's topics claiming to be w1 leave w1's exported track
/// within 100 m of its start; the live board refuses them too, and counts them.
#[test]
fn forged_messages_leave_the_debrief_alone() {
    let Some(bin) = mosquitto("forged_messages_leave_the_debrief_alone") else {
        return;
    };
    let d = tmp("forged");
    let b = Broker::start(bin, &d, "");
    let p = post(&d, &b.url(false), 12.0, &[]);
    std::thread::sleep(Duration::from_millis(800));
    let w = walker(&d, &b.url(false), "w1", "20", &[]).output().unwrap();
    assert!(w.status.success(), "{}", out(&w));
    // w1's own session, as the record has it, forged onto evil's topic: far away.
    let rec = std::fs::read_to_string(d.join("rec/team-t.jsonl")).unwrap();
    let real: serde_json::Value = rec
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .find(|v| v["topic"] == "pdr/v1/t/w1/state")
        .expect("a w1 state")["message"]
        .clone();
    let mut forged = real.clone();
    forged["seq"] = serde_json::json!(5000);
    forged["x_m"] = serde_json::json!(5000.0);
    publish(
        &b,
        &d,
        "pdr/v1/t/evil/state",
        forged.to_string().as_bytes(),
        false,
    );
    let status = serde_json::json!({
        "walker": "w1", "team": "t", "state": "online", "session": real["session"],
        "started_utc": "2026-12-17T12:00:00.000Z", "origin": "-33.9,151.2,0,0"
    });
    publish(
        &b,
        &d,
        "pdr/v1/t/evil/status",
        status.to_string().as_bytes(),
        true,
    );
    // Another team's walker of the same name, on its own topic: its own walk.
    let mut other = real.clone();
    other["team"] = serde_json::json!("u");
    other["x_m"] = serde_json::json!(9000.0);
    publish(
        &b,
        &d,
        "pdr/v1/u/w1/state",
        other.to_string().as_bytes(),
        false,
    );
    std::thread::sleep(Duration::from_millis(1500));
    let text = wait_out(p);
    assert!(text.contains("forged"), "{text}");
    assert!(row(&last_rows(&text), "evil").is_none(), "{text}");
    // The debrief, placed at an origin.
    let gpx = d.join("team.gpx");
    let o = pdr(&d)
        .args(["team", "export"])
        .arg(d.join("rec"))
        .args(["-f", "gpx", "--origin", "52.0,13.0,40,0", "-o"])
        .arg(&gpx)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", out(&o));
    assert!(
        out(&o).contains("refused"),
        "the passed-over lines are said: {}",
        out(&o)
    );
    let g = std::fs::read_to_string(&gpx).unwrap();
    assert!(!g.contains("<name>evil"), "{g}");
    let mut n = 0;
    for part in g.split("<trkpt ").skip(1) {
        let num = |k: &str| -> f64 {
            let s = &part[part.find(k).unwrap() + k.len()..];
            s[..s.find('"').unwrap()].parse().unwrap()
        };
        let (lat, lon) = (num("lat=\""), num("lon=\""));
        let north = (lat - 52.0).to_radians() * 6_371_000.0;
        let east = (lon - 13.0).to_radians() * 6_371_000.0 * 52f64.to_radians().cos();
        assert!(
            north.hypot(east) < 100.0,
            "a point {north:.0} m N {east:.0} m E of the start"
        );
        n += 1;
    }
    assert!(n as u64 >= DEMO_STEPS, "{n} points");
    let _ = std::fs::remove_dir_all(&d);
}

/// The bars: no ESC or BEL a walker sent reaches the operator's terminal; an older
/// seq after a newer one leaves the newer state on every post (two posts here); seq
/// at the end of the range is refused, not a crash.
#[test]
fn what_walkers_send_cannot_drive_the_terminal_or_turn_back_the_state() {
    let Some(bin) = mosquitto("what_walkers_send_cannot_drive_the_terminal_or_turn_back_the_state")
    else {
        return;
    };
    let d = tmp("escapes");
    let b = Broker::start(bin, &d, "");
    let p1 = post(&d, &b.url(false), 6.0, &[]);
    let p2 = other_post(&d, &b.url(false), 6.0, "post-two");
    std::thread::sleep(Duration::from_millis(1000));
    let mut evil = state("w9", "s", 1, 1, 0.0);
    evil["drift"] = serde_json::json!("\u{1b}[2J\u{7}gotcha");
    evil["motion"] = serde_json::json!("\u{1b}]0;pwned\u{7}");
    publish(
        &b,
        &d,
        "pdr/v1/t/w9/state",
        evil.to_string().as_bytes(),
        false,
    );
    publish(
        &b,
        &d,
        "pdr/v1/t/w2/state",
        state("w2", "s", u64::MAX, 1, 0.0).to_string().as_bytes(),
        false,
    );
    publish(
        &b,
        &d,
        "pdr/v1/t/w2/state",
        state("w2", "s", 10, 10, 1.0).to_string().as_bytes(),
        false,
    );
    publish(
        &b,
        &d,
        "pdr/v1/t/w2/state",
        state("w2", "s", 5, 5, 0.5).to_string().as_bytes(),
        false,
    );
    for p in [p1, p2] {
        let o = p.wait_with_output().unwrap();
        assert!(o.status.success(), "{}", out(&o));
        for bytes in [&o.stdout, &o.stderr] {
            assert!(
                !bytes.contains(&0x1b) && !bytes.contains(&0x07),
                "{}",
                out(&o)
            );
        }
        let text = out(&o);
        let rows = last_rows(&text);
        let r = row(&rows, "w2").unwrap_or_else(|| panic!("no w2: {text}"));
        assert!(r.contains("steps    10"), "the newer state stays: {r}");
        assert!(row(&rows, "w9").is_none(), "{text}");
        assert!(text.contains("invalid"), "{text}");
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// The bar: a post that joins mid-walk reports no missing messages for what was sent
/// before it joined.
#[test]
fn a_post_that_joins_late_counts_nothing_before_it_as_missing() {
    let Some(bin) = mosquitto("a_post_that_joins_late_counts_nothing_before_it_as_missing") else {
        return;
    };
    let d = tmp("late");
    let b = Broker::start(bin, &d, "");
    let mut w = walker(&d, &b.url(false), "w1", "6", &[])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_secs(4));
    let p = post(&d, &b.url(false), 30.0, &[]);
    let t = Instant::now();
    while w.try_wait().unwrap().is_none() && t.elapsed() < Duration::from_secs(40) {
        std::thread::sleep(Duration::from_millis(200));
    }
    std::thread::sleep(Duration::from_millis(1500));
    let _ = Command::new("kill").arg(p.id().to_string()).status();
    let text = wait_out(p);
    let rows = last_rows(&text);
    let r = row(&rows, "w1").unwrap_or_else(|| panic!("no w1: {text}"));
    assert!(r.contains(&format!("steps {:>5}", DEMO_STEPS)), "{r}");
    assert!(!r.contains("missing"), "{r}");
    let _ = std::fs::remove_dir_all(&d);
}

/// A queue line no broker takes (over the largest message) is dropped, counted and
/// said, never retried for ever: the rest of the walk arrives, and the exit status
/// says a message was lost.
#[test]
fn an_oversized_queue_line_is_dropped_not_retried_for_ever() {
    let Some(bin) = mosquitto("an_oversized_queue_line_is_dropped_not_retried_for_ever") else {
        return;
    };
    let d = tmp("queue-line");
    let b = Broker::start(bin, &d, "");
    let q = d.join("data/pdr/uplink/t/w1");
    std::fs::create_dir_all(&q).unwrap();
    let huge = format!("{{\"walker\":\"w1\",\"pad\":\"{}\"}}", "x".repeat(20_000));
    std::fs::write(q.join("queue.jsonl"), format!("{huge}\n")).unwrap();
    let p = post(&d, &b.url(false), 12.0, &[]);
    std::thread::sleep(Duration::from_millis(800));
    let t = Instant::now();
    let w = walker(&d, &b.url(false), "w1", "20", &[]).output().unwrap();
    assert!(
        t.elapsed() < Duration::from_secs(30),
        "the walker was wedged"
    );
    let text = out(&w);
    assert!(!w.status.success(), "a loss is in the exit status: {text}");
    assert!(
        text.contains("lost 1 messages") && text.contains("too large"),
        "{text}"
    );
    let text = wait_out(p);
    let r = last_rows(&text);
    let r = row(&r, "w1").unwrap_or_else(|| panic!("no w1: {text}"));
    assert!(r.contains(&format!("steps {:>5}", DEMO_STEPS)), "{r}");
    let _ = std::fs::remove_dir_all(&d);
}

/// A full disk under the walker's queue while the broker is up: nothing is lost (the
/// queue goes on in memory and says so), the walk arrives whole, and a session with
/// no disk at all still starts. Needs a small tmpfs (root).
#[test]
fn a_full_disk_under_the_queue_loses_nothing_while_the_broker_is_up() {
    let Some(bin) = mosquitto("a_full_disk_under_the_queue_loses_nothing_while_the_broker_is_up")
    else {
        return;
    };
    let d = tmp("full-queue");
    let data = d.join("data");
    std::fs::create_dir_all(&data).unwrap();
    let mounted = Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=64k", "tmpfs"])
        .arg(&data)
        .output()
        .is_ok_and(|o| o.status.success());
    if !mounted {
        if std::env::var_os("CI").is_some() {
            panic!("CI runs as root: the tmpfs must mount");
        }
        common::skipped(
            "full disk under the queue",
            "cannot mount a small tmpfs (needs root)",
        );
        return;
    }
    // Fill it: the queue folder exists, and no byte more fits.
    let q = data.join("pdr/uplink/t/w1");
    std::fs::create_dir_all(&q).unwrap();
    if let Ok(mut f) = std::fs::File::create(data.join("filler")) {
        let block = vec![0u8; 4096];
        while f.write_all(&block).is_ok() {}
    }
    let b = Broker::start(bin, &d, "");
    let p = post(&d, &b.url(false), 12.0, &[]);
    std::thread::sleep(Duration::from_millis(800));
    let w = walker(&d, &b.url(false), "w1", "20", &[]).output().unwrap();
    let wtext = out(&w);
    let text = wait_out(p);
    let _ = Command::new("umount").arg(&data).status();
    assert!(w.status.success(), "nothing was lost: {wtext}");
    assert!(wtext.contains("QUEUE NOT ON DISK"), "{wtext}");
    let rows = last_rows(&text);
    let r = row(&rows, "w1").unwrap_or_else(|| panic!("no w1: {text}"));
    assert!(
        r.contains(&format!("steps {:>5}", DEMO_STEPS)) && !r.contains("missing"),
        "{r}"
    );
    let _ = std::fs::remove_dir_all(&d);
}

/// Broker addresses with a login or a stray port are parsed or refused at once,
/// never retried as host names.
#[test]
fn broker_addresses_are_parsed_or_refused_at_once() {
    let d = tmp("urls");
    let t = Instant::now();
    let o = walker(&d, "mqtt://127.0.0.1:18840:1", "w1", "0", &[])
        .output()
        .unwrap();
    assert!(
        !o.status.success() && t.elapsed() < Duration::from_secs(5),
        "{}",
        out(&o)
    );
    assert!(
        out(&o).contains("port \"18840:1\" is not 1-65535"),
        "{}",
        out(&o)
    );
    let o = walker(&d, "mqtt://127.0.0.1.5:1883", "w1", "0", &[])
        .output()
        .unwrap();
    assert!(out(&o).contains("is not an IPv4 address"), "{}", out(&o));
    let Some(bin) = mosquitto("broker_addresses_are_parsed_or_refused_at_once") else {
        return;
    };
    // A login in the address reaches a broker that wants one.
    let pw = d.join("passwd");
    let o = Command::new(tool("mosquitto_passwd").expect("mosquitto_passwd"))
        .args(["-c", "-b"])
        .arg(&pw)
        .args(["w1", "s3cret"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", out(&o));
    let b = Broker::start(
        bin,
        &d,
        &format!("allow_anonymous false\npassword_file {}\n", pw.display()),
    );
    let url = format!("mqtt://w1:s3cret@127.0.0.1:{}", b.port);
    let o = walker(&d, &url, "w1", "0", &[]).output().unwrap();
    assert!(o.status.success(), "{}", out(&o));
    assert!(out(&o).contains("delivered"), "{}", out(&o));
    let _ = std::fs::remove_dir_all(&d);
}

/// The bar: with the main post running, a second `pdr team --no-tui --duration 3` of the
/// same team on the same host (the default client id) leaves the main post connected:
/// it never says `broker unreachable` and counts nothing missing.
#[test]
fn a_second_post_on_the_host_never_kicks_the_first_off_the_broker() {
    let Some(bin) = mosquitto("a_second_post_on_the_host_never_kicks_the_first_off_the_broker")
    else {
        return;
    };
    let d = tmp("second-post");
    let b = Broker::start(bin, &d, "");
    let main = post(&d, &b.url(false), 11.0, &[]);
    std::thread::sleep(Duration::from_millis(1000));
    let w = walker(&d, &b.url(false), "w1", "20", &[])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1000));
    let check = pdr(&d)
        .args(["team", "--broker", &b.url(false), "--team", "t", "--no-tui"])
        .args(["--duration", "3"])
        .output()
        .unwrap();
    let check_text = out(&check);
    assert!(check.status.success(), "{check_text}");
    assert!(
        check_text.contains("another post holds the client id"),
        "{check_text}"
    );
    assert!(!check_text.contains("unreachable"), "{check_text}");
    let w = w.wait_with_output().unwrap();
    assert!(w.status.success());
    let text = wait_out(main);
    assert!(!text.contains("unreachable"), "{text}");
    assert!(!text.contains("missing"), "{text}");
    let rows = last_rows(&text);
    let r = row(&rows, "w1").unwrap_or_else(|| panic!("no w1: {text}"));
    assert!(r.contains(&format!("steps {:>5}", DEMO_STEPS)), "{r}");
    let _ = std::fs::remove_dir_all(&d);
}

/// The bar: a PAR roll call from the post to three replayed walkers: each shows it,
/// answers through standard input (`par`), and the post lists all three answered, each
/// with its time. An order on the post's topic that is not one (another kind's, another
/// team's) is refused and counted by the walkers.
#[test]
fn a_roll_call_reaches_every_walker_and_the_post_lists_who_answered() {
    use std::io::BufRead;
    let Some(bin) = mosquitto("a_roll_call_reaches_every_walker_and_the_post_lists_who_answered")
    else {
        return;
    };
    let d = tmp("roll-call");
    let b = Broker::start(bin, &d, "");
    // The post and the walkers share the team's order key (their config).
    common::broker::share_order_key(&d);
    let mut post = pdr(&d)
        .args(["team", "--broker", &b.url(false), "--team", "t", "--no-tui"])
        .args(["--duration", "25", "--record"])
        .arg(d.join("rec"))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut post_in = post.stdin.take().unwrap();
    let (ptx, prx) = std::sync::mpsc::channel::<String>();
    let pout = post.stdout.take().unwrap();
    std::thread::spawn(move || {
        for l in std::io::BufReader::new(pout).lines().map_while(Result::ok) {
            let _ = ptx.send(l);
        }
    });
    std::thread::sleep(Duration::from_millis(800));
    let mut walkers = Vec::new();
    let (wtx, wrx) = std::sync::mpsc::channel::<(usize, String)>();
    for k in 0..3 {
        let mut c = walker(&d, &b.url(false), &format!("w{}", k + 1), "5", &[])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let o = c.stdout.take().unwrap();
        let tx = wtx.clone();
        std::thread::spawn(move || {
            for l in std::io::BufReader::new(o).lines().map_while(Result::ok) {
                let _ = tx.send((k, l));
            }
        });
        walkers.push(c);
    }
    // The post sees the three walkers, then calls the roll.
    let deadline = Instant::now() + Duration::from_secs(15);
    let mut post_text = String::new();
    while Instant::now() < deadline && !post_text.contains("3 walkers") {
        if let Ok(l) = prx.recv_timeout(Duration::from_millis(100)) {
            post_text.push_str(&l);
            post_text.push('\n');
        }
    }
    assert!(post_text.contains("3 walkers"), "{post_text}");
    // On the post's topics, from an anonymous client on a broker without the ACL: an
    // order of another kind's topic, and a well-formed evacuation the post did not
    // sign. Both refused.
    publish(
        &b,
        &d,
        "pdr/v1/t/.post/order/roll-call",
        br#"{"team":"t","id":"x","order":"evacuate","t_utc":"2026-12-16T12:00:00.000Z"}"#,
        false,
    );
    publish(
        &b,
        &d,
        "pdr/v1/t/.post/order/evacuate",
        br#"{"team":"t","id":"y","order":"evacuate","t_utc":"2026-12-16T12:00:01.000Z"}"#,
        false,
    );
    writeln!(post_in, "roll-call").unwrap();
    // Each walker shows the order and answers it.
    let mut shown = [false; 3];
    let mut walker_text = String::new();
    while Instant::now() < deadline && shown.iter().any(|s| !s) {
        if let Ok((k, l)) = wrx.recv_timeout(Duration::from_millis(100)) {
            if l.contains("ORDER from the post: ROLL CALL") && !shown[k] {
                shown[k] = true;
                let stdin = walkers[k].stdin.as_mut().unwrap();
                writeln!(stdin, "par").unwrap();
            }
            walker_text.push_str(&format!("w{}: {l}\n", k + 1));
        }
    }
    assert!(shown.iter().all(|s| *s), "{walker_text}");
    assert!(
        !walker_text.contains("EVACUATE"),
        "a forged order was shown: {walker_text}"
    );
    let mut answered = None;
    while Instant::now() < deadline + Duration::from_secs(5) && answered.is_none() {
        if let Ok(l) = prx.recv_timeout(Duration::from_millis(100)) {
            if l.contains("ROLL CALL") && l.contains("not yet none") {
                answered = Some(l.clone());
            }
            post_text.push_str(&l);
            post_text.push('\n');
        }
    }
    let line = answered.unwrap_or_else(|| panic!("not all answered:\n{post_text}"));
    for w in ["w1", "w2", "w3"] {
        assert!(
            line.contains(&format!("{w} 20")),
            "{w} with its time: {line}"
        );
    }
    // The walkers counted what they refused on the post's topic.
    let until = Instant::now() + Duration::from_secs(8);
    while Instant::now() < until && !walker_text.contains("order topics refused") {
        if let Ok((k, l)) = wrx.recv_timeout(Duration::from_millis(100)) {
            walker_text.push_str(&format!("w{}: {l}\n", k + 1));
        }
    }
    assert!(
        walker_text.contains("2 messages on the post's order topics refused"),
        "{walker_text}"
    );
    for mut c in walkers {
        let _ = c.kill();
        let _ = c.wait();
    }
    let _ = post.kill();
    let _ = post.wait();
    // The debrief has the order and the three answers, at their times and places.
    let json = d.join("team.geojson");
    let o = pdr(&d)
        .args(["team", "export"])
        .arg(d.join("rec"))
        .args(["-f", "geojson", "--origin", "42.29,-83.71,250,30", "-o"])
        .arg(&json)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", out(&o));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let features = v["features"].as_array().unwrap();
    let answers: Vec<&serde_json::Value> = features
        .iter()
        .filter(|f| f["properties"]["event"] == "answer")
        .collect();
    assert_eq!(answers.len(), 3, "{v}");
    for a in &answers {
        assert!(a["properties"]["time"].as_str().unwrap().starts_with("20"));
        assert_eq!(a["geometry"]["type"], "Point");
    }
    assert!(
        features
            .iter()
            .any(|f| f["properties"]["event"] == "order" && f["properties"]["order"] == "roll-call"),
        "{v}"
    );
    let _ = std::fs::remove_dir_all(&d);
}
