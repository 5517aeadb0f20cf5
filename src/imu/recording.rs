//! The project's recording format: a CSV file any spreadsheet or script opens, with a
//! commented header, in SI units. `pdr simulate` writes it, live sessions record it,
//! and `pdr replay` and `pdr eval` read it.
//!
//! ```text
//! # pdr recording v1
//! # rate_hz: 200
//! # sensor: nimu
//! # source: pdr simulate config/scenarios/demo.toml (seed 1)
//! t_s,gx_rps,gy_rps,gz_rps,ax_mps2,ay_mps2,az_mps2,mx_ut,my_ut,mz_ut,temp_c
//! 0.00000,0.000131,-0.000262,0.000000,0.04790,-0.01915,9.80641,24.71,43.29,-43.30,22.00
//! ```
//! Time in seconds from the start of the recording, rates in rad/s, specific force in
//! m/s^2, the field in uT, the temperature in degC; the magnetometer and temperature
//! columns are present when the sensor has them. Every row ends with a newline, so a
//! last line without one is a write cut short (a crash): it is dropped on reading.
//! Values are written to fixed decimals (1e-6 rad/s, 1e-5 m/s^2), far below any foot
//! IMU's noise; [`round_like_file`] gives the exact values a reader will see.

use std::io::{BufRead, Write};
use std::path::Path;

use super::import::{ImportError, Recording};
use super::lines::{LineReader, MAX_RECORDING_BYTES, open_file};
use super::manifest::{AccelUnit, GyroUnit, MagUnit, RecordingSpec, TimeSpec, TimeUnit, VecSpec};
use super::stream::SampleReader;
use crate::nav::ImuSample;

pub const MAGIC: &str = "# pdr recording v1";

const COLUMNS: [&str; 7] = [
    "t_s", "gx_rps", "gy_rps", "gz_rps", "ax_mps2", "ay_mps2", "az_mps2",
];

/// What the header says about a recording.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordingHeader {
    pub rate_hz: f64,
    pub sensor: String,
    pub source: String,
    pub has_mag: bool,
    pub has_temp: bool,
    /// Other `# key: value` lines, in order.
    pub extra: Vec<(String, String)>,
}

impl RecordingHeader {
    pub fn new(rate_hz: f64, sensor: &str, source: &str) -> Self {
        Self {
            rate_hz,
            sensor: sensor.into(),
            source: source.into(),
            has_mag: false,
            has_temp: false,
            extra: Vec::new(),
        }
    }

    fn column_line(&self) -> String {
        let mut c = COLUMNS.join(",");
        if self.has_mag {
            c.push_str(",mx_ut,my_ut,mz_ut");
        }
        if self.has_temp {
            c.push_str(",temp_c");
        }
        c
    }

    /// The header text, column line included.
    pub fn to_text(&self) -> String {
        let mut s = format!(
            "{MAGIC}\n# rate_hz: {}\n# sensor: {}\n# source: {}\n",
            self.rate_hz,
            one_line(&self.sensor),
            one_line(&self.source)
        );
        for (k, v) in &self.extra {
            s.push_str(&format!("# {}: {}\n", one_line(k), one_line(v)));
        }
        s.push_str(&self.column_line());
        s.push('\n');
        s
    }

    /// Lines before the first sample row.
    pub fn line_count(&self) -> usize {
        5 + self.extra.len()
    }

    /// The manifest entry (the README's schema) that reads this recording.
    pub fn manifest_entry(&self, name: &str, file: &str) -> String {
        let mut s = format!(
            "[[recording]]\nname = {}\nfile = {}\nsource = {}\nsensor = {}\nrate_hz = {}\n\
             delimiter = \",\"\nskip_lines = {}\ntime = {{ column = 0, unit = \"s\" }}\n\
             gyro = {{ columns = [1, 2, 3], unit = \"rad/s\" }}\n\
             accel = {{ columns = [4, 5, 6], unit = \"m/s^2\" }}\n",
            toml_str(name),
            toml_str(file),
            toml_str(&self.source),
            toml_str(&self.sensor),
            self.rate_hz,
            self.line_count()
        );
        if self.has_mag {
            s.push_str("mag = { columns = [7, 8, 9], unit = \"uT\" }\n");
        }
        if self.has_temp {
            s.push_str(&format!(
                "temperature = {}\n",
                if self.has_mag { 10 } else { 7 }
            ));
        }
        s
    }

    fn spec(&self, file: &Path) -> RecordingSpec {
        let fields = 7 + if self.has_mag { 3 } else { 0 } + usize::from(self.has_temp);
        RecordingSpec {
            name: file.display().to_string(),
            file: file.to_path_buf(),
            source: Some(self.source.clone()),
            sensor: Some(self.sensor.clone()),
            rate_hz: self.rate_hz,
            delimiter: ",".into(),
            skip_lines: self.line_count(),
            min_fields: Some(fields),
            time: Some(TimeSpec {
                column: 0,
                unit: TimeUnit::S,
            }),
            gyro: VecSpec {
                columns: [1, 2, 3],
                unit: GyroUnit::RadPerS,
            },
            accel: VecSpec {
                columns: [4, 5, 6],
                unit: AccelUnit::MPerS2,
            },
            mag: self.has_mag.then_some(VecSpec {
                columns: [7, 8, 9],
                unit: MagUnit::MicroTesla,
            }),
            temperature: self.has_temp.then_some(if self.has_mag { 10 } else { 7 }),
            truth: None,
        }
    }
}

fn one_line(s: &str) -> String {
    s.replace(['\n', '\r'], " ")
}

fn toml_str(s: &str) -> String {
    toml::Value::String(s.to_string()).to_string()
}

/// One sample as a row (newline included), at the format's fixed precision.
pub fn format_row(s: &ImuSample, header: &RecordingHeader, out: &mut String) {
    write_row(s, header, out, false);
}

/// One sample as a row with every digit a float needs to read back bit for bit (the
/// shortest that round-trips): what `pdr import` writes, so a converted recording
/// navigates exactly as the original does.
pub fn format_row_exact(s: &ImuSample, header: &RecordingHeader, out: &mut String) {
    write_row(s, header, out, true);
}

/// The row: at the format's digits (time 5, gyro 6, accelerometer 5, magnetometer and
/// temperature 2), or `exact`.
fn write_row(s: &ImuSample, header: &RecordingHeader, out: &mut String, exact: bool) {
    use std::fmt::Write as _;
    // Writing to a String cannot fail.
    let mut put = |sep: &str, v: f64, digits: usize| {
        out.push_str(sep);
        let _ = if exact {
            write!(out, "{v}")
        } else {
            write!(out, "{v:.digits$}")
        };
    };
    let (g, a) = (&s.gyro_rps, &s.accel_mps2);
    put("", s.t_s, 5);
    for v in [g.x, g.y, g.z] {
        put(",", v, 6);
    }
    for v in [a.x, a.y, a.z] {
        put(",", v, 5);
    }
    if header.has_mag {
        let m = s.mag_ut.unwrap_or_else(nalgebra::Vector3::zeros);
        for v in [m.x, m.y, m.z] {
            put(",", v, 2);
        }
    }
    if header.has_temp {
        put(",", s.temp_c.unwrap_or(f64::NAN), 2);
    }
    out.push('\n');
}

/// The sample exactly as a reader of the file will see it.
pub fn round_like_file(s: &ImuSample, header: &RecordingHeader) -> ImuSample {
    let r = |v: f64, d: i32| {
        let k = 10f64.powi(d);
        // Parse the printed value: identical to what the reader gets.
        format!("{:.*}", d as usize, v)
            .parse::<f64>()
            .unwrap_or((v * k).round() / k)
    };
    ImuSample {
        t_s: r(s.t_s, 5),
        gyro_rps: s.gyro_rps.map(|v| r(v, 6)),
        accel_mps2: s.accel_mps2.map(|v| r(v, 5)),
        mag_ut: if header.has_mag {
            Some(
                s.mag_ut
                    .unwrap_or_else(nalgebra::Vector3::zeros)
                    .map(|v| r(v, 2)),
            )
        } else {
            None
        },
        temp_c: if header.has_temp {
            s.temp_c.map(|v| r(v, 2))
        } else {
            None
        },
    }
}

/// Writes a recording: the header first, then rows. Call [`RecordingWriter::flush`]
/// to push rows to the file (live sessions do it at least once a second).
pub struct RecordingWriter<W: Write> {
    out: W,
    header: RecordingHeader,
    line: String,
    rows: u64,
    exact: bool,
}

impl<W: Write> RecordingWriter<W> {
    pub fn new(mut out: W, header: RecordingHeader) -> std::io::Result<Self> {
        out.write_all(header.to_text().as_bytes())?;
        Ok(Self {
            out,
            header,
            line: String::with_capacity(128),
            rows: 0,
            exact: false,
        })
    }

    /// Rows with every digit (see [`format_row_exact`]) instead of the format's fixed
    /// precision.
    pub fn exact(mut self) -> Self {
        self.exact = true;
        self
    }

    pub fn header(&self) -> &RecordingHeader {
        &self.header
    }

    pub fn write(&mut self, s: &ImuSample) -> std::io::Result<()> {
        self.line.clear();
        if self.exact {
            format_row_exact(s, &self.header, &mut self.line);
        } else {
            format_row(s, &self.header, &mut self.line);
        }
        self.rows += 1;
        self.out.write_all(self.line.as_bytes())
    }

    pub fn rows(&self) -> u64 {
        self.rows
    }

    pub fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()
    }

    /// The writer underneath.
    pub fn get_ref(&self) -> &W {
        &self.out
    }

    pub fn into_inner(self) -> W {
        self.out
    }
}

pub use crate::files::write_atomic;

/// Writes a whole recording to `path`, atomically.
pub fn write_recording(
    path: &Path,
    header: &RecordingHeader,
    samples: &[ImuSample],
) -> std::io::Result<()> {
    crate::files::refuse_known_inputs(path)?;
    write_atomic(path, |out| {
        let mut w = RecordingWriter::new(out, header.clone())?;
        for s in samples {
            w.write(s)?;
        }
        Ok(())
    })
}

/// Whether the text starts like a `pdr` recording.
pub fn is_pdr_recording(text: &str) -> bool {
    text.starts_with(MAGIC)
}

/// Reads a `pdr` recording: its header and samples (all of them, into memory:
/// [`open_pdr_recording`] streams them instead).
pub fn read_recording(path: &Path) -> Result<(RecordingHeader, Recording), ImportError> {
    let (header, reader) = open_pdr_recording(path)?;
    Ok((header, super::stream::collect(reader)?))
}

/// A file reader of a `pdr` recording: its header, read, and its samples, to stream.
pub type FileReader = SampleReader<std::io::BufReader<std::fs::File>>;

/// Opens a `pdr` recording: its header, and a reader of its samples.
pub fn open_pdr_recording(path: &Path) -> Result<(RecordingHeader, FileReader), ImportError> {
    let input = open_file(path, MAX_RECORDING_BYTES)?;
    pdr_reader(input, path)
}

/// Parses the text of a `pdr` recording (named `path` in messages).
pub fn parse_pdr_recording(
    text: &str,
    path: &Path,
) -> Result<(RecordingHeader, Recording), ImportError> {
    let (header, reader) = pdr_reader(text.as_bytes(), path)?;
    Ok((header, super::stream::collect(reader)?))
}

/// Reads the header of a `pdr` recording from `input`; the reader of its rows follows.
pub fn pdr_reader<R: BufRead>(
    input: R,
    path: &Path,
) -> Result<(RecordingHeader, SampleReader<R>), ImportError> {
    let file_err = |message: String| ImportError::File {
        path: path.to_path_buf(),
        message,
    };
    let mut lines = LineReader::new(input, path);
    let not_ours = || {
        file_err(format!(
            "not a pdr recording (the first line is not {MAGIC:?}): describe another \
             format in a manifest, then give MANIFEST#NAME (or convert it with `pdr import`)"
        ))
    };
    if lines.next_line()?.is_none() || !lines.current().starts_with(MAGIC.as_bytes()) {
        return Err(not_ours());
    }
    let mut header = RecordingHeader::new(0.0, "", "");
    let mut rate = None;
    let mut columns = None;
    while lines.next_line()?.is_some() {
        let line = String::from_utf8_lossy(lines.current()).into_owned();
        let i = lines.line_number() - 1;
        if let Some(meta) = line.strip_prefix('#') {
            let Some((k, v)) = meta.split_once(':') else {
                continue;
            };
            let (k, v) = (k.trim(), v.trim());
            match k {
                "rate_hz" => {
                    let range = crate::nav::validate::RATE_RANGE_HZ;
                    rate = Some(
                        v.parse::<f64>()
                            .ok()
                            .filter(|r| range.contains(r))
                            .ok_or_else(|| ImportError::Row {
                                path: path.to_path_buf(),
                                line: i + 1,
                                message: format!(
                                    "rate_hz {} is not a rate within 1..10000 Hz",
                                    crate::files::quote(v)
                                ),
                            })?,
                    )
                }
                "sensor" => header.sensor = v.into(),
                "source" => header.source = v.into(),
                _ => header.extra.push((k.into(), v.into())),
            }
        } else {
            columns = Some((i, line));
            break;
        }
    }
    let (col_line, cols) =
        columns.ok_or_else(|| file_err("the header has no column line".into()))?;
    header.rate_hz = rate.ok_or_else(|| file_err("the header has no rate_hz line".into()))?;
    let names: Vec<&str> = cols.split(',').map(str::trim).collect();
    let base = COLUMNS.to_vec();
    let with_mag = [&base[..], &["mx_ut", "my_ut", "mz_ut"]].concat();
    header.has_mag = names.len() >= 10 && names[..10] == with_mag[..];
    header.has_temp = names.last() == Some(&"temp_c");
    let expected = 7 + if header.has_mag { 3 } else { 0 } + usize::from(header.has_temp);
    if names.len() != expected || names[..7] != base[..] {
        return Err(ImportError::Row {
            path: path.to_path_buf(),
            line: col_line + 1,
            message: format!(
                "unexpected columns {}; a pdr recording has {}[,mx_ut,my_ut,mz_ut][,temp_c]",
                crate::files::quote(&cols),
                base.join(",")
            ),
        });
    }
    // The rows follow the column line; a last one without its newline was cut
    // mid-write and is dropped.
    let reader = SampleReader::after_header(&header.spec(path), lines)?;
    Ok((header, reader))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn sample(t: f64) -> ImuSample {
        ImuSample {
            t_s: t,
            gyro_rps: Vector3::new(0.1234567, -2.0, 1e-7),
            accel_mps2: Vector3::new(0.5, -0.25, 9.80665),
            mag_ut: Some(Vector3::new(20.0, -3.333, 40.0)),
            temp_c: Some(24.5),
        }
    }

    fn header() -> RecordingHeader {
        RecordingHeader {
            has_mag: true,
            has_temp: true,
            extra: vec![("started".into(), "2026-12-14T12:00:00Z".into())],
            ..RecordingHeader::new(200.0, "nimu", "test")
        }
    }

    #[test]
    fn write_then_read_gives_the_rounded_samples() {
        let h = header();
        let mut w = RecordingWriter::new(Vec::new(), h.clone()).unwrap();
        for k in 0..10 {
            w.write(&sample(k as f64 * 0.005)).unwrap();
        }
        let text = String::from_utf8(w.into_inner()).unwrap();
        let (h2, rec) = parse_pdr_recording(&text, Path::new("r.csv")).unwrap();
        assert_eq!(h2, h);
        assert_eq!(rec.samples.len(), 10);
        for (k, s) in rec.samples.iter().enumerate() {
            assert_eq!(*s, round_like_file(&sample(k as f64 * 0.005), &h));
        }
    }

    #[test]
    fn a_cut_last_line_is_dropped_and_counted() {
        let h = header();
        let mut w = RecordingWriter::new(Vec::new(), h).unwrap();
        for k in 0..5 {
            w.write(&sample(k as f64)).unwrap();
        }
        let mut text = String::from_utf8(w.into_inner()).unwrap();
        // Cut in the middle of the last row's last number: still a number, but wrong.
        text.truncate(text.len() - 3);
        let (_, rec) = parse_pdr_recording(&text, Path::new("r.csv")).unwrap();
        assert_eq!(rec.samples.len(), 4);
        assert_eq!(rec.stats.truncated, 1);
    }

    #[test]
    fn bad_headers_name_the_problem() {
        let e = parse_pdr_recording("t,x\n1,2\n", Path::new("a.csv")).unwrap_err();
        assert!(e.to_string().contains("a.csv") && e.to_string().contains("not a pdr"));
        let e = parse_pdr_recording(&format!("{MAGIC}\n# rate_hz: fast\n"), Path::new("b.csv"))
            .unwrap_err();
        assert!(e.to_string().contains("b.csv:2"), "{e}");
        let e = parse_pdr_recording(
            &format!("{MAGIC}\n# rate_hz: 100\nt_s,gx,gy\n"),
            Path::new("c.csv"),
        )
        .unwrap_err();
        assert!(e.to_string().contains("c.csv:3"), "{e}");
    }

    #[test]
    fn manifest_entry_reads_the_same_samples() {
        let h = header();
        let dir = std::env::temp_dir().join(format!("pdr-rec-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let samples: Vec<_> = (0..20).map(|k| sample(k as f64 * 0.005)).collect();
        write_recording(&dir.join("walk.csv"), &h, &samples).unwrap();
        let m = crate::imu::Manifest::parse(
            &h.manifest_entry("w", "walk.csv"),
            &dir.join("manifest.toml"),
        )
        .unwrap();
        let rec = crate::imu::load_recording(&m.recordings[0], &dir).unwrap();
        let (_, direct) = read_recording(&dir.join("walk.csv")).unwrap();
        assert_eq!(rec.samples, direct.samples);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
