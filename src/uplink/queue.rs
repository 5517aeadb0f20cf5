//! The uplink's store-and-forward queue on disk: every message is appended to
//! `queue.jsonl` before it is sent, and `queue.acked` counts the lines the broker has
//! acknowledged. A restarted pdr sends what is left, in order. Bounded: past
//! `queue_max` unacknowledged messages the oldest are dropped (and counted). One
//! process at a time: the `lock` file is held with an advisory lock (`flock`), which
//! the kernel lets go when its process ends, however it ends.
//!
//! A disk that refuses a write (full, read-only, gone) never costs a message: the
//! queue goes on in memory, says why ([`DiskQueue::disk_error`]) and counts what it
//! holds only there; only what is still in memory when the process ends is lost, and
//! the uplink says so.

use std::collections::VecDeque;
use std::fs::{File, OpenOptions};
use std::io::{BufReader, Write};
use std::path::{Path, PathBuf};

use super::MAX_MESSAGE_BYTES;
use crate::imu::lines::{Line, LineReader};

/// After this many delivered lines, with nothing waiting, the log starts afresh.
const COMPACT_AFTER_LINES: u64 = 10_000;

#[derive(Debug, thiserror::Error)]
pub enum QueueError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(
        "{path}: the uplink queue is in use by another pdr{holder} (one session per walker on a machine)"
    )]
    Busy { path: PathBuf, holder: String },
}

pub struct DiskQueue {
    log_path: PathBuf,
    acked_path: PathBuf,
    /// The log, while the disk takes writes.
    log: Option<File>,
    /// The held lock (released when the queue is dropped).
    _lock: Option<File>,
    /// Messages not yet acknowledged, oldest first.
    pending: VecDeque<String>,
    /// Lines of the log before the first pending one.
    done_lines: u64,
    /// `done_lines` as last written to `queue.acked`.
    saved_done: u64,
    dropped: u64,
    oversized: u64,
    /// Messages queued after the disk refused a write: held in memory only.
    memory_only: u64,
    disk_error: Option<String>,
    /// Something found on opening that the user should know (said once).
    warning: Option<String>,
    max: u64,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> QueueError + '_ {
    move |source| QueueError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// What an earlier session left: the messages after the acknowledged ones, and how
/// many lines were too long to send.
struct Left {
    pending: VecDeque<String>,
    lines: u64,
    oversized: u64,
}

fn read_left(log_path: &Path, acked: u64) -> Result<Left, QueueError> {
    let mut left = Left {
        pending: VecDeque::new(),
        lines: 0,
        oversized: 0,
    };
    let Ok(f) = File::open(log_path) else {
        return Ok(left);
    };
    let mut r = LineReader::new(BufReader::new(f), log_path);
    while let Some(l) = r.next_record().map_err(|e| QueueError::Io {
        path: log_path.to_path_buf(),
        source: std::io::Error::other(e.to_string()),
    })? {
        left.lines += 1;
        if left.lines <= acked {
            continue;
        }
        if l == Line::TooLong || r.current().len() > MAX_MESSAGE_BYTES {
            left.oversized += 1;
            continue;
        }
        // A line cut by a crash or a full disk is not valid JSON: it is not sent.
        match std::str::from_utf8(r.current()) {
            Ok(s) if s.starts_with('{') && s.ends_with('}') => {
                left.pending.push_back(s.to_string())
            }
            _ => {}
        }
    }
    Ok(left)
}

impl DiskQueue {
    /// Opens (or creates) the queue in `dir`, with what an earlier session left. Only
    /// another process holding the queue is an error: a disk that cannot be written
    /// leaves a queue in memory that says why.
    pub fn open(dir: &Path, max: u64) -> Result<Self, QueueError> {
        let log_path = dir.join("queue.jsonl");
        let acked_path = dir.join("queue.acked");
        let mut q = Self {
            log_path,
            acked_path,
            log: None,
            _lock: None,
            pending: VecDeque::new(),
            done_lines: 0,
            saved_done: 0,
            dropped: 0,
            oversized: 0,
            memory_only: 0,
            disk_error: None,
            warning: None,
            max,
        };
        if let Err(e) = std::fs::create_dir_all(dir) {
            q.disk_error = Some(format!("{}: {e}", dir.display()));
            return Ok(q);
        }
        match take_lock(dir) {
            Ok(f) => q._lock = Some(f),
            Err(e @ QueueError::Busy { .. }) => return Err(e),
            Err(e) => {
                q.disk_error = Some(e.to_string());
                return Ok(q);
            }
        }
        let acked_text = std::fs::read_to_string(&q.acked_path).ok();
        let acked: u64 = acked_text
            .as_deref()
            .and_then(|s| s.trim().parse().ok())
            .unwrap_or(0);
        let mut left = read_left(&q.log_path, acked)?;
        if acked > left.lines {
            // More acknowledged than the log holds: the count is wrong, not the log.
            // Everything is sent again (receivers drop what they have already).
            q.warning = Some(format!(
                "{} said {acked} delivered but the log holds {} lines: all are sent again",
                q.acked_path.display(),
                left.lines
            ));
            left = read_left(&q.log_path, 0)?;
        }
        q.oversized = left.oversized;
        q.pending = left.pending;
        if left.lines > 0 {
            // The log starts afresh with what waits: the count first (a crash between
            // the two sends again what was delivered, never loses what was not), then
            // the log, clean of delivered and cut lines.
            let rewritten = crate::files::write_atomic(&q.acked_path, |w| writeln!(w, "0"))
                .map_err(io(&q.acked_path))
                .and_then(|()| {
                    crate::files::write_atomic(&q.log_path, |w| {
                        for m in &q.pending {
                            w.write_all(m.as_bytes())?;
                            w.write_all(b"\n")?;
                        }
                        Ok(())
                    })
                    .map_err(io(&q.log_path))
                });
            if let Err(e) = rewritten {
                // The old log and count still stand on disk; this session keeps its
                // queue in memory.
                q.disk_error = Some(e.to_string());
                q.memory_only = q.pending.len() as u64;
                q.enforce_bound();
                return Ok(q);
            }
        }
        match OpenOptions::new()
            .create(true)
            .append(true)
            .open(&q.log_path)
        {
            Ok(f) => q.log = Some(f),
            Err(e) => q.disk_error = Some(format!("{}: {e}", q.log_path.display())),
        }
        q.enforce_bound();
        Ok(q)
    }

    /// Appends a message (one JSON line). Never loses it: a message too large to send
    /// is dropped and counted; one the disk refuses is kept in memory (and the queue
    /// stays in memory from then on).
    pub fn push(&mut self, json: &str) {
        if json.len() > MAX_MESSAGE_BYTES {
            self.oversized += 1;
            return;
        }
        if let Some(log) = self.log.as_mut() {
            let mut line = String::with_capacity(json.len() + 1);
            line.push_str(json);
            line.push('\n');
            if let Err(e) = log.write_all(line.as_bytes()) {
                self.disk_error = Some(format!("{}: {e}", self.log_path.display()));
                // The log's line numbers no longer match the queue: it is left as it
                // is (what it holds is sent again by the next session, and dropped by
                // receivers that have it).
                self.log = None;
            }
        }
        if self.log.is_none() {
            self.memory_only += 1;
        }
        self.pending.push_back(json.to_string());
        self.enforce_bound();
    }

    fn enforce_bound(&mut self) {
        while self.pending.len() as u64 > self.max {
            self.pending.pop_front();
            self.done_lines += 1;
            self.dropped += 1;
        }
    }

    /// Waiting messages.
    pub fn len(&self) -> usize {
        self.pending.len()
    }

    pub fn is_empty(&self) -> bool {
        self.pending.is_empty()
    }

    /// The absolute number (line of the log, from 0) of the oldest waiting message.
    pub fn front_index(&self) -> u64 {
        self.done_lines
    }

    /// The waiting message of absolute number `i`, if it still waits.
    pub fn get(&self, i: u64) -> Option<&str> {
        let k = i.checked_sub(self.done_lines)?;
        self.pending.get(k as usize).map(String::as_str)
    }

    /// The oldest message was acknowledged.
    pub fn pop_front(&mut self) {
        if self.pending.pop_front().is_some() {
            self.done_lines += 1;
        }
    }

    /// Messages dropped because the queue was full.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Messages dropped for being larger than any receiver takes.
    pub fn oversized(&self) -> u64 {
        self.oversized
    }

    /// Why the queue is not (or no longer) on disk, if it is not.
    pub fn disk_error(&self) -> Option<&str> {
        self.disk_error.as_deref()
    }

    /// Waiting messages held in memory only (lost if the process ends before they
    /// are delivered).
    pub fn memory_only(&self) -> u64 {
        self.memory_only.min(self.pending.len() as u64)
    }

    /// What opening found that the user should know, once.
    pub fn take_warning(&mut self) -> Option<String> {
        self.warning.take()
    }

    /// Writes what is acknowledged, syncs the log, and starts it afresh when all of a
    /// long log is delivered. A failure puts the queue in memory (and says why).
    pub fn save(&mut self) {
        let Some(log) = self.log.as_mut() else { return };
        let (log_path, acked_path) = (&self.log_path, &self.acked_path);
        let mut r = log.sync_data().map_err(io(log_path));
        if r.is_ok() && self.pending.is_empty() && self.done_lines >= COMPACT_AFTER_LINES {
            // The log first, then the count: a crash between the two leaves a count
            // past the log's end, which is caught on opening.
            r = log.set_len(0).map_err(io(log_path));
            if r.is_ok() {
                self.done_lines = 0;
            }
        }
        if r.is_ok() && self.done_lines != self.saved_done {
            r = crate::files::write_atomic(acked_path, |w| writeln!(w, "{}", self.done_lines))
                .map_err(io(acked_path));
            if r.is_ok() {
                self.saved_done = self.done_lines;
            }
        }
        if let Err(e) = r {
            self.disk_error = Some(e.to_string());
            self.log = None;
            self.memory_only = self.pending.len() as u64;
        }
    }
}

impl Drop for DiskQueue {
    fn drop(&mut self) {
        self.save();
    }
}

/// The queue's lock: `lock` held with `flock`. The pid written in it only names the
/// holder in the message another process gets.
fn take_lock(dir: &Path) -> Result<File, QueueError> {
    let path = dir.join("lock");
    match crate::files::try_lock_file(&path).map_err(io(&path))? {
        Some(mut f) => {
            // Naming the holder is a courtesy: a full disk does not stop the queue.
            let _ = f.set_len(0);
            let _ = writeln!(f, "{}", std::process::id());
            Ok(f)
        }
        None => {
            let holder = std::fs::read_to_string(&path)
                .ok()
                .and_then(|s| s.trim().parse::<u32>().ok())
                .map_or(String::new(), |pid| format!(" (process {pid})"));
            Err(QueueError::Busy { path, holder })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::BufRead;

    fn read_lines(path: &Path) -> std::io::Result<Vec<String>> {
        BufReader::new(File::open(path)?).lines().collect()
    }

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("pdr-queue-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn what_is_not_acknowledged_survives_a_restart_in_order() {
        let d = dir("restart");
        {
            let mut q = DiskQueue::open(&d, 100).unwrap();
            for k in 0..5 {
                q.push(&format!("{{\"seq\":{k}}}"));
            }
            q.pop_front();
            q.pop_front();
            q.save();
        }
        let q = DiskQueue::open(&d, 100).unwrap();
        assert_eq!(q.len(), 3);
        let i = q.front_index();
        assert_eq!(q.get(i), Some("{\"seq\":2}"));
        assert_eq!(q.get(i + 2), Some("{\"seq\":4}"));
        drop(q);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_full_queue_drops_the_oldest_and_counts_them() {
        let d = dir("full");
        let mut q = DiskQueue::open(&d, 10).unwrap();
        for k in 0..25 {
            q.push(&format!("{{\"seq\":{k}}}"));
        }
        assert_eq!(q.len(), 10);
        assert_eq!(q.dropped(), 15);
        assert_eq!(q.get(q.front_index()), Some("{\"seq\":15}"));
        drop(q);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn one_process_per_queue() {
        let d = dir("lock");
        let q = DiskQueue::open(&d, 10).unwrap();
        let e = DiskQueue::open(&d, 10).err().unwrap().to_string();
        assert!(e.contains("in use by another pdr"), "{e}");
        assert!(
            e.contains(&format!("process {}", std::process::id())),
            "{e}"
        );
        drop(q);
        // A lock file naming a live process that holds no lock (pid 1) is no holder.
        std::fs::write(d.join("lock"), "1\n").unwrap();
        assert!(DiskQueue::open(&d, 10).is_ok());
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_count_past_the_log_sends_everything_again() {
        let d = dir("acked");
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("queue.jsonl"), "{\"seq\":1}\n{\"seq\":2}\n").unwrap();
        std::fs::write(d.join("queue.acked"), "65\n").unwrap();
        let mut q = DiskQueue::open(&d, 10).unwrap();
        assert_eq!(q.len(), 2);
        let w = q.take_warning().unwrap();
        assert!(
            w.contains("said 65 delivered but the log holds 2 lines"),
            "{w}"
        );
        drop(q);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn oversized_lines_are_dropped_and_counted_never_sent() {
        let d = dir("oversized");
        std::fs::create_dir_all(&d).unwrap();
        let big = format!("{{\"x\":\"{}\"}}", "a".repeat(20_000));
        let huge = format!("{{\"x\":\"{}\"}}", "a".repeat(100_000));
        std::fs::write(
            d.join("queue.jsonl"),
            format!("{{\"seq\":1}}\n{big}\n{huge}\n{{\"seq\":2}}\n"),
        )
        .unwrap();
        let mut q = DiskQueue::open(&d, 10).unwrap();
        assert_eq!((q.len(), q.oversized()), (2, 2));
        q.push(&big);
        assert_eq!((q.len(), q.oversized()), (2, 3));
        drop(q);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_disk_that_refuses_writes_keeps_the_queue_in_memory() {
        // /dev/full: every write fails with "no space left on device".
        let d = dir("full-disk");
        std::fs::create_dir_all(&d).unwrap();
        let mut q = DiskQueue::open(&d, 100).unwrap();
        q.log = Some(OpenOptions::new().append(true).open("/dev/full").unwrap());
        for k in 0..5 {
            q.push(&format!("{{\"seq\":{k}}}"));
        }
        assert_eq!(q.len(), 5);
        assert_eq!((q.dropped(), q.memory_only()), (0, 5));
        assert!(
            q.disk_error().unwrap().contains("No space left"),
            "{:?}",
            q.disk_error()
        );
        // Delivered in order from memory.
        assert_eq!(q.get(q.front_index()), Some("{\"seq\":0}"));
        q.pop_front();
        assert_eq!(q.memory_only(), 4);
        drop(q);
        // A queue folder that cannot be made: a queue in memory, not a refusal.
        let q = DiskQueue::open(Path::new("/proc/pdr-no-such/queue"), 10).unwrap();
        assert!(q.disk_error().is_some());
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_cut_last_line_is_not_sent() {
        let d = dir("cut");
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("queue.jsonl"), "{\"seq\":1}\n{\"seq\":2}\n{\"se").unwrap();
        let mut q = DiskQueue::open(&d, 10).unwrap();
        assert_eq!(q.len(), 2);
        q.push("{\"seq\":3}");
        drop(q);
        let lines = read_lines(&d.join("queue.jsonl")).unwrap();
        assert_eq!(lines.last().map(String::as_str), Some("{\"seq\":3}"));
        std::fs::remove_dir_all(&d).unwrap();
    }
}
