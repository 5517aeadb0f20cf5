//! Helpers shared by the integration tests (each test file uses some of them).
#![allow(dead_code)]

pub mod broker;
pub mod fts;
pub mod gait;
pub mod gnss_chk;
pub mod live;
pub mod ots;
pub mod peak;
pub mod slow_link;

use std::io::Write;
use std::path::PathBuf;

/// Says that a test could not run, where the test runner shows it: the runner
/// captures `eprintln!`, not a direct write to the standard error stream. `.ci/run`
/// counts these lines in its closing line.
pub fn skipped(test: &str, why: &str) {
    let _ = writeln!(std::io::stderr(), "SKIPPED {test}: {why}");
}

/// A file of the shared datasets beside the repository, or None (said as SKIPPED) when
/// it is not there. In CI it must be there.
pub fn shared_dataset(rel: &str, test: &str) -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/datasets")
        .join(rel);
    if p.exists() {
        Some(p)
    } else if std::env::var_os("CI").is_some() {
        panic!(
            "{} is missing: CI must have the shared datasets",
            p.display()
        );
    } else {
        skipped(
            test,
            &format!(
                "{} not found (clone beside ../shared to run the accuracy bars)",
                p.display()
            ),
        );
        None
    }
}

/// A vendor CSV of a boot at rest (`rows` samples at 100 Hz: time in s, gyro in rad/s,
/// accel in m/s^2, one header line) at `dir/FILE`, and the manifest `dir/MANIFEST`
/// that describes it as the recording `name`.
pub fn still_vendor_recording(
    dir: &std::path::Path,
    manifest: &str,
    name: &str,
    file: &str,
    rows: usize,
) {
    std::fs::write(
        dir.join(manifest),
        format!(
            "[[recording]]\nname = \"{name}\"\nfile = \"{file}\"\nrate_hz = 100.0\nskip_lines = 1\n\
             time = {{ column = 0, unit = \"s\" }}\ngyro = {{ columns = [1, 2, 3], unit = \"rad/s\" }}\n\
             accel = {{ columns = [4, 5, 6], unit = \"m/s^2\" }}\n"
        ),
    )
    .unwrap();
    let mut csv = String::from("time,gx,gy,gz,ax,ay,az\n");
    for k in 0..rows {
        csv.push_str(&format!("{:.2},0,0,0,0,0,9.81\n", k as f64 * 0.01));
    }
    std::fs::write(dir.join(file), &csv).unwrap();
}

/// The pdr binary under test, as a command (no arguments yet).
pub fn pdr_bin() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_pdr"))
}

/// Runs `cmd`, which must succeed (else its standard error is shown): its standard
/// output.
pub fn run(cmd: &mut std::process::Command) -> String {
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{:?}: {}",
        cmd,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// A process and its group, stopped however the test ends: asked (TERM), and killed
/// if it has not ended within 3 s.
pub struct ProcessGroup(pub std::process::Child);

impl Drop for ProcessGroup {
    fn drop(&mut self) {
        let g = format!("-{}", self.0.id());
        let _ = std::process::Command::new("kill")
            .args(["-TERM", "--", &g])
            .status();
        let t = std::time::Instant::now();
        while t.elapsed() < std::time::Duration::from_secs(3) {
            if let Ok(Some(_)) = self.0.try_wait() {
                return;
            }
            std::thread::sleep(std::time::Duration::from_millis(100));
        }
        let _ = std::process::Command::new("kill")
            .args(["-KILL", "--", &g])
            .status();
        let _ = self.0.wait();
    }
}
