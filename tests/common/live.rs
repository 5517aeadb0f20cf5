//! Live sessions in tests: the demo walk as a CSV board sends it, the recording a
//! session left, and the positions its output says.

use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::mpsc::Receiver;
use std::time::{Duration, Instant};

use super::broker::{pdr, repo};

/// The bundled demo walk's samples.
pub fn demo_samples() -> Vec<pdr::nav::ImuSample> {
    let (_, rec) = pdr::imu::recording::parse_pdr_recording(
        &std::fs::read_to_string(repo().join("assets/demo/walk.csv")).unwrap(),
        Path::new("walk.csv"),
    )
    .unwrap();
    rec.samples
}

/// The demo walk's first `n` samples as the lines a CSV board sends.
pub fn demo_lines(n: usize) -> Vec<String> {
    let fmt = pdr::imu::csvline::CsvFormat::default();
    demo_samples()
        .iter()
        .take(n)
        .map(|s| pdr::imu::csvline::encode_line(s, &fmt))
        .collect()
}

/// A pseudo-terminal: its master end and the slave's path (the slave itself closed,
/// for `pdr live --port` to open).
pub fn pty() -> (serialport::TTYPort, String) {
    let (master, slave) = serialport::TTYPort::pair().unwrap();
    let name = serialport::SerialPort::name(&slave).unwrap();
    drop(slave);
    (master, name)
}

/// `x, y, z` after `key (` in the last line of `text` that has it (the live summary's
/// "position (", the replay's "ended at (").
pub fn position_after(text: &str, key: &str) -> [f64; 3] {
    let line = text
        .lines()
        .rev()
        .find(|l| l.contains(key))
        .unwrap_or_else(|| panic!("no {key:?} in\n{text}"));
    let rest = &line[line.find(key).unwrap() + key.len()..];
    let inner = &rest[..rest.find(')').unwrap()];
    let v: Vec<f64> = inner
        .split(',')
        .map(|x| x.trim().parse().unwrap())
        .collect();
    [v[0], v[1], v[2]]
}

/// The one recording a live session left in `dir` (not its fixes or events files).
pub fn recording_in(dir: &Path) -> PathBuf {
    let recs: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            let s = p.to_string_lossy();
            s.ends_with(".csv") && !s.ends_with("-gnss.csv") && !s.ends_with("-events.csv")
        })
        .collect();
    assert_eq!(recs.len(), 1, "{recs:?}");
    recs[0].clone()
}

/// `pdr live --no-tui --protocol csv` (run in `dir`) on the pty `port`, recording into
/// `rec_dir`, for `secs`; the caller adds its options and streams.
pub fn live_on(dir: &Path, port: &str, rec_dir: &Path, secs: u32) -> Command {
    let mut c = pdr(dir);
    c.args(["live", "--no-tui", "--protocol", "csv", "--duration"])
        .arg(secs.to_string())
        .arg("--port")
        .arg(port)
        .arg("--record")
        .arg(rec_dir);
    c
}

/// The lines of a child's output, as they come.
pub fn lines_of(r: impl std::io::Read + Send + 'static) -> Receiver<String> {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for l in std::io::BufReader::new(r).lines().map_while(Result::ok) {
            if tx.send(l).is_err() {
                return;
            }
        }
    });
    rx
}

/// Waits up to `secs` for a line of `rx` containing `what`, keeping every line in
/// `all`.
pub fn wait_for(rx: &Receiver<String>, what: &str, secs: f64, all: &mut String) -> Option<String> {
    let until = Instant::now() + Duration::from_secs_f64(secs);
    while Instant::now() < until {
        if let Ok(l) = rx.recv_timeout(Duration::from_millis(50)) {
            all.push_str(&l);
            all.push('\n');
            if l.contains(what) {
                return Some(l);
            }
        }
    }
    None
}
