//! CSV text lines as small boards send them (an Arduino or ESP32 with an MPU, ICM or
//! BMI IMU): `ax,ay,az,gx,gy,gz` or with a timestamp, in whatever order and units the
//! firmware prints. Takes the byte stream in arbitrary chunks; garbled or partial lines
//! are counted and skipped.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::imu::manifest::{AccelUnit, GyroUnit, TimeUnit};
use crate::nav::validate::{Invalid, RATE_RANGE_HZ, check_range};
use crate::nav::{ImuSample, STANDARD_GRAVITY};

/// Longest line accepted (a board printing garbage without newlines is cut off).
const MAX_LINE: usize = 512;

/// A field of a line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Field {
    T,
    Gx,
    Gy,
    Gz,
    Ax,
    Ay,
    Az,
    Mx,
    My,
    Mz,
    Temp,
    /// A field that is there but not used.
    Skip,
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct CsvFormat {
    /// The fields of a line in order, e.g. ["t", "ax", "ay", "az", "gx", "gy", "gz"].
    pub columns: Vec<Field>,
    /// "," ";" "\t" or " " (runs of spaces).
    pub delimiter: String,
    pub time_unit: TimeUnit,
    pub gyro_unit: GyroUnit,
    pub accel_unit: AccelUnit,
    /// Without a time column, sample k is at k / rate_hz (set from `live.rate_hz`).
    /// Magnetometer fields are in uT, temperature in degC.
    #[serde(skip)]
    pub rate_hz: f64,
}

impl Default for CsvFormat {
    fn default() -> Self {
        use Field::*;
        Self {
            columns: vec![T, Gx, Gy, Gz, Ax, Ay, Az],
            delimiter: ",".into(),
            time_unit: TimeUnit::Ms,
            gyro_unit: GyroUnit::DegPerS,
            accel_unit: AccelUnit::G,
            rate_hz: 100.0,
        }
    }
}

impl CsvFormat {
    pub fn validate(&self) -> Result<(), Invalid> {
        use Field::*;
        for need in [Gx, Gy, Gz, Ax, Ay, Az] {
            if self.columns.iter().filter(|c| **c == need).count() != 1 {
                return Err(Invalid::new(
                    "columns",
                    format!("needs each of gx gy gz ax ay az exactly once (check {need:?})"),
                ));
            }
        }
        for once in [T, Mx, My, Mz, Temp] {
            if self.columns.iter().filter(|c| **c == once).count() > 1 {
                return Err(Invalid::new("columns", format!("{once:?} appears twice")));
            }
        }
        let mags = [Mx, My, Mz]
            .iter()
            .filter(|m| self.columns.contains(m))
            .count();
        if mags != 0 && mags != 3 {
            return Err(Invalid::new("columns", "mx my mz go together"));
        }
        if ![",", ";", "\t", " "].contains(&self.delimiter.as_str()) {
            return Err(Invalid::new(
                "delimiter",
                format!(
                    "{:?} is not one of \",\" \";\" \"\\t\" \" \"",
                    self.delimiter
                ),
            ));
        }
        check_range("rate_hz", self.rate_hz, RATE_RANGE_HZ)
    }
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct CsvCounters {
    pub bytes: u64,
    pub lines: u64,
    pub samples: u64,
    /// Lines with the wrong number of fields or a field that is not a number.
    pub garbled: u64,
    /// Lines over 512 bytes, cut off.
    pub too_long: u64,
    /// Lines whose time did not advance (dropped as duplicates by the pipeline too).
    pub time_steps_back: u64,
}

#[derive(Debug, Clone)]
pub struct CsvDecoder {
    fmt: CsvFormat,
    line: Vec<u8>,
    overflow: bool,
    counters: CsvCounters,
    /// The first line's time (times are relative to it).
    t0: Option<f64>,
    last_t: Option<f64>,
    /// Offset added to times after a restart.
    t_offset: f64,
}

impl CsvDecoder {
    pub fn new(fmt: CsvFormat) -> Self {
        Self {
            fmt,
            line: Vec::with_capacity(128),
            overflow: false,
            counters: CsvCounters::default(),
            t0: None,
            last_t: None,
            t_offset: 0.0,
        }
    }

    pub fn counters(&self) -> CsvCounters {
        self.counters
    }

    /// After a reconnection: a partial line is dropped, and the next line's time
    /// continues from `t_s` (a board restarting its clock would otherwise jump back).
    pub fn restart(&mut self, t_s: f64) {
        self.line.clear();
        self.overflow = false;
        self.t0 = None;
        self.t_offset = t_s;
    }

    pub fn push(&mut self, bytes: &[u8], out: &mut Vec<ImuSample>) {
        self.counters.bytes += bytes.len() as u64;
        for &b in bytes {
            if b == b'\n' || b == b'\r' {
                if self.overflow {
                    self.counters.too_long += 1;
                    self.overflow = false;
                } else if !self.line.is_empty() {
                    let line = std::mem::take(&mut self.line);
                    self.counters.lines += 1;
                    match self.parse(&line) {
                        Some(s) => {
                            self.counters.samples += 1;
                            out.push(s);
                        }
                        None => self.counters.garbled += 1,
                    }
                    self.line = line;
                }
                self.line.clear();
            } else if self.line.len() >= MAX_LINE {
                self.overflow = true;
                self.line.clear();
            } else if !self.overflow {
                self.line.push(b);
            }
        }
    }

    fn parse(&mut self, line: &[u8]) -> Option<ImuSample> {
        let text = std::str::from_utf8(line).ok()?.trim();
        if text.is_empty() || text.starts_with('#') {
            return None;
        }
        let fields: Vec<&str> = if self.fmt.delimiter == " " {
            text.split_whitespace().collect()
        } else {
            text.split(self.fmt.delimiter.as_str())
                .map(str::trim)
                .collect()
        };
        if fields.len() != self.fmt.columns.len() {
            return None;
        }
        let mut g = Vector3::zeros();
        let mut a = Vector3::zeros();
        let mut m = Vector3::zeros();
        let mut has_m = false;
        let mut t = None;
        let mut temp = None;
        for (f, v) in self.fmt.columns.iter().zip(&fields) {
            if *f == Field::Skip {
                continue;
            }
            let x: f64 = v.parse().ok().filter(|x: &f64| x.is_finite())?;
            match f {
                Field::T => t = Some(x * self.fmt.time_unit.to_seconds()),
                Field::Gx => g.x = x,
                Field::Gy => g.y = x,
                Field::Gz => g.z = x,
                Field::Ax => a.x = x,
                Field::Ay => a.y = x,
                Field::Az => a.z = x,
                Field::Mx => (m.x, has_m) = (x, true),
                Field::My => m.y = x,
                Field::Mz => m.z = x,
                Field::Temp => temp = Some(x),
                Field::Skip => {}
            }
        }
        let gs = match self.fmt.gyro_unit {
            GyroUnit::RadPerS => 1.0,
            GyroUnit::DegPerS => std::f64::consts::PI / 180.0,
        };
        let asc = match self.fmt.accel_unit {
            AccelUnit::MPerS2 => 1.0,
            AccelUnit::G => STANDARD_GRAVITY,
        };
        let t_s = match t {
            Some(t) => {
                let t0 = *self.t0.get_or_insert(t);
                t - t0 + self.t_offset
            }
            None => self.counters.samples as f64 / self.fmt.rate_hz,
        };
        if self.last_t.is_some_and(|l| t_s <= l) {
            self.counters.time_steps_back += 1;
        }
        self.last_t = Some(t_s);
        Some(ImuSample {
            t_s,
            gyro_rps: g * gs,
            accel_mps2: a * asc,
            mag_ut: has_m.then_some(m),
            temp_c: temp,
        })
    }
}

/// One sample as a line in `fmt` (for `pdr feed`).
pub fn encode_line(s: &ImuSample, fmt: &CsvFormat) -> String {
    let gs = match fmt.gyro_unit {
        GyroUnit::RadPerS => 1.0,
        GyroUnit::DegPerS => 180.0 / std::f64::consts::PI,
    };
    let asc = match fmt.accel_unit {
        AccelUnit::MPerS2 => 1.0,
        AccelUnit::G => 1.0 / STANDARD_GRAVITY,
    };
    let m = s.mag_ut.unwrap_or_else(Vector3::zeros);
    let fields: Vec<String> = fmt
        .columns
        .iter()
        .map(|f| match f {
            Field::T => format!("{:.6}", s.t_s / fmt.time_unit.to_seconds()),
            Field::Gx => format!("{:.6}", s.gyro_rps.x * gs),
            Field::Gy => format!("{:.6}", s.gyro_rps.y * gs),
            Field::Gz => format!("{:.6}", s.gyro_rps.z * gs),
            Field::Ax => format!("{:.6}", s.accel_mps2.x * asc),
            Field::Ay => format!("{:.6}", s.accel_mps2.y * asc),
            Field::Az => format!("{:.6}", s.accel_mps2.z * asc),
            Field::Mx => format!("{:.3}", m.x),
            Field::My => format!("{:.3}", m.y),
            Field::Mz => format!("{:.3}", m.z),
            Field::Temp => format!("{:.2}", s.temp_c.unwrap_or(25.0)),
            Field::Skip => "0".into(),
        })
        .collect();
    let mut line = fields.join(fmt.delimiter.as_str());
    line.push_str("\r\n");
    line
}

/// The CSV line protocol in the registry.
pub struct Csv;

impl super::ProtocolImpl for Csv {
    fn device(&self) -> &'static str {
        "CSV serial IMU"
    }
    fn decoder(&self, s: &super::Settings) -> Box<dyn super::Decoder> {
        let mut f = s.csv.clone();
        f.rate_hz = s.rate_hz;
        Box::new(CsvDecoder::new(f))
    }
    fn encode(&self, sample: &ImuSample, s: &super::Settings) -> Vec<u8> {
        encode_line(sample, s.csv).into_bytes()
    }
    fn has_mag(&self, s: &super::Settings) -> bool {
        s.csv.columns.contains(&Field::Mx)
    }
    fn has_temp(&self, s: &super::Settings) -> bool {
        s.csv.columns.contains(&Field::Temp)
    }
}

impl super::Decoder for CsvDecoder {
    fn push(&mut self, bytes: &[u8], out: &mut Vec<super::Decoded>) {
        let mut v = Vec::new();
        CsvDecoder::push(self, bytes, &mut v);
        out.extend(v.into_iter().map(|sample| super::Decoded {
            sample,
            saturated: false,
        }));
    }
    fn restart(&mut self) {
        CsvDecoder::restart(self, 0.0);
    }
    fn counters(&self) -> super::Counters {
        let c = CsvDecoder::counters(self);
        super::Counters {
            bytes: c.bytes,
            frames: c.samples,
            garbled: c.garbled + c.too_long,
            ..super::Counters::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn lines(n: usize) -> String {
        (0..n)
            .map(|k| {
                format!(
                    "{},{},-0.5,0.25,0.01,0.02,1.0\r\n",
                    1000 + 10 * k,
                    k as f64 * 0.1
                )
            })
            .collect()
    }

    fn decode(bytes: &[u8], chunk: usize) -> (Vec<ImuSample>, CsvCounters) {
        let mut d = CsvDecoder::new(CsvFormat::default());
        let mut out = Vec::new();
        for c in bytes.chunks(chunk.max(1)) {
            d.push(c, &mut out);
        }
        (out, d.counters())
    }

    #[test]
    fn units_order_and_relative_time() {
        let (out, c) = decode(lines(3).as_bytes(), 5);
        assert_eq!(out.len(), 3);
        assert_eq!(c.garbled, 0);
        assert!((out[2].t_s - 0.02).abs() < 1e-12);
        assert!((out[1].gyro_rps.x - 0.1f64.to_radians()).abs() < 1e-12);
        assert!((out[0].accel_mps2.z - STANDARD_GRAVITY).abs() < 1e-12);
    }

    #[test]
    fn garbled_and_partial_lines_are_counted() {
        let text = format!(
            "{}1010,1,2\r\nhello world\r\n1020,x,0,0,0,0,1\r\n{}",
            lines(1),
            "1030,0,0"
        );
        let (out, c) = decode(text.as_bytes(), 3);
        assert_eq!(out.len(), 1);
        assert_eq!(c.garbled, 3);
        // The last partial line waits for its newline.
        assert_eq!(c.lines, 4);
    }

    #[test]
    fn endless_lines_are_cut_off() {
        let mut text = "1".repeat(5000);
        text.push('\n');
        text.push_str(&lines(2));
        let (out, c) = decode(text.as_bytes(), 100);
        assert_eq!(out.len(), 2);
        assert_eq!(c.too_long, 1);
    }

    #[test]
    fn encode_decode_round_trip() {
        let fmt = CsvFormat::default();
        let s = ImuSample::new(
            0.0,
            Vector3::new(0.1, -0.2, 0.3),
            Vector3::new(1.0, 2.0, 9.8),
        );
        let (out, _) = decode(encode_line(&s, &fmt).as_bytes(), 64);
        assert!((out[0].gyro_rps - s.gyro_rps).norm() < 1e-6);
        assert!((out[0].accel_mps2 - s.accel_mps2).norm() < 1e-5);
    }

    proptest! {
        #[test]
        fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..3000),
                                       chunk in 1usize..50) {
            let (_o, c) = decode(&bytes, chunk);
            prop_assert_eq!(c.bytes, bytes.len() as u64);
        }

        #[test]
        fn any_chunking_gives_the_same_samples(chunk in 1usize..200) {
            let text = lines(50);
            let (whole, _) = decode(text.as_bytes(), text.len());
            let (split, _) = decode(text.as_bytes(), chunk);
            prop_assert_eq!(whole, split);
        }
    }
}
