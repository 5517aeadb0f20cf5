//! GNSS at the door: the simulated long walk bounded by fixes outdoors, placed on the
//! earth without a typed origin, bad fixes refused and counted, and a live session
//! reading a real gpsd (fed by gpsfake from the gpsd project's own receiver logs, in
//! `tests/gnss/` with their licence) while its IMU streams through a pseudo-terminal.

mod common;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::broker::{free_port, tmp, tool};
use common::skipped;
use pdr::nav::geo::Origin;
use pdr::sim::Scenario;

fn pdr() -> Command {
    Command::new(env!("CARGO_BIN_EXE_pdr"))
}

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn paper_table_6_with_gnss_is_bounded() {
    let out = pdr()
        .args(["paper", "--gnss", "--json", "--filter", "table-6"])
        .current_dir(repo())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let t = &v["tables"][0];
    let avg = t["average_e_r_pct"].as_f64().unwrap();
    eprintln!("table 6 with GNSS: average E_r {avg:.3} %");
    assert!(avg <= 0.5, "average E_r {avg} % (bar 0.5 %)");
    for w in t["walks"].as_array().unwrap() {
        let g = &w["gnss"];
        assert!(g["used"].as_u64().unwrap() > 100, "{g}");
        // Inside there are no fixes, near the door poor ones: refused, not used.
        assert!(g["refused_by"]["inaccurate"].as_u64().unwrap() > 0, "{g}");
        assert!(g["origin_error_m"].as_f64().unwrap() < 5.0, "{g}");
    }
    // Without the receiver the same walks end far off (the bar is GNSS's doing).
    let plain = pdr()
        .args(["paper", "--json", "--filter", "table-6"])
        .current_dir(repo())
        .output()
        .unwrap();
    let p: serde_json::Value = serde_json::from_slice(&plain.stdout).unwrap();
    assert!(p["tables"][0]["average_e_r_pct"].as_f64().unwrap() > 2.0);
    assert!(p["tables"][0]["walks"][0].get("gnss").is_none());
}

/// The first track point of a GPX, (lat, lon).
fn first_trkpt(gpx: &str) -> (f64, f64) {
    let i = gpx.find("<trkpt").unwrap();
    let attr = |k: &str| -> f64 {
        let s = &gpx[i..];
        let a = s.find(&format!("{k}=\"")).unwrap() + k.len() + 2;
        s[a..a + s[a..].find('"').unwrap()].parse().unwrap()
    };
    (attr("lat"), attr("lon"))
}

#[test]
fn a_simulated_walk_with_gnss_exports_gpx_without_an_origin() {
    for name in ["paper-long-walk-ccw", "paper-long-walk-cw"] {
        let dir = tmp(&format!("gnss-gpx-{name}"));
        let sc = repo().join(format!("config/scenarios/{name}.toml"));
        let o = pdr()
            .args(["simulate"])
            .arg(&sc)
            .arg("-o")
            .arg(&dir)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(dir.join("walk-gnss.csv").is_file());
        let gpx = dir.join("w.gpx");
        let o = pdr()
            .arg("export")
            .arg(dir.join("walk.csv"))
            .args(["-f", "gpx", "-o"])
            .arg(&gpx)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let (lat, lon) = first_trkpt(&std::fs::read_to_string(&gpx).unwrap());
        let origin = Scenario::load(&sc).unwrap().gnss.unwrap().origin;
        let (e, n) = pdr::nav::geo::east_north_m((origin.lat_deg, origin.lon_deg), (lat, lon));
        eprintln!(
            "{name}: first point {:.2} m from the scenario's origin",
            e.hypot(n)
        );
        assert!(e.hypot(n) <= 5.0, "{name}: {:.2} m", e.hypot(n));
        // Without the fixes the walk cannot be placed.
        std::fs::remove_file(dir.join("walk-gnss.csv")).unwrap();
        let o = pdr()
            .arg("export")
            .arg(dir.join("walk.csv"))
            .args(["-f", "gpx", "-o"])
            .arg(dir.join("x.gpx"))
            .output()
            .unwrap();
        assert!(!o.status.success());
        assert!(String::from_utf8_lossy(&o.stderr).contains("needs an origin"));
    }
}

#[test]
fn bad_fixes_are_refused_and_counted_and_harmless() {
    let sc = Scenario::load(&repo().join("config/scenarios/paper-long-walk-ccw.toml")).unwrap();
    let walk = sc.simulate(Some(1));
    let nav = pdr::sim::paper::nav_config_for(&sc.sensor, &pdr::nav::NavConfig::default());
    let n = walk.fixes.len();
    let spoiled = [n - 60, n - 50, n - 40, n - 30, n - 20];
    // The same walk without those fixes: what the bad ones must leave it as.
    let without: Vec<pdr::nav::GnssFix> = (0..n)
        .filter(|i| !spoiled.contains(i))
        .map(|i| walk.fixes[i])
        .collect();
    let good = pdr::walk::navigate_with_fixes(&walk.samples, &without, &nav, sc.rate_hz);
    let mut fixes = walk.fixes.clone();
    // Late in the walk (after the fit): one fix 100 km away, one whose receiver time
    // runs backwards, one 2-D, one with no accuracy at all, and one not on the earth.
    let mut far = fixes[n - 60];
    far.lat_deg += 0.9;
    fixes[n - 60] = far;
    let mut back = fixes[n - 50];
    back.utc_s = back.utc_s.map(|u| u - 100.0);
    fixes[n - 50] = back;
    fixes[n - 40].mode = pdr::nav::FixMode::TwoD;
    fixes[n - 30].eph_m = None;
    fixes[n - 30].hdop = None;
    fixes[n - 20].lat_deg = f64::NAN;
    let bad = pdr::walk::navigate_with_fixes(&walk.samples, &fixes, &nav, sc.rate_hz);
    let (g, b) = (good.final_state.gnss, bad.final_state.gnss);
    assert!(g.georef.is_some() && b.georef.is_some());
    assert_eq!(b.refused.gate, g.refused.gate + 1, "{b:?}");
    assert_eq!(b.refused.stale, g.refused.stale + 1, "{b:?}");
    assert_eq!(b.refused.not_3d, g.refused.not_3d + 1);
    assert_eq!(b.refused.inaccurate, g.refused.inaccurate + 1);
    assert_eq!(b.refused.unusable, g.refused.unusable + 1);
    assert_eq!(b.corrections, 0);
    let d = (bad.final_state.position_n - good.final_state.position_n)
        .xy()
        .norm();
    assert!(d < 1e-9, "the bad fixes moved the end by {d} m");
}

#[test]
fn a_fix_regained_far_off_is_a_visible_correction() {
    // The same walk, its fixes after the fit shifted 30 m east from a point on: the
    // dead-reckoned track is 30 m off what the receiver says (as after a long indoor
    // stretch); once the fixes have agreed for long enough that dead reckoning could
    // have drifted that far (a share of the distance since a fix was last used), the
    // position jumps to them, said.
    let sc = Scenario::load(&repo().join("config/scenarios/paper-long-walk-cw.toml")).unwrap();
    let walk = sc.simulate(Some(2));
    let nav = pdr::sim::paper::nav_config_for(&sc.sensor, &pdr::nav::NavConfig::default());
    let o: Origin = sc.gnss.as_ref().unwrap().origin;
    let mut fixes = walk.fixes.clone();
    let n = fixes.len();
    for f in &mut fixes[n - 200..] {
        let p = o.local_of(f.lat_deg, f.lon_deg, f.height_m.unwrap());
        let shifted = o.enu(&p) + nalgebra::Vector3::new(30.0, 0.0, 0.0);
        let back = Origin {
            heading_deg: 90.0,
            ..o
        };
        (f.lat_deg, f.lon_deg, _) = back.geodetic(&shifted);
    }
    let w = pdr::walk::navigate_with_fixes(&walk.samples, &fixes, &nav, sc.rate_hz);
    let g = w.final_state.gnss;
    assert!(g.corrections >= 1, "{g:?}");
    assert!(g.last_correction_m.unwrap() > 10.0, "{g:?}");
    // The correction moved the track, not the distance walked.
    let plain = pdr::walk::navigate_with_fixes(&walk.samples, &walk.fixes, &nav, sc.rate_hz);
    let (d, d0) = (w.final_state.distance_m, plain.final_state.distance_m);
    assert!((d - d0).abs() < 2.0, "distance {d} against {d0}");
}

#[test]
fn a_gnss_excursion_moves_nothing_and_adds_no_distance() {
    // The long walk; 12 fixes in a row after the fit jump 44 m north (eph 2 m) and come
    // back. Dead reckoning cannot have drifted 44 m while fixes were used a few metres
    // back: they are outliers, and the distance walked is the strides' whatever fixes do.
    let sc = Scenario::load(&repo().join("config/scenarios/paper-long-walk-ccw.toml")).unwrap();
    let walk = sc.simulate(Some(1));
    let nav = pdr::sim::paper::nav_config_for(&sc.sensor, &pdr::nav::NavConfig::default());
    let o: Origin = sc.gnss.as_ref().unwrap().origin;
    let good = pdr::walk::navigate_with_fixes(&walk.samples, &walk.fixes, &nav, sc.rate_hz);
    let mut fixes = walk.fixes.clone();
    let n = fixes.len();
    for f in &mut fixes[n - 100..n - 88] {
        let p = o.local_of(f.lat_deg, f.lon_deg, f.height_m.unwrap());
        let moved = o.enu(&p) + nalgebra::Vector3::new(0.0, 44.0, 0.0);
        let back = Origin {
            heading_deg: 90.0,
            ..o
        };
        (f.lat_deg, f.lon_deg, _) = back.geodetic(&moved);
        f.eph_m = Some(2.0);
    }
    let w = pdr::walk::navigate_with_fixes(&walk.samples, &fixes, &nav, sc.rate_hz);
    let (g, b) = (good.final_state, w.final_state);
    assert_eq!(b.gnss.corrections, 0, "{:?}", b.gnss);
    assert!(
        b.gnss.refused.gate >= g.gnss.refused.gate + 12,
        "{:?}",
        b.gnss
    );
    assert!(
        (b.distance_m - g.distance_m).abs() < 0.5,
        "distance {} against {}",
        b.distance_m,
        g.distance_m
    );
    assert!((b.position_n - g.position_n).xy().norm() < 0.5);
}

/// The demo walk's samples as the text lines `--protocol csv` reads.
fn demo_lines() -> Vec<String> {
    let (_, rec) = pdr::imu::recording::parse_pdr_recording(
        &std::fs::read_to_string(repo().join("assets/demo/walk.csv")).unwrap(),
        Path::new("walk.csv"),
    )
    .unwrap();
    let fmt = pdr::imu::csvline::CsvFormat::default();
    rec.samples
        .iter()
        .map(|s| pdr::imu::csvline::encode_line(s, &fmt))
        .collect()
}

#[test]
fn live_with_gpsd_records_the_fixes_beside_the_samples() {
    let test = "live_with_gpsd_records_the_fixes_beside_the_samples";
    let Some(gpsfake) = tool("gpsfake").filter(|_| tool("gpsd").is_some()) else {
        if std::env::var_os("CI").is_some() {
            panic!("gpsd and gpsfake are missing: CI must have them (Debian gpsd, gpsd-clients)");
        }
        skipped(
            test,
            "gpsd/gpsfake not installed (Debian packages gpsd, gpsd-clients)",
        );
        return;
    };
    let dir = tmp("gnss-live");
    let port = free_port();
    // gpsd on a port of its own, fed a real receiver's log (an NMEA GlobalSat BU-353S4),
    // a sentence every 0.1 s.
    let mut fake = Command::new(gpsfake)
        .args(["-q", "-1", "-c", "0.1", "-P", &port.to_string()])
        .arg(repo().join("tests/gnss/bu353s4.log"))
        .current_dir(&dir)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let (mut master, slave) = serialport::TTYPort::pair().unwrap();
    let pty = serialport::SerialPort::name(&slave).unwrap();
    drop(slave);
    // gpsfake starts its gpsd when asked; pdr retries until it listens.
    let live = pdr()
        .args([
            "live",
            "--no-tui",
            "--protocol",
            "csv",
            "--duration",
            "14",
            "--port",
        ])
        .arg(&pty)
        .arg("--gnss")
        .arg(format!("gpsd://127.0.0.1:{port}"))
        .arg("--record")
        .arg(&dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(800));
    // The IMU, at its rate, for 12 s.
    let start = Instant::now();
    for (k, l) in demo_lines().iter().take(2400).enumerate() {
        let due = Duration::from_secs_f64(k as f64 / 200.0);
        if let Some(w) = due.checked_sub(start.elapsed()) {
            std::thread::sleep(w);
        }
        if std::io::Write::write_all(&mut master, l.as_bytes()).is_err() {
            break;
        }
    }
    let out = live.wait_with_output().unwrap();
    stop_gpsfake(&mut fake, port);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("GNSS gpsd 127.0.0.1"), "{stdout}");
    let gnss: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.to_string_lossy().ends_with("-gnss.csv"))
        .collect();
    assert_eq!(gnss.len(), 1, "{gnss:?}");
    let fixes = pdr::imu::gnss_log::read_fixes(&gnss[0]).unwrap();
    assert!(fixes.len() >= 5, "{} fixes\n{stdout}", fixes.len());
    for f in &fixes {
        // Hamilton, New Zealand (the log's receiver), on the recording's clock.
        assert!(
            (f.lat_deg + 37.78).abs() < 0.01 && (f.lon_deg - 175.31).abs() < 0.01,
            "{f:?}"
        );
        assert!(f.t_s >= 0.0 && f.t_s < 20.0, "{f:?}");
    }
    assert!(fixes.windows(2).all(|w| w[0].t_s <= w[1].t_s));
    // A replay reads them beside the recording.
    let rec = gnss[0].to_string_lossy().replace("-gnss.csv", ".csv");
    let o = pdr()
        .args(["replay", "--no-tui"])
        .arg(&rec)
        .output()
        .unwrap();
    assert!(o.status.success());
    let _ = std::io::stderr().write_all(b"");
}

/// Every line of a receiver log through the NMEA parser: the fixes it makes.
fn parse_log(name: &str) -> (Vec<pdr::nav::GnssFix>, pdr::session::gnss::LineCounters) {
    let text = std::fs::read_to_string(repo().join("tests/gnss").join(name)).unwrap();
    let mut p = pdr::session::gnss::NmeaParser::default();
    let mut fixes: Vec<pdr::nav::GnssFix> = text
        .lines()
        .filter(|l| !l.starts_with('#'))
        .flat_map(|l| p.line(l))
        .collect();
    fixes.extend(p.flush());
    (fixes, p.counters)
}

#[test]
fn real_receiver_logs_parse_to_fixes() {
    // A GlobalSat BU-353S4 (SiRF IV): GGA, GSA, RMC, no GST; accuracy from HDOP.
    let (f, c) = parse_log("bu353s4.log");
    assert_eq!((f.len(), c.bad_checksums, c.garbled), (25, 0, 0));
    assert!(f.iter().all(|x| x.mode == pdr::nav::FixMode::ThreeD));
    assert!(f.iter().all(|x| matches!(x.sats, Some(7 | 8))));
    assert!(
        f.iter()
            .all(|x| x.eph_m.is_none() && x.hdop.is_some_and(|h| h > 0.5 && h < 2.0))
    );
    assert!(f.windows(2).all(|w| w[1].utc_s > w[0].utc_s));
    // A u-blox ZED-F9P: GST gives the accuracy (centimetres: an RTK receiver).
    let (f, c) = parse_log("ublox-zed-f9p-nmea.log");
    assert!(f.len() >= 20, "{}", f.len());
    assert_eq!(c.bad_checksums, 0);
    assert!(f.iter().filter(|x| x.eph_m.is_some()).count() >= 20);
    assert!(f.iter().all(|x| (x.lat_deg + 45.8776).abs() < 0.01));
}

#[test]
fn bad_nmea_is_counted_and_harmless() {
    let text = std::fs::read_to_string(repo().join("tests/gnss/bu353s4.log")).unwrap();
    let mut p = pdr::session::gnss::NmeaParser::default();
    let mut fixes = 0;
    for (k, l) in text.lines().filter(|l| !l.starts_with('#')).enumerate() {
        let l = match k % 7 {
            // A flipped character: the checksum no longer matches.
            3 => l.replacen('7', "8", 1),
            5 => l[..l.len() / 2].to_string(),
            _ => l.to_string(),
        };
        fixes += p.line(&l).len();
        assert!(p.line("\u{0}\u{ff}$GP,,,*ZZ garbage").is_empty());
    }
    assert!(fixes > 10 && fixes < 25, "{fixes}");
    assert!(p.counters.bad_checksums > 5, "{:?}", p.counters);
    assert!(p.counters.garbled > 90, "{:?}", p.counters);
}

#[test]
fn an_nmea_receiver_on_a_serial_port() {
    let (mut master, slave) = serialport::TTYPort::pair().unwrap();
    let path = serialport::SerialPort::name(&slave).unwrap();
    drop(slave);
    let rx = pdr::session::gnss::GnssReceiver::start(
        pdr::session::gnss::GnssUrl::parse(&format!("nmea:{path}"), 4800).unwrap(),
    )
    .unwrap();
    let text = std::fs::read_to_string(repo().join("tests/gnss/bu353s4.log")).unwrap();
    std::thread::sleep(Duration::from_millis(300));
    for l in text.lines().filter(|l| !l.starts_with('#')) {
        std::io::Write::write_all(&mut master, format!("{l}\r\n").as_bytes()).unwrap();
    }
    let until = Instant::now() + Duration::from_secs(10);
    let mut got = Vec::new();
    while got.len() < 25 && Instant::now() < until {
        got.extend(rx.fixes());
        std::thread::sleep(Duration::from_millis(50));
    }
    assert_eq!(got.len(), 25);
    assert!(rx.view().connected);
}

/// Ends a gpsfake and its gpsd on `port`. Asked to end (SIGTERM), gpsfake ends its gpsd
/// and then itself; but when its gpsd has died first, gpsfake (3.22) never reaps it and
/// signals the zombie for ever. So after 5 s it is killed, and a gpsd left on the port
/// with it.
fn stop_gpsfake(fake: &mut std::process::Child, port: u16) {
    let _ = Command::new("kill").arg(fake.id().to_string()).status();
    let until = Instant::now() + Duration::from_secs(5);
    while Instant::now() < until {
        if matches!(fake.try_wait(), Ok(Some(_))) {
            return;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = fake.kill();
    let _ = fake.wait();
    let _ = Command::new("pkill")
        .args(["-KILL", "-f", &format!("gpsd -b -N -S {port} ")])
        .status();
}

/// gpsfake replaying `log` on `port`, a sentence every `cycle` s.
fn gpsfake(port: u16, log: &str, cycle: &str, dir: &Path) -> std::process::Child {
    Command::new(tool("gpsfake").unwrap())
        .args(["-q", "-c", cycle, "-P", &port.to_string()])
        .arg(repo().join("tests/gnss").join(log))
        .current_dir(dir)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

#[test]
fn gpsd_that_vanishes_and_comes_back_is_reconnected() {
    let test = "gpsd_that_vanishes_and_comes_back_is_reconnected";
    if tool("gpsfake").is_none() || tool("gpsd").is_none() {
        if std::env::var_os("CI").is_some() {
            panic!("gpsd and gpsfake are missing: CI must have them");
        }
        skipped(
            test,
            "gpsd/gpsfake not installed (Debian packages gpsd, gpsd-clients)",
        );
        return;
    }
    let dir = tmp("gnss-vanish");
    let port = free_port();
    let rx = pdr::session::gnss::GnssReceiver::start(
        pdr::session::gnss::GnssUrl::parse(&format!("gpsd://127.0.0.1:{port}"), 9600).unwrap(),
    )
    .unwrap();
    let wait_fixes = |n: usize, secs: u64| {
        let until = Instant::now() + Duration::from_secs(secs);
        let mut got = 0;
        while got < n && Instant::now() < until {
            got += rx.fixes().len();
            std::thread::sleep(Duration::from_millis(50));
        }
        got
    };
    let mut a = gpsfake(port, "bu353s4.log", "0.05", &dir);
    assert!(wait_fixes(3, 20) >= 3, "{:?}", rx.view());
    stop_gpsfake(&mut a, port);
    // Gone: the link says so.
    let until = Instant::now() + Duration::from_secs(10);
    while rx.view().connected && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(!rx.view().connected);
    let _ = rx.fixes();
    // Back (another receiver's log): fixes flow again.
    let mut b = gpsfake(port, "ublox-zed-f9p-nmea.log", "0.02", &dir);
    let got = wait_fixes(3, 30);
    stop_gpsfake(&mut b, port);
    assert!(got >= 3, "{:?}", rx.view());
    assert!(rx.view().reconnects >= 1, "{:?}", rx.view());
}
