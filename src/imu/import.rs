//! Import of text recordings described by a manifest entry.

use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use thiserror::Error;

use super::manifest::{AccelUnit, Delimiter, GyroUnit, MagUnit, RecordingSpec};
use crate::nav::{ImuSample, STANDARD_GRAVITY};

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

fn split<'a>(line: &'a str, d: Delimiter, out: &mut Vec<&'a str>) {
    out.clear();
    match d {
        Delimiter::Whitespace => out.extend(line.split_whitespace()),
        Delimiter::Char(c) => out.extend(line.split(c).map(str::trim)),
    }
}

/// Reads the recording of `spec`, its `file` resolved against `base_dir`.
pub fn load_recording(spec: &RecordingSpec, base_dir: &Path) -> Result<Recording, ImportError> {
    let path = if spec.file.is_absolute() {
        spec.file.clone()
    } else {
        base_dir.join(&spec.file)
    };
    let bytes = crate::files::read_regular(&path, crate::imu::recording::MAX_RECORDING_BYTES)
        .map_err(|source| ImportError::Io {
            path: path.clone(),
            source,
        })?;
    let text = String::from_utf8_lossy(&bytes);
    parse_recording(spec, &text, &path)
}

/// Parses recording text (exposed for tests and in-memory sources).
pub fn parse_recording(
    spec: &RecordingSpec,
    text: &str,
    path: &Path,
) -> Result<Recording, ImportError> {
    let delim = spec.delimiter().map_err(|message| ImportError::File {
        path: path.to_path_buf(),
        message,
    })?;
    let need = spec.max_column() + 1;
    let min_fields = spec.min_fields.unwrap_or(need).max(need);
    let gyro_scale = match spec.gyro.unit {
        GyroUnit::RadPerS => 1.0,
        GyroUnit::DegPerS => std::f64::consts::PI / 180.0,
    };
    let accel_scale = match spec.accel.unit {
        AccelUnit::MPerS2 => 1.0,
        AccelUnit::G => STANDARD_GRAVITY,
    };
    let mag_scale = spec.mag.as_ref().map(|m| match m.unit {
        MagUnit::Gauss => 100.0,
        MagUnit::MicroTesla => 1.0,
        MagUnit::NanoTesla => 1e-3,
    });
    let ends_without_newline = !text.ends_with('\n');
    let lines: Vec<&str> = text.lines().collect();
    let n_lines = lines.len();
    let mut stats = ImportStats::default();
    let mut samples = Vec::with_capacity(n_lines.saturating_sub(spec.skip_lines));
    let mut fields = Vec::with_capacity(min_fields + 4);
    let mut t_first: Option<f64> = None;
    for (i, raw) in lines.iter().enumerate().skip(spec.skip_lines) {
        let line_no = i + 1;
        let line = raw.trim_end_matches('\r');
        if line.trim().is_empty() {
            stats.blank += 1;
            continue;
        }
        split(line, delim, &mut fields);
        if fields.len() < min_fields {
            stats.truncated += 1;
            continue;
        }
        let last_line = i + 1 == n_lines && ends_without_newline;
        let num = |c: usize, what: &str| -> Result<f64, ImportError> {
            let f = fields[c];
            match f.parse::<f64>() {
                Ok(v) => Ok(v),
                Err(_) => Err(ImportError::Row {
                    path: path.to_path_buf(),
                    line: line_no,
                    message: format!("column {c} ({what}) is not a number: {f:?}"),
                }),
            }
        };
        let parsed = (|| -> Result<ImuSample, ImportError> {
            let g = Vector3::new(
                num(spec.gyro.columns[0], "gyro x")?,
                num(spec.gyro.columns[1], "gyro y")?,
                num(spec.gyro.columns[2], "gyro z")?,
            ) * gyro_scale;
            let a = Vector3::new(
                num(spec.accel.columns[0], "accel x")?,
                num(spec.accel.columns[1], "accel y")?,
                num(spec.accel.columns[2], "accel z")?,
            ) * accel_scale;
            let t = match &spec.time {
                Some(ts) => num(ts.column, "time")? * ts.unit.to_seconds(),
                None => samples.len() as f64 / spec.rate_hz,
            };
            let mag_ut = match (&spec.mag, mag_scale) {
                (Some(m), Some(k)) => Some(
                    Vector3::new(
                        num(m.columns[0], "mag x")?,
                        num(m.columns[1], "mag y")?,
                        num(m.columns[2], "mag z")?,
                    ) * k,
                ),
                _ => None,
            };
            let temp_c = match spec.temperature {
                Some(c) => Some(num(c, "temperature")?),
                None => None,
            };
            Ok(ImuSample {
                t_s: t,
                gyro_rps: g,
                accel_mps2: a,
                mag_ut,
                temp_c,
            })
        })();
        match parsed {
            Ok(mut s) => {
                if spec.time.is_some() {
                    let t0 = *t_first.get_or_insert(s.t_s);
                    s.t_s -= t0;
                }
                samples.push(s);
                stats.rows += 1;
            }
            // A last line cut mid-number is a truncated write, not a corrupt file.
            Err(_) if last_line => stats.truncated += 1,
            Err(e) => return Err(e),
        }
    }
    if samples.is_empty() {
        return Err(ImportError::File {
            path: path.to_path_buf(),
            message: format!(
                "no sample rows (skip_lines = {}, {} rows too short for {} fields)",
                spec.skip_lines, stats.truncated, min_fields
            ),
        });
    }
    Ok(Recording {
        path: path.to_path_buf(),
        samples,
        stats,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::imu::manifest::Manifest;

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
