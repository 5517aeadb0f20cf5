//! Receiver output to fixes: gpsd's JSON reports (TPV, SKY) here, NMEA 0183 in
//! [`super::epoch`]. Each parser is fed one line at a time and gives a fix when a line
//! completes one; bad lines are counted, never fatal.

use crate::nav::{FixMode, GnssFix};

/// What the lines so far looked like.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct LineCounters {
    pub lines: u64,
    /// Lines that were not a sentence or report (garbage, cut short).
    pub garbled: u64,
    /// NMEA sentences whose checksum was wrong.
    pub bad_checksums: u64,
    /// Fixes whose values no receiver can mean (a latitude of 1000, 5000
    /// satellites): counted here, never used or recorded.
    pub invalid: u64,
    pub fixes: u64,
    /// NMEA: sentences read (any type), epochs decided, epochs without a fix, and
    /// epochs that were simulator output or dead reckoning (no satellite position;
    /// on gpsd, TPVs of such a status).
    pub sentences: u64,
    pub epochs: u64,
    pub no_fix: u64,
    pub not_satellite: u64,
    /// gpsd: reports of another receiver than the one read.
    pub other_device: u64,
}

impl LineCounters {
    /// A fix as read: kept when its values can be meant, else counted as invalid.
    pub(super) fn take(&mut self, f: GnssFix) -> Option<GnssFix> {
        match f.check() {
            Ok(()) => {
                self.fixes += 1;
                Some(f)
            }
            Err(e) => {
                self.invalid += 1;
                tracing::debug!("GNSS fix refused as read: {e}");
                None
            }
        }
    }

    /// "garbled 2, bad checksum 1, invalid 3" (what went wrong, or "no bad lines").
    pub fn describe_bad(&self) -> String {
        let parts: Vec<String> = [
            ("garbled", self.garbled),
            ("bad checksum", self.bad_checksums),
            ("invalid", self.invalid),
            ("simulated or dead reckoning", self.not_satellite),
            ("another receiver's", self.other_device),
        ]
        .iter()
        .filter(|(_, n)| *n > 0)
        .map(|(k, n)| format!("{k} {n}"))
        .collect();
        if parts.is_empty() {
            "no bad lines".into()
        } else {
            parts.join(", ")
        }
    }
}

/// A fix as the receiver gives it: its time on the IMU's clock is set on arrival.
fn fix(lat: f64, lon: f64) -> GnssFix {
    GnssFix {
        t_s: f64::NAN,
        utc_s: None,
        lat_deg: lat,
        lon_deg: lon,
        height_m: None,
        eph_m: None,
        epv_m: None,
        hdop: None,
        mode: FixMode::Unknown,
        sats: None,
    }
}

/// gpsd's error estimates (`eph`, `epv`, `epx`, `epy`) are at 95 % confidence; fixes
/// carry 1 sigma (2-D 95 % is 2.45 sigma, 1-D 1.96).
const GPSD_EPH_TO_SIGMA: f64 = 1.0 / 2.45;
const GPSD_EPV_TO_SIGMA: f64 = 1.0 / 1.96;

/// gpsd's JSON watch stream.
#[derive(Debug, Default)]
pub struct GpsdParser {
    pub counters: LineCounters,
    /// Satellites used and HDOP, from the last SKY report.
    sky: (Option<u32>, Option<f64>),
    /// gpsd's version, from its VERSION report.
    pub version: Option<String>,
    /// The receiver to read (`gnss.device`); `None`: the first that gives a fix.
    pub device: Option<String>,
    locked: Option<String>,
}

impl GpsdParser {
    /// A parser reading the receiver `device` of a gpsd (`None`: the first with a fix).
    pub fn reading(device: Option<String>) -> Self {
        Self {
            device,
            ..Self::default()
        }
    }

    pub fn line(&mut self, line: &str) -> Option<GnssFix> {
        self.counters.lines += 1;
        let Ok(v) = serde_json::from_str::<serde_json::Value>(line.trim()) else {
            self.counters.garbled += 1;
            return None;
        };
        let num = |k: &str| {
            v.get(k)
                .and_then(serde_json::Value::as_f64)
                .filter(|x| x.is_finite())
        };
        match v.get("class").and_then(|c| c.as_str()) {
            Some("VERSION") => {
                self.version = v.get("release").and_then(|r| r.as_str()).map(String::from);
                None
            }
            Some("SKY") => {
                let used = num("uSat")
                    .map(|u| u.clamp(0.0, f64::from(u32::MAX)) as u32)
                    .or_else(|| {
                        v.get("satellites").and_then(|s| s.as_array()).map(|a| {
                            a.iter()
                                .filter(|s| s.get("used").and_then(|u| u.as_bool()) == Some(true))
                                .count() as u32
                        })
                    });
                let hdop = num("hdop");
                if used.is_some_and(|n| n > crate::nav::gnss::MAX_SATS)
                    || hdop.is_some_and(|h| !(0.0..=1.0e6).contains(&h))
                {
                    // A report no receiver can mean: its figures are not used.
                    self.counters.invalid += 1;
                    return None;
                }
                self.sky = (used.or(self.sky.0), hdop.or(self.sky.1));
                None
            }
            Some("TPV") => {
                // Two receivers on one gpsd: one is read (the one named, else the
                // first with a fix), never a mix of both.
                if let Some(d) = v.get("device").and_then(|d| d.as_str()) {
                    let want = self.device.as_ref().or(self.locked.as_ref());
                    match want {
                        Some(w) if w != d => {
                            self.counters.other_device += 1;
                            return None;
                        }
                        None if num("mode").is_some_and(|m| m >= 2.0) => {
                            self.locked = Some(d.to_string());
                        }
                        _ => {}
                    }
                }
                // gpsd's status 5, 6 (dead reckoning) and 8 (simulator): no position
                // from satellites.
                if matches!(num("status").map(|s| s as i64), Some(5 | 6 | 8)) {
                    self.counters.not_satellite += 1;
                    return None;
                }
                let (lat, lon) = (num("lat")?, num("lon")?);
                let mut f = fix(lat, lon);
                f.mode = FixMode::from_number(num("mode").map_or(0, |m| m as i64));
                f.utc_s = v
                    .get("time")
                    .and_then(|t| t.as_str())
                    .and_then(crate::walk::time::parse_iso);
                f.height_m = num("altHAE").or_else(|| num("alt"));
                f.eph_m = num("eph")
                    .or_else(|| Some(num("epx")?.hypot(num("epy")?)))
                    .map(|e| e * GPSD_EPH_TO_SIGMA);
                f.epv_m = num("epv").map(|e| e * GPSD_EPV_TO_SIGMA);
                (f.sats, f.hdop) = self.sky;
                self.counters.take(f)
            }
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fixes_no_receiver_can_mean_are_counted_never_given() {
        // gpsd: a 309-digit latitude, a latitude of 95.5, a SKY of 5000 satellites.
        let mut g = GpsdParser::default();
        let lat309 = format!(
            r#"{{"class":"TPV","mode":3,"lat":{},"lon":11.5}}"#,
            "9".repeat(309)
        );
        assert!(g.line(&lat309).is_none());
        assert!(
            g.line(r#"{"class":"TPV","mode":3,"lat":95.5,"lon":11.5}"#)
                .is_none()
        );
        assert!(g.line(r#"{"class":"SKY","uSat":5000}"#).is_none());
        let f = g
            .line(r#"{"class":"TPV","mode":3,"lat":48.1,"lon":11.5,"eph":4.9}"#)
            .unwrap();
        assert_eq!(f.sats, None);
        // The 309 digits are past what a JSON number can hold here: a garbled line.
        assert_eq!((g.counters.invalid, g.counters.garbled), (2, 1));
        assert_eq!(g.counters.describe_bad(), "garbled 1, invalid 2");
    }

    #[test]
    fn gpsd_reads_one_receiver_and_no_simulator() {
        let mut p = GpsdParser::default();
        let tpv = |dev: &str, lat: f64, status: u8| {
            format!(
                r#"{{"class":"TPV","device":"{dev}","status":{status},"mode":3,"lat":{lat},"lon":11.5}}"#
            )
        };
        // The first receiver with a fix is read; the other is counted, never mixed.
        assert!(p.line(&tpv("/dev/ttyUSB0", 48.1, 1)).is_some());
        assert!(p.line(&tpv("/dev/ttyACM0", -33.9, 1)).is_none());
        assert!(p.line(&tpv("/dev/ttyUSB0", 48.1, 8)).is_none());
        assert!(p.line(&tpv("/dev/ttyUSB0", 48.1, 6)).is_none());
        assert_eq!((p.counters.other_device, p.counters.not_satellite), (1, 2));
        // The one named in the config, whichever comes first.
        let mut p = GpsdParser::reading(Some("/dev/ttyACM0".into()));
        assert!(p.line(&tpv("/dev/ttyUSB0", 48.1, 1)).is_none());
        assert!(p.line(&tpv("/dev/ttyACM0", -33.9, 2)).is_some());
    }

    #[test]
    fn gpsd_tpv_and_sky() {
        let mut p = GpsdParser::default();
        assert!(p.line(r#"{"class":"VERSION","release":"3.22"}"#).is_none());
        assert!(p.line(r#"{"class":"SKY","hdop":0.9,"satellites":[{"used":true},{"used":true},{"used":false}]}"#).is_none());
        let f = p
            .line(r#"{"class":"TPV","mode":3,"time":"2014-12-31T03:07:19.000Z","lat":-37.7,"lon":175.3,"altHAE":83.6,"eph":4.9,"epv":3.92}"#)
            .unwrap();
        assert_eq!(
            (f.mode, f.sats, f.hdop),
            (FixMode::ThreeD, Some(2), Some(0.9))
        );
        assert!((f.eph_m.unwrap() - 2.0).abs() < 1e-9 && (f.epv_m.unwrap() - 2.0).abs() < 1e-9);
        assert_eq!(f.utc_s, Some(1_419_995_239.0));
        assert!(p.line("{not json").is_none());
        assert_eq!(p.counters.garbled, 1);
        assert_eq!(p.version.as_deref(), Some("3.22"));
    }
}
