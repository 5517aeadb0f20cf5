//! Crash-safe session recording: every sample that arrives goes to a recording in the
//! project's format, flushed to the file at least twice a second, so a crash or a
//! kill -9 loses at most the last half second.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use super::recording::{RecordingHeader, RecordingWriter};
use crate::nav::ImuSample;

pub const FLUSH_EVERY: Duration = Duration::from_millis(500);

pub struct SessionRecorder {
    path: PathBuf,
    w: RecordingWriter<BufWriter<LineCounter>>,
    last_flush: Instant,
    /// Lines of the header (not rows).
    header_lines: u64,
}

/// The file, counting the lines it has accepted (so a full disk is told with the rows
/// really in the file, not those handed to the buffer).
struct LineCounter {
    file: File,
    lines: u64,
}

impl std::io::Write for LineCounter {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.file.write(buf)?;
        self.lines += buf[..n].iter().filter(|b| **b == b'\n').count() as u64;
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.file.flush()
    }
}

/// The user's data directory for recordings: `$XDG_DATA_HOME/pdr`, else
/// `~/.local/share/pdr`, else `./pdr-data`.
pub fn default_data_dir() -> PathBuf {
    if let Some(x) = std::env::var_os("XDG_DATA_HOME").filter(|v| !v.is_empty()) {
        return PathBuf::from(x).join("pdr");
    }
    if let Some(h) = std::env::var_os("HOME").filter(|v| !v.is_empty()) {
        return PathBuf::from(h).join(".local/share/pdr");
    }
    PathBuf::from("pdr-data")
}

/// A session's recording file, created (so its name is taken and the directory known
/// to be writable) before its header is known: the header carries the sample rate
/// measured from the stream's first timestamps.
pub struct ReservedRecording {
    path: PathBuf,
    file: File,
}

impl ReservedRecording {
    /// Creates `dir/name`, never overwriting: if the name is taken (another session
    /// started in the same second), `-1`, `-2`, ... is added, atomically (`O_EXCL`).
    pub fn create(dir: &Path, name: &str) -> std::io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        let stem = Path::new(name).file_stem().map_or_else(
            || "session".to_string(),
            |s| s.to_string_lossy().into_owned(),
        );
        for k in 0..10_000 {
            let path = if k == 0 {
                dir.join(name)
            } else {
                dir.join(format!("{stem}-{k}.csv"))
            };
            match File::options().write(true).create_new(true).open(&path) {
                Ok(file) => return Ok(Self { path, file }),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
                Err(e) => return Err(e),
            }
        }
        Err(std::io::Error::new(
            std::io::ErrorKind::AlreadyExists,
            format!("{}: 10000 sessions named {stem}", dir.display()),
        ))
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes the header: the recording starts.
    pub fn start(self, header: RecordingHeader) -> std::io::Result<SessionRecorder> {
        let out = LineCounter {
            file: self.file,
            lines: 0,
        };
        let mut w = RecordingWriter::new(BufWriter::with_capacity(64 * 1024, out), header)?;
        w.flush()?;
        let header_lines = w.get_ref().get_ref().lines;
        Ok(SessionRecorder {
            path: self.path,
            w,
            last_flush: Instant::now(),
            header_lines,
        })
    }
}

impl SessionRecorder {
    /// Creates `dir/name` (never overwriting: a suffix is added if it exists).
    pub fn create(dir: &Path, name: &str, header: RecordingHeader) -> std::io::Result<Self> {
        ReservedRecording::create(dir, name)?.start(header)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn rows(&self) -> u64 {
        self.w.rows()
    }

    pub fn header(&self) -> &RecordingHeader {
        self.w.header()
    }

    pub fn write(&mut self, s: &ImuSample) -> std::io::Result<()> {
        self.w.write(s)
    }

    /// Flushes when the last flush is `FLUSH_EVERY` old.
    pub fn maybe_flush(&mut self, now: Instant) -> std::io::Result<()> {
        if now.duration_since(self.last_flush) >= FLUSH_EVERY {
            self.flush()?;
            self.last_flush = now;
        }
        Ok(())
    }

    pub fn flush(&mut self) -> std::io::Result<()> {
        self.w.flush()
    }

    /// Rows the file has accepted (whole lines; a row cut by a full disk is not
    /// counted, and a reader drops it as a cut last line).
    pub fn durable_rows(&self) -> u64 {
        self.w
            .get_ref()
            .get_ref()
            .lines
            .saturating_sub(self.header_lines)
    }
}

impl Drop for SessionRecorder {
    fn drop(&mut self) {
        let _ = self.w.flush();
    }
}

/// A UTC timestamp `YYYYMMDD-HHMMSS` and ISO 8601 `YYYY-MM-DDTHH:MM:SSZ` for file names
/// and headers (days from the civil calendar algorithm, no time crate needed).
pub fn utc_stamps(t: std::time::SystemTime) -> (String, String) {
    let secs = t
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs()) as i64;
    let days = secs.div_euclid(86_400);
    let sod = secs.rem_euclid(86_400);
    let (h, mi, s) = (sod / 3600, (sod / 60) % 60, sod % 60);
    // Howard Hinnant's days_from_civil inverse.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    (
        format!("{y:04}{m:02}{d:02}-{h:02}{mi:02}{s:02}"),
        format!("{y:04}-{m:02}-{d:02}T{h:02}:{mi:02}:{s:02}Z"),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_stamp_known_date() {
        let t = std::time::UNIX_EPOCH + Duration::from_secs(1_797_249_600); // 2026-12-14 12:00:00
        assert_eq!(utc_stamps(t).1, "2026-12-14T12:00:00Z");
        assert_eq!(utc_stamps(t).0, "20261214-120000");
    }

    #[test]
    fn never_overwrites() {
        let d = std::env::temp_dir().join(format!("pdr-recorder-{}", std::process::id()));
        let h = RecordingHeader::new(100.0, "test", "test");
        let a = SessionRecorder::create(&d, "s.csv", h.clone()).unwrap();
        let b = SessionRecorder::create(&d, "s.csv", h).unwrap();
        assert_ne!(a.path(), b.path());
        std::fs::remove_dir_all(&d).unwrap();
    }
}
