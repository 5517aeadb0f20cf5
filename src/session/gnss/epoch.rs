//! NMEA sentences to fixes, an epoch at a time, as gpsd decides them.
//!
//! A receiver sends each solution as a burst of sentences (GGA, RMC, GSA, GSV, ...,
//! in an order of its own, any talker). They are gathered into one epoch by their
//! time of day; the epoch is decided once its sentences are in: when a sentence of the
//! next time arrives, when the sentence that ended the last two epochs arrives (the
//! receiver's cycle end, learned), or when the receiver goes quiet ([`NmeaParser::flush`]).
//! Sentences without a time (GSA) belong to the epoch they are sent in.
//!
//! The fix mode is gpsd's (`driver_nmea0183.c`), so a receiver is judged the same
//! whether pdr reads it or gpsd does: each sentence of the epoch sets the mode in the
//! order the receiver sent them, and what stands once all are in is the epoch's:
//! - GGA: quality 0 or no position: no fix; a position: 2-D, 3-D with an altitude and
//!   at least 4 satellites (a GP/GN GGA with fewer than 3: no fix).
//! - GNS: likewise, from its mode characters (all `N`: no fix).
//! - RMC, GLL: status `V`: no fix; `A`: 2-D, 3-D when the receiver has given an
//!   altitude or a GSA lists more than 3 satellites.
//! - GSA: its satellites count for RMC and GLL; its own mode is not used (in gpsd
//!   it never outlasts the GGA of the same epoch).
//!
//! Simulator output (GGA quality 8, mode `S`) and dead reckoning (quality 6, mode `E`)
//! are not positions from satellites: such an epoch gives no fix (counted).
//!
//! The date is the epoch's own (RMC or ZDA of the same time), else the last one given,
//! a day later when the time of day has wrapped past midnight since. An epoch with no
//! date known yet gives a fix without UTC.

use super::parse::LineCounters;
use super::sentence::{self, Bad, Days, Position, Sentence, Solution, TimeOfDay};
use crate::nav::{FixMode, GnssFix};

/// A sentence's name for cycle-end learning: talker and type (`GPRMC`); a GSV is the
/// cycle's end only as its last part.
type SentenceId = String;

#[derive(Debug, Clone, Default)]
struct Epoch {
    time: Option<TimeOfDay>,
    date: Option<Days>,
    /// The sentences in the order they came.
    sentences: Vec<(String, Sentence)>,
    /// The sentences' names, and the last one's with how many of it came before.
    seen: Vec<SentenceId>,
    last: Option<SentenceId>,
}

/// NMEA 0183 to fixes; see the module's comment.
#[derive(Debug, Default)]
pub struct NmeaParser {
    pub counters: LineCounters,
    open: Option<Epoch>,
    /// Sentences without a time since the last epoch was decided: the next epoch's.
    pending: Vec<(String, Sentence)>,
    /// The time of the last epoch decided (a late sentence of it is dropped).
    last_time: Option<TimeOfDay>,
    /// The sentence that ended the last epoch, and the one learned as the cycle's end.
    last_ender: Option<SentenceId>,
    ender: Option<SentenceId>,
    /// The last date given, and the time of day it was given at.
    date: Option<(Days, TimeOfDay)>,
    /// What gpsd keeps between epochs: an altitude was given, the satellites the last
    /// GSA listed, and the last epoch's mode.
    altitude_known: bool,
    gsa_used: u32,
    last_mode: FixMode,
    /// The last fix's HDOP and satellites: an epoch of RMC or GLL alone (which give
    /// neither) has them, as gpsd keeps them, until an epoch without a fix.
    last_hdop: Option<f64>,
    last_sats: Option<u32>,
}

impl NmeaParser {
    /// One line from the receiver: the fixes of the epochs it completes.
    pub fn line(&mut self, line: &str) -> Vec<GnssFix> {
        let mut out = Vec::new();
        let line = line.trim();
        if line.is_empty() {
            return out;
        }
        self.counters.lines += 1;
        let frame = match sentence::frame(line) {
            Ok(f) => f,
            Err(Bad::Garbled) => {
                self.counters.garbled += 1;
                return out;
            }
            Err(Bad::Checksum) => {
                self.counters.bad_checksums += 1;
                return out;
            }
        };
        self.counters.sentences += 1;
        let s = Sentence::read(&frame);
        let id = match (&s, frame.kind) {
            (_, "GSV") if frame.fields.first() != frame.fields.get(1) => {
                format!("{}GSV-part", frame.talker)
            }
            _ => format!("{}{}", frame.talker, frame.kind),
        };
        let time = match &s {
            Sentence::Gga(p) | Sentence::Gns(p) | Sentence::Rmc(p, _) | Sentence::Gll(p) => p.time,
            _ => None,
        };
        if let Some(t) = time {
            if self
                .open
                .as_ref()
                .is_some_and(|e| e.time.is_some_and(|o| o != t))
            {
                // The next epoch began: the open one is complete.
                self.close(&mut out, false);
            }
            if self.open.is_none() && self.last_time == Some(t) {
                // A sentence of an epoch already decided: the cycle's end was learned
                // wrong (a receiver whose last sentence varies). Not learned now.
                self.ender = None;
                return out;
            }
            let e = self.open.get_or_insert_with(Epoch::default);
            e.time = Some(t);
            e.sentences.append(&mut self.pending);
        }
        if let Sentence::Zda {
            time: Some(t),
            date: Some(d),
        } = s
        {
            self.date = Some((d, t));
        }
        if let Sentence::Rmc(Position { time: Some(t), .. }, Some(dmy)) = s
            && let Some(d) = sentence::rmc_days(dmy)
        {
            self.date = Some((d, t));
        }
        let dated_now = matches!(
            s,
            Sentence::Zda { date: Some(_), .. } | Sentence::Rmc(_, Some(_))
        );
        let mut pushed = false;
        match self.open.as_mut() {
            Some(e) => {
                let same_time = match &s {
                    Sentence::Zda { time, .. } | Sentence::Gst { time, .. } => {
                        time.is_none() || *time == e.time
                    }
                    _ => true,
                };
                if same_time {
                    if dated_now && self.date.is_some_and(|(_, t)| Some(t) == e.time) {
                        e.date = self.date.map(|(d, _)| d);
                    }
                    // The second GNGSA of an epoch is not its first.
                    let n = e.seen.iter().filter(|x| **x == id).count();
                    e.seen.push(id.clone());
                    e.last = Some(format!("{id}#{n}"));
                    e.sentences.push((frame.talker.to_string(), s));
                    pushed = true;
                }
            }
            None => {
                if !matches!(s, Sentence::Other | Sentence::Zda { .. }) {
                    self.pending.push((frame.talker.to_string(), s));
                }
            }
        }
        if pushed
            && self
                .open
                .as_ref()
                .is_some_and(|e| e.last.is_some() && e.last == self.ender)
        {
            self.close(&mut out, true);
        }
        out
    }

    /// The receiver went quiet: the open epoch is complete.
    pub fn flush(&mut self) -> Option<GnssFix> {
        let mut out = Vec::new();
        if self.open.is_none() && self.pending.iter().any(|(_, s)| is_position(s)) {
            self.open = Some(Epoch {
                sentences: std::mem::take(&mut self.pending),
                ..Epoch::default()
            });
        }
        self.close(&mut out, true);
        out.pop()
    }

    fn close(&mut self, out: &mut Vec<GnssFix>, at_end: bool) {
        let Some(e) = self.open.take() else { return };
        if !at_end {
            // Learned: the sentence that ended the last two epochs ends them.
            if e.last.is_some() && e.last == self.last_ender {
                self.ender = e.last.clone();
            }
            self.last_ender = e.last.clone();
        }
        self.last_time = e.time;
        self.counters.epochs += 1;
        if let Some(f) = self.decide(&e) {
            out.extend(self.counters.take(f));
        }
    }

    /// The epoch's fix, gpsd's way (see the module's comment).
    fn decide(&mut self, e: &Epoch) -> Option<GnssFix> {
        let mut mode = FixMode::Unknown;
        let mut not_satellite = false;
        let mut fix: Option<GnssFix> = None;
        let mut have_full = false;
        let mut gsa_this_epoch = false;
        let mut gsa_prns: Vec<u32> = Vec::new();
        let mut gga_sats: Vec<(&str, u32)> = Vec::new();
        let mut gsa_hdop = None;
        let (mut eph, mut epv) = (None, None);
        for (talker, s) in &e.sentences {
            match s {
                Sentence::Gga(p) | Sentence::Gns(p) => {
                    let gns = matches!(s, Sentence::Gns(_));
                    not_satellite |=
                        matches!(p.solution, Solution::Simulated | Solution::Estimated);
                    let sats = p.sats.unwrap_or(0);
                    if !gns && let Some(n) = p.sats {
                        gga_sats.push((talker.as_str(), n));
                    }
                    mode = match (p.solution, p.lat_lon) {
                        (Solution::None, _) | (_, None) => FixMode::NoFix,
                        _ if !gns && sats < 3 && matches!(talker.as_str(), "GP" | "GN") => {
                            FixMode::NoFix
                        }
                        (_, Some(_)) if p.alt_msl.is_some() && sats >= 4 => FixMode::ThreeD,
                        (_, Some(_)) => FixMode::TwoD,
                    };
                    if p.alt_msl.is_some() {
                        self.altitude_known = true;
                    }
                    if p.lat_lon.is_some() && p.solution != Solution::None {
                        merge(&mut fix, p, true, &mut have_full);
                    }
                }
                Sentence::Rmc(p, _) | Sentence::Gll(p) => {
                    not_satellite |=
                        matches!(p.solution, Solution::Simulated | Solution::Estimated);
                    mode = match (p.solution, p.lat_lon) {
                        (Solution::Fix | Solution::Unsaid, Some(_)) => {
                            let rmc_after_3d =
                                matches!(s, Sentence::Rmc(..)) && self.last_mode == FixMode::ThreeD;
                            if self.altitude_known || self.gsa_used > 3 || rmc_after_3d {
                                FixMode::ThreeD
                            } else {
                                FixMode::TwoD
                            }
                        }
                        _ => FixMode::NoFix,
                    };
                    if p.lat_lon.is_some() && matches!(p.solution, Solution::Fix | Solution::Unsaid)
                    {
                        merge(&mut fix, p, false, &mut have_full);
                    }
                }
                Sentence::Gsa {
                    estimated,
                    used,
                    hdop,
                    ..
                } => {
                    // Its mode is not the epoch's: gpsd reports the epoch before a GSA
                    // sent after the GGA changes it, and a GGA sent after one sets the
                    // mode again (a receiver whose GSA says 2-D while its GGA gives an
                    // altitude from 4 or more satellites is 3-D in gpsd).
                    not_satellite |= *estimated;
                    // One GSA a constellation: the satellites of all of them.
                    if !gsa_this_epoch {
                        gsa_prns.clear();
                        gsa_this_epoch = true;
                    }
                    for p in used {
                        if !gsa_prns.contains(p) {
                            gsa_prns.push(*p);
                        }
                    }
                    self.gsa_used = gsa_prns.len() as u32;
                    gsa_hdop = gsa_hdop.or(*hdop);
                }
                Sentence::Gst {
                    lat_m,
                    lon_m,
                    alt_m,
                    ..
                } => {
                    if let (Some(a), Some(b)) = (lat_m, lon_m) {
                        eph = Some(a.hypot(*b));
                    }
                    epv = *alt_m;
                }
                Sentence::Zda { .. } | Sentence::Other => {}
            }
        }
        self.last_mode = mode;
        if not_satellite {
            self.counters.not_satellite += 1;
            return None;
        }
        let Some(mut f) = fix.filter(|_| matches!(mode, FixMode::TwoD | FixMode::ThreeD)) else {
            self.counters.no_fix += 1;
            (self.last_hdop, self.last_sats) = (None, None);
            return None;
        };
        f.mode = mode;
        // One GGA a constellation (GPGGA, GLGGA, ...): the satellites of all of them.
        gga_sats.dedup_by(|a, b| a.0 == b.0);
        if gsa_this_epoch && self.gsa_used > 0 {
            // The satellites the receiver lists as used (every constellation's GSA, each
            // PRN once), as gpsd counts them.
            f.sats = Some(self.gsa_used);
        } else if let Some(gn) = gga_sats.iter().find(|(t, _)| *t == "GN") {
            f.sats = Some(gn.1);
        } else if !gga_sats.is_empty() {
            f.sats = Some(gga_sats.iter().map(|(_, n)| n).sum());
        } else if f.sats.is_none() && self.gsa_used > 0 {
            f.sats = Some(self.gsa_used);
        }
        f.hdop = f.hdop.or(gsa_hdop).or(self.last_hdop);
        f.sats = f.sats.or(self.last_sats);
        (self.last_hdop, self.last_sats) = (f.hdop, f.sats);
        f.eph_m = eph.filter(|e| *e > 0.0);
        f.epv_m = epv.filter(|e| *e > 0.0);
        if let Some(t) = e.time {
            let days = e.date.or_else(|| {
                let (d, at) = self.date?;
                // The time of day wrapped past midnight since the date was given.
                const HALF_DAY_MS: u32 = 12 * 3_600_000;
                Some(if t.0 + HALF_DAY_MS < at.0 {
                    d + 1
                } else if at.0 + HALF_DAY_MS < t.0 {
                    d - 1
                } else {
                    d
                })
            });
            f.utc_s = days.map(|d| d as f64 * 86_400.0 + t.seconds());
        }
        Some(f)
    }
}

fn is_position(s: &Sentence) -> bool {
    matches!(
        s,
        Sentence::Gga(_) | Sentence::Gns(_) | Sentence::Rmc(..) | Sentence::Gll(_)
    )
}

/// The epoch's position: a GGA's or GNS's (the whole solution: height, satellites,
/// HDOP; a receiver's RMC of the same time can be metres from it), else the first
/// RMC's or GLL's; the height and satellites of the first sentence that gives them.
fn merge(fix: &mut Option<GnssFix>, p: &Position, full: bool, have_full: &mut bool) {
    let Some((lat, lon)) = p.lat_lon else { return };
    if full && !*have_full {
        *have_full = true;
        if let Some(f) = fix.as_mut() {
            (f.lat_deg, f.lon_deg) = (lat, lon);
        }
    }
    let f = fix.get_or_insert_with(|| super::parse::fix(lat, lon));
    if f.height_m.is_none() {
        f.height_m = p.alt_msl.map(|a| a + p.geoid_sep.unwrap_or(0.0));
    }
    f.hdop = f.hdop.or(p.hdop);
    f.sats = f.sats.or(p.sats);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(lines: &[&str]) -> (Vec<GnssFix>, NmeaParser) {
        let mut p = NmeaParser::default();
        let mut fixes: Vec<GnssFix> = lines.iter().flat_map(|l| p.line(l)).collect();
        fixes.extend(p.flush());
        (fixes, p)
    }

    #[test]
    fn an_epoch_with_gst_and_bad_lines() {
        let (fixes, p) = run(&[
            "$GPRMC,030719.000,A,3747.0873,S,17518.8938,E,0.69,181.39,311214,,,A*7D",
            "$GPGSA,A,3,17,28,06,01,30,20,26,13,,,,,1.8,1.1,1.5*33",
            "$GPGGA,030719.000,3747.0873,S,17518.8938,E,1,08,1.1,59.9,M,23.7,M,,0000*7D",
            "$GPGGA,030719.000,3747.0873,S,17518.8938,E,1,08,1.1,59.9,M,23.7,M,,0000*7E",
            "\u{1}\u{2}garbage$$",
        ]);
        assert_eq!(fixes.len(), 1);
        let f = fixes[0];
        assert!((f.lat_deg + 37.784_788).abs() < 1e-5 && (f.lon_deg - 175.314_897).abs() < 1e-5);
        assert_eq!((f.mode, f.sats), (FixMode::ThreeD, Some(8)));
        assert!((f.height_m.unwrap() - 83.6).abs() < 1e-3);
        // 2014-12-31T03:07:19Z
        assert_eq!(f.utc_s, Some(1_419_995_239.0));
        assert_eq!((p.counters.bad_checksums, p.counters.garbled), (1, 1));
    }

    use super::super::sentence::with_checksum as sentence;

    #[test]
    fn the_first_fix_after_midnight_has_the_new_date_though_its_gga_came_first() {
        let lines: Vec<String> = [
            "GPGGA,235959.00,4807.0380,N,01131.0000,E,1,08,0.9,545.4,M,46.9,M,,",
            "GPRMC,235959.00,A,4807.0380,N,01131.0000,E,0.0,0.0,311226,,,A",
            "GPGGA,000000.00,4807.0380,N,01131.0000,E,1,08,0.9,545.4,M,46.9,M,,",
            "GPRMC,000000.00,A,4807.0380,N,01131.0000,E,0.0,0.0,010127,,,A",
            // No RMC in this epoch: the last date, the same day.
            "GPGGA,000001.00,4807.0380,N,01131.0000,E,1,08,0.9,545.4,M,46.9,M,,",
        ]
        .iter()
        .map(|b| sentence(b))
        .collect();
        let refs: Vec<&str> = lines.iter().map(String::as_str).collect();
        let (f, _) = run(&refs);
        let utc: Vec<f64> = f.iter().filter_map(|f| f.utc_s).collect();
        // 2026-12-31T23:59:59Z, 2027-01-01T00:00:00Z and 00:00:01Z.
        assert_eq!(utc, vec![1_798_761_599.0, 1_798_761_600.0, 1_798_761_601.0]);
    }

    #[test]
    fn receivers_of_one_sentence_and_simulators() {
        // GLL alone: 2-D, no date (no fix UTC); RMC alone: 2-D, dated.
        let gll = sentence("GPGLL,5119.881,N,00125.169,E,164326,A,D");
        let (f, _) = run(&[&gll]);
        assert_eq!((f.len(), f[0].mode, f[0].utc_s), (1, FixMode::TwoD, None));
        let rmc = sentence("GPRMC,164326,A,5119.881,N,00125.169,E,0.0,0.0,210322,,,A");
        let (f, _) = run(&[&rmc]);
        assert!(f[0].utc_s.is_some() && f[0].mode == FixMode::TwoD);
        // A simulator (GGA quality 8, RMC mode S): no fix, counted.
        let (f, p) = run(&[
            &sentence("GPRMC,214350,V,4023.8600,N,00339.1630,W,10.8,0.0,140605,2.5,W,S"),
            &sentence("GPGGA,214350,4023.8600,N,00339.1630,W,8,09,2.0,695.7,M,51.6,M,,"),
        ]);
        assert!(f.is_empty());
        assert_eq!(p.counters.not_satellite, 1);
    }

    #[test]
    fn fixes_no_receiver_can_mean_are_counted_never_given() {
        // A GGA whose checksum is right, at 99 deg 59' N: not a latitude, so no
        // position at all.
        let (fixes, p) =
            run(&["$GPGGA,030719.000,9959.0000,N,17159.0000,W,1,08,1.1,59.9,M,23.7,M,,0000*7E"]);
        assert!(fixes.is_empty());
        assert_eq!((p.counters.no_fix, p.counters.fixes), (1, 0));
    }
}
