//! Streaming readers: a recording's rows become samples as they are read, with bounded
//! buffers (one line, one read buffer), so a walk of any length replays, exports and
//! evaluates in the same memory. Fields are parsed in place from the bytes (no line
//! or field is copied into a `String`), numbers with `fast-float2` (correctly rounded:
//! the same values as the standard parser).
//!
//! [`SampleReader`] is an iterator of samples; the error that ends it early (a bad
//! number, a broken clock) and the whole-file checks (too many backward rows, a rate
//! the timestamps disagree with, an accelerometer unit that is not 1 g at rest) come
//! from [`SampleReader::finish`], which every caller calls after the last sample.
//! [`super::Prefetch`] runs a reader on its own thread, one block of samples ahead.

use std::io::{BufRead, BufReader};
use std::path::Path;

use super::import::{ImportError, ImportStats, Recording, Timeline};
use super::lines::{LineReader, MAX_RECORDING_BYTES, open_file};
use super::manifest::RecordingSpec;
use super::row::{RowPlan, parse_row, split_fields};
use crate::nav::{ImuSample, STANDARD_GRAVITY};

/// A bounded sample of the accelerometer's magnitude for the unit check: every
/// `step`-th sample, the step doubled (and every other kept value dropped) whenever
/// the buffer fills, so it holds between half and all of `CAP` evenly spread values.
#[derive(Debug, Default, Clone)]
pub(crate) struct Spread {
    values: Vec<f64>,
    step: usize,
    seen: usize,
}

impl Spread {
    const CAP: usize = 16_384;

    pub(crate) fn add(&mut self, v: f64) {
        if self.step == 0 {
            self.step = 1;
        }
        if self.seen.is_multiple_of(self.step) {
            if self.values.len() == Self::CAP {
                let mut k = 0;
                self.values.retain(|_| {
                    k += 1;
                    k % 2 == 1
                });
                self.step *= 2;
            }
            if self.seen.is_multiple_of(self.step) {
                self.values.push(v);
            }
        }
        self.seen += 1;
    }

    /// The kept values.
    pub(crate) fn values(&self) -> &[f64] {
        &self.values
    }

    pub(crate) fn median(&mut self) -> Option<f64> {
        if self.values.is_empty() {
            return None;
        }
        let mid = self.values.len() / 2;
        let (_, m, _) = self.values.select_nth_unstable_by(mid, f64::total_cmp);
        Some(*m)
    }
}

/// A recording's samples, streamed. See the module docs.
pub struct SampleReader<R> {
    lines: LineReader<R>,
    plan: RowPlan,
    /// Lines still to skip (the header), and how many the entry said.
    skip: usize,
    skip_lines: usize,
    /// A last line without its newline is a write cut short: dropped (the project's
    /// format, whose rows always end with one) rather than read if it parses.
    drop_unterminated: bool,
    fields: Vec<(u32, u32)>,
    stats: ImportStats,
    t_first: Option<f64>,
    timeline: Timeline,
    accel: Spread,
    error: Option<ImportError>,
    done: bool,
}

impl<R: BufRead> SampleReader<R> {
    /// Rows of a manifest entry's recording from `input` (named `path` in messages).
    pub fn new(spec: &RecordingSpec, input: R, path: &Path) -> Result<Self, ImportError> {
        let plan = RowPlan::new(spec, path)?;
        Ok(Self::with_lines(
            LineReader::new(input, path),
            plan,
            spec.skip_lines,
            false,
        ))
    }

    /// Rows of a project recording whose header `lines` has already read.
    pub(crate) fn after_header(
        spec: &RecordingSpec,
        lines: LineReader<R>,
    ) -> Result<Self, ImportError> {
        let plan = RowPlan::new(spec, lines.path())?;
        Ok(Self::with_lines(lines, plan, 0, true))
    }

    fn with_lines(lines: LineReader<R>, plan: RowPlan, skip: usize, drop: bool) -> Self {
        Self {
            lines,
            fields: Vec::with_capacity(plan.min_fields + 4),
            plan,
            skip,
            skip_lines: skip,
            drop_unterminated: drop,
            stats: ImportStats::default(),
            t_first: None,
            timeline: Timeline::default(),
            accel: Spread::default(),
            error: None,
            done: false,
        }
    }

    pub fn path(&self) -> &Path {
        self.lines.path()
    }

    /// After the last sample: the counts, or the error that ended the stream, or what
    /// the whole file shows to be wrong.
    pub fn finish(mut self) -> Result<ImportStats, ImportError> {
        // Samples not taken by the caller are still checked.
        while !self.done {
            if self.next_sample().is_none() {
                break;
            }
        }
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        let path = self.lines.path().to_path_buf();
        if self.stats.rows == 0 {
            return Err(ImportError::File {
                path,
                message: format!(
                    "no sample rows (skip_lines = {}, {} rows too short for {} fields)",
                    self.skip_lines, self.stats.truncated, self.plan.min_fields
                ),
            });
        }
        if self.plan.time.is_some() {
            std::mem::take(&mut self.timeline).finish(
                self.plan.rate_hz,
                &self.stats,
                &path,
                "rate_hz",
            )?;
        }
        check_accel_unit(&mut self.accel, self.stats.rows, &self.plan, &path)?;
        Ok(self.stats)
    }

    fn fail(&mut self, e: ImportError) -> Option<ImuSample> {
        self.error = Some(e);
        self.done = true;
        None
    }

    fn next_sample(&mut self) -> Option<ImuSample> {
        loop {
            if self.done {
                return None;
            }
            let terminated = match self.lines.next_line() {
                Ok(Some(l)) => l,
                Ok(None) => {
                    self.done = true;
                    return None;
                }
                Err(e) => return self.fail(e),
            };
            if self.skip > 0 {
                self.skip -= 1;
                continue;
            }
            if !terminated && self.drop_unterminated {
                self.stats.truncated += 1;
                self.done = true;
                return None;
            }
            let line = &self.lines.line[..];
            if line.iter().all(u8::is_ascii_whitespace) {
                self.stats.blank += 1;
                continue;
            }
            split_fields(line, self.plan.delim, &mut self.fields);
            if self.fields.len() < self.plan.min_fields {
                self.stats.truncated += 1;
                continue;
            }
            let line_no = self.lines.number;
            let parsed = parse_row(
                line,
                &self.fields,
                &self.plan,
                self.stats.rows,
                line_no,
                &self.lines.path,
            );
            match parsed {
                Ok(mut s) => {
                    if self.plan.time.is_some() {
                        let t0 = *self.t_first.get_or_insert(s.t_s);
                        s.t_s -= t0;
                        match self.timeline.accept(
                            s.t_s,
                            line_no,
                            self.plan.rate_hz,
                            &mut self.stats,
                            &self.lines.path,
                        ) {
                            Ok(true) => {}
                            Ok(false) => continue,
                            Err(e) => return self.fail(e),
                        }
                    }
                    self.stats.rows += 1;
                    self.stats.duration_s = s.t_s;
                    self.accel.add(s.accel_mps2.norm());
                    return Some(s);
                }
                // A last line cut mid-number is a truncated write, not a corrupt file.
                Err(_) if !terminated => {
                    self.stats.truncated += 1;
                    self.done = true;
                    return None;
                }
                Err(e) => return self.fail(e),
            }
        }
    }
}

impl<R: BufRead> Iterator for SampleReader<R> {
    type Item = ImuSample;

    fn next(&mut self) -> Option<ImuSample> {
        self.next_sample()
    }
}

/// A boot-mounted accelerometer reads about 1 g at its median (the foot rests most of
/// the time): far from that, the declared unit is wrong (m/s^2 read as g, or g as m/s^2).
fn check_accel_unit(
    spread: &mut Spread,
    rows: usize,
    plan: &RowPlan,
    path: &Path,
) -> Result<(), ImportError> {
    if rows < 100 {
        return Ok(());
    }
    let Some(med) = spread.median() else {
        return Ok(());
    };
    let g = med / STANDARD_GRAVITY;
    if (0.3..=3.0).contains(&g) {
        return Ok(());
    }
    let declared_g = plan.accel_scale != 1.0;
    let hint = match declared_g {
        true if g > 3.0 => "; is the unit m/s^2 rather than g?",
        false if g < 0.3 => "; is the unit g rather than m/s^2?",
        _ => "",
    };
    Err(ImportError::File {
        path: path.to_path_buf(),
        message: format!("the accelerometer reads {g:.2} g at its median, not about 1 g{hint}"),
    })
}

/// Streams a manifest entry's recording from its file.
pub fn open_recording(
    spec: &RecordingSpec,
    base_dir: &Path,
) -> Result<SampleReader<BufReader<std::fs::File>>, ImportError> {
    let path = if spec.file.is_absolute() {
        spec.file.clone()
    } else {
        base_dir.join(&spec.file)
    };
    let input = open_file(&path, MAX_RECORDING_BYTES)?;
    SampleReader::new(spec, input, &path)
}

/// Reads everything from a reader into memory (tests, small inputs, the calibration
/// fits).
pub fn collect<R: BufRead>(mut reader: SampleReader<R>) -> Result<Recording, ImportError> {
    let path = reader.path().to_path_buf();
    let samples: Vec<ImuSample> = reader.by_ref().collect();
    let stats = reader.finish()?;
    Ok(Recording {
        path,
        samples,
        stats,
    })
}

/// Reads the recording of `spec`, its `file` resolved against `base_dir` (all of it,
/// into memory: [`open_recording`] streams it instead).
pub fn load_recording(spec: &RecordingSpec, base_dir: &Path) -> Result<Recording, ImportError> {
    collect(open_recording(spec, base_dir)?)
}

/// Parses recording text (exposed for tests and in-memory sources).
pub fn parse_recording(
    spec: &RecordingSpec,
    text: &str,
    path: &Path,
) -> Result<Recording, ImportError> {
    collect(SampleReader::new(spec, text.as_bytes(), path)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::imu::manifest::Manifest;

    #[test]
    fn the_spread_keeps_an_even_bounded_sample() {
        let mut s = Spread::default();
        for k in 0..100_000 {
            s.add(k as f64);
        }
        assert!(s.values.len() <= Spread::CAP && s.values.len() >= Spread::CAP / 2);
        let m = s.median().unwrap();
        assert!((m - 50_000.0).abs() < 2_000.0, "{m}");
    }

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
