//! CPU share of the whole `pdr live` process with the screen at its frame rate and a
//! 400 Hz nIMU feed on a pseudo-terminal (the bar: <= 5 % of one core). Needs tmux
//! for a terminal; run with `cargo bench --bench tui` (after `cargo build --release`).

use std::io::Write;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use pdr::imu::memsense::{MemsenseConfig, encode};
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

fn cpu_s(pid: u32) -> Option<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let f: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
    let u: f64 = f.get(11)?.parse().ok()?;
    let s: f64 = f.get(12)?.parse().ok()?;
    Some((u + s) / 100.0)
}

fn main() {
    if !Command::new("tmux")
        .arg("-V")
        .output()
        .is_ok_and(|o| o.status.success())
    {
        println!("tui benchmark skipped: tmux is not installed");
        return;
    }
    let bin = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/release/pdr");
    if !bin.exists() {
        println!("tui benchmark skipped: build the release binary first (cargo build --release)");
        return;
    }
    let samples = Scenario::parse(WALK, Path::new("bench.toml"))
        .expect("scenario")
        .simulate(None)
        .samples;
    let cfg = MemsenseConfig {
        gyro_deg_s_per_count: 1200.0 / 32768.0,
        accel_g_per_count: 10.0 / 32768.0,
        ..MemsenseConfig::default()
    };
    let dir = std::env::temp_dir().join(format!("pdr-bench-tui-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let conf = dir.join("pdr.toml");
    std::fs::write(
        &conf,
        format!(
            "[live]\nrate_hz = 400.0\ndata_dir = {:?}\n[live.memsense]\ngyro_deg_s_per_count = {}\naccel_g_per_count = {}\n",
            dir.display().to_string(),
            cfg.gyro_deg_s_per_count,
            cfg.accel_g_per_count
        ),
    )
    .expect("config");
    let (mut master, slave) = TTYPort::pair().expect("pty");
    master.set_timeout(Duration::from_secs(5)).expect("timeout");
    let port = slave.name().expect("name");
    drop(slave);
    let sock = format!("pdr-bench-{}", std::process::id());
    let tmux = |args: &[&str]| {
        Command::new("tmux")
            .args(["-L", &sock])
            .args(args)
            .output()
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
            .unwrap_or_default()
    };
    let cmd = format!(
        "{} live --port {port} --config {}",
        bin.display(),
        conf.display()
    );
    tmux(&[
        "new-session",
        "-d",
        "-s",
        "b",
        "-x",
        "120",
        "-y",
        "40",
        &cmd,
    ]);
    std::thread::sleep(Duration::from_millis(800));
    let pid: u32 = tmux(&["display", "-p", "-t", "b", "#{pane_pid}"])
        .parse()
        .unwrap_or(0);
    let cpu0 = cpu_s(pid).unwrap_or(f64::NAN);
    let start = Instant::now();
    let total = 400 * 15;
    let mut k = 0;
    while k < total.min(samples.len()) {
        let end = (k + 8).min(samples.len());
        let chunk: Vec<u8> = samples[k..end]
            .iter()
            .flat_map(|s| encode(s, &cfg, 0xFF))
            .collect();
        if master.write_all(&chunk).is_err() {
            break;
        }
        k = end;
        let due = Duration::from_secs_f64(k as f64 / 400.0);
        if let Some(w) = due.checked_sub(start.elapsed()) {
            std::thread::sleep(w);
        }
    }
    let wall = start.elapsed().as_secs_f64();
    let cpu = cpu_s(pid).unwrap_or(f64::NAN) - cpu0;
    let pane = tmux(&["capture-pane", "-p", "-t", "b"]);
    tmux(&["send-keys", "-t", "b", "q"]);
    std::thread::sleep(Duration::from_millis(300));
    tmux(&["send-keys", "-t", "b", "y"]);
    std::thread::sleep(Duration::from_millis(500));
    tmux(&["kill-server"]);
    println!(
        "pdr live with the screen at 15 fps, 400 Hz feed: {:.2} % of one core ({:.2} s CPU in {:.1} s; screen shows steps: {})",
        100.0 * cpu / wall,
        cpu,
        wall,
        pane.contains("STEPS")
    );
    let _ = std::fs::remove_dir_all(&dir);
}
