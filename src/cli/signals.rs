//! Signals: SIGINT, SIGTERM and SIGHUP set [`STOP`]; every loop that runs for long
//! checks it and ends cleanly (a recording flushed, the terminal restored, an export
//! never left half-written). The process then exits 128 + the signal (130, 143, 129).
//!
//! A headless `pdr live` (under `nohup`, a service manager, or a terminal that closed)
//! ignores SIGHUP and keeps recording. A command that does not stop by itself within
//! [`GRACE`] of the signal is ended by a watchdog, after removing its temporary files
//! and restoring the terminal; a second signal ends it at once the same way.

use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};
use std::time::Duration;

use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM, SIGUSR1, SIGUSR2};

/// Set by a signal: stop what you are doing.
pub(crate) static STOP: AtomicBool = AtomicBool::new(false);
/// The signal that set [`STOP`] (0: none).
static SIGNAL: AtomicI32 = AtomicI32::new(0);
/// A headless live session keeps running on SIGHUP.
static KEEP_ON_HUP: AtomicBool = AtomicBool::new(false);
/// The command checks [`STOP`] itself (a live session, a paced replay, the feeder, the
/// screen): it gets [`GRACE`] to flush and close. Batch commands get [`BATCH_GRACE`]:
/// their outputs are written whole or not at all, so ending them loses nothing.
static GRACEFUL: AtomicBool = AtomicBool::new(false);
/// The screen is open (the watchdog restores the terminal).
pub(crate) static SCREEN_OPEN: AtomicBool = AtomicBool::new(false);

/// How long a command that stops by itself has to do so after a signal.
pub(crate) const GRACE: Duration = Duration::from_millis(1500);
/// How long a batch command runs on after a signal.
pub(crate) const BATCH_GRACE: Duration = Duration::from_millis(300);

/// This command watches [`STOP`] and stops by itself (see [`GRACEFUL`]).
pub(crate) fn stops_by_itself() {
    GRACEFUL.store(true, Ordering::Relaxed);
}

/// The walker's alarm keys without a screen, counted until the session takes them:
/// "I am fine", mayday (SIGUSR1), cancel (SIGUSR2).
static ALARM_KEYS: [AtomicI32; 5] = [
    AtomicI32::new(0),
    AtomicI32::new(0),
    AtomicI32::new(0),
    AtomicI32::new(0),
    AtomicI32::new(0),
];

fn alarm_key(k: pdr::live::AlarmKey) {
    let i = match k {
        pdr::live::AlarmKey::Fine => 0,
        pdr::live::AlarmKey::Mayday => 1,
        pdr::live::AlarmKey::Cancel => 2,
        pdr::live::AlarmKey::Answer => 3,
        pdr::live::AlarmKey::AckOrders => 4,
    };
    ALARM_KEYS[i].fetch_add(1, Ordering::SeqCst);
}

/// The alarm keys that came since the last call (in the order fine, mayday, cancel).
pub(crate) fn take_alarm_keys() -> Vec<pdr::live::AlarmKey> {
    use pdr::live::AlarmKey;
    let mut v = Vec::new();
    for (i, k) in [
        AlarmKey::Fine,
        AlarmKey::Mayday,
        AlarmKey::Cancel,
        AlarmKey::Answer,
        AlarmKey::AckOrders,
    ]
    .into_iter()
    .enumerate()
    {
        if ALARM_KEYS[i].swap(0, Ordering::SeqCst) > 0 {
            v.push(k);
        }
    }
    v
}

/// Check-ins asked for on standard input (the points' names), not yet taken.
static CHECK_IN_NAMES: std::sync::Mutex<Vec<String>> = std::sync::Mutex::new(Vec::new());

fn check_in_name(name: &str) {
    if let Ok(mut g) = CHECK_IN_NAMES.lock()
        && g.len() < 100
    {
        g.push(name.chars().take(80).collect());
    }
}

/// The check-ins asked for on standard input since the last call.
pub(crate) fn take_check_in_names() -> Vec<String> {
    CHECK_IN_NAMES
        .lock()
        .map(|mut g| std::mem::take(&mut *g))
        .unwrap_or_default()
}

/// Without a screen, the walker's keys are lines on standard input: `fine`, `mayday`,
/// `cancel` (the alarm), `par` (answer the post's roll call), `ack` (acknowledge its
/// orders), `checkin NAME` (at the known point NAME) (read on a thread of its own; an input that ends, such as
/// /dev/null, ends the thread and nothing else).
pub(crate) fn read_alarm_keys_from_stdin() {
    let _ = std::thread::Builder::new()
        .name("pdr-stdin".into())
        .spawn(|| {
            use std::io::BufRead;
            for line in std::io::stdin().lock().lines() {
                let Ok(line) = line else { return };
                let said = line.trim();
                if let Some(name) = said
                    .strip_prefix("checkin ")
                    .or_else(|| said.strip_prefix("check-in "))
                {
                    check_in_name(name.trim());
                    continue;
                }
                match said.to_ascii_lowercase().as_str() {
                    "fine" | "ok" => alarm_key(pdr::live::AlarmKey::Fine),
                    "mayday" => alarm_key(pdr::live::AlarmKey::Mayday),
                    "cancel" => alarm_key(pdr::live::AlarmKey::Cancel),
                    "par" | "answer" => alarm_key(pdr::live::AlarmKey::Answer),
                    "ack" => alarm_key(pdr::live::AlarmKey::AckOrders),
                    "" => {}
                    other => tracing::warn!(
                        "standard input: {:?} is not fine, mayday, cancel, par, ack or checkin NAME",
                        pdr::files::printable(other)
                    ),
                }
            }
        });
}

/// Installs the handler thread.
pub(crate) fn install() {
    let mut signals =
        match signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP, SIGUSR1, SIGUSR2]) {
            Ok(s) => s,
            Err(e) => {
                eprintln!("pdr: cannot install the signal handler: {e}");
                return;
            }
        };
    let spawned = std::thread::Builder::new()
        .name("pdr-signals".into())
        .spawn(move || {
            for sig in signals.forever() {
                if sig == SIGUSR1 || sig == SIGUSR2 {
                    alarm_key(if sig == SIGUSR1 {
                        pdr::live::AlarmKey::Mayday
                    } else {
                        pdr::live::AlarmKey::Cancel
                    });
                    continue;
                }
                if sig == SIGHUP && KEEP_ON_HUP.load(Ordering::Relaxed) {
                    tracing::warn!("hangup: the terminal is gone; recording on, headless");
                    continue;
                }
                tracing::info!("signal {sig}: stopping");
                if STOP.swap(true, Ordering::SeqCst) {
                    // The second signal: now.
                    end_now(sig);
                }
                SIGNAL.store(sig, Ordering::SeqCst);
                std::thread::spawn(move || {
                    let grace = if GRACEFUL.load(Ordering::Relaxed) {
                        GRACE
                    } else {
                        BATCH_GRACE
                    };
                    std::thread::sleep(grace);
                    tracing::info!("still running {grace:?} after signal {sig}: ending now");
                    end_now(sig);
                });
            }
        });
    if let Err(e) = spawned {
        eprintln!("pdr: cannot start the signal handler: {e}");
    }
}

fn end_now(sig: i32) -> ! {
    if SCREEN_OPEN.load(Ordering::SeqCst) {
        let _ = ratatui::try_restore();
    }
    pdr::files::remove_temporaries();
    std::process::exit(128 + sig)
}

/// From now on SIGHUP does not stop the process (a headless live session).
pub(crate) fn keep_running_on_hangup() {
    KEEP_ON_HUP.store(true, Ordering::Relaxed);
}

/// The exit status a signal asks for, if one came.
pub(crate) fn exit_code() -> Option<u8> {
    match SIGNAL.load(Ordering::SeqCst) {
        0 => None,
        s => u8::try_from(128 + s).ok(),
    }
}

/// Whether a signal asked to stop.
pub(crate) fn stopping() -> bool {
    STOP.load(Ordering::Relaxed)
}

/// Sleeps until `due_s` seconds after `start` (in short naps, so a signal is seen within
/// 50 ms); an error if a signal asked to stop.
pub(crate) fn wait_until(start: std::time::Instant, due_s: f64) -> anyhow::Result<()> {
    loop {
        check()?;
        let left = due_s - start.elapsed().as_secs_f64();
        if left.is_nan() || left <= 0.0 {
            return Ok(());
        }
        std::thread::sleep(Duration::from_secs_f64(left.min(0.05)));
    }
}

/// An error if a signal asked to stop (for loops that do not sleep).
pub(crate) fn check() -> anyhow::Result<()> {
    if stopping() {
        anyhow::bail!("stopped by a signal");
    }
    Ok(())
}
