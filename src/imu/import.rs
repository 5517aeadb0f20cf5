//! Import of text recordings described by a manifest entry.

use std::path::{Path, PathBuf};

use thiserror::Error;

use super::manifest::RecordingSpec;
use crate::nav::ImuSample;

#[derive(Debug, Error)]
pub enum ImportError {
    #[error("{path}: cannot read: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}:{line}: {message}")]
    Row {
        path: PathBuf,
        line: usize,
        message: String,
    },
    #[error("{path}: {message}")]
    File { path: PathBuf, message: String },
}

#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct ImportStats {
    /// Sample rows read.
    pub rows: usize,
    /// Rows with fewer fields than required (a cut write): skipped.
    pub truncated: usize,
    /// Empty lines skipped.
    pub blank: usize,
    /// Rows whose time repeats the row before (kept: host clocks batch rows).
    pub frozen: usize,
    /// Rows whose time goes back: dropped.
    pub backwards: usize,
    /// Steps forward of more than 10 sample intervals (the pipeline bridges them).
    pub jumps: usize,
    /// Time of the last row kept, from the first, s.
    pub duration_s: f64,
}

/// A time step longer than this is a broken clock, not a gap: the file is refused.
pub const MAX_JUMP_S: f64 = 3600.0;
/// More than this share of backward rows: the timestamps are refused.
pub const MAX_BACKWARDS_SHARE: f64 = 0.05;
/// More than this share of frozen rows: the clock is refused as stopped.
pub const MAX_FROZEN_SHARE: f64 = 0.5;
/// A rate that disagrees with the timestamps by more than this share is an error.
pub const RATE_TOLERANCE: f64 = 0.10;

/// The rate a stream's timestamps show: the mean of its intervals, steps of more than
/// 10 nominal intervals (gaps) left out. Host-stamped clocks batch rows (repeated times
/// beside double intervals), which fools a median; the mean is not fooled. Recordings
/// (through [`Timeline`]) and live sessions (their first samples) measure it this way.
#[derive(Debug, Default, Clone, Copy)]
pub struct IntervalRate {
    sum_dt: f64,
    n: u64,
}

impl IntervalRate {
    /// One interval (`dt >= 0`); true if it was a gap, left out.
    pub fn add(&mut self, dt: f64, nominal_hz: f64) -> bool {
        if dt > 10.0 / nominal_hz {
            return true;
        }
        self.sum_dt += dt;
        self.n += 1;
        false
    }

    /// The rate, once at least `min_intervals` intervals (not all zero) were added.
    pub fn rate_hz(&self, min_intervals: u64) -> Option<f64> {
        (self.n >= min_intervals && self.sum_dt > 0.0).then(|| self.n as f64 / self.sum_dt)
    }
}

/// Checks a recording's timeline as its rows arrive. A row whose time repeats the one
/// before (host-stamped clocks batch rows) is kept and counted; a row whose time goes
/// back is dropped and counted; a step of more than 10 intervals is counted (the
/// pipeline bridges it as a gap); a step past [`MAX_JUMP_S`] or a time that is not
/// finite is an error naming the line. At the end, too many backward or frozen rows,
/// or a stated rate the timestamps disagree with (their mean interval, gaps left out),
/// is an error naming both.
#[derive(Debug, Default)]
pub struct Timeline {
    last: Option<f64>,
    /// The intervals that are not jumps.
    rate: IntervalRate,
    first_bad_line: Option<usize>,
}

impl Timeline {
    /// Whether to keep a row at time `t` (relative to the first).
    pub fn accept(
        &mut self,
        t: f64,
        line: usize,
        rate_hz: f64,
        stats: &mut ImportStats,
        path: &Path,
    ) -> Result<bool, ImportError> {
        if !t.is_finite() {
            return Err(ImportError::Row {
                path: path.to_path_buf(),
                line,
                message: format!("the time is {t}, not a finite number"),
            });
        }
        let Some(last) = self.last else {
            self.last = Some(t);
            return Ok(true);
        };
        let dt = t - last;
        if dt < 0.0 {
            stats.backwards += 1;
            self.first_bad_line.get_or_insert(line);
            return Ok(false);
        }
        if dt == 0.0 {
            stats.frozen += 1;
        }
        if dt > MAX_JUMP_S {
            return Err(ImportError::Row {
                path: path.to_path_buf(),
                line,
                message: format!(
                    "the time jumps {} s ahead (from {last} s to {} s): the clock is broken",
                    crate::nav::validate::num(dt),
                    crate::nav::validate::num(t)
                ),
            });
        }
        if self.rate.add(dt, rate_hz) {
            stats.jumps += 1;
        }
        self.last = Some(t);
        Ok(true)
    }

    /// The whole file read: too many backward or frozen rows, or a rate the timestamps
    /// disagree with, is an error.
    pub fn finish(
        self,
        rate_hz: f64,
        stats: &ImportStats,
        path: &Path,
        rate_from: &str,
    ) -> Result<(), ImportError> {
        let all = (stats.rows + stats.backwards) as f64;
        if stats.backwards > 0 && stats.backwards as f64 > MAX_BACKWARDS_SHARE * all {
            return Err(ImportError::File {
                path: path.to_path_buf(),
                message: format!(
                    "the timestamps go back in {} of {} rows (the first at line {}): the clock is broken",
                    stats.backwards,
                    all,
                    self.first_bad_line.unwrap_or(0)
                ),
            });
        }
        if stats.frozen as f64 > MAX_FROZEN_SHARE * all {
            return Err(ImportError::File {
                path: path.to_path_buf(),
                message: format!(
                    "the time repeats in {} of {} rows: the clock is stopped",
                    stats.frozen, all
                ),
            });
        }
        if let Some(measured) = self.rate.rate_hz(10)
            && (measured - rate_hz).abs() > RATE_TOLERANCE * rate_hz
        {
            return Err(ImportError::File {
                path: path.to_path_buf(),
                message: format!(
                    "the timestamps say {measured:.1} Hz but {rate_from} says {rate_hz} Hz (more than {:.0} % apart): correct the rate, or the time column's unit",
                    100.0 * RATE_TOLERANCE
                ),
            });
        }
        Ok(())
    }
}

#[derive(Debug, Clone)]
pub struct Recording {
    pub path: PathBuf,
    /// Samples with time relative to the first row (the recording's own clock minus its
    /// first value, or k / rate_hz without a time column).
    pub samples: Vec<ImuSample>,
    pub stats: ImportStats,
}

impl Recording {
    pub fn duration_s(&self) -> f64 {
        match (self.samples.first(), self.samples.last()) {
            (Some(a), Some(b)) => b.t_s - a.t_s,
            _ => 0.0,
        }
    }
}

/// Reads the recording of `spec`, its `file` resolved against `base_dir` (all of it,
/// into memory: [`super::stream::open_recording`] streams it instead).
pub fn load_recording(spec: &RecordingSpec, base_dir: &Path) -> Result<Recording, ImportError> {
    super::stream::collect(super::stream::open_recording(spec, base_dir)?)
}

/// Parses recording text (exposed for tests and in-memory sources).
pub fn parse_recording(
    spec: &RecordingSpec,
    text: &str,
    path: &Path,
) -> Result<Recording, ImportError> {
    super::stream::collect(super::stream::SampleReader::new(
        spec,
        text.as_bytes(),
        path,
    )?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::imu::manifest::Manifest;
    use crate::nav::STANDARD_GRAVITY;

    fn spec(extra: &str) -> RecordingSpec {
        let text = format!(
            r#"
[[recording]]
name = "t"
file = "t.csv"
rate_hz = 100.0
delimiter = ","
skip_lines = 1
min_fields = 7
{extra}
gyro = {{ columns = [1, 2, 3], unit = "deg/s" }}
accel = {{ columns = [4, 5, 6], unit = "g" }}
"#
        );
        Manifest::parse(&text, Path::new("m.toml"))
            .unwrap()
            .recordings
            .remove(0)
    }

    #[test]
    fn units_header_and_truncation() {
        let s = spec(r#"time = { column = 0, unit = "ms" }"#);
        let text = "t,gx,gy,gz,ax,ay,az\n1000,180,0,0,0,0,1\n1010,0,0,0,0,0,1\n\n1020,0,0";
        let r = parse_recording(&s, text, Path::new("t.csv")).unwrap();
        assert_eq!(r.samples.len(), 2);
        assert_eq!(r.stats.truncated, 1);
        assert_eq!(r.stats.blank, 1);
        assert!((r.samples[0].gyro_rps.x - std::f64::consts::PI).abs() < 1e-12);
        assert!((r.samples[1].t_s - 0.01).abs() < 1e-12);
        assert!((r.samples[0].accel_mps2.z - STANDARD_GRAVITY).abs() < 1e-12);
    }

    #[test]
    fn bad_number_names_file_and_line() {
        let s = spec("");
        let text = "h\n0,1,2,3,4,5,6\n0,1,x2,3,4,5,6\n0,1,2,3,4,5,6\n";
        let e = parse_recording(&s, text, Path::new("walk.csv"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("walk.csv:3"), "{e}");
        assert!(e.contains("gyro y"), "{e}");
    }

    #[test]
    fn cut_last_line_is_truncation() {
        let s = spec("");
        let text = "h\n0,1,2,3,4,5,6\n0,1,2,3,4,5,-";
        let r = parse_recording(&s, text, Path::new("walk.csv")).unwrap();
        assert_eq!(r.samples.len(), 1);
        assert_eq!(r.stats.truncated, 1);
    }

    #[test]
    fn no_time_column_uses_rate() {
        let s = spec("");
        let text = "h\n0,0,0,0,0,0,1\n0,0,0,0,0,0,1\n0,0,0,0,0,0,1\n";
        let r = parse_recording(&s, text, Path::new("w.csv")).unwrap();
        assert!((r.samples[2].t_s - 0.02).abs() < 1e-12);
    }

    #[test]
    fn unknown_unit_is_an_error() {
        let text = r#"
[[recording]]
name = "t"
file = "t.csv"
rate_hz = 100.0
gyro = { columns = [1, 2, 3], unit = "rpm" }
accel = { columns = [4, 5, 6], unit = "g" }
"#;
        let e = Manifest::parse(text, Path::new("m.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("m.toml") && e.contains("rpm"), "{e}");
    }
}
