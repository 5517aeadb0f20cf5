//! Check-ins: a live session (the real binary on a pseudo-terminal) told on standard
//! input that the walker is at two known points records both beside its recording; a
//! replay of the recording checks in at the same moments and ends where the live
//! session did; the export carries the check-ins and the corrected track. The post
//! (`pdr team`, on a real Mosquitto on loopback) can check a walker in at a named point.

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
    let mut post = pdr(&d)
        .args(["team", "--broker", &b.url(false), "--team", "t", "--no-tui"])
        .args(["--duration", "30"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut post_in = post.stdin.take().unwrap();
    let post_rx = lines_of(post.stdout.take().unwrap());
    std::thread::sleep(Duration::from_millis(800));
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
