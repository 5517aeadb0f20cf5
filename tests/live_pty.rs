//! The live link on real pseudo-terminals: frames written to one end, `pdr`'s reader on
//! the other, exactly as with a USB serial adapter.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use pdr::imu::memsense::{self, MemsenseConfig, MemsenseDecoder};
use pdr::imu::recording::{RecordingHeader, round_like_file};
use pdr::live::{
    LinkState, LiveConfig, LiveSession, LiveState, Protocol, SessionSetup, StateSource,
    serial_opener,
};
use pdr::nav::{ImuSample, NavConfig};
use pdr::sim::{Scenario, Xorshift64};
use pdr::walk::navigate as run_walk;
use serialport::{SerialPort, TTYPort};

const WALK: &str = r#"
seed = 2
rate_hz = 200
loops = 2
speed_mps = 1.3
start_still_s = 3
loop_still_s = 6
[path]
shape = "rectangle"
width_m = 8
height_m = 5
[sensor]
profile = "nimu"
"#;

fn walk() -> Vec<ImuSample> {
    Scenario::parse(WALK, Path::new("walk.toml"))
        .unwrap()
        .simulate(None)
        .samples
}

/// The paper's unit: +-1200 deg/s and +-10 g in 16 bits (the default scales).
fn unit() -> MemsenseConfig {
    MemsenseConfig::default()
}

fn frames(samples: &[ImuSample]) -> Vec<[u8; memsense::PACKET_LEN]> {
    samples
        .iter()
        .map(|s| memsense::encode(s, &unit(), 0xFF))
        .collect()
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pdr-pty-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A pty pair: the far end (master) to write to, and the path `pdr` opens.
fn pty() -> (TTYPort, String) {
    let (mut master, slave) = TTYPort::pair().expect("pty pair");
    master.set_timeout(Duration::from_secs(10)).unwrap();
    let name = slave.name().expect("slave name");
    drop(slave);
    (master, name)
}

/// A session on `port`, once it has the port open (a pty's far end cannot be written
/// before its near end is open).
fn session(port: &str, record: Option<PathBuf>) -> LiveSession {
    let live = LiveConfig {
        port: port.into(),
        protocol: Protocol::Memsense,
        memsense: unit(),
        ..LiveConfig::default()
    };
    session_with(live, record)
}

/// A session with these settings, once it has its port open.
fn session_with(live: LiveConfig, record: Option<PathBuf>) -> LiveSession {
    let s = LiveSession::start(SessionSetup {
        opener: serial_opener(&live),
        live,
        nav: NavConfig::default(),
        record_dir: record,
        uplink: None,
        gnss: None,
        alarm: Default::default(),
        points: None,
    })
    .unwrap();
    let st = wait_for(&s, |st| st.link.state != LinkState::Connecting, 5.0);
    assert_ne!(st.link.state, LinkState::Connecting, "{:?}", st.link);
    s
}

fn wait_for(s: &LiveSession, what: impl Fn(&LiveState) -> bool, secs: f64) -> LiveState {
    let until = Instant::now() + Duration::from_secs_f64(secs);
    loop {
        let st = s.state();
        if what(&st) || Instant::now() > until {
            return st;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// What the session navigates on: the decoded stream, rounded like the recording.
fn offline(bytes: &[u8]) -> (Vec<ImuSample>, pdr::imu::memsense::DecoderCounters) {
    let mut d = MemsenseDecoder::new(unit());
    let mut out = Vec::new();
    d.push(bytes, &mut out);
    let mut h = RecordingHeader::new(200.0, "", "");
    h.has_mag = true;
    h.has_temp = true;
    (
        out.iter().map(|p| round_like_file(&p.sample, &h)).collect(),
        d.counters(),
    )
}

fn write_chunked(master: &mut TTYPort, bytes: &[u8], rng: &mut Xorshift64) {
    let mut i = 0;
    while i < bytes.len() {
        let n = (1 + (rng.next_u64() % 300) as usize).min(bytes.len() - i);
        master.write_all(&bytes[i..i + n]).unwrap();
        i += n;
    }
}

#[test]
fn live_track_equals_offline_and_the_recording_replays_it() {
    let samples = walk();
    let bytes: Vec<u8> = frames(&samples).concat();
    let (expect, _) = offline(&bytes);
    let dir = tmp("same");
    let (mut master, port) = pty();
    let s = session(&port, Some(dir.clone()));
    write_chunked(&mut master, &bytes, &mut Xorshift64::new(1));
    let st = wait_for(&s, |st| st.link.samples as usize >= expect.len(), 30.0);
    assert_eq!(st.link.samples as usize, expect.len());
    let st = s.stop();
    let reference = run_walk(&expect, &NavConfig::default(), 200.0);
    assert_eq!(st.snapshot.position_n, reference.final_state.position_n);
    assert_eq!(st.snapshot.steps, reference.final_state.steps);
    assert_eq!(st.footfalls, reference.footfalls);
    assert!(st.snapshot.steps > 20, "{}", st.snapshot.steps);
    // The recording holds exactly what was navigated.
    let rec_path = st.link.recording.clone().unwrap();
    let (_, rec) = pdr::imu::read_recording(&rec_path).unwrap();
    assert_eq!(rec.samples, expect);
    let replayed = run_walk(&rec.samples, &NavConfig::default(), 200.0);
    assert_eq!(replayed.final_state.position_n, st.snapshot.position_n);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn corruption_gives_correct_counters_and_no_panic() {
    let samples = walk();
    let fr = frames(&samples);
    let mut rng = Xorshift64::new(9);
    let mut bytes = Vec::new();
    let mut flipped = 0;
    for (k, f) in fr.iter().enumerate() {
        let mut f = *f;
        match k % 97 {
            13 => {
                // A bit flip in the payload: a bad checksum.
                f[10 + (rng.next_u64() % 27) as usize] ^= 1 << (rng.next_u64() % 8);
                flipped += 1;
            }
            29 => {
                // A truncated frame.
                bytes.extend_from_slice(&f[..(rng.next_u64() % 37) as usize]);
                continue;
            }
            41 => bytes.extend(std::iter::repeat_n(0xFF, 60)),
            53 => bytes.extend((0..(rng.next_u64() % 100)).map(|_| rng.next_u64() as u8)),
            _ => {}
        }
        bytes.extend_from_slice(&f);
    }
    let (expect, counters) = offline(&bytes);
    assert!(counters.bad_checksums >= flipped as u64, "{counters:?}");
    assert!(expect.len() < fr.len() && expect.len() > fr.len() * 9 / 10);
    let (mut master, port) = pty();
    let s = session(&port, None);
    write_chunked(&mut master, &bytes, &mut rng);
    let st = wait_for(&s, |st| st.link.samples as usize >= expect.len(), 30.0);
    assert_eq!(st.link.samples as usize, expect.len());
    assert_eq!(st.link.bad_checksums, counters.bad_checksums);
    assert_eq!(st.link.resyncs, counters.resyncs);
    assert_eq!(st.link.dropped_packets, counters.dropped_packets);
    assert_eq!(st.link.saturated, counters.saturated);
    assert!(st.link.dropped_packets > 0);
    assert_ne!(st.link.state, LinkState::Stopped);
    let reference = run_walk(&expect, &NavConfig::default(), 200.0);
    let st = s.stop();
    assert_eq!(st.snapshot.position_n, reference.final_state.position_n);
}

#[test]
fn the_far_end_going_away_and_coming_back_reconnects() {
    let samples = walk();
    let fr = frames(&samples);
    // Split in the standstill after the first loop.
    let split = fr.len() / 2;
    let dir = tmp("reconnect");
    let link = dir.join("imu");
    let (mut a, pa) = pty();
    std::os::unix::fs::symlink(&pa, &link).unwrap();
    let s = session(link.to_str().unwrap(), None);
    a.write_all(&fr[..split].concat()).unwrap();
    let st = wait_for(&s, |st| st.link.samples as usize >= split, 30.0);
    assert_eq!(st.link.samples as usize, split);
    assert_eq!(st.link.state, LinkState::Connected);
    drop(a); // the adapter is pulled, and its device node goes
    std::fs::remove_file(&link).unwrap();
    let st = wait_for(&s, |st| st.link.state == LinkState::Lost, 10.0);
    assert_eq!(st.link.state, LinkState::Lost, "{:?}", st.link);
    std::thread::sleep(Duration::from_millis(300));
    // It comes back (udev points the same path at the new device).
    let (mut b, pb) = pty();
    std::os::unix::fs::symlink(&pb, &link).unwrap();
    let st = wait_for(&s, |st| st.link.reconnects == 1, 10.0);
    assert_eq!(st.link.reconnects, 1, "{:?}", st.link);
    b.write_all(&fr[split..].concat()).unwrap();
    let st = wait_for(&s, |st| st.link.samples as usize >= fr.len(), 30.0);
    let st2 = s.stop();
    assert_eq!(st.link.samples as usize, fr.len());
    assert_eq!(st2.link.reconnects, 1);
    assert!(st2.gaps >= 1, "the time away is marked as a gap");
    // The walk continued: all its steps, and the loop still closes.
    let reference = run_walk(&offline(&fr.concat()).0, &NavConfig::default(), 200.0);
    assert_eq!(st2.snapshot.steps, reference.final_state.steps);
    let back = st2.snapshot.position_n.xy().norm();
    assert!(back < 0.5, "ended {back} m from the start");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn no_data_is_flagged_while_connected() {
    let (mut master, port) = pty();
    let s = session(&port, None);
    let st = wait_for(&s, |st| st.link.state == LinkState::NoData, 5.0);
    assert_eq!(st.link.state, LinkState::NoData);
    master.write_all(&frames(&walk()[..50]).concat()).unwrap();
    let st = wait_for(
        &s,
        |st| st.link.state == LinkState::Connected && st.link.samples == 50,
        5.0,
    );
    assert_eq!(st.link.state, LinkState::Connected);
    assert!(st.link.last_sample_age_s < 0.5);
}

#[test]
fn kill_9_while_recording_loses_at_most_a_second() {
    let samples = walk();
    let fr = frames(&samples);
    let dir = tmp("kill");
    let (mut master, port) = pty();
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_pdr"))
        .args([
            "live",
            "--port",
            &port,
            "--protocol",
            "memsense",
            "--no-tui",
        ])
        .arg("--record")
        .arg(&dir)
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Wait for it to open the port, then stream in real time (4 frames per 20 ms).
    std::thread::sleep(Duration::from_millis(500));
    let start = Instant::now();
    let mut written = 0;
    while start.elapsed() < Duration::from_secs(3) && written + 4 <= fr.len() {
        master
            .write_all(&fr[written..written + 4].concat())
            .unwrap();
        written += 4;
        let due = Duration::from_millis(5 * written as u64);
        if let Some(w) = due.checked_sub(start.elapsed()) {
            std::thread::sleep(w);
        }
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let rec = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .find(|p| p.extension().is_some_and(|x| x == "csv"))
        .expect("a recording");
    let (_, r) = pdr::imu::read_recording(&rec).unwrap();
    let lost = written - r.samples.len();
    eprintln!(
        "written {written}, recorded {}, lost {lost}",
        r.samples.len()
    );
    assert!(lost <= 200, "lost {lost} samples (> 1 s at 200 Hz)");
    assert!(r.samples.len() > 300);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn feed_streams_a_recording_at_its_rate() {
    let dir = tmp("feed");
    let samples: Vec<ImuSample> = walk().into_iter().take(400).collect();
    let mut h = RecordingHeader::new(200.0, "test", "test");
    h.has_mag = true;
    h.has_temp = true;
    let file = dir.join("walk.csv");
    pdr::imu::write_recording(&file, &h, &samples).unwrap();
    let (mut master, slave) = TTYPort::pair().unwrap();
    master.set_timeout(Duration::from_millis(200)).unwrap();
    let port = slave.name().unwrap();
    let start = Instant::now();
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_pdr"))
        .args([
            "feed",
            "--port",
            &port,
            "--protocol",
            "memsense",
            "--speed",
            "2",
        ])
        .arg(&file)
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut got = Vec::new();
    let mut buf = [0u8; 4096];
    let mut d = MemsenseDecoder::new(MemsenseConfig::default());
    let mut decoded = Vec::new();
    while decoded.len() < samples.len() && start.elapsed() < Duration::from_secs(10) {
        match std::io::Read::read(&mut master, &mut buf) {
            Ok(n) => {
                got.extend_from_slice(&buf[..n]);
                d.push(&buf[..n], &mut decoded);
            }
            Err(_) => std::thread::sleep(Duration::from_millis(5)),
        }
    }
    let took = start.elapsed().as_secs_f64();
    assert!(child.wait().unwrap().success());
    drop(slave);
    assert_eq!(decoded.len(), samples.len());
    assert_eq!(d.counters().bad_checksums, 0);
    // 400 samples at 200 Hz, twice as fast: about 1 s.
    assert!(took > 0.9 && took < 5.0, "{took} s");
    for (a, b) in decoded.iter().zip(&samples) {
        assert!((a.sample.accel_mps2 - b.accel_mps2).norm() < 0.01);
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn csv_board_lines_with_garbage_navigate_like_offline() {
    use pdr::imu::csvline::{CsvDecoder, CsvFormat, encode_line};
    let samples = walk();
    let fmt = CsvFormat {
        rate_hz: 200.0,
        ..CsvFormat::default()
    };
    let mut text = String::new();
    for (k, s) in samples.iter().enumerate() {
        let line = encode_line(s, &fmt);
        match k % 251 {
            7 => text.push_str(&line[..line.len() / 2]), // cut mid-line
            19 => text.push_str("MPU6050 reset\r\n"),
            _ => {}
        }
        text.push_str(&line);
    }
    let mut d = CsvDecoder::new(fmt.clone());
    let mut raw = Vec::new();
    d.push(text.as_bytes(), &mut raw);
    let h = RecordingHeader::new(200.0, "", "");
    let expect: Vec<ImuSample> = raw.iter().map(|s| round_like_file(s, &h)).collect();
    let (mut master, port) = pty();
    let live = LiveConfig {
        port,
        protocol: Protocol::Csv,
        csv: fmt,
        ..LiveConfig::default()
    };
    let s = session_with(live, None);
    write_chunked(&mut master, text.as_bytes(), &mut Xorshift64::new(4));
    let st = wait_for(&s, |st| st.link.samples as usize >= expect.len(), 30.0);
    assert_eq!(st.link.samples as usize, expect.len());
    assert_eq!(
        st.link.garbled_lines,
        d.counters().garbled + d.counters().too_long
    );
    assert!(st.link.garbled_lines > 0);
    let st = s.stop();
    let reference = run_walk(&expect, &NavConfig::default(), 200.0);
    assert_eq!(st.snapshot.position_n, reference.final_state.position_n);
    assert!(st.snapshot.steps > 20);
}

/// Every protocol carries the bundled demo walk: `pdr feed --protocol P` into one
/// pseudo-terminal, relayed into a second, read by `pdr live --protocol P`; the live
/// session counts the steps `pdr replay` counts on the same file.
#[test]
fn every_protocol_carries_the_demo_walk_from_feed_to_live() {
    let demo = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/demo/walk.csv");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_pdr"))
        .args(["replay", "--no-tui", "--speed", "0"])
        .arg(&demo)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    let steps = |text: &str, prefix: &str| -> u64 {
        let line = text
            .lines()
            .find(|l| l.starts_with(prefix))
            .unwrap_or_else(|| panic!("no {prefix:?} line in {text}"));
        line[prefix.len()..]
            .split_whitespace()
            .next()
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("no step count in {line}"))
    };
    let replay_steps = steps(&text, "done: ");
    assert!(replay_steps > 50, "{text}");
    // The distance in a summary line: the number before " m".
    let distance = |text: &str, prefix: &str| -> f64 {
        let line = text.lines().find(|l| l.starts_with(prefix)).unwrap_or("");
        line.split(", ")
            .find_map(|p| {
                let p = p.strip_suffix(" walked").unwrap_or(p);
                p.strip_suffix(" m").and_then(|n| n.trim().parse().ok())
            })
            .unwrap_or_else(|| panic!("no distance in {line:?}"))
    };
    let replay_m = distance(&text, "done: ");
    // Default config throughout: the default [live.memsense] scales are the demo walk's
    // nIMU (the seed paper's +-1200 deg/s, +-10 g unit).
    for protocol in ["memsense", "csv", "mip", "xsens"] {
        let (mut feed_master, feed_slave) = TTYPort::pair().unwrap();
        let (mut live_master, live_slave) = TTYPort::pair().unwrap();
        feed_master.set_timeout(Duration::from_millis(50)).unwrap();
        let (feed_port, live_port) = (feed_slave.name().unwrap(), live_slave.name().unwrap());
        let live = std::process::Command::new(env!("CARGO_BIN_EXE_pdr"))
            .args(["live", "--no-tui", "--no-record", "--duration", "11"])
            .args(["--port", &live_port, "--protocol", protocol])
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(500));
        let mut feed = std::process::Command::new(env!("CARGO_BIN_EXE_pdr"))
            .args([
                "feed",
                "--port",
                &feed_port,
                "--protocol",
                protocol,
                "--speed",
                "25",
            ])
            .arg(&demo)
            .stdout(std::process::Stdio::null())
            .spawn()
            .unwrap();
        // The relay between the two terminals, until the feeder is done and drained.
        let mut buf = [0u8; 4096];
        let mut relayed = 0usize;
        let start = Instant::now();
        let mut fed = false;
        while start.elapsed() < Duration::from_secs(10) {
            match std::io::Read::read(&mut feed_master, &mut buf) {
                Ok(n) if n > 0 => {
                    live_master.write_all(&buf[..n]).unwrap();
                    relayed += n;
                }
                _ if fed => break,
                _ => {}
            }
            if !fed && feed.try_wait().unwrap().is_some() {
                fed = true;
            }
        }
        assert!(feed.wait().unwrap().success(), "{protocol}: feed failed");
        let out = live.wait_with_output().unwrap();
        let text = String::from_utf8_lossy(&out.stdout).into_owned();
        let live_steps = steps(&text, "stopped: ");
        eprintln!("{protocol}: {relayed} bytes, {live_steps} steps live, {replay_steps} replayed");
        assert_eq!(
            live_steps,
            replay_steps,
            "{protocol}: {text}\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let live_m = distance(&text, "stopped: ");
        assert!(
            (live_m - replay_m).abs() <= 0.01 * replay_m,
            "{protocol}: {live_m} m live, {replay_m} m replayed"
        );
        drop((feed_slave, live_slave));
    }
}

/// `[live] rate_hz = 400` with a 200 Hz IMU: the session says so, navigates at the
/// rate the timestamps show, and records that rate (so the recording replays the
/// track); full-scale readings are SATURATED with their share.
#[test]
fn a_stream_at_another_rate_is_said_and_navigated_at_its_own() {
    let mut samples = walk();
    let n = samples.len();
    for s in samples.iter_mut().skip(n / 2).take(20) {
        s.gyro_rps.x = 100.0; // far past +-1200 deg/s
    }
    let bytes: Vec<u8> = frames(&samples).concat();
    let (expect, _) = offline(&bytes);
    let dir = tmp("rate");
    let (mut master, port) = pty();
    let live = LiveConfig {
        port,
        protocol: Protocol::Memsense,
        rate_hz: 400.0,
        ..LiveConfig::default()
    };
    let s = session_with(live, Some(dir.clone()));
    write_chunked(&mut master, &bytes, &mut Xorshift64::new(9));
    wait_for(&s, |st| st.link.samples as usize >= expect.len(), 30.0);
    let st = s.stop();
    let (measured, configured) = st.link.rate_mismatch.expect("a rate mismatch");
    assert!(
        (measured - 200.0).abs() < 2.0 && configured == 400.0,
        "{measured}"
    );
    let alerts: Vec<String> = st.link.alerts().iter().map(|a| a.to_string()).collect();
    assert!(
        alerts.iter().any(|a| a.starts_with("RATE 200 Hz")),
        "{alerts:?}"
    );
    assert!(
        alerts.iter().any(|a| a.starts_with("SATURATED")),
        "{alerts:?}"
    );
    let reference = run_walk(&expect, &NavConfig::default(), measured);
    assert_eq!(st.snapshot.steps, reference.final_state.steps);
    assert!(st.snapshot.steps > 20);
    let rec = st.link.recording.clone().unwrap();
    let (h, r) = pdr::imu::read_recording(&rec).unwrap();
    assert!((h.rate_hz - 200.0).abs() < 2.0, "{}", h.rate_hz);
    assert_eq!(r.samples.len(), expect.len());
    assert_eq!(st.link.recorded_rows as usize, expect.len());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Half the CSV lines garbled: LINK DEGRADED, not "link ok".
#[test]
fn a_garbled_link_is_degraded() {
    use pdr::imu::csvline::{CsvFormat, encode_line};
    let fmt = CsvFormat::default();
    let mut text = String::new();
    for (k, s) in walk().iter().take(3000).enumerate() {
        let line = encode_line(s, &fmt);
        if k % 2 == 0 {
            text.push_str(&line);
        } else {
            text.push_str(&line.replace(',', ";x"));
        }
    }
    let (mut master, port) = pty();
    let live = LiveConfig {
        port,
        protocol: Protocol::Csv,
        csv: fmt,
        ..LiveConfig::default()
    };
    let s = session_with(live, None);
    master.write_all(text.as_bytes()).unwrap();
    let st = wait_for(&s, |st| st.link.samples >= 1500, 20.0);
    let alerts: Vec<String> = st.link.alerts().iter().map(|a| a.to_string()).collect();
    assert!(
        alerts.iter().any(|a| a.starts_with("LINK DEGRADED: 50")),
        "{alerts:?} {:?}",
        st.link
    );
    drop(s);
}

/// `pdr feed` whose port goes away fails (exit 1), saying so.
#[test]
fn feed_fails_when_its_port_goes_away() {
    let (master, slave) = TTYPort::pair().unwrap();
    let name = slave.name().unwrap();
    let demo = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/demo/walk.csv");
    let mut feed = std::process::Command::new(env!("CARGO_BIN_EXE_pdr"))
        .args(["feed", "--port", &name, "--protocol", "csv", "--speed", "1"])
        .arg(&demo)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(700));
    drop((master, slave));
    let t0 = Instant::now();
    let st = loop {
        if let Some(st) = feed.try_wait().unwrap() {
            break st;
        }
        assert!(t0.elapsed() < Duration::from_secs(5), "feed still running");
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut err = String::new();
    std::io::Read::read_to_string(feed.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert_eq!(st.code(), Some(1), "{err}");
    assert!(err.contains(&name), "{err}");
}

/// A full disk: RECORDING FAILED, with the rows that are really in the file (never
/// more than the file holds); navigation goes on. Needs a small tmpfs (root).
#[test]
fn a_full_disk_is_recording_failed_with_the_rows_on_disk() {
    let dir = tmp("full");
    let mounted = std::process::Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=96k", "tmpfs"])
        .arg(&dir)
        .output()
        .is_ok_and(|o| o.status.success());
    if !mounted {
        common_skip("full disk", "cannot mount a small tmpfs (needs root)");
        return;
    }
    let samples = walk();
    let bytes: Vec<u8> = frames(&samples).concat();
    let (expect, _) = offline(&bytes);
    let (mut master, port) = pty();
    let s = session(&port, Some(dir.clone()));
    write_chunked(&mut master, &bytes, &mut Xorshift64::new(5));
    wait_for(&s, |st| st.link.samples as usize >= expect.len(), 30.0);
    let st = s.stop();
    let rec = st.link.recording.clone().expect("a recording");
    let text = std::fs::read_to_string(&rec).unwrap_or_default();
    let on_disk = text
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("t_s") && l.matches(',').count() >= 6)
        .count() as u64;
    let _ = std::process::Command::new("umount").arg(&dir).status();
    let alerts: Vec<String> = st.link.alerts().iter().map(|a| a.to_string()).collect();
    assert!(
        alerts.iter().any(|a| a.starts_with("RECORDING FAILED")),
        "{alerts:?}"
    );
    assert!(
        st.link.recorded_rows > 0 && st.link.recorded_rows <= on_disk,
        "claimed {} rows, {on_disk} on disk",
        st.link.recorded_rows
    );
    assert!((on_disk as usize) < expect.len());
    // Navigation did not stop with the recording.
    assert_eq!(st.link.samples as usize, expect.len());
    assert!(st.snapshot.steps > 20);
    let _ = std::fs::remove_dir_all(&dir);
}

fn common_skip(test: &str, why: &str) {
    let _ = writeln!(std::io::stderr(), "SKIPPED {test}: {why}");
}
