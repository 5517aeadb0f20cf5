//! End to end: the real binary on a real terminal (tmux), keys sent, the pane read.
//! Needs tmux (`.ci/run` installs it); skipped locally without it, required in CI.

mod common;

use std::path::PathBuf;
use std::process::Command;
use std::time::Duration;

struct Tmux {
    socket: String,
}

impl Tmux {
    fn cmd(&self, args: &[&str]) -> String {
        let out = Command::new("tmux")
            .args(["-L", &self.socket])
            .args(args)
            .output()
            .expect("run tmux");
        String::from_utf8_lossy(&out.stdout).into_owned()
    }

    fn pane(&self) -> String {
        self.cmd(&["capture-pane", "-p", "-t", "pdr"])
    }

    fn keys(&self, keys: &[&str]) {
        let mut a = vec!["send-keys", "-t", "pdr"];
        a.extend_from_slice(keys);
        self.cmd(&a);
    }

    fn wait_for(&self, what: &str, secs: f64) -> String {
        let until = std::time::Instant::now() + Duration::from_secs_f64(secs);
        loop {
            let p = self.pane();
            if p.contains(what) || std::time::Instant::now() > until {
                return p;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

impl Drop for Tmux {
    fn drop(&mut self) {
        let _ = Command::new("tmux")
            .args(["-L", &self.socket, "kill-server"])
            .output();
    }
}

fn tmux_available() -> bool {
    Command::new("tmux")
        .arg("-V")
        .output()
        .is_ok_and(|o| o.status.success())
}

/// A tmux server of this test's own (`name` in its socket), or None when tmux is not
/// installed: said as SKIPPED, and a failure in CI.
fn tmux(test: &str, name: &str) -> Option<Tmux> {
    if !tmux_available() {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI needs tmux (.ci/run installs it)"
        );
        common::skipped(test, "tmux not installed");
        return None;
    }
    Some(Tmux {
        socket: format!("pdr-{name}-{}", std::process::id()),
    })
}

#[test]
fn the_screen_shows_the_walk_and_q_leaves_the_terminal_clean() {
    let Some(t) = tmux("screen in tmux", "test") else {
        return;
    };
    t.cmd(&[
        "new-session",
        "-d",
        "-s",
        "pdr",
        "-x",
        "100",
        "-y",
        "30",
        "bash",
        "--norc",
        "--noprofile",
    ]);
    let bin = env!("CARGO_BIN_EXE_pdr");
    let walk = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/demo/walk.csv");
    // The screen's log goes to the data directory: a temporary one here.
    let data = std::env::temp_dir().join(format!("pdr-tmux-{}", std::process::id()));
    t.keys(&[
        &format!(
            "XDG_DATA_HOME={} {bin} replay {} --speed 5; echo PDR-EXITED",
            data.display(),
            walk.display()
        ),
        "Enter",
    ]);
    let first = t.wait_for("DISTANCE", 10.0);
    assert!(
        first.contains("STEPS") && first.contains("DISTANCE"),
        "{first}"
    );
    assert!(first.contains("REPLAY walk.csv"), "{first}");
    std::thread::sleep(Duration::from_millis(2500));
    let later = t.pane();
    assert_ne!(first, later, "the figures change as the walk plays");
    let clock = |p: &str| p.lines().next().unwrap_or("").to_string();
    assert_ne!(
        clock(&first),
        clock(&later),
        "{}\n{}",
        clock(&first),
        clock(&later)
    );
    // Help, then quit.
    t.keys(&["?"]);
    let help = t.wait_for("reset the origin here", 3.0);
    assert!(help.contains("reset the origin here"), "{help}");
    t.keys(&["Escape"]);
    std::thread::sleep(Duration::from_millis(300));
    t.keys(&["q"]);
    let after = t.wait_for("PDR-EXITED", 5.0);
    assert!(after.contains("PDR-EXITED"), "{after}");
    assert!(!after.contains("STEPS"), "the screen is gone: {after}");
    // The terminal is back in cooked mode.
    t.keys(&[
        "stty -a | tr ' ' '\\n' | grep -qx -- -icanon && echo RAW || echo COOKED",
        "Enter",
    ]);
    let tty = t.wait_for("COOKED", 3.0);
    assert!(tty.contains("COOKED") && !tty.contains("\nRAW"), "{tty}");
    // SIGTERM (a tablet shutting down) also restores the terminal.
    t.keys(&["clear", "Enter"]);
    t.keys(&[
        &format!(
            "bash -c 'XDG_DATA_HOME={} {bin} replay {} & p=$!; sleep 3; kill -TERM $p; wait $p; echo TERM-EXITED $?'",
            data.display(),
            walk.display()
        ),
        "Enter",
    ]);
    let mid = t.wait_for("DISTANCE", 5.0);
    assert!(mid.contains("STEPS"), "{mid}");
    let after = t.wait_for("TERM-EXITED 1", 8.0);
    assert!(
        after.contains("TERM-EXITED 143") && !after.contains("STEPS"),
        "{after}"
    );
    t.keys(&[
        "stty -a | tr ' ' '\\n' | grep -qx -- -icanon && echo RAW2 || echo COOKED2",
        "Enter",
    ]);
    let tty = t.wait_for("COOKED2", 3.0);
    assert!(tty.contains("COOKED2"), "{tty}");
    let log = std::fs::read_to_string(data.join("pdr/pdr.log")).unwrap_or_default();
    assert!(
        log.contains("screen closed"),
        "the log went to its file: {log:?}"
    );
    let _ = std::fs::remove_dir_all(&data);
}

/// A screen whose terminal goes away (the tmux session killed, like an ssh drop or a
/// closed window) ends within 2 s: no invisible process left spinning.
#[test]
fn a_screen_whose_terminal_goes_away_ends() {
    let Some(t) = tmux("terminal gone in tmux", "gone") else {
        return;
    };
    // A copy of the walk under a unique name, to find the process by.
    let data = std::env::temp_dir().join(format!("pdr-gone-{}", std::process::id()));
    std::fs::create_dir_all(&data).unwrap();
    let walk = data.join("gone-walk.csv");
    std::fs::copy(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/demo/walk.csv"),
        &walk,
    )
    .unwrap();
    let bin = env!("CARGO_BIN_EXE_pdr");
    t.cmd(&[
        "new-session",
        "-d",
        "-s",
        "pdr",
        "-x",
        "100",
        "-y",
        "30",
        &format!(
            "XDG_DATA_HOME={} {bin} replay {}",
            data.display(),
            walk.display()
        ),
    ]);
    let on = t.wait_for("DISTANCE", 10.0);
    assert!(on.contains("STEPS"), "{on}");
    let running = || {
        Command::new("pgrep")
            .args(["-f", walk.to_str().unwrap()])
            .output()
            .map(|o| !o.stdout.is_empty())
            .unwrap_or(false)
    };
    assert!(running(), "pdr is running");
    t.cmd(&["kill-session", "-t", "pdr"]);
    let t0 = std::time::Instant::now();
    while running() && t0.elapsed() < Duration::from_secs(4) {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(!running(), "pdr still running after its terminal went away");
    assert!(t0.elapsed() < Duration::from_secs(2), "{:?}", t0.elapsed());
    let _ = std::fs::remove_dir_all(&data);
}

/// `pdr live` on a pseudo-terminal that sends nothing: WAITING FOR DATA, never
/// ALIGNING; after a burst of samples stops, the last sample's age visibly grows.
#[test]
fn a_silent_port_waits_and_a_stopped_feed_ages() {
    use serialport::SerialPort;
    use std::io::Write;
    let Some(t) = tmux("silent port in tmux", "silent") else {
        return;
    };
    let (mut master, slave) = serialport::TTYPort::pair().expect("pty pair");
    master
        .set_timeout(std::time::Duration::from_secs(5))
        .unwrap();
    let port = slave.name().unwrap();
    let data = std::env::temp_dir().join(format!("pdr-silent-{}", std::process::id()));
    let bin = env!("CARGO_BIN_EXE_pdr");
    t.cmd(&[
        "new-session",
        "-d",
        "-s",
        "pdr",
        "-x",
        "120",
        "-y",
        "40",
        &format!(
            "XDG_DATA_HOME={} {bin} live --port {port} --protocol csv --no-record",
            data.display()
        ),
    ]);
    let p = t.wait_for("WAITING FOR DATA", 10.0);
    assert!(
        p.contains("WAITING FOR DATA") && !p.contains("ALIGNING"),
        "{p}"
    );
    std::thread::sleep(Duration::from_millis(1500));
    let p = t.pane();
    assert!(!p.contains("ALIGNING"), "{p}");
    // A second of samples (t in ms, deg/s, g), then silence.
    let mut burst = String::new();
    for k in 0..200 {
        burst.push_str(&format!("{},0.1,0.2,0.1,0.0,0.0,1.0\n", k * 5));
    }
    master.write_all(burst.as_bytes()).unwrap();
    let seen = t.wait_for("s ago", 5.0);
    assert!(seen.contains("s ago"), "{seen}");
    let age = |p: &str| -> f64 {
        p.lines()
            .find_map(|l| {
                let i = l.find("last ")?;
                l[i + 5..].split_whitespace().next()?.parse().ok()
            })
            .unwrap_or(f64::NAN)
    };
    std::thread::sleep(Duration::from_millis(1000));
    let a = age(&t.pane());
    std::thread::sleep(Duration::from_millis(1500));
    let b = age(&t.pane());
    assert!(b > a + 1.0, "the age grows: {a} then {b}");
    drop(slave);
    let _ = std::fs::remove_dir_all(&data);
}
