//! Check-ins: a live session (the real binary on a pseudo-terminal) told on standard
//! input that the walker is at two known points records both beside its recording; a
//! replay of the recording checks in at the same moments and ends where the live
//! session did; the export carries the check-ins and the corrected track. The post
//! (`pdr team`, on a real Mosquitto on loopback) can check a walker in at a named point,
//! and send a rescuer the way to a walker who is down (`rescue`, below).

mod common;

use std::io::Write;
use std::process::Stdio;
use std::time::{Duration, Instant};

use common::broker::{Broker, mosquitto, pdr, tmp};
use common::live::{demo_lines, lines_of, live_on, position_after, recording_in, wait_for};

#[test]
fn two_check_ins_are_recorded_and_replay_to_the_live_position() {
    let d = tmp("checkin");
    // The known points, where pdr finds them: beside the user's config file.
    std::fs::create_dir_all(d.join("config/pdr")).unwrap();
    std::fs::write(
        d.join("config/pdr/points.toml"),
        "[[point]]\nname = \"Entry door\"\nx_m = 0.3\ny_m = -0.2\nsigma_m = 0.3\n\
         [[point]]\nname = \"Stairwell B\"\nx_m = 12.0\ny_m = 3.0\nfloor = 2\nsigma_m = 0.5\n",
    )
    .unwrap();
    let lines = demo_lines(5000);
    let (mut master, pty) = common::live::pty();
    let rec_dir = d.join("rec");
    let mut live = live_on(&d, &pty, &rec_dir, 31)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut live_in = live.stdin.take().unwrap();
    let rx = lines_of(live.stdout.take().unwrap());
    std::thread::sleep(Duration::from_millis(800));
    let start = Instant::now();
    let mut said = [false; 2];
    for (k, l) in lines.iter().enumerate() {
        let due = Duration::from_secs_f64(k as f64 / 200.0);
        if let Some(w) = due.checked_sub(start.elapsed()) {
            std::thread::sleep(w);
        }
        master.write_all(l.as_bytes()).unwrap();
        // At 8 s and at 20 s of the walk, the walker checks in.
        for (i, (at, name)) in [(1600, "entry"), (4000, "Stairwell B")].iter().enumerate() {
            if k == *at && !said[i] {
                writeln!(live_in, "checkin {name}").unwrap();
                said[i] = true;
            }
        }
    }
    let out = live.wait_with_output().unwrap();
    let mut live_text = String::new();
    while let Ok(l) = rx.try_recv() {
        live_text.push_str(&l);
        live_text.push('\n');
    }
    live_text.push_str(&String::from_utf8_lossy(&out.stdout));
    assert!(
        out.status.success(),
        "{live_text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(live_text.matches("CHECK-IN at ").count(), 2, "{live_text}");
    assert!(live_text.contains("CHECK-IN at Entry door"), "{live_text}");
    let rec = recording_in(&rec_dir);
    let events = pdr::imu::events_log::read_events_beside(&rec).unwrap();
    let ins = pdr::imu::events_log::check_ins(&events);
    assert_eq!(ins.len(), 2, "{events:?}");
    assert!((ins[1].x_m - 12.0).abs() < 1e-9 && (ins[1].sigma_m - 0.5).abs() < 1e-9);

    // The replay checks in at the same moments and ends where the live session did.
    let o = pdr(&d)
        .args(["replay", "--no-tui"])
        .arg(&rec)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let replayed = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(o.status.success(), "{replayed}");
    assert_eq!(replayed.matches("checked in (").count(), 2, "{replayed}");
    // Stairwell B is on floor 2: the floor count is set to it, live and replayed.
    assert!(ins[1].floor == Some(2), "{ins:?}");
    assert!(live_text.contains(", floor 2, "), "{live_text}");
    assert!(replayed.contains("floor 2 at the end"), "{replayed}");
    let a = position_after(&live_text, "position (");
    let b = position_after(&replayed, "ended at (");
    for k in 0..3 {
        assert!(
            (a[k] - b[k]).abs() <= 0.011,
            "live {a:?} replay {b:?}\n{live_text}\n{replayed}"
        );
    }
    // The export has the check-ins, and the walk's last footfall where the replay is.
    let gpx = d.join("walk.gpx");
    let o = pdr(&d)
        .args(["export"])
        .arg(&rec)
        .args(["-f", "gpx", "--origin", "52.0,13.0,40,90", "-o"])
        .arg(&gpx)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let g = std::fs::read_to_string(&gpx).unwrap();
    assert!(g.contains("<name>CHECK-IN Entry door</name>"), "{g}");
    assert!(g.contains("<name>CHECK-IN Stairwell B</name>"));
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn the_post_checks_a_walker_in_at_a_named_point_and_the_replay_does_it_again() {
    let Some(bin) =
        mosquitto("the_post_checks_a_walker_in_at_a_named_point_and_the_replay_does_it_again")
    else {
        return;
    };
    let d = tmp("checkin-post");
    let b = Broker::start(bin, &d, "");
    common::broker::share_order_key(&d);
    std::fs::create_dir_all(d.join("config/pdr")).unwrap();
    std::fs::write(
        d.join("config/pdr/points.toml"),
        "[[point]]\nname = \"Stairwell B\"\nx_m = 12.0\ny_m = 3.0\nsigma_m = 0.5\n",
    )
    .unwrap();
    let (mut post, mut post_in, post_rx) =
        common::broker::talking_post(&d, &b.url(false), 30.0, &[]);
    let lines = demo_lines(4000);
    let (mut master, pty) = common::live::pty();
    let rec_dir = d.join("rec");
    let mut live = live_on(&d, &pty, &rec_dir, 24)
        .args(["--publish", &b.url(false), "--team", "t", "--walker", "w1"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let rx = lines_of(live.stdout.take().unwrap());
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
        std::thread::sleep(Duration::from_secs(6));
    });
    let (mut live_text, mut post_text) = (String::new(), String::new());
    assert!(
        wait_for(&post_rx, "w1", 12.0, &mut post_text).is_some(),
        "{post_text}"
    );
    std::thread::sleep(Duration::from_secs(6));
    // "w1 is at stairwell B": the post's order, for that walker alone.
    writeln!(post_in, "checkin w1 Stairwell B").unwrap();
    assert!(
        wait_for(
            &post_rx,
            "told w1 they are at Stairwell B",
            5.0,
            &mut post_text
        )
        .is_some(),
        "{post_text}"
    );
    assert!(
        wait_for(&rx, "CHECK-IN at Stairwell B", 5.0, &mut live_text).is_some(),
        "{live_text}"
    );
    let out = live.wait_with_output().unwrap();
    while let Ok(l) = rx.try_recv() {
        live_text.push_str(&l);
        live_text.push('\n');
    }
    live_text.push_str(&String::from_utf8_lossy(&out.stdout));
    let _ = feeder.join();
    let _ = post.kill();
    let _ = post.wait();
    assert!(out.status.success(), "{live_text}");
    let rec = recording_in(&rec_dir);
    let events = pdr::imu::events_log::read_events_beside(&rec).unwrap();
    let ins = pdr::imu::events_log::check_ins(&events);
    assert_eq!(ins.len(), 1, "{events:?}");
    assert!((ins[0].x_m - 12.0).abs() < 1e-9, "{ins:?}");
    assert!(events.iter().any(|e| e.what == "check-in"), "{events:?}");
    // The replay checks in at the same moment (from the events file, not the broker).
    let o = pdr(&d)
        .args(["replay", "--no-tui"])
        .arg(&rec)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let replayed = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(o.status.success(), "{replayed}");
    assert_eq!(replayed.matches("checked in (").count(), 1, "{replayed}");
    let a = position_after(&live_text, "position (");
    let b = position_after(&replayed, "ended at (");
    for k in 0..3 {
        assert!(
            (a[k] - b[k]).abs() <= 0.011,
            "live {a:?} replay {b:?}\n{live_text}\n{replayed}"
        );
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// The way to a walker who is down (issue 43's bar): two walkers on a real Mosquitto on
/// loopback, each with an origin of its own (so the way must be joined on the earth);
/// the first climbs a stair and calls a mayday; the post (`pdr team --no-tui`) is told
/// `way w2`; the rescuer w2 gets the way within 2 s, its directions take the stairs, and
/// it ends within the downed walker's stated 95 % radius of that walker's last position.
/// `pdr team export` writes the way as a GPX route.
mod rescue {
    use super::common;
    use std::io::Write;
    use std::process::Stdio;
    use std::time::{Duration, Instant};

    use common::broker::{Broker, mosquitto, pdr, tmp};
    use common::live::{lines_of, wait_for};

    /// A short walk: along a corridor, round a corner, up one storey by a switchback stair,
    /// on along the floor above, where the walker goes down.
    const DOWNED_WALK: &str = r#"
    name = "downed"
    description = "a corridor, a corner, one storey up a switchback stair, a corridor"
    seed = 5
    rate_hz = 200
    speed_mps = 1.1
    start_still_s = 8
    loop_still_s = 0

    [path]
    shape = "legs"
    turn_radius_m = 0.5
    legs = [
      { straight_m = 14 },
      { turn_deg = 90, radius_m = 0.5 },
      { straight_m = 6 },
      { straight_m = 2.52, rise_m = 1.5, stairs = true },
      { turn_deg = 180, radius_m = 0.6 },
      { straight_m = 2.52, rise_m = 1.5, stairs = true },
      { turn_deg = 180, radius_m = 0.6 },
      { straight_m = 9 },
      { turn_deg = -90, radius_m = 0.5 },
      { straight_m = 5 },
    ]
    "#;

    /// The numbers after `key` in `text`, comma separated: "ends at 52.1,13.2, ...".
    fn numbers_after(text: &str, key: &str) -> Vec<f64> {
        let at = text
            .find(key)
            .unwrap_or_else(|| panic!("{key:?} in {text}"))
            + key.len();
        text[at..]
            .split(|c: char| c == ',' || c.is_whitespace())
            .filter(|v| !v.is_empty())
            .take(2)
            .map(|v| v.parse().unwrap_or_else(|_| panic!("{v:?} in {text}")))
            .collect()
    }

    #[test]
    fn a_rescuer_gets_the_way_to_a_walker_in_mayday_from_the_post() {
        let Some(bin) = mosquitto("a_rescuer_gets_the_way_to_a_walker_in_mayday_from_the_post")
        else {
            return;
        };
        let d = tmp("rescue");
        let b = Broker::start(bin, &d, "");
        let url = b.url(false);
        let scenario = d.join("downed.toml");
        std::fs::write(&scenario, DOWNED_WALK).unwrap();
        let walk = d.join("downed");
        let o = pdr(&d)
            .arg("simulate")
            .arg(&scenario)
            .arg("-o")
            .arg(&walk)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", common::broker::out(&o));
        let rec = d.join("rec");
        let (mut post, mut post_in, post_rx) =
            common::broker::talking_post(&d, &url, 60.0, &["--record", rec.to_str().unwrap()]);
        // Two origins metres apart, the local frames turned 45 degrees to each other.
        let walker = |name: &str, walk: &str, speed: &str, origin: &str| {
            pdr(&d)
                .args(["replay", walk, "--no-tui", "--speed", speed])
                .args(["--publish", &url, "--team", "t", "--walker", name])
                .args(["--origin", origin])
                .stdin(Stdio::piped())
                .stdout(Stdio::piped())
                .stderr(Stdio::null())
                .spawn()
                .unwrap()
        };
        let mut downed = walker(
            "w1",
            walk.join("walk.csv").to_str().unwrap(),
            "6",
            "52.0,13.0,40,90",
        );
        let mut rescuer = walker("w2", common::broker::DEMO, "1", "52.00003,13.00004,40,45");
        let rescuer_rx = lines_of(rescuer.stdout.take().unwrap());
        writeln!(downed.stdin.take().unwrap(), "mayday").unwrap();
        let downed_out = common::broker::wait_out(downed);
        assert!(downed_out.contains("MAYDAY called"), "{downed_out}");
        let mut post_text = String::new();
        assert!(
            wait_for(&post_rx, "MAYDAY", 10.0, &mut post_text).is_some(),
            "{post_text}"
        );
        std::thread::sleep(Duration::from_secs(2));
        // The post's choice: w2 goes to the walker in distress.
        let chosen = Instant::now();
        writeln!(post_in, "way w2").unwrap();
        let sent = wait_for(&post_rx, "sent w2 the way to w1", 5.0, &mut post_text);
        assert!(sent.is_some(), "{post_text}");
        let mut rescuer_text = String::new();
        let got = wait_for(
            &rescuer_rx,
            "WAY TO w1 from the post",
            5.0,
            &mut rescuer_text,
        );
        let took = chosen.elapsed().as_secs_f64();
        assert!(got.is_some(), "{rescuer_text}");
        assert!(
            took <= 2.0,
            "the way came {took:.2} s after the post's choice"
        );
        eprintln!("the way came {took:.3} s after the post's choice");
        assert!(
            got.as_deref().unwrap().contains("joined on the earth"),
            "{rescuer_text}"
        );
        // Its directions and where it ends.
        std::thread::sleep(Duration::from_millis(300));
        while let Ok(l) = rescuer_rx.try_recv() {
            rescuer_text.push_str(&l);
            rescuer_text.push('\n');
        }
        let way_text = &rescuer_text[rescuer_text.find("WAY TO w1").unwrap()..];
        assert!(way_text.contains("stairs up 1 floor"), "{way_text}");
        eprintln!("{way_text}");
        let end = numbers_after(way_text, "ends at ");
        // The downed walker's last position and its stated radius, as the post recorded it.
        let rec = std::fs::read_to_string(d.join("rec/team-t.jsonl")).unwrap();
        let last = rec
            .lines()
            .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
            .filter(|v| v["topic"].as_str().is_some_and(|t| t.ends_with("w1/state")))
            .max_by_key(|v| v["message"]["seq"].as_u64())
            .expect("w1's states recorded");
        let m = &last["message"];
        let (lat, lon, ce95) = (
            m["lat"].as_f64().unwrap(),
            m["lon"].as_f64().unwrap(),
            m["ce95_m"].as_f64().unwrap(),
        );
        let (e, n) = pdr::walk::geo::east_north_m((lat, lon), (end[0], end[1]));
        let off = e.hypot(n);
        assert!(
            off <= ce95,
            "the way ends {off:.2} m from w1's last position, its 95 % radius {ce95:.2} m\n{way_text}"
        );
        // The frames differ: the way's end in the rescuer's frame is not w1's local one.
        let local = numbers_after(way_text, "local (");
        let w1_local = (m["x_m"].as_f64().unwrap(), m["y_m"].as_f64().unwrap());
        assert!(
            (local[0] - w1_local.0).hypot(local[1] - w1_local.1) > 3.0,
            "{local:?} {w1_local:?}"
        );
        let _ = rescuer.kill();
        let _ = rescuer.wait();
        writeln!(post_in, "roll-call").unwrap();
        std::thread::sleep(Duration::from_millis(500));
        let _ = post.kill();
        let _ = post.wait();
        // The debrief: the way as a GPX route, its last point the way's end.
        let gpx = d.join("team.gpx");
        let o = pdr(&d)
            .args(["team", "export"])
            .arg(d.join("rec"))
            .args(["-f", "gpx", "-o"])
            .arg(&gpx)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", common::broker::out(&o));
        let text = std::fs::read_to_string(&gpx).unwrap();
        let rte = &text[text.find("<rte>").expect("a route")..text.find("</rte>").unwrap()];
        assert!(rte.contains("way to w1 for w2"), "{rte}");
        let last_pt = &rte[rte.rfind("<rtept").unwrap()..];
        let attr = |name: &str| -> f64 {
            let at = last_pt.find(&format!("{name}=\"")).unwrap() + name.len() + 2;
            last_pt[at..at + last_pt[at..].find('"').unwrap()]
                .parse()
                .unwrap()
        };
        let (e, n) = pdr::walk::geo::east_north_m((lat, lon), (attr("lat"), attr("lon")));
        assert!(e.hypot(n) <= ce95, "{last_pt}");
        drop(b);
        let _ = std::fs::remove_dir_all(&d);
    }
}
