//! Receiver output to fixes: gpsd's JSON reports (TPV, SKY) and NMEA 0183 sentences
//! (GGA, GSA, GST, RMC, through the `nmea` crate). Each parser is fed one line at a
//! time and gives a fix when a line completes one; bad lines are counted, never fatal.

use chrono::{Datelike, Timelike};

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
}

impl LineCounters {
    /// A fix as read: kept when its values can be meant, else counted as invalid.
    fn take(&mut self, f: GnssFix) -> Option<GnssFix> {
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
}

impl GpsdParser {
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

/// NMEA 0183: a fix on each GGA, with the mode of the last GSA, the accuracy of the
/// last GST of the same second and the date of the last RMC.
#[derive(Debug, Default)]
pub struct NmeaParser {
    pub counters: LineCounters,
    mode: Option<FixMode>,
    /// (UTC seconds of the day, lat, lon, alt sigma) of the last GST.
    gst: Option<(f64, f64, f64, Option<f64>)>,
    /// Days since 1970 of the last RMC.
    date_days: Option<i64>,
}

fn seconds_of_day(t: &chrono::NaiveTime) -> f64 {
    f64::from(t.num_seconds_from_midnight()) + f64::from(t.nanosecond()) * 1e-9
}

impl NmeaParser {
    pub fn line(&mut self, line: &str) -> Option<GnssFix> {
        let line = line.trim();
        if line.is_empty() {
            return None;
        }
        self.counters.lines += 1;
        let parsed = match nmea::parse_str(line) {
            Ok(p) => p,
            Err(nmea::Error::ChecksumMismatch { .. }) => {
                self.counters.bad_checksums += 1;
                return None;
            }
            // A sentence this parser does not read (GSV, VTG, ...) is no error.
            Err(nmea::Error::Unsupported(_)) | Err(nmea::Error::DisabledSentence) => return None,
            Err(_) => {
                self.counters.garbled += 1;
                return None;
            }
        };
        match parsed {
            nmea::ParseResult::GSA(_) => {
                // The crate checked the sentence; its fix mode (the third field: 1, 2
                // or 3) is not public in it.
                let m = line.split(',').nth(2).and_then(|f| f.parse::<i64>().ok());
                self.mode = Some(FixMode::from_number(m.unwrap_or(0)));
                None
            }
            nmea::ParseResult::GST(g) => {
                if let (Some(t), Some(la), Some(lo)) = (g.time, g.lat_sd, g.long_sd) {
                    self.gst = Some((
                        seconds_of_day(&t),
                        f64::from(la),
                        f64::from(lo),
                        g.alt_sd.map(f64::from),
                    ));
                }
                None
            }
            nmea::ParseResult::RMC(r) => {
                if let Some(d) = r.fix_date {
                    let epoch = chrono::NaiveDate::from_ymd_opt(1970, 1, 1)?;
                    self.date_days = Some((d - epoch).num_days());
                    let _ = d.year();
                }
                None
            }
            nmea::ParseResult::GGA(g) => {
                let (Some(lat), Some(lon)) = (g.latitude, g.longitude) else {
                    // No position yet: the receiver is searching.
                    self.mode = Some(FixMode::NoFix);
                    return None;
                };
                let mut f = fix(lat, lon);
                let valid = !matches!(g.fix_type, None | Some(nmea::sentences::FixType::Invalid));
                f.sats = g.fix_satellites;
                f.hdop = g.hdop.map(f64::from);
                f.height_m = match (g.altitude, g.geoid_separation) {
                    (Some(a), Some(n)) => Some(f64::from(a) + f64::from(n)),
                    (Some(a), None) => Some(f64::from(a)),
                    _ => None,
                };
                f.mode = match (valid, self.mode) {
                    (false, _) => FixMode::NoFix,
                    (true, Some(m)) => m,
                    (true, None) if f.height_m.is_some() && f.sats.is_some_and(|n| n >= 4) => {
                        FixMode::ThreeD
                    }
                    (true, None) => FixMode::TwoD,
                };
                if let Some(t) = g.fix_time {
                    let sod = seconds_of_day(&t);
                    f.utc_s = self.date_days.map(|d| d as f64 * 86_400.0 + sod);
                    if let Some((gt, la, lo, alt)) = self.gst
                        && (gt - sod).abs() <= 1.5
                    {
                        f.eph_m = Some(la.hypot(lo));
                        f.epv_m = alt;
                    }
                }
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
    fn nmea_epoch_with_gst_and_bad_lines() {
        let mut p = NmeaParser::default();
        let lines = [
            "$GPRMC,030719.000,A,3747.0873,S,17518.8938,E,0.69,181.39,311214,,,A*7D",
            "$GPGSA,A,3,17,28,06,01,30,20,26,13,,,,,1.8,1.1,1.5*33",
            "$GPGGA,030719.000,3747.0873,S,17518.8938,E,1,08,1.1,59.9,M,23.7,M,,0000*7D",
            "$GPGGA,030719.000,3747.0873,S,17518.8938,E,1,08,1.1,59.9,M,23.7,M,,0000*7E",
            "\u{1}\u{2}garbage$$",
        ];
        let fixes: Vec<GnssFix> = lines.iter().filter_map(|l| p.line(l)).collect();
        assert_eq!(fixes.len(), 1);
        let f = fixes[0];
        assert!((f.lat_deg + 37.784_788).abs() < 1e-5 && (f.lon_deg - 175.314_897).abs() < 1e-5);
        assert_eq!((f.mode, f.sats), (FixMode::ThreeD, Some(8)));
        assert!((f.height_m.unwrap() - 83.6).abs() < 1e-3);
        // 2014-12-31T03:07:19Z
        assert_eq!(f.utc_s, Some(1_419_995_239.0));
        assert_eq!(p.counters.bad_checksums, 1);
        assert_eq!(p.counters.garbled, 1);
    }

    #[test]
    fn fixes_no_receiver_can_mean_are_counted_never_given() {
        // A GGA whose checksum is right, at 99 deg 59' N, 181 deg 59' W.
        let mut p = NmeaParser::default();
        let gga = "$GPGGA,030719.000,9959.0000,N,18159.0000,W,1,08,1.1,59.9,M,23.7,M,,0000*71";
        assert!(p.line(gga).is_none());
        assert_eq!(
            (
                p.counters.invalid,
                p.counters.bad_checksums,
                p.counters.fixes
            ),
            (1, 0, 0)
        );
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
