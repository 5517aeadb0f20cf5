//! The serial side: decoder throughput (MB/s) for both protocols, and the CPU share of
//! a headless live session fed at 400 Hz through a pseudo-terminal (the session
//! thread's own CPU time over wall time, from /proc). Run with `cargo bench --bench live`.

use std::io::Write;
use std::path::Path;
use std::time::{Duration, Instant};

use pdr::imu::csvline::{CsvDecoder, CsvFormat, encode_line};
use pdr::imu::memsense::{MemsenseConfig, MemsenseDecoder, encode};
use pdr::live::{LiveConfig, LiveSession, Protocol, SessionSetup, serial_opener};
use pdr::nav::{ImuSample, NavConfig};
use pdr::sim::Scenario;
use serialport::{SerialPort, TTYPort};

const WALK: &str = r#"
rate_hz = 400
loops = 20
speed_mps = 1.3
start_still_s = 3
loop_still_s = 2
[path]
shape = "rectangle"
width_m = 8
height_m = 5
[sensor]
profile = "nimu"
"#;

fn walk() -> Vec<ImuSample> {
    Scenario::parse(WALK, Path::new("bench.toml"))
        .expect("scenario")
        .simulate(None)
        .samples
}

/// CPU seconds (user + system) of the thread named `name` in this process.
fn thread_cpu_s(name: &str) -> Option<f64> {
    let tick = 100.0; // USER_HZ on Linux
    for e in std::fs::read_dir("/proc/self/task").ok()?.flatten() {
        let comm = std::fs::read_to_string(e.path().join("comm")).ok()?;
        if comm.trim() == name {
            let stat = std::fs::read_to_string(e.path().join("stat")).ok()?;
            let rest = stat.rsplit_once(')')?.1;
            let f: Vec<&str> = rest.split_whitespace().collect();
            let (u, s): (f64, f64) = (f.get(11)?.parse().ok()?, f.get(12)?.parse().ok()?);
            return Some((u + s) / tick);
        }
    }
    None
}

fn main() {
    let samples = walk();
    // Decoder throughput.
    let cfg = MemsenseConfig {
        gyro_deg_s_per_count: 1200.0 / 32768.0,
        accel_g_per_count: 10.0 / 32768.0,
        ..MemsenseConfig::default()
    };
    let bytes: Vec<u8> = samples.iter().flat_map(|s| encode(s, &cfg, 0xFF)).collect();
    let t = Instant::now();
    let mut n = 0;
    for _ in 0..5 {
        let mut d = MemsenseDecoder::new(cfg.clone());
        let mut out = Vec::new();
        for c in bytes.chunks(256) {
            d.push(c, &mut out);
        }
        n += out.len();
    }
    let mb = 5.0 * bytes.len() as f64 / 1e6;
    println!(
        "memsense decoder: {:.0} MB/s ({} packets)",
        mb / t.elapsed().as_secs_f64(),
        n
    );
    let fmt = CsvFormat {
        rate_hz: 400.0,
        ..CsvFormat::default()
    };
    let text: String = samples.iter().map(|s| encode_line(s, &fmt)).collect();
    let t = Instant::now();
    let mut d = CsvDecoder::new(fmt);
    let mut out = Vec::new();
    for c in text.as_bytes().chunks(256) {
        d.push(c, &mut out);
    }
    println!(
        "csv decoder: {:.0} MB/s ({} lines)",
        text.len() as f64 / 1e6 / t.elapsed().as_secs_f64(),
        out.len()
    );

    // A headless live session at 400 Hz, recording, for 10 s of wall time.
    let (mut master, slave) = TTYPort::pair().expect("pty");
    master.set_timeout(Duration::from_secs(5)).expect("timeout");
    let port = slave.name().expect("name");
    drop(slave);
    let dir = std::env::temp_dir().join(format!("pdr-bench-live-{}", std::process::id()));
    let live = LiveConfig {
        port,
        protocol: Protocol::Memsense,
        rate_hz: 400.0,
        memsense: cfg.clone(),
        ..LiveConfig::default()
    };
    let session = LiveSession::start(SessionSetup {
        opener: serial_opener(&live),
        live,
        nav: NavConfig::default(),
        record_dir: Some(dir.clone()),
        uplink: None,
        gnss: None,
        alarm: Default::default(),
        points: None,
    })
    .expect("session");
    std::thread::sleep(Duration::from_millis(300));
    let cpu0 = thread_cpu_s("pdr-link").unwrap_or(0.0);
    let start = Instant::now();
    let secs = 10.0;
    let total = (secs * 400.0) as usize;
    let mut k = 0;
    while k < total.min(samples.len()) {
        // 8 packets every 20 ms, as a USB adapter delivers them.
        let end = (k + 8).min(samples.len());
        let chunk: Vec<u8> = samples[k..end]
            .iter()
            .flat_map(|s| encode(s, &cfg, 0xFF))
            .collect();
        master.write_all(&chunk).expect("write");
        k = end;
        let due = Duration::from_secs_f64(k as f64 / 400.0);
        if let Some(w) = due.checked_sub(start.elapsed()) {
            std::thread::sleep(w);
        }
    }
    std::thread::sleep(Duration::from_millis(200));
    let wall = start.elapsed().as_secs_f64();
    let cpu = thread_cpu_s("pdr-link").unwrap_or(f64::NAN) - cpu0;
    let st = session.stop();
    println!(
        "live session at 400 Hz (decode, record, navigate): {:.2} % of one core ({:.3} s CPU in {:.1} s, {} samples, {} steps)",
        100.0 * cpu / wall,
        cpu,
        wall,
        st.link.samples,
        st.snapshot.steps
    );
    let _ = std::fs::remove_dir_all(&dir);
}
