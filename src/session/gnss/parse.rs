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
pub(super) fn fix(lat: f64, lon: f64) -> GnssFix {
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
/// gpsd's error model for receivers that give no estimate of their own: `eph` is HDOP
/// times these, m at 95 % (`P_UERE_NO_DGPS`, `P_UERE_WITH_DGPS` in its
/// `libgpsd_core.c`).
const GPSD_P_UERE_M: f64 = 19.0;
const GPSD_P_UERE_DGPS_M: f64 = 4.75;
/// The receivers a gpsd may name that are kept (gpsd serves a handful; a forged stream
/// of DEVICE reports must not grow the list without end).
const MAX_DEVICES: usize = 64;

/// gpsd's JSON watch stream.
///
/// gpsd reports an epoch several times as its sentences come in; the fix given is the
/// epoch's last report, handed on when the next epoch's first comes or gpsd goes quiet
/// ([`GpsdParser::flush`]), as the NMEA reader decides an epoch once its sentences are
/// in. A report of no fix with the time of a fix held is not that epoch's (gpsd keeps
/// the last time when an RMC says V).
///
/// One accuracy model for both ways of reading a receiver: a fix's accuracy is the
/// receiver's own estimate (an NMEA GST; the TPV's `eph` of a receiver gpsd reads in
/// its binary protocol), else its HDOP times `nav.gnss.uere_m`. For a receiver gpsd
/// reads as NMEA (its DEVICE report's driver), the TPV's `eph` is gpsd's own HDOP
/// model (HDOP times 19 m at 95 %), not the receiver's: it is not used, and the GST
/// report of the epoch is.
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
    /// Receivers gpsd reads as NMEA (their DEVICE reports).
    nmea_devices: Vec<String>,
    /// The last GST report: its time, and the horizontal and vertical 1-sigma, m.
    gst: Option<(Option<String>, Option<f64>, Option<f64>)>,
    /// The epoch's last report so far: its time (or none), its device, and its fix.
    held: Option<Held>,
}

#[derive(Debug, Clone)]
struct Held {
    /// gpsd's status is DGPS (its model's UERE is smaller).
    dgps: bool,
    time: Option<String>,
    device: Option<String>,
    fix: Option<GnssFix>,
}

impl GpsdParser {
    /// A parser reading the receiver `device` of a gpsd (`None`: the first with a fix).
    pub fn reading(device: Option<String>) -> Self {
        Self {
            device,
            ..Self::default()
        }
    }

    /// gpsd went quiet: the epoch it was reporting is complete.
    pub fn flush(&mut self) -> Option<GnssFix> {
        let h = self.held.take()?;
        self.finish(h)
    }

    fn finish(&mut self, h: Held) -> Option<GnssFix> {
        let mut f = h.fix?;
        (f.sats, f.hdop) = self.sky;
        // No fix is made from no satellites: a count of 0 with one is no count (gpsd
        // says 0 for receivers whose GSA it cannot read).
        f.sats = f.sats.filter(|n| *n > 0);
        let nmea = h
            .device
            .as_ref()
            .is_some_and(|d| self.nmea_devices.contains(d));
        if nmea {
            // No SKY with an HDOP (a receiver without GSV): the HDOP gpsd's model made
            // its eph from.
            if f.hdop.is_none() {
                let uere = if h.dgps {
                    GPSD_P_UERE_DGPS_M
                } else {
                    GPSD_P_UERE_M
                };
                f.hdop = f
                    .eph_m
                    .map(|e| e / GPSD_EPH_TO_SIGMA / uere)
                    .filter(|d| *d > 0.0);
            }
            // gpsd's HDOP model, not the receiver's estimate: the GST's, if any.
            (f.eph_m, f.epv_m) = match &self.gst {
                Some((t, eh, ev)) if t.is_some() && *t == h.time => (*eh, *ev),
                _ => (None, None),
            };
        }
        self.counters.take(f)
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
        let text = |k: &str| v.get(k).and_then(|x| x.as_str()).map(String::from);
        let device_report = |d: &serde_json::Value, list: &mut Vec<String>| {
            let path = d.get("path").and_then(|x| x.as_str());
            let driver = d.get("driver").and_then(|x| x.as_str());
            // The receivers gpsd reads as NMEA, as it last said (a device it identified
            // again under another driver leaves the list); at most a few dozen kept.
            if let (Some(p), Some(drv)) = (path, driver) {
                list.retain(|x| x != p);
                if drv.starts_with("NMEA") {
                    if list.len() >= MAX_DEVICES {
                        list.remove(0);
                    }
                    list.push(p.to_string());
                }
            }
        };
        match v.get("class").and_then(|c| c.as_str()) {
            Some("VERSION") => {
                self.version = text("release");
                None
            }
            Some("DEVICE") => {
                device_report(&v, &mut self.nmea_devices);
                None
            }
            Some("DEVICES") => {
                for d in v
                    .get("devices")
                    .and_then(|d| d.as_array())
                    .into_iter()
                    .flatten()
                {
                    device_report(d, &mut self.nmea_devices);
                }
                None
            }
            Some("GST") => {
                let h = match (num("lat"), num("lon")) {
                    (Some(a), Some(b)) if a >= 0.0 && b >= 0.0 => Some(a.hypot(b)),
                    _ => None,
                };
                self.gst = Some((text("time"), h, num("alt").filter(|a| *a >= 0.0)));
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
                let device = text("device");
                // Two receivers on one gpsd: one is read (the one named, else the
                // first with a fix), never a mix of both.
                if let Some(d) = &device {
                    let want = self.device.as_ref().or(self.locked.as_ref());
                    match want {
                        Some(w) if w != d => {
                            self.counters.other_device += 1;
                            return None;
                        }
                        None if num("mode").is_some_and(|m| m >= 2.0) => {
                            self.locked = Some(d.clone());
                        }
                        _ => {}
                    }
                }
                let time = text("time");
                // gpsd's status 5, 6 (dead reckoning) and 8 (simulator): no position
                // from satellites.
                let not_satellite = matches!(num("status").map(|s| s as i64), Some(5 | 6 | 8));
                if not_satellite {
                    self.counters.not_satellite += 1;
                }
                let fix = match (num("lat"), num("lon")) {
                    (Some(lat), Some(lon)) if !not_satellite => {
                        let mut f = fix(lat, lon);
                        f.mode = FixMode::from_number(num("mode").map_or(0, |m| m as i64));
                        f.utc_s = time.as_deref().and_then(crate::walk::time::parse_iso);
                        f.height_m = num("altHAE").or_else(|| num("alt"));
                        f.eph_m = num("eph")
                            .or_else(|| Some(num("epx")?.hypot(num("epy")?)))
                            .map(|e| e * GPSD_EPH_TO_SIGMA);
                        f.epv_m = num("epv").map(|e| e * GPSD_EPV_TO_SIGMA);
                        Some(f).filter(|f| matches!(f.mode, FixMode::TwoD | FixMode::ThreeD))
                    }
                    _ => None,
                };
                let same_epoch = self.held.as_ref().is_some_and(|h| {
                    h.device == device
                        && match (&h.time, &time, &h.fix, &fix) {
                            (Some(a), Some(b), _, _) => a == b,
                            // Untimed and then timed at one place: gpsd reported the
                            // epoch before its date came (GGA before RMC), then with it.
                            (None, _, Some(a), Some(b)) => {
                                a.lat_deg == b.lat_deg && a.lon_deg == b.lon_deg
                            }
                            // A withdrawal of an untimed fix.
                            (None, None, Some(_), None) => true,
                            _ => false,
                        }
                });
                if same_epoch {
                    if let Some(h) = self.held.as_mut()
                        && (fix.is_some() || h.time.is_none() || not_satellite)
                    {
                        h.fix = fix;
                        h.time = h.time.take().or(time);
                    }
                    return None;
                }
                let done = self.held.take().and_then(|h| self.finish(h));
                let dgps = num("status").is_some_and(|s| s as i64 == 2);
                self.held = Some(Held {
                    dgps,
                    time,
                    device,
                    fix,
                });
                done
            }
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One report, as its own epoch: the fix it gives once gpsd goes quiet.
    fn epoch(p: &mut GpsdParser, line: &str) -> Option<GnssFix> {
        assert!(p.line(line).is_none(), "a fix before the epoch ended");
        p.flush()
    }

    #[test]
    fn fixes_no_receiver_can_mean_are_counted_never_given() {
        // gpsd: a 309-digit latitude, a latitude of 95.5, a SKY of 5000 satellites.
        let mut g = GpsdParser::default();
        let lat309 = format!(
            r#"{{"class":"TPV","mode":3,"lat":{},"lon":11.5}}"#,
            "9".repeat(309)
        );
        assert!(epoch(&mut g, &lat309).is_none());
        assert!(epoch(&mut g, r#"{"class":"TPV","mode":3,"lat":95.5,"lon":11.5}"#).is_none());
        assert!(g.line(r#"{"class":"SKY","uSat":5000}"#).is_none());
        let f = epoch(
            &mut g,
            r#"{"class":"TPV","mode":3,"lat":48.1,"lon":11.5,"eph":4.9}"#,
        )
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
        assert!(epoch(&mut p, &tpv("/dev/ttyUSB0", 48.1, 1)).is_some());
        assert!(epoch(&mut p, &tpv("/dev/ttyACM0", -33.9, 1)).is_none());
        assert!(epoch(&mut p, &tpv("/dev/ttyUSB0", 48.1, 8)).is_none());
        assert!(epoch(&mut p, &tpv("/dev/ttyUSB0", 48.1, 6)).is_none());
        assert_eq!((p.counters.other_device, p.counters.not_satellite), (1, 2));
        // The one named in the config, whichever comes first.
        let mut p = GpsdParser::reading(Some("/dev/ttyACM0".into()));
        assert!(epoch(&mut p, &tpv("/dev/ttyUSB0", 48.1, 1)).is_none());
        assert!(epoch(&mut p, &tpv("/dev/ttyACM0", -33.9, 2)).is_some());
    }

    #[test]
    fn gpsd_tpv_and_sky() {
        let mut p = GpsdParser::default();
        assert!(p.line(r#"{"class":"VERSION","release":"3.22"}"#).is_none());
        assert!(p.line(r#"{"class":"SKY","hdop":0.9,"satellites":[{"used":true},{"used":true},{"used":false}]}"#).is_none());
        let f = epoch(&mut p, r#"{"class":"TPV","mode":3,"time":"2014-12-31T03:07:19.000Z","lat":-37.7,"lon":175.3,"altHAE":83.6,"eph":4.9,"epv":3.92}"#).unwrap();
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

    #[test]
    fn gpsd_gives_an_epoch_once_with_the_receivers_own_accuracy() {
        let mut p = GpsdParser::default();
        let dev = r#"{"class":"DEVICE","path":"/dev/ttyUSB0","driver":"NMEA0183"}"#;
        let tpv = |t: &str, mode: u8| {
            format!(
                r#"{{"class":"TPV","device":"/dev/ttyUSB0","mode":{mode},"time":"2014-12-31T03:07:{t}.000Z","lat":-37.7,"lon":175.3,"eph":51.7}}"#
            )
        };
        assert!(p.line(dev).is_none());
        // Three reports of one epoch, and its GST: one fix, at the next epoch.
        assert!(p.line(&tpv("19", 2)).is_none());
        assert!(p.line(&tpv("19", 3)).is_none());
        assert!(p.line(&tpv("19", 3)).is_none());
        let gst = r#"{"class":"GST","device":"/dev/ttyUSB0","time":"2014-12-31T03:07:19.000Z","lat":0.3,"lon":0.4,"alt":0.9}"#;
        assert!(p.line(gst).is_none());
        let f = p.line(&tpv("20", 3)).unwrap();
        // The GST's 0.5 m, not gpsd's HDOP model (51.7 m at 95 %).
        assert_eq!(
            (f.mode, f.eph_m, f.epv_m),
            (FixMode::ThreeD, Some(0.5), Some(0.9))
        );
        // No GST in this epoch: no estimate of the receiver's (HDOP times UERE, later).
        let f = p.flush().unwrap();
        assert_eq!((f.utc_s, f.eph_m), (Some(1_419_995_240.0), None));
        // A report of no fix with a fix's time is a later epoch's (an RMC saying V).
        assert!(p.line(&tpv("21", 3)).is_none());
        assert!(p.line(r#"{"class":"TPV","device":"/dev/ttyUSB0","mode":1,"time":"2014-12-31T03:07:21.000Z"}"#).is_none());
        assert!(p.flush().is_some_and(|f| f.mode == FixMode::ThreeD));
        assert_eq!(p.counters.fixes, 3);
    }

    #[test]
    fn the_receivers_read_as_nmea_are_as_gpsd_last_said_and_bounded() {
        let mut g = GpsdParser::default();
        let dev = |path: &str, driver: &str| {
            format!(r#"{{"class":"DEVICE","path":"{path}","driver":"{driver}"}}"#)
        };
        assert!(g.line(&dev("/dev/ttyUSB0", "NMEA0183")).is_none());
        assert_eq!(g.nmea_devices, ["/dev/ttyUSB0"]);
        // Identified again as a u-blox: no longer NMEA.
        assert!(g.line(&dev("/dev/ttyUSB0", "u-blox")).is_none());
        assert!(g.nmea_devices.is_empty());
        // A stream of forged DEVICE reports keeps at most MAX_DEVICES, the newest.
        for k in 0..1000 {
            let _ = g.line(&dev(&format!("/dev/x{k}"), "NMEA0183"));
        }
        assert_eq!(g.nmea_devices.len(), MAX_DEVICES);
        assert_eq!(g.nmea_devices.last().map(String::as_str), Some("/dev/x999"));
    }
}
