//! Nothing from outside loses a recording (hardening, second round): a receiver that
//! sends absurd fixes, an IMU whose clock restarts mid-walk, and commands asked to write
//! over their own inputs. Each live session here runs the real binary on a
//! pseudo-terminal, and its recording is replayed by `pdr replay` to the same place.

mod common;

use std::io::{BufRead, Write};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::broker::{repo, tmp};
use common::live::{demo_samples, position_after, recording_in};

fn pdr() -> Command {
    Command::new(env!("CARGO_BIN_EXE_pdr"))
}

/// `pdr live --no-tui --protocol csv` on a pty, fed `lines` at 200 Hz (with a pause of
/// `pause_s` before line `pause_at`), recording into `dir`; its standard output.
fn live_on_pty(
    dir: &Path,
    lines: &[String],
    pause_at: usize,
    pause_s: f64,
    extra: &[String],
) -> String {
    let (mut master, pty) = common::live::pty();
    let secs = lines.len() as f64 / 200.0 + pause_s + 3.0;
    let live = pdr()
        .args(["live", "--no-tui", "--protocol", "csv", "--duration"])
        .arg(format!("{secs:.0}"))
        .arg("--port")
        .arg(&pty)
        .arg("--record")
        .arg(dir)
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(800));
    let start = Instant::now();
    for (k, l) in lines.iter().enumerate() {
        let mut due = Duration::from_secs_f64(k as f64 / 200.0);
        if k >= pause_at {
            due += Duration::from_secs_f64(pause_s);
        }
        if let Some(w) = due.checked_sub(start.elapsed()) {
            std::thread::sleep(w);
        }
        if master.write_all(l.as_bytes()).is_err() {
            break;
        }
    }
    let out = live.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

/// The demo walk's first `samples` through `pdr live` on a pty at 200 Hz, with a
/// gpsd at `port`; its standard output.
fn demo_live_with_gpsd(dir: &Path, samples: usize, port: u16) -> String {
    let fmt = pdr::imu::csvline::CsvFormat::default();
    let lines: Vec<String> = demo_samples()
        .iter()
        .take(samples)
        .map(|s| pdr::imu::csvline::encode_line(s, &fmt))
        .collect();
    live_on_pty(
        dir,
        &lines,
        usize::MAX,
        0.0,
        &["--gnss".into(), format!("gpsd://127.0.0.1:{port}")],
    )
}

/// `pdr replay --no-tui` of `rec`: it must succeed; its output.
fn replay(rec: &Path) -> String {
    let o = pdr()
        .args(["replay", "--no-tui"])
        .arg(rec)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        o.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    text
}

fn assert_same_place(live: &str, replayed: &str) {
    let a = position_after(live, "position (");
    let b = position_after(replayed, "ended at (");
    for k in 0..3 {
        assert!(
            (a[k] - b[k]).abs() <= 0.011,
            "live {a:?} replay {b:?}\n{live}\n{replayed}"
        );
    }
}

#[test]
fn an_imu_whose_clock_restarts_is_recorded_as_navigated_and_replays() {
    let dir = tmp("clock-restart");
    let fmt = pdr::imu::csvline::CsvFormat::default();
    // The demo walk's first 12 s; at 4.0 s the device restarts: 0.5 s of silence,
    // then its clock starts again at 1.3 s.
    let mut samples = demo_samples();
    samples.truncate(2400);
    let reset_at = 800;
    let back = samples[reset_at].t_s - 1.3;
    for s in &mut samples[reset_at..] {
        s.t_s -= back;
    }
    let lines: Vec<String> = samples
        .iter()
        .map(|s| pdr::imu::csvline::encode_line(s, &fmt))
        .collect();
    let live = live_on_pty(&dir, &lines, reset_at, 0.5, &[]);
    assert!(live.contains("1 device restarts"), "{live}");
    let rec = recording_in(&dir);
    // The recording goes forward only, with every sample in it.
    let (_, r) = pdr::imu::read_recording(&rec).unwrap();
    assert_eq!(r.samples.len(), samples.len());
    assert!(r.samples.windows(2).all(|w| w[1].t_s > w[0].t_s));
    let gap = r.samples[reset_at].t_s - r.samples[reset_at - 1].t_s;
    assert!(gap > 0.3 && gap < 2.0, "the restart's gap {gap} s");
    let replayed = replay(&rec);
    assert_same_place(&live, &replayed);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A fake gpsd on loopback: a fix every 0.2 s near Munich, with absurd reports between
/// them (a 309-digit latitude or longitude, latitudes of 95.5 and 1000, a SKY of 5000
/// satellites).
fn fake_gpsd() -> (u16, std::thread::JoinHandle<u64>) {
    let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = l.local_addr().unwrap().port();
    let h = std::thread::spawn(move || {
        let Ok((mut s, _)) = l.accept() else { return 0 };
        let mut r = std::io::BufReader::new(s.try_clone().unwrap());
        let mut watch = String::new();
        let _ = r.read_line(&mut watch);
        let _ = writeln!(
            s,
            r#"{{"class":"VERSION","release":"3.22","proto_major":3}}"#
        );
        let mut sent = 0u64;
        for k in 0..80u64 {
            let now = chrono::DateTime::<chrono::Utc>::from(std::time::SystemTime::now())
                .format("%Y-%m-%dT%H:%M:%S%.3fZ");
            let lat = 48.137 + k as f64 * 1e-7;
            let bad = match k % 5 {
                0 => format!(
                    r#"{{"class":"TPV","mode":3,"time":"{now}","lat":48.1,"lon":{},"eph":3.0}}"#,
                    "9".repeat(309)
                ),
                4 => format!(
                    r#"{{"class":"TPV","mode":3,"time":"{now}","lat":{},"lon":11.5,"eph":3.0}}"#,
                    "9".repeat(309)
                ),
                1 => format!(
                    r#"{{"class":"TPV","mode":3,"time":"{now}","lat":95.5,"lon":11.5,"eph":3.0}}"#
                ),
                2 => r#"{"class":"SKY","uSat":5000,"hdop":0.9}"#.to_string(),
                _ => format!(
                    r#"{{"class":"TPV","mode":3,"time":"{now}","lat":1000,"lon":11.5,"eph":3.0}}"#
                ),
            };
            let good = format!(
                r#"{{"class":"TPV","mode":3,"time":"{now}","lat":{lat:.9},"lon":11.575,"altHAE":520.0,"eph":4.9,"epv":7.8}}"#
            );
            if writeln!(s, "{bad}\n{good}").is_err() {
                break;
            }
            sent += 1;
            std::thread::sleep(Duration::from_millis(200));
        }
        sent
    });
    (port, h)
}

#[test]
fn absurd_fixes_from_gpsd_are_never_recorded_and_the_walk_replays() {
    let dir = tmp("absurd-fixes");
    let (port, gpsd) = fake_gpsd();
    let live = demo_live_with_gpsd(&dir, 2400, port);
    let sent = gpsd.join().unwrap();
    assert!(sent > 10, "{sent}");
    // The summary counts the absurd reports it would not take.
    assert!(live.contains("invalid "), "{live}");
    let rec = recording_in(&dir);
    let fixes_path = pdr::imu::gnss_log::gnss_path_for(&rec);
    let read = pdr::imu::gnss_log::read_fixes_counted(&fixes_path).unwrap();
    assert_eq!(read.skipped_rows, 0, "{:?}", read.skipped);
    assert!(read.fixes.len() >= 5, "{}", read.fixes.len());
    for f in &read.fixes {
        assert!((f.lat_deg - 48.137).abs() < 1e-3 && (f.lon_deg - 11.575).abs() < 1e-6);
    }
    let replayed = replay(&rec);
    assert_same_place(&live, &replayed);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_bad_row_in_a_fixes_file_is_skipped_and_named_not_fatal() {
    let dir = tmp("bad-fixes-row");
    let rec = dir.join("walk.csv");
    std::fs::copy(repo().join("assets/demo/walk.csv"), &rec).unwrap();
    std::fs::write(
        dir.join("walk-gnss.csv"),
        "# pdr gnss v1\nt_s,utc_s,lat_deg,lon_deg,height_m,eph_m,epv_m,hdop,mode,sats\n\
         5.0,,48.1,11.5,,3.0,,,3,8\n6.0,,1000,11.5,,3.0,,,3,8\n7.0,,48.1,11.5,,3.0,,,3,5001\n",
    )
    .unwrap();
    let o = pdr()
        .args(["replay", "--no-tui"])
        .arg(&rec)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("walk-gnss.csv:4:") && err.contains("walk-gnss.csv:5:"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The bytes of every file in `dir`, by name.
fn snapshot(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.path().is_file())
        .map(|e| {
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

#[test]
fn no_command_writes_over_its_own_inputs() {
    let dir = tmp("own-inputs");
    // An import whose output folder is its own folder.
    common::still_vendor_recording(&dir, "manifest.toml", "vendor", "vendor.csv", 300);
    let before = snapshot(&dir);
    let o = pdr()
        .arg("import")
        .arg(dir.join("manifest.toml"))
        .arg("-o")
        .arg(&dir)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(err.contains("would destroy it"), "{err}");
    assert_eq!(snapshot(&dir), before);

    // Two entries whose names sanitise alike.
    let m2 = dir.join("two.toml");
    let entry = std::fs::read_to_string(dir.join("manifest.toml")).unwrap();
    std::fs::write(
        &m2,
        format!(
            "{}\n{}",
            entry.replace("\"vendor\"", "\"a/b\""),
            entry.replace("\"vendor\"", "\"a_b\"")
        ),
    )
    .unwrap();
    let out = dir.join("out");
    let o = pdr()
        .arg("import")
        .arg(&m2)
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(err.contains("would both be written to"), "{err}");

    // An export onto the walk's own fixes file.
    let rec = dir.join("walk.csv");
    std::fs::copy(repo().join("assets/demo/walk.csv"), &rec).unwrap();
    let fixes = "# pdr gnss v1\nt_s,utc_s,lat_deg,lon_deg,height_m,eph_m,epv_m,hdop,mode,sats\n\
                 5.0,,48.1,11.5,,3.0,,,3,8\n";
    std::fs::write(dir.join("walk-gnss.csv"), fixes).unwrap();
    let o = pdr()
        .args(["export", "-f", "csv"])
        .arg(&rec)
        .arg("-o")
        .arg(dir.join("walk-gnss.csv"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(err.contains("would destroy it"), "{err}");
    assert_eq!(
        std::fs::read_to_string(dir.join("walk-gnss.csv")).unwrap(),
        fixes
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A fake gpsd that writes as fast as it can for `secs`: TPV reports, each a fix.
fn flooding_gpsd(secs: f64) -> (u16, std::thread::JoinHandle<u64>) {
    let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = l.local_addr().unwrap().port();
    let h = std::thread::spawn(move || {
        let Ok((s, _)) = l.accept() else { return 0 };
        let mut w = std::io::BufWriter::new(s);
        let until = Instant::now() + Duration::from_secs_f64(secs);
        let mut sent = 0u64;
        while Instant::now() < until {
            let now = chrono::DateTime::<chrono::Utc>::from(std::time::SystemTime::now())
                .format("%Y-%m-%dT%H:%M:%S%.3fZ");
            for _ in 0..1000 {
                if writeln!(
                    w,
                    r#"{{"class":"TPV","mode":3,"time":"{now}","lat":48.137,"lon":11.575,"altHAE":520.0,"eph":4.9}}"#
                )
                .is_err()
                {
                    return sent;
                }
                sent += 1;
            }
        }
        let _ = w.flush();
        sent
    });
    (port, h)
}

#[test]
fn a_receiver_flooding_reports_records_only_what_a_receiver_can_mean() {
    let dir = tmp("gnss-flood");
    let (port, gpsd) = flooding_gpsd(4.0);
    let live = demo_live_with_gpsd(&dir, 1600, port);
    let sent = gpsd.join().unwrap();
    assert!(sent > 20_000, "the fake gpsd wrote only {sent}");
    assert!(live.contains("past 20 a second dropped"), "{live}");
    let rec = recording_in(&dir);
    let read =
        pdr::imu::gnss_log::read_fixes_counted(&pdr::imu::gnss_log::gnss_path_for(&rec)).unwrap();
    let span = read.fixes.last().unwrap().t_s - read.fixes[0].t_s;
    assert!(
        read.fixes.len() as f64 <= 20.0 * span + 21.0,
        "{} fixes in {span:.1} s",
        read.fixes.len()
    );
    let replayed = replay(&rec);
    assert_same_place(&live, &replayed);
    std::fs::remove_dir_all(&dir).unwrap();
}
