//! The uplink's store-and-forward queue on disk: every message is appended to
//! `queue.jsonl` before it is sent, and `queue.acked` counts the lines the broker has
//! acknowledged. A restarted pdr sends what is left, in order. Bounded: past
//! `queue_max` unacknowledged messages the oldest are dropped (and counted). One
//! process at a time: a `lock` file names the pid that holds the queue.

use std::collections::VecDeque;
use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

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
        "{path}: the uplink queue is in use by pdr process {pid} (one session per walker on a machine)"
    )]
    Busy { path: PathBuf, pid: u32 },
}

pub struct DiskQueue {
    dir: PathBuf,
    log_path: PathBuf,
    acked_path: PathBuf,
    log: File,
    /// Messages not yet acknowledged, oldest first.
    pending: VecDeque<String>,
    /// Lines of the log before the first pending one.
    done_lines: u64,
    /// `done_lines` as last written to `queue.acked`.
    saved_done: u64,
    dropped: u64,
    max: u64,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> QueueError + '_ {
    move |source| QueueError::Io {
        path: path.to_path_buf(),
        source,
    }
}

impl DiskQueue {
    /// Opens (or creates) the queue in `dir`, with what an earlier session left.
    pub fn open(dir: &Path, max: u64) -> Result<Self, QueueError> {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        take_lock(dir)?;
        let log_path = dir.join("queue.jsonl");
        let acked_path = dir.join("queue.acked");
        let acked: u64 = std::fs::read_to_string(&acked_path)
            .ok()
            .and_then(|s| s.trim().parse().ok())
            .unwrap_or(0);
        let mut pending = VecDeque::new();
        let mut lines = 0u64;
        if let Ok(f) = File::open(&log_path) {
            for line in BufReader::new(f).split(b'\n') {
                let line = line.map_err(io(&log_path))?;
                lines += 1;
                if lines <= acked {
                    continue;
                }
                // A line cut by a crash is not valid JSON: it is not sent.
                match String::from_utf8(line) {
                    Ok(s) if s.starts_with('{') && s.ends_with('}') => pending.push_back(s),
                    _ => {}
                }
            }
        }
        if lines > 0 {
            // The log starts afresh with what waits: the count first (a crash between
            // the two sends again what was delivered, never loses what was not), then
            // the log, clean of delivered and cut lines.
            crate::files::write_atomic(&acked_path, |w| writeln!(w, "0"))
                .map_err(io(&acked_path))?;
            crate::files::write_atomic(&log_path, |w| {
                for m in &pending {
                    w.write_all(m.as_bytes())?;
                    w.write_all(b"\n")?;
                }
                Ok(())
            })
            .map_err(io(&log_path))?;
        }
        let log = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&log_path)
            .map_err(io(&log_path))?;
        let mut q = Self {
            dir: dir.to_path_buf(),
            log_path,
            acked_path,
            log,
            done_lines: 0,
            saved_done: 0,
            pending,
            dropped: 0,
            max,
        };
        q.enforce_bound();
        Ok(q)
    }

    /// Appends a message (one JSON line).
    pub fn push(&mut self, json: &str) -> Result<(), QueueError> {
        let mut line = String::with_capacity(json.len() + 1);
        line.push_str(json);
        line.push('\n');
        self.log
            .write_all(line.as_bytes())
            .map_err(io(&self.log_path))?;
        self.pending.push_back(json.to_string());
        self.enforce_bound();
        Ok(())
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

    /// Writes what is acknowledged, syncs the log, and starts it afresh when all of a
    /// long log is delivered.
    pub fn save(&mut self) -> Result<(), QueueError> {
        let (log_path, acked_path) = (&self.log_path, &self.acked_path);
        self.log.sync_data().map_err(io(log_path))?;
        if self.pending.is_empty() && self.done_lines >= COMPACT_AFTER_LINES {
            // The log first, then the count: a crash between the two leaves a count
            // past the log's end, which reads as all delivered.
            self.log.set_len(0).map_err(io(log_path))?;
            self.done_lines = 0;
        }
        if self.done_lines != self.saved_done {
            crate::files::write_atomic(acked_path, |w| writeln!(w, "{}", self.done_lines))
                .map_err(io(acked_path))?;
            self.saved_done = self.done_lines;
        }
        Ok(())
    }
}

impl Drop for DiskQueue {
    fn drop(&mut self) {
        let _ = self.save();
        let _ = std::fs::remove_file(self.dir.join("lock"));
    }
}

/// The queue's lock: created exclusively with this pid; a lock whose process is gone
/// is taken over.
fn take_lock(dir: &Path) -> Result<(), QueueError> {
    let path = dir.join("lock");
    for _ in 0..2 {
        match OpenOptions::new().write(true).create_new(true).open(&path) {
            Ok(mut f) => {
                writeln!(f, "{}", std::process::id()).map_err(io(&path))?;
                return Ok(());
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                let pid: Option<u32> = std::fs::read_to_string(&path)
                    .ok()
                    .and_then(|s| s.trim().parse().ok());
                match pid {
                    Some(pid)
                        if pid != std::process::id()
                            && Path::new(&format!("/proc/{pid}")).exists() =>
                    {
                        return Err(QueueError::Busy { path, pid });
                    }
                    _ => {
                        let _ = std::fs::remove_file(&path);
                    }
                }
            }
            Err(e) => return Err(io(&path)(e)),
        }
    }
    Err(QueueError::Io {
        path,
        source: std::io::Error::other("cannot take the lock"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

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
                q.push(&format!("{{\"seq\":{k}}}")).unwrap();
            }
            q.pop_front();
            q.pop_front();
            q.save().unwrap();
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
            q.push(&format!("{{\"seq\":{k}}}")).unwrap();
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
        // A lock naming a live process (pid 1) is refused; this process's own is not
        // a second holder, so fake another.
        drop(q);
        std::fs::write(d.join("lock"), "1\n").unwrap();
        let e = DiskQueue::open(&d, 10).err().unwrap().to_string();
        assert!(e.contains("in use by pdr process 1"), "{e}");
        // A stale lock (no such process) is taken over.
        std::fs::write(d.join("lock"), "4000000000\n").unwrap();
        assert!(DiskQueue::open(&d, 10).is_ok());
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_cut_last_line_is_not_sent() {
        let d = dir("cut");
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("queue.jsonl"), "{\"seq\":1}\n{\"seq\":2}\n{\"se").unwrap();
        let mut q = DiskQueue::open(&d, 10).unwrap();
        assert_eq!(q.len(), 2);
        q.push("{\"seq\":3}").unwrap();
        drop(q);
        let lines = read_lines(&d.join("queue.jsonl")).unwrap();
        assert_eq!(lines.last().map(String::as_str), Some("{\"seq\":3}"));
        std::fs::remove_dir_all(&d).unwrap();
    }
}
