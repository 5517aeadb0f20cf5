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
//! [`Prefetch`] runs a reader on its own thread, one block of samples ahead, so
//! parsing and navigation share the two cores.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::sync::mpsc;

use nalgebra::Vector3;

use super::import::{ImportError, ImportStats, Recording, Timeline};
use super::manifest::{AccelUnit, Delimiter, GyroUnit, MagUnit, RecordingSpec};
use crate::files::MAX_LINE;
use crate::nav::{ImuSample, STANDARD_GRAVITY};

/// Read buffer of a file reader, bytes.
const READ_BUFFER: usize = 256 * 1024;

/// Lines of at most [`MAX_LINE`] bytes from a reader, into one reused buffer.
pub struct LineReader<R> {
    input: R,
    line: Vec<u8>,
    /// 1-based number of the line in `line`.
    number: usize,
    path: PathBuf,
}

impl<R: BufRead> LineReader<R> {
    pub fn new(input: R, path: &Path) -> Self {
        Self {
            input,
            line: Vec::with_capacity(256),
            number: 0,
            path: path.to_path_buf(),
        }
    }

    /// Reads the next line (then [`LineReader::current`], without its `\n` and `\r`);
    /// whether it ended with a newline, or `None` at the end of the input.
    pub fn next_line(&mut self) -> Result<Option<bool>, ImportError> {
        self.line.clear();
        let mut terminated = false;
        loop {
            let buf = match self.input.fill_buf() {
                Ok(b) => b,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(source) => {
                    return Err(ImportError::Io {
                        path: self.path.clone(),
                        source,
                    });
                }
            };
            if buf.is_empty() {
                break;
            }
            let (take, done) = match memchr::memchr(b'\n', buf) {
                Some(i) => (i, true),
                None => (buf.len(), false),
            };
            if self.line.len() + take > MAX_LINE {
                return Err(ImportError::Row {
                    path: self.path.clone(),
                    line: self.number + 1,
                    message: format!("the line is longer than {} KiB", MAX_LINE / 1024),
                });
            }
            self.line.extend_from_slice(&buf[..take]);
            self.input.consume(take + usize::from(done));
            if done {
                terminated = true;
                break;
            }
        }
        if !terminated && self.line.is_empty() {
            return Ok(None);
        }
        self.number += 1;
        if self.line.last() == Some(&b'\r') {
            self.line.pop();
        }
        Ok(Some(terminated))
    }

    /// The line last read.
    pub fn current(&self) -> &[u8] {
        &self.line
    }

    /// The number of the last line returned.
    pub fn line_number(&self) -> usize {
        self.number
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Opens a recording file for streaming: a regular file of at most `max` bytes.
pub fn open_file(path: &Path, max: u64) -> Result<BufReader<std::fs::File>, ImportError> {
    let io = |source| ImportError::Io {
        path: path.to_path_buf(),
        source,
    };
    let f = crate::files::open_regular(path).map_err(io)?;
    let len = f.metadata().map_err(io)?.len();
    if len > max {
        return Err(ImportError::File {
            path: path.to_path_buf(),
            message: format!("is {len} bytes, more than the {max} this reader takes"),
        });
    }
    Ok(BufReader::with_capacity(READ_BUFFER, f))
}

/// What a row holds, resolved once from the manifest entry.
#[derive(Debug, Clone)]
struct RowPlan {
    delim: Delimiter,
    min_fields: usize,
    gyro: [usize; 3],
    gyro_scale: f64,
    accel: [usize; 3],
    accel_scale: f64,
    /// Time column and its scale to seconds.
    time: Option<(usize, f64)>,
    mag: Option<([usize; 3], f64)>,
    temp: Option<usize>,
    rate_hz: f64,
}

impl RowPlan {
    fn new(spec: &RecordingSpec, path: &Path) -> Result<Self, ImportError> {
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
fn split_fields(line: &[u8], d: Delimiter, out: &mut Vec<(u32, u32)>) {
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

/// One row's sample (time as written, not yet relative to the first row).
fn parse_row(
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

/// Samples sent between the reading thread and the consumer.
const BLOCK: usize = 4096;
/// Blocks in flight (bounds the memory: about 0.4 MB a block).
const BLOCKS_AHEAD: usize = 3;

/// A [`SampleReader`] on its own thread, a few blocks of samples ahead of the consumer.
/// The samples and their order are the reader's; [`Prefetch::finish`] returns its
/// result.
pub struct Prefetch {
    rx: Option<mpsc::Receiver<Vec<ImuSample>>>,
    block: std::vec::IntoIter<ImuSample>,
    /// The reading thread, or why there is none.
    thread: Result<std::thread::JoinHandle<Result<ImportStats, ImportError>>, std::io::Error>,
    path: PathBuf,
}

impl Prefetch {
    pub fn start<R: BufRead + Send + 'static>(mut reader: SampleReader<R>) -> Self {
        let path = reader.path().to_path_buf();
        let (tx, rx) = mpsc::sync_channel::<Vec<ImuSample>>(BLOCKS_AHEAD);
        let thread = std::thread::Builder::new()
            .name("pdr-read".into())
            .spawn(move || {
                loop {
                    let block: Vec<ImuSample> = reader.by_ref().take(BLOCK).collect();
                    let last = block.len() < BLOCK;
                    if !block.is_empty() && tx.send(block).is_err() {
                        break;
                    }
                    if last {
                        break;
                    }
                }
                reader.finish()
            });
        // Without a thread the stream is empty, and `finish` says why.
        Self {
            rx: thread.is_ok().then_some(rx),
            block: Vec::new().into_iter(),
            thread,
            path,
        }
    }

    pub fn finish(mut self) -> Result<ImportStats, ImportError> {
        self.rx = None;
        match self.thread {
            Ok(t) => t.join().unwrap_or_else(|_| {
                Err(ImportError::File {
                    path: self.path.clone(),
                    message: "the reading thread failed".into(),
                })
            }),
            Err(source) => Err(ImportError::Io {
                path: self.path,
                source,
            }),
        }
    }
}

impl Iterator for Prefetch {
    type Item = ImuSample;

    fn next(&mut self) -> Option<ImuSample> {
        loop {
            if let Some(s) = self.block.next() {
                return Some(s);
            }
            let block = self.rx.as_ref()?.recv().ok()?;
            self.block = block.into_iter();
        }
    }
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
    let input = open_file(&path, super::recording::MAX_RECORDING_BYTES)?;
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

    #[test]
    fn long_lines_are_refused_as_they_are_read() {
        let big = vec![b'1'; MAX_LINE + 10];
        let mut r = LineReader::new(&big[..], Path::new("x.csv"));
        let e = r.next_line().unwrap_err().to_string();
        assert!(e.contains("x.csv:1") && e.contains("longer than"), "{e}");
    }
}
