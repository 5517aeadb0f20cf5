//! Import of text recordings described by a manifest entry.

use std::path::{Path, PathBuf};

use thiserror::Error;

use crate::nav::ImuSample;

#[derive(Debug, Error)]
pub enum ImportError {
    #[error("{}: cannot read: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: cannot write: {source}", path.display())]
    Write {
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
    /// The manifest that describes the recording (its error names the file).
    #[error(transparent)]
    Manifest(#[from] crate::error::FileError),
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
