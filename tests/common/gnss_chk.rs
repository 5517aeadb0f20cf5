//! Holding fixes against gpsd's own decoding of a receiver log (its `.chk`: one JSON
//! report a line; the TPVs carry `time`, `mode`, `lat`, `lon`, `status`).
//!
//! gpsd reports an epoch several times as its sentences come in; the epoch's verdict is
//! its last TPV. TPVs without a time (gpsd knew no date yet) are matched by position,
//! in order. TPVs whose status is dead reckoning or simulation (gpsd 5, 6, 8) are no
//! satellite position: a fix recorded there is counted as one where gpsd has none.

use pdr::nav::{FixMode, GnssFix};

#[derive(Debug, Clone, Copy)]
pub struct ChkFix {
    pub mode: u8,
    pub lat: f64,
    pub lon: f64,
    /// No satellite position (dead reckoning, simulator).
    pub not_satellite: bool,
}

impl ChkFix {
    pub fn is_fix(&self) -> bool {
        self.mode >= 2 && !self.not_satellite
    }
}

#[derive(Debug, Default)]
pub struct Chk {
    /// Timed epochs (consecutive TPVs of one time; a log's time may go back), each
    /// its last TPV.
    pub timed: Vec<(i64, ChkFix)>,
    /// TPVs with a position and no time, in order.
    pub untimed: Vec<ChkFix>,
    /// Every position gpsd reported a satellite fix at.
    pub fix_positions: Vec<(f64, f64)>,
}

pub fn read_chk(text: &str) -> Chk {
    let mut c = Chk::default();
    let mut last_untimed_fix = false;
    for l in text.lines() {
        let Ok(v) = serde_json::from_str::<serde_json::Value>(l) else {
            continue;
        };
        if v.get("class").and_then(|c| c.as_str()) != Some("TPV") {
            continue;
        }
        let num = |k: &str| v.get(k).and_then(serde_json::Value::as_f64);
        let f = ChkFix {
            mode: num("mode").unwrap_or(0.0) as u8,
            lat: num("lat").unwrap_or(f64::NAN),
            lon: num("lon").unwrap_or(f64::NAN),
            not_satellite: matches!(num("status").map(|s| s as i64), Some(5 | 6 | 8)),
        };
        if f.is_fix() && f.lat.is_finite() {
            c.fix_positions.push((f.lat, f.lon));
        }
        match v.get("time").and_then(|t| t.as_str()).and_then(utc_ms) {
            Some(t) => match c.timed.last_mut() {
                // gpsd reported the epoch before its date came in the same epoch
                // (GGA before RMC), then again with the time: one epoch.
                _ if untimed_last_is(&c.untimed, &f) => {
                    while untimed_last_is(&c.untimed, &f) {
                        c.untimed.pop();
                    }
                    c.timed.push((t, f));
                }
                // A no-fix report keeps the time of the last fix (gpsd takes no
                // time from an RMC saying V): it is a later epoch's, not this one's.
                Some(last) if last.0 == t && last.1.is_fix() && !f.lat.is_finite() => {}
                Some(last) if last.0 == t => last.1 = f,
                _ => c.timed.push((t, f)),
            },
            None if f.lat.is_finite() => c.untimed.push(f),
            // A report of no fix right after an untimed fix: the epoch's later
            // sentence (an RMC saying V after the GGA) withdrew it.
            None => {
                if last_untimed_fix && let Some(u) = c.untimed.last_mut() {
                    u.mode = f.mode;
                }
            }
        }
        last_untimed_fix = v.get("time").is_none() && f.lat.is_finite();
    }
    c
}

fn untimed_last_is(untimed: &[ChkFix], f: &ChkFix) -> bool {
    untimed
        .last()
        .is_some_and(|u| u.lat == f.lat && u.lon == f.lon)
}

/// `2009-12-09T15:25:05.500Z` in ms since 1970 (23:59:60 is the next day's 00:00:00).
pub fn utc_ms(s: &str) -> Option<i64> {
    let (date, time) = s.trim_end_matches('Z').split_once('T')?;
    let mut ymd = date.split('-').map(|x| x.parse::<u32>().ok());
    let (y, mo, da) = (ymd.next()??, ymd.next()??, ymd.next()??);
    let d = chrono::NaiveDate::from_ymd_opt(i32::try_from(y).ok()?, mo, da)?;
    let days = (d - chrono::NaiveDate::from_ymd_opt(1970, 1, 1)?).num_days();
    let mut it = time.split(':');
    let h: i64 = it.next()?.parse().ok()?;
    let m: i64 = it.next()?.parse().ok()?;
    let sec: f64 = it.next()?.parse().ok()?;
    Some(days * 86_400_000 + (h * 3600 + m * 60) * 1000 + (sec * 1000.0).round() as i64)
}

fn metres(a: (f64, f64), b: (f64, f64)) -> f64 {
    let dn = (a.0 - b.0).to_radians() * 6_371_000.0;
    let de = (a.1 - b.1).to_radians() * 6_371_000.0 * a.0.to_radians().cos();
    dn.hypot(de)
}

/// One log's fixes against its `.chk`.
#[derive(Debug, Default, Clone, Copy)]
pub struct Score {
    /// Epochs where gpsd has a fix, and of them: recorded, with gpsd's mode, within 1 m.
    pub chk_fixes: usize,
    pub recorded: usize,
    pub same_mode: usize,
    pub within_1m: usize,
    /// Fixes recorded where gpsd has none (no fix, no such epoch, not a satellite fix).
    pub extra: usize,
    /// Fixes at an epoch's time of day with another date.
    pub wrong_date: usize,
    /// Fixes at a time gpsd reported nothing at (its cycle detector skipped the epoch).
    pub unreported: usize,
    /// Fixes a week-rollover correction of gpsd's moved 1024 weeks on (the receiver's
    /// date, left as it said).
    pub gpsd_rolled: usize,
}

impl Score {
    pub fn add(&mut self, o: &Score) {
        self.chk_fixes += o.chk_fixes;
        self.recorded += o.recorded;
        self.same_mode += o.same_mode;
        self.within_1m += o.within_1m;
        self.extra += o.extra;
        self.wrong_date += o.wrong_date;
        self.unreported += o.unreported;
        self.gpsd_rolled += o.gpsd_rolled;
    }
}

/// gpsd moves a date it takes for a GPS week rollover on by 1024 weeks.
const ROLLOVER_MS: i64 = 1024 * 7 * 86_400_000;

/// `debug`: each mismatch said on the standard error stream.
pub fn score(fixes: &[GnssFix], chk: &Chk, debug: bool) -> Score {
    // Untimed TPVs: gpsd reports an epoch several times; consecutive equal ones are one.
    let mut untimed: Vec<ChkFix> = Vec::new();
    for c in &chk.untimed {
        match untimed.last_mut() {
            Some(l) if l.lat == c.lat && l.lon == c.lon => *l = *c,
            _ => untimed.push(*c),
        }
    }
    let mut s = Score {
        chk_fixes: chk.timed.iter().filter(|(_, f)| f.is_fix()).count()
            + untimed.iter().filter(|f| f.is_fix()).count(),
        ..Score::default()
    };
    // Each time's epochs, in order; the next one to match.
    let mut by_time: std::collections::BTreeMap<i64, (Vec<ChkFix>, usize)> = Default::default();
    for (t, c) in &chk.timed {
        by_time.entry(*t).or_default().0.push(*c);
    }
    // The next untimed epoch, and the last one matched (several fixes may be one).
    let mut untimed_next = 0usize;
    for f in fixes {
        if !matches!(f.mode, FixMode::TwoD | FixMode::ThreeD) {
            continue;
        }
        let here = (f.lat_deg, f.lon_deg);
        let key = f.utc_s.map(|u| (u * 1000.0).round() as i64);
        let timed = key.and_then(|k| {
            for (shift, rolled) in [(0, false), (ROLLOVER_MS, true), (2 * ROLLOVER_MS, true)] {
                if let Some((cs, next)) = by_time.get_mut(&(k + shift)) {
                    *next += 1;
                    return Some((cs.get(*next - 1).copied(), rolled));
                }
            }
            None
        });
        let c = match timed {
            Some((c, rolled)) => {
                let Some(c) = c else {
                    // A second fix for one epoch.
                    s.extra += 1;
                    continue;
                };
                if rolled {
                    s.gpsd_rolled += 1;
                }
                Some(c)
            }
            None => {
                let other_date = key.is_some_and(|k| {
                    let tod = k.rem_euclid(86_400_000);
                    by_time.keys().any(|c| c.rem_euclid(86_400_000) == tod)
                });
                // gpsd had no date: by position, in order.
                let found = untimed[untimed_next.min(untimed.len())..]
                    .iter()
                    .position(|c| c.is_fix() && metres(here, (c.lat, c.lon)) < 1.0);
                let again = untimed_next > 0
                    && untimed
                        .get(untimed_next - 1)
                        .is_some_and(|c| metres(here, (c.lat, c.lon)) < 1.0);
                match found {
                    Some(i) => {
                        untimed_next += i + 1;
                        Some(untimed[untimed_next - 1])
                    }
                    None if again => continue,
                    None if other_date => {
                        s.wrong_date += 1;
                        if debug {
                            eprintln!("  wrong date {f:?}");
                        }
                        continue;
                    }
                    // Where gpsd reported a fix, not as an epoch of its own.
                    None if key.is_some()
                        || chk.fix_positions.iter().any(|p| metres(here, *p) < 1.0) =>
                    {
                        s.unreported += 1;
                        continue;
                    }
                    None => None,
                }
            }
        };
        match c {
            Some(c) if c.is_fix() => {
                s.recorded += 1;
                if f.mode.number() == c.mode {
                    s.same_mode += 1;
                } else if debug {
                    eprintln!(
                        "  mode {} gpsd {} at {:?}",
                        f.mode.number(),
                        c.mode,
                        f.utc_s
                    );
                }
                if metres(here, (c.lat, c.lon)) < 1.0 {
                    s.within_1m += 1;
                } else if debug {
                    eprintln!(
                        "  {:.1} m off at {:?}: {:.7} {:.7} gpsd {:.7} {:.7}",
                        metres(here, (c.lat, c.lon)),
                        f.utc_s,
                        f.lat_deg,
                        f.lon_deg,
                        c.lat,
                        c.lon
                    );
                }
            }
            _ => {
                s.extra += 1;
                if debug {
                    eprintln!("  extra {f:?} gpsd {c:?}");
                }
            }
        }
    }
    s
}

/// A receiver log's lines as a receiver sends them (the submitters' `#` notes out),
/// bytes kept: some receivers mix binary with their sentences.
pub fn log_lines(bytes: &[u8]) -> Vec<Vec<u8>> {
    bytes
        .split(|b| *b == b'\n')
        .filter(|l| !l.starts_with(b"#") && !l.is_empty())
        .map(|l| l.to_vec())
        .collect()
}

/// The logs of the GNSS set: (name, log path, chk path) from its `manifest.json`.
pub fn logs(dir: &std::path::Path) -> Vec<(String, std::path::PathBuf, std::path::PathBuf)> {
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("manifest.json")).unwrap()).unwrap();
    m["logs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| {
            let log = l["log"].as_str().unwrap().to_string();
            let chk = l["chk"].as_str().unwrap().to_string();
            (log.clone(), dir.join(&log), dir.join(chk))
        })
        .collect()
}
