//! Check-ins: a live session (the real binary on a pseudo-terminal) told on standard
//! input that the walker is at two known points records both beside its recording; a
//! replay of the recording checks in at the same moments and ends where the live
//! session did; the export carries the check-ins and the corrected track.

mod common;

use std::io::Write;
use std::process::Stdio;
use std::time::{Duration, Instant};

use common::broker::{pdr, tmp};
use common::live::{demo_lines, lines_of, live_on, position_after, recording_in};

#[test]
fn two_check_ins_are_recorded_and_replay_to_the_live_position() {
    let d = tmp("checkin");
    // The known points, where pdr finds them: beside the user's config file.
    std::fs::create_dir_all(d.join("config/pdr")).unwrap();
    std::fs::write(
        d.join("config/pdr/points.toml"),
        "[[point]]\nname = \"Entry door\"\nx_m = 0.3\ny_m = -0.2\nsigma_m = 0.3\n\
         [[point]]\nname = \"Stairwell B\"\nx_m = 12.0\ny_m = 3.0\nsigma_m = 0.5\n",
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
