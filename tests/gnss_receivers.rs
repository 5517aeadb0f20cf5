//! GNSS from every receiver (issue 40): gpsd's own regression logs of real receivers
//! (the shared set `gnss/`), each read by pdr and held against gpsd's decoding of it.

mod common;

use common::gnss_chk::{Score, log_lines, logs, read_chk, score};
use pdr::nav::GnssFix;

fn table(rows: &[(String, Score)]) -> String {
    let mut t = String::from(
        "log                              gpsd  rec  mode  1m  extra  date unrep rolled\n",
    );
    let mut all = Score::default();
    for (n, s) in rows {
        all.add(s);
        t += &format!(
            "{n:32} {:4} {:4} {:5} {:3} {:6} {:5} {:5} {:5}\n",
            s.chk_fixes,
            s.recorded,
            s.same_mode,
            s.within_1m,
            s.extra,
            s.wrong_date,
            s.unreported,
            s.gpsd_rolled
        );
    }
    t += &format!(
        "{:32} {:4} {:4} {:5} {:3} {:6} {:5} {:5} {:5}\n",
        "all",
        all.chk_fixes,
        all.recorded,
        all.same_mode,
        all.within_1m,
        all.extra,
        all.wrong_date,
        all.unreported,
        all.gpsd_rolled
    );
    t
}

fn parse_all(lines: &[Vec<u8>]) -> Vec<GnssFix> {
    let mut p = pdr::session::gnss::NmeaParser::default();
    let mut fixes: Vec<GnssFix> = lines
        .iter()
        .flat_map(|l| p.line(&String::from_utf8_lossy(l)))
        .collect();
    fixes.extend(p.flush());
    fixes
}

#[test]
fn every_receiver_log_read_as_gpsd_reads_it() {
    let Some(dir) = common::shared_dataset("gnss", "every_receiver_log_read_as_gpsd_reads_it")
    else {
        return;
    };
    let mut rows = Vec::new();
    for (name, log, chk) in logs(&dir) {
        let lines = log_lines(&std::fs::read(&log).unwrap());
        let fixes = parse_all(&lines);
        let c = read_chk(&std::fs::read_to_string(&chk).unwrap());
        // PDR_GNSS_DEBUG=NAME says each mismatch of the logs named NAME...
        let debug = std::env::var("PDR_GNSS_DEBUG").is_ok_and(|d| name.starts_with(&d));
        if debug {
            eprintln!("{name}:");
        }
        rows.push((name.clone(), score(&fixes, &c, debug)));
    }
    assert_bars(&rows, "NMEA parser");
}

/// The bars of issue 40 on one path's scores.
fn assert_bars(rows: &[(String, Score)], path: &str) {
    let t = table(rows);
    let mut all = Score::default();
    for (_, s) in rows {
        all.add(s);
    }
    let taken = all.recorded as f64 / all.chk_fixes as f64;
    let moded = all.same_mode as f64 / all.recorded.max(1) as f64;
    eprintln!(
        "{path}: {:.1} % of gpsd's fix epochs recorded, {:.1} % with its mode\n{t}",
        taken * 100.0,
        moded * 100.0
    );
    assert!(
        taken >= 0.97,
        "{path}: {:.1} % recorded\n{t}",
        taken * 100.0
    );
    assert!(
        moded >= 0.97,
        "{path}: {:.1} % with gpsd's mode\n{t}",
        moded * 100.0
    );
    assert_eq!(
        all.within_1m, all.recorded,
        "{path}: positions more than 1 m from gpsd's\n{t}"
    );
    assert_eq!(all.extra, 0, "{path}: fixes where gpsd has none\n{t}");
    assert_eq!(all.wrong_date, 0, "{path}: wrong dates\n{t}");
    for (n, s) in rows {
        assert!(
            s.chk_fixes == 0 || s.recorded > 0,
            "{path}: {n} gave no fix\n{t}"
        );
    }
}

#[test]
fn every_receiver_log_through_a_serial_port() {
    let test = "every_receiver_log_through_a_serial_port";
    let Some(dir) = common::shared_dataset("gnss", test) else {
        return;
    };
    let logs = logs(&dir);
    // Four receivers at a time, each on a pty of its own, read by the receiver thread
    // `pdr live --gnss nmea:PTY` runs.
    let rows: Vec<(String, Score)> = std::thread::scope(|sc| {
        let handles: Vec<_> = logs
            .chunks(logs.len().div_ceil(4))
            .map(|chunk| {
                sc.spawn(move || {
                    chunk
                        .iter()
                        .map(|(name, log, chk)| {
                            let fixes = through_pty(&std::fs::read(log).unwrap());
                            let c = read_chk(&std::fs::read_to_string(chk).unwrap());
                            (name.clone(), score(&fixes, &c, false))
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap())
            .collect()
    });
    assert_bars(&rows, "nmea: on a pty");
}

/// A receiver log written to a pty as the receiver would, read by pdr's receiver
/// thread: the fixes it hands the session.
fn through_pty(log: &[u8]) -> Vec<GnssFix> {
    use std::time::{Duration, Instant};
    let (mut master, slave) = serialport::TTYPort::pair().unwrap();
    let path = serialport::SerialPort::name(&slave).unwrap();
    let rx = pdr::session::gnss::GnssReceiver::start(
        pdr::session::gnss::GnssUrl::parse(&format!("nmea:{path}"), 9600).unwrap(),
    )
    .unwrap();
    let until = Instant::now() + Duration::from_secs(5);
    while !rx.view().connected && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(10));
    }
    let bytes: Vec<u8> = log_lines(log).iter().flat_map(|l| as_sent(l)).collect();
    std::io::Write::write_all(&mut master, &bytes).unwrap();
    // All read once the line counter stops for a second.
    let got = fixes_until_quiet(&rx, Duration::from_secs(1));
    drop(slave);
    got
}

/// The fixes `rx` hands on until its line counter has not moved for `quiet` (at most
/// 30 s).
fn fixes_until_quiet(
    rx: &pdr::session::gnss::GnssReceiver,
    quiet: std::time::Duration,
) -> Vec<GnssFix> {
    use std::time::{Duration, Instant};
    let mut got = Vec::new();
    let mut last = (0, Instant::now());
    let until = Instant::now() + Duration::from_secs(30);
    while Instant::now() < until {
        got.extend(rx.fixes());
        let n = rx.view().counters.lines;
        if n != last.0 {
            last = (n, Instant::now());
        } else if last.1.elapsed() > quiet {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    got.extend(rx.fixes());
    got
}

/// A log line as a receiver sends it: ended by CR LF.
fn as_sent(l: &[u8]) -> Vec<u8> {
    let mut b = l.strip_suffix(b"\r").unwrap_or(l).to_vec();
    b.extend_from_slice(b"\r\n");
    b
}

/// A receiver log fed to a real gpsd (Debian's) on a pty, read by pdr's receiver thread
/// as `pdr live --gnss gpsd://` reads it: the fixes it hands the session.
fn through_gpsd(gpsd: &std::path::Path, log: &[u8]) -> Vec<GnssFix> {
    use std::process::{Command, Stdio};
    use std::time::{Duration, Instant};
    let (mut master, slave) = serialport::TTYPort::pair().unwrap();
    let path = serialport::SerialPort::name(&slave).unwrap();
    let port = common::broker::free_port();
    // -b: the receiver is opened read-only (gpsd sends it nothing); -n: read it before
    // any client asks.
    let mut daemon = Command::new(gpsd)
        .args(["-N", "-n", "-b", "-S", &port.to_string(), &path])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let rx = pdr::session::gnss::GnssReceiver::start(
        pdr::session::gnss::GnssUrl::parse(&format!("gpsd://127.0.0.1:{port}"), 9600).unwrap(),
    )
    .unwrap();
    let until = Instant::now() + Duration::from_secs(10);
    while !rx.view().connected && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(20));
    }
    // gpsd flushes what a device sent before it opened and identified it: a harmless
    // sentence (TXT) is sent until gpsd says it reads an NMEA receiver there.
    wait_for_nmea_driver(port, &mut master);
    for l in log_lines(log) {
        std::io::Write::write_all(&mut master, &as_sent(&l)).unwrap();
        std::thread::sleep(Duration::from_millis(1));
    }
    let got = fixes_until_quiet(&rx, Duration::from_millis(1500));
    drop(rx);
    let _ = daemon.kill();
    let _ = daemon.wait();
    drop(slave);
    got
}

fn wait_for_nmea_driver(port: u16, master: &mut serialport::TTYPort) {
    use std::io::{BufRead, Write};
    use std::time::{Duration, Instant};
    let mut s = std::net::TcpStream::connect(("127.0.0.1", port)).unwrap();
    s.set_read_timeout(Some(Duration::from_millis(100)))
        .unwrap();
    s.write_all(b"?WATCH={\"enable\":true,\"json\":true};\n")
        .unwrap();
    let mut r = std::io::BufReader::new(s);
    let until = Instant::now() + Duration::from_secs(15);
    let mut line = String::new();
    while Instant::now() < until {
        master
            .write_all(b"$GPTXT,01,01,02,pdr test*1D\r\n")
            .unwrap();
        loop {
            line.clear();
            match r.read_line(&mut line) {
                Ok(n) if n > 0 => {
                    if line.contains("\"driver\":\"NMEA0183\"") {
                        return;
                    }
                }
                _ => break,
            }
        }
    }
    panic!("gpsd never read the pty as an NMEA receiver");
}

/// How the two ways of reading one receiver judge its epochs: (epochs either gives a
/// fix for, epochs both accept or both refuse).
fn same_judgement(nmea: &[GnssFix], gpsd: &[GnssFix], debug: bool) -> (usize, usize) {
    let cfg = pdr::nav::gnss::GnssConfig::default();
    let tod = |f: &GnssFix| f.utc_s.map(|u| (u * 1000.0).round() as i64 % 86_400_000);
    let near = |a: &GnssFix, b: &GnssFix| {
        let dn = (a.lat_deg - b.lat_deg).to_radians() * 6.371e6;
        let de = (a.lon_deg - b.lon_deg).to_radians() * 6.371e6 * a.lat_deg.to_radians().cos();
        dn.hypot(de) < 1.0
    };
    let mut used = vec![false; gpsd.len()];
    let (mut epochs, mut same) = (0, 0);
    for n in nmea {
        // gpsd (3.22) moves old dates on by 1024 weeks: epochs are matched by their time
        // of day (and place).
        let m = gpsd.iter().enumerate().position(|(k, g)| {
            !used[k] && near(n, g) && (tod(n) == tod(g) || tod(n).is_none() || tod(g).is_none())
        });
        let a = n.fitness(&cfg).is_ok();
        let b = m.is_some_and(|k| gpsd[k].fitness(&cfg).is_ok());
        if let Some(k) = m {
            used[k] = true;
        }
        epochs += 1;
        if a == b {
            same += 1;
        } else if debug {
            eprintln!(
                "  nmea {:?} gpsd {:?}: {n:?} / {:?}",
                n.fitness(&cfg),
                m.map(|k| gpsd[k].fitness(&cfg)),
                m.map(|k| gpsd[k])
            );
        }
    }
    for (k, g) in gpsd.iter().enumerate().filter(|(k, _)| !used[*k]) {
        epochs += 1;
        if g.fitness(&cfg).is_err() {
            same += 1;
        } else if debug {
            eprintln!("  gpsd only, used: {g:?} (k {k})");
        }
    }
    (epochs, same)
}

#[test]
fn every_receiver_log_through_gpsd_is_judged_as_through_nmea() {
    let test = "every_receiver_log_through_gpsd_is_judged_as_through_nmea";
    let Some(dir) = common::shared_dataset("gnss", test) else {
        return;
    };
    let Some(gpsd) = common::broker::tool("gpsd") else {
        if std::env::var_os("CI").is_some() {
            panic!("gpsd is missing: CI must have it (Debian package gpsd)");
        }
        common::skipped(test, "gpsd not installed (Debian package gpsd)");
        return;
    };
    let logs = logs(&dir);
    let debug = std::env::var("PDR_GNSS_DEBUG").ok();
    let rows: Vec<(String, usize, usize, usize)> = std::thread::scope(|sc| {
        let handles: Vec<_> = logs
            .chunks(logs.len().div_ceil(4))
            .map(|chunk| {
                let (gpsd, debug) = (&gpsd, &debug);
                sc.spawn(move || {
                    chunk
                        .iter()
                        .map(|(name, log, _)| {
                            let bytes = std::fs::read(log).unwrap();
                            let nmea = parse_all(&log_lines(&bytes));
                            let via = through_gpsd(gpsd, &bytes);
                            let d = debug.as_ref().is_some_and(|d| name.starts_with(d));
                            let (e, s) = same_judgement(&nmea, &via, d);
                            (name.clone(), via.len(), e, s)
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap())
            .collect()
    });
    let mut t = String::from("log                              gpsd fixes  epochs  same\n");
    let (mut e, mut s) = (0, 0);
    for (n, g, ep, sm) in &rows {
        t += &format!("{n:32} {g:10} {ep:7} {sm:5}\n");
        e += ep;
        s += sm;
    }
    let share = s as f64 / e.max(1) as f64;
    eprintln!(
        "gpsd:// and nmea: judge {:.1} % of {e} epochs the same\n{t}",
        share * 100.0
    );
    assert!(share >= 0.95, "{:.1} % the same\n{t}", share * 100.0);
}
