//! One row of a recording: which fields hold what (resolved once from the manifest
//! entry), the fields split in place on the bytes, and the row's sample parsed from
//! them with `fast-float2`.

use std::path::Path;

use nalgebra::Vector3;

use super::import::ImportError;
use super::manifest::{AccelUnit, Delimiter, GyroUnit, MagUnit, RecordingSpec};
use crate::nav::{ImuSample, STANDARD_GRAVITY};

/// What a row holds, resolved once from the manifest entry.
#[derive(Debug, Clone)]
pub(super) struct RowPlan {
    pub(super) delim: Delimiter,
    pub(super) min_fields: usize,
    pub(super) gyro: [usize; 3],
    pub(super) gyro_scale: f64,
    pub(super) accel: [usize; 3],
    pub(super) accel_scale: f64,
    /// Time column and its scale to seconds.
    pub(super) time: Option<(usize, f64)>,
    pub(super) mag: Option<([usize; 3], f64)>,
    pub(super) temp: Option<usize>,
    pub(super) rate_hz: f64,
}

impl RowPlan {
    pub(super) fn new(spec: &RecordingSpec, path: &Path) -> Result<Self, ImportError> {
        let file_err = |message: String| ImportError::File {
            path: path.to_path_buf(),
            message,
        };
        let delim = spec.delimiter().map_err(file_err)?;
        if !(crate::nav::validate::RATE_RANGE_HZ.contains(&spec.rate_hz)) {
            return Err(file_err(format!(
                "rate_hz {} is outside 1..10000 Hz",
                crate::nav::validate::num(spec.rate_hz)
            )));
        }
        let need = spec.max_column() + 1;
        Ok(Self {
            delim,
            min_fields: spec.min_fields.unwrap_or(need).max(need),
            gyro: spec.gyro.columns,
            gyro_scale: match spec.gyro.unit {
                GyroUnit::RadPerS => 1.0,
                GyroUnit::DegPerS => std::f64::consts::PI / 180.0,
            },
            accel: spec.accel.columns,
            accel_scale: match spec.accel.unit {
                AccelUnit::MPerS2 => 1.0,
                AccelUnit::G => STANDARD_GRAVITY,
            },
            time: spec.time.as_ref().map(|t| (t.column, t.unit.to_seconds())),
            mag: spec.mag.as_ref().map(|m| {
                let k = match m.unit {
                    MagUnit::Gauss => 100.0,
                    MagUnit::MicroTesla => 1.0,
                    MagUnit::NanoTesla => 1e-3,
                };
                (m.columns, k)
            }),
            temp: spec.temperature,
            rate_hz: spec.rate_hz,
        })
    }
}

/// Field boundaries of one line (start, end), trimmed of ASCII whitespace.
pub(super) fn split_fields(line: &[u8], d: Delimiter, out: &mut Vec<(u32, u32)>) {
    out.clear();
    match d {
        Delimiter::Whitespace => {
            let mut i = 0;
            let n = line.len();
            while i < n {
                while i < n && line[i].is_ascii_whitespace() {
                    i += 1;
                }
                let start = i;
                while i < n && !line[i].is_ascii_whitespace() {
                    i += 1;
                }
                if i > start {
                    out.push((start as u32, i as u32));
                }
            }
        }
        Delimiter::Char(c) => {
            // The delimiters a manifest allows are ASCII.
            let c = u8::try_from(c).unwrap_or(b',');
            let mut start = 0;
            for i in memchr::memchr_iter(c, line).chain(std::iter::once(line.len())) {
                let (mut a, mut b) = (start, i);
                while a < b && line[a].is_ascii_whitespace() {
                    a += 1;
                }
                while b > a && line[b - 1].is_ascii_whitespace() {
                    b -= 1;
                }
                out.push((a as u32, b as u32));
                start = i + 1;
            }
        }
    }
}

/// One row's sample (time as written, not yet relative to the first row).
pub(super) fn parse_row(
    line: &[u8],
    fields: &[(u32, u32)],
    plan: &RowPlan,
    index: usize,
    line_no: usize,
    path: &Path,
) -> Result<ImuSample, ImportError> {
    // `nan_ok`: a magnetometer column may say "no reading" with NaN.
    let read = |c: usize, what: &str, nan_ok: bool| -> Result<f64, ImportError> {
        let (a, b) = fields[c];
        let f = &line[a as usize..b as usize];
        match fast_float2::parse::<f64, _>(f) {
            Ok(v) if v.is_finite() || (nan_ok && v.is_nan()) => Ok(v),
            Ok(v) => Err(ImportError::Row {
                path: path.to_path_buf(),
                line: line_no,
                message: format!("column {c} ({what}) is {v}, not a finite number"),
            }),
            Err(_) => Err(ImportError::Row {
                path: path.to_path_buf(),
                line: line_no,
                message: format!(
                    "column {c} ({what}) is not a number: {}",
                    crate::files::quote(&String::from_utf8_lossy(f))
                ),
            }),
        }
    };
    let num = |c: usize, what: &str| read(c, what, false);
    let g = Vector3::new(
        num(plan.gyro[0], "gyro x")?,
        num(plan.gyro[1], "gyro y")?,
        num(plan.gyro[2], "gyro z")?,
    ) * plan.gyro_scale;
    let a = Vector3::new(
        num(plan.accel[0], "accel x")?,
        num(plan.accel[1], "accel y")?,
        num(plan.accel[2], "accel z")?,
    ) * plan.accel_scale;
    let t = match plan.time {
        Some((c, k)) => num(c, "time")? * k,
        None => index as f64 / plan.rate_hz,
    };
    let mag_ut = match plan.mag {
        Some((cols, k)) => Some(
            Vector3::new(
                read(cols[0], "mag x", true)?,
                read(cols[1], "mag y", true)?,
                read(cols[2], "mag z", true)?,
            ) * k,
        ),
        None => None,
    };
    let temp_c = match plan.temp {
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
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_are_split_and_trimmed() {
        let mut f = Vec::new();
        let line = b" 1, 2 ,,3";
        split_fields(line, Delimiter::Char(','), &mut f);
        let s: Vec<&[u8]> = f
            .iter()
            .map(|&(a, b)| &line[a as usize..b as usize])
            .collect();
        assert_eq!(s, vec![&b"1"[..], b"2", b"", b"3"]);
        let line = b"  1\t2   3 ";
        split_fields(line, Delimiter::Whitespace, &mut f);
        assert_eq!(f.len(), 3);
    }
}
