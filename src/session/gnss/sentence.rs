//! NMEA 0183 sentences, one line at a time: the frame (`$`, address, fields, `*hh`)
//! checked, and the fields of the seven sentences a position epoch is made of (GGA, RMC,
//! GNS, GLL, GSA, GST, ZDA, from any talker) read as receivers really write them.
//!
//! Read by hand rather than with the `nmea` crate (0.8): on real receivers' logs the
//! crate refuses sentences that are well formed and that gpsd reads (73 of 78 GNS with a
//! mode per constellation, a GSA with an empty VDOP, a GLL without its mode field, a
//! GGA with an empty quality field), and it does not give the GSA's fix mode at all.

/// A line that is not a sentence, and why.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Bad {
    /// Not a sentence: no `$`, no address, no checksum, a character no sentence has.
    Garbled,
    /// A sentence whose checksum is wrong.
    Checksum,
}

/// One checked sentence: its talker (`GP`, `GN`, ...; empty for a proprietary
/// sentence), its type (`GGA`; for a proprietary one the whole address, `PGRME`) and
/// its fields after the address.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frame<'a> {
    pub talker: &'a str,
    pub kind: &'a str,
    pub fields: Vec<&'a str>,
}

/// The sentence in `line`, from its last `$`: a receiver that mixes NMEA with its
/// binary protocol puts binary bytes before a sentence on the same line. AIS (`!`)
/// and proprietary (`$P...`) sentences are frames too (of no use here, and no error).
pub fn frame(line: &str) -> Result<Frame<'_>, Bad> {
    let start = line.rfind(['$', '!']).ok_or(Bad::Garbled)?;
    let s = line[start..].trim_end();
    let (body, sum) = s[1..].rsplit_once('*').ok_or(Bad::Garbled)?;
    let sum = sum.get(..2).ok_or(Bad::Garbled)?;
    if !body.bytes().all(|b| (0x20..0x7f).contains(&b)) {
        return Err(Bad::Garbled);
    }
    let want = u8::from_str_radix(sum, 16).map_err(|_| Bad::Garbled)?;
    if body.bytes().fold(0u8, |a, b| a ^ b) != want {
        return Err(Bad::Checksum);
    }
    let mut parts = body.split(',');
    let address = parts.next().unwrap_or_default();
    if address.len() < 2 || !address.bytes().all(|b| b.is_ascii_alphanumeric()) {
        return Err(Bad::Garbled);
    }
    let fields = parts.collect();
    if s.starts_with('!') || address.starts_with('P') || address.len() != 5 {
        return Ok(Frame {
            talker: "",
            kind: address,
            fields,
        });
    }
    Ok(Frame {
        talker: &address[..2],
        kind: &address[2..],
        fields,
    })
}

impl Frame<'_> {
    fn field(&self, k: usize) -> &str {
        self.fields.get(k).copied().unwrap_or_default().trim()
    }
    fn num(&self, k: usize) -> Option<f64> {
        self.field(k).parse::<f64>().ok().filter(|v| v.is_finite())
    }
    fn count(&self, k: usize) -> Option<u32> {
        self.field(k).parse::<u32>().ok()
    }
    fn first_char(&self, k: usize) -> Option<char> {
        self.field(k).chars().next()
    }
    fn time(&self, k: usize) -> Option<TimeOfDay> {
        TimeOfDay::parse(self.field(k))
    }
    fn lat_lon(&self, k: usize) -> Option<(f64, f64)> {
        let lat = degrees(self.field(k), self.field(k + 1), 'N', 'S', 90.0)?;
        let lon = degrees(self.field(k + 2), self.field(k + 3), 'E', 'W', 180.0)?;
        Some((lat, lon))
    }
}

/// `ddmm.mmmm` (or `dddmm.mmmm`) and its hemisphere to signed degrees.
fn degrees(v: &str, hemi: &str, pos: char, neg: char, max: f64) -> Option<f64> {
    let x: f64 = v
        .parse()
        .ok()
        .filter(|x: &f64| x.is_finite() && *x >= 0.0)?;
    let deg = (x / 100.0).trunc();
    let min = x - deg * 100.0;
    if min >= 60.0 {
        return None;
    }
    let d = deg + min / 60.0;
    if d > max {
        return None;
    }
    match hemi.chars().next() {
        Some(c) if c == pos => Some(d),
        Some(c) if c == neg => Some(-d),
        _ => None,
    }
}

/// A sentence's UTC time of day, in milliseconds (`hhmmss.sss`; 23:59:60 is a leap
/// second, 86 400 000).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct TimeOfDay(pub u32);

impl TimeOfDay {
    pub fn parse(s: &str) -> Option<Self> {
        let (hms, frac) = s.split_once('.').unwrap_or((s, ""));
        if hms.len() != 6 || !hms.bytes().all(|b| b.is_ascii_digit()) {
            return None;
        }
        let n = |r: std::ops::Range<usize>| hms[r].parse::<u32>().ok();
        let (h, m, sec) = (n(0..2)?, n(2..4)?, n(4..6)?);
        let leap = h == 23 && m == 59 && sec == 60;
        if h > 23 || m > 59 || (sec > 59 && !leap) {
            return None;
        }
        let ms = if frac.is_empty() {
            0
        } else {
            if !frac.bytes().all(|b| b.is_ascii_digit()) {
                return None;
            }
            let f: f64 = format!("0.{frac}").parse().ok()?;
            (f * 1000.0).round() as u32
        };
        Some(Self((h * 3600 + m * 60 + sec) * 1000 + ms))
    }

    pub fn seconds(self) -> f64 {
        f64::from(self.0) / 1000.0
    }
}

/// A date, as days since 1970-01-01.
pub type Days = i64;

fn days_from_ymd(y: i32, m: u32, d: u32) -> Option<Days> {
    let date = chrono::NaiveDate::from_ymd_opt(y, m, d)?;
    let epoch = chrono::NaiveDate::from_ymd_opt(1970, 1, 1)?;
    Some((date - epoch).num_days())
}

/// What a fix sentence says of the solution: the FAA mode indicator (NMEA 2.3) or the
/// GGA quality, as one word.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Solution {
    /// A position from the satellites (autonomous, differential, RTK, ...).
    Fix,
    /// The receiver says it has none (quality 0, status V, mode N).
    None,
    /// Dead reckoning (estimated): the receiver's guess, not a satellite position.
    Estimated,
    /// Simulator output.
    Simulated,
    /// The sentence does not say.
    Unsaid,
}

fn faa(c: Option<char>) -> Solution {
    match c {
        None => Solution::Unsaid,
        Some('N' | 'V') => Solution::None,
        Some('E') => Solution::Estimated,
        Some('S') => Solution::Simulated,
        Some(_) => Solution::Fix,
    }
}

/// A position sentence's content (GGA, GNS, RMC, GLL).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Position {
    pub time: Option<TimeOfDay>,
    pub lat_lon: Option<(f64, f64)>,
    pub solution: Solution,
    pub sats: Option<u32>,
    pub hdop: Option<f64>,
    /// Altitude above mean sea level and the geoid's separation, m.
    pub alt_msl: Option<f64>,
    pub geoid_sep: Option<f64>,
}

/// The sentences an epoch is made of.
#[derive(Debug, Clone, PartialEq)]
pub enum Sentence {
    Gga(Position),
    Gns(Position),
    /// RMC: the position, and its date (`ddmmyy`).
    Rmc(Position, Option<(u32, u32, u32)>),
    Gll(Position),
    /// GSA: the fix mode (1 none, 2 2-D, 3 3-D; `None` when unreadable, or `E`) and the
    /// satellites used (PRNs listed) and HDOP.
    Gsa {
        mode: Option<u8>,
        estimated: bool,
        used: Vec<u32>,
        hdop: Option<f64>,
    },
    /// GST: the time and the 1-sigma latitude, longitude and altitude errors, m.
    Gst {
        time: Option<TimeOfDay>,
        lat_m: Option<f64>,
        lon_m: Option<f64>,
        alt_m: Option<f64>,
    },
    /// ZDA: the time and the date (days since 1970).
    Zda {
        time: Option<TimeOfDay>,
        date: Option<Days>,
    },
    /// Any other sentence (GSV, VTG, TXT, proprietary, AIS, ...).
    Other,
}

/// DOPs past these are a receiver's "no value" (99.99, 0.00).
fn dop(v: Option<f64>) -> Option<f64> {
    v.filter(|d| (0.01..=89.99).contains(d))
}

impl Sentence {
    pub fn read(f: &Frame<'_>) -> Self {
        match f.kind {
            "GGA" => {
                let quality = f.count(5);
                Self::Gga(Position {
                    time: f.time(0),
                    lat_lon: f.lat_lon(1),
                    solution: match quality {
                        None => Solution::Unsaid,
                        Some(0) => Solution::None,
                        Some(6) => Solution::Estimated,
                        Some(8) => Solution::Simulated,
                        Some(_) => Solution::Fix,
                    },
                    sats: f.count(6),
                    hdop: dop(f.num(7)),
                    alt_msl: f.num(8),
                    geoid_sep: f.num(10),
                })
            }
            "GNS" => {
                // One mode character a constellation: the fix is the best of them.
                let modes = f.field(5);
                let solution = if modes.is_empty() {
                    Solution::Unsaid
                } else if modes.chars().any(|c| faa(Some(c)) == Solution::Fix) {
                    Solution::Fix
                } else {
                    faa(modes.chars().next())
                };
                // NMEA 4.1 navigational status U (unsafe) or V (not valid for
                // navigation): the sentence is not used, as gpsd does not.
                if matches!(f.first_char(12), Some('U' | 'V')) {
                    return Self::Other;
                }
                Self::Gns(Position {
                    time: f.time(0),
                    lat_lon: f.lat_lon(1),
                    solution,
                    sats: f.count(6),
                    hdop: dop(f.num(7)),
                    alt_msl: f.num(8),
                    geoid_sep: f.num(9),
                })
            }
            "RMC" => {
                let status = match f.first_char(1) {
                    Some('A') => Solution::Fix,
                    _ => Solution::None,
                };
                let solution = match (status, faa(f.first_char(11))) {
                    (Solution::Fix, Solution::Unsaid) => Solution::Fix,
                    (Solution::Fix, m) => m,
                    // Garmin's simulator says V and S.
                    (_, Solution::Simulated) => Solution::Simulated,
                    (s, _) => s,
                };
                let d = f.field(8);
                let date = (d.len() == 6 && d.bytes().all(|b| b.is_ascii_digit())).then(|| {
                    let n = |r: std::ops::Range<usize>| d[r].parse::<u32>().unwrap_or(0);
                    (n(0..2), n(2..4), n(4..6))
                });
                Self::Rmc(
                    Position {
                        time: f.time(0),
                        lat_lon: f.lat_lon(2),
                        solution,
                        sats: None,
                        hdop: None,
                        alt_msl: None,
                        geoid_sep: None,
                    },
                    date,
                )
            }
            "GLL" => {
                let status = match f.first_char(5) {
                    Some('A') => Solution::Fix,
                    // Old receivers (the Garmin 65) give no time and no status.
                    None => Solution::Unsaid,
                    Some(_) => Solution::None,
                };
                let solution = match (status, faa(f.first_char(6))) {
                    (Solution::None, Solution::Simulated) => Solution::Simulated,
                    (Solution::None, _) => Solution::None,
                    (s, Solution::Unsaid) => s,
                    (_, m) => m,
                };
                Self::Gll(Position {
                    time: f.time(4),
                    lat_lon: f.lat_lon(0),
                    solution,
                    sats: None,
                    hdop: None,
                    alt_msl: None,
                    geoid_sep: None,
                })
            }
            "GSA" => {
                let m = f.field(1);
                // The PRNs, up to the PDOP (the first field with a point).
                let used = f.fields[2.min(f.fields.len())..]
                    .iter()
                    .take_while(|x| !x.contains('.'))
                    .filter_map(|x| x.trim().parse::<u32>().ok())
                    .filter(|p| (1..=600).contains(p))
                    .collect();
                Self::Gsa {
                    mode: m.parse::<u8>().ok().filter(|m| (1..=3).contains(m)),
                    estimated: m == "E",
                    used,
                    // PDOP, HDOP, VDOP after 12 PRNs (and an NMEA 4.1 system id),
                    // or last, after 24 (the Navior CH-4701).
                    hdop: dop(if f.fields.len() <= 19 {
                        f.num(15)
                    } else {
                        f.num(f.fields.len() - 2)
                    }),
                }
            }
            "GST" => Self::Gst {
                time: f.time(0),
                lat_m: f.num(5),
                lon_m: f.num(6),
                alt_m: f.num(7),
            },
            "ZDA" => {
                let (d, m, y) = (f.count(1), f.count(2), f.field(3).parse::<i32>().ok());
                Self::Zda {
                    time: f.time(0),
                    date: match (y, m, d) {
                        (Some(y), Some(m), Some(d)) if y >= 1980 => days_from_ymd(y, m, d),
                        _ => None,
                    },
                }
            }
            _ => Self::Other,
        }
    }
}

/// RMC's `ddmmyy` as days since 1970: years 80-99 are 19xx, the rest 20xx.
pub fn rmc_days((d, m, yy): (u32, u32, u32)) -> Option<Days> {
    let y = if yy >= 80 { 1900 + yy } else { 2000 + yy };
    days_from_ymd(i32::try_from(y).ok()?, m, d)
}

/// `body` as a sentence, with its checksum (for tests).
#[cfg(test)]
pub(crate) fn with_checksum(body: &str) -> String {
    format!("${body}*{:02X}", body.bytes().fold(0u8, |a, b| a ^ b))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_and_fields() {
        let f = frame("$GPGGA,030719.000,3747.0873,S,17518.8938,E,1,08,1.1,59.9,M,23.7,M,,0000*7D")
            .unwrap();
        assert_eq!((f.talker, f.kind), ("GP", "GGA"));
        let Sentence::Gga(p) = Sentence::read(&f) else {
            panic!()
        };
        assert_eq!(p.time, Some(TimeOfDay(11_239_000)));
        let (la, lo) = p.lat_lon.unwrap();
        assert!((la + 37.784_788).abs() < 1e-5 && (lo - 175.314_897).abs() < 1e-5);
        assert_eq!(
            (p.solution, p.sats, p.hdop),
            (Solution::Fix, Some(8), Some(1.1))
        );
        // Binary bytes before the sentence on its line.
        let junk = "\u{b5}b\u{1}\u{7}$GPGGA,030719.000,3747.0873,S,17518.8938,E,1,08,1.1,59.9,M,23.7,M,,0000*7D";
        assert!(frame(junk).is_ok());
        assert_eq!(
            frame("$GPGGA,030719.000,3747.0873,S,17518.8938,E,1,08,1.1,59.9,M,23.7,M,,0000*7E"),
            Err(Bad::Checksum)
        );
        assert_eq!(frame("$GPGGA,0307"), Err(Bad::Garbled));
        assert_eq!(frame("garbage"), Err(Bad::Garbled));
        // Proprietary: a frame, of no type read here.
        let p = frame("$PGRME,15.0,M,22.5,M,27.0,M*1A").unwrap();
        assert_eq!((p.talker, p.kind), ("", "PGRME"));
        assert_eq!(Sentence::read(&p), Sentence::Other);
    }

    #[test]
    fn what_receivers_really_write() {
        let read = |l: &str| Sentence::read(&frame(l).unwrap());
        // A GSA with an empty VDOP.
        assert_eq!(
            read("$GPGSA,A,2,10,13,23,,,,,,,,,,10.5,10.5,*1F"),
            Sentence::Gsa {
                mode: Some(2),
                estimated: false,
                used: vec![10, 13, 23],
                hdop: Some(10.5),
            }
        );
        // A GNS with a mode a constellation.
        let gns = "$GNGNS,043539.00,4333.190206,N,00127.618380,E,AAAAN,14,1.3,250.8,50.0,,,V*62";
        // Navigational status V: not valid for navigation, not used.
        assert_eq!(read(gns), Sentence::Other);
        let Sentence::Gns(p) = read(&with_checksum(
            "GNGNS,043539.00,4333.190206,N,00127.618380,E,NNANN,14,1.3,250.8,50.0,,,S",
        )) else {
            panic!()
        };
        assert_eq!(
            (p.solution, p.sats, p.alt_msl),
            (Solution::Fix, Some(14), Some(250.8))
        );
        // A GLL without its mode field.
        let Sentence::Gll(p) = read("$GPGLL,4527.458,S,16709.165,E,225309,A*3E") else {
            panic!()
        };
        assert_eq!(p.solution, Solution::Fix);
        assert_eq!(p.time, TimeOfDay::parse("225309"));
        // A GGA with an empty quality field.
        let Sentence::Gga(p) =
            read("$GPGGA,105025.80,5612.9999,N,00306.7096,W,,2,60.000,160.002,M,,M,,*56")
        else {
            panic!()
        };
        assert_eq!(
            (p.solution, p.sats, p.hdop),
            (Solution::Unsaid, Some(2), Some(60.0))
        );
        // Garmin's simulator.
        let Sentence::Rmc(p, d) =
            read("$GPRMC,214350,V,4023.8600,N,00339.1630,W,10.8,0.0,140605,2.5,W,S*21")
        else {
            panic!()
        };
        assert_eq!((p.solution, d), (Solution::Simulated, Some((14, 6, 5))));
        assert_eq!(TimeOfDay::parse("235960.00"), Some(TimeOfDay(86_400_000)));
        assert_eq!(TimeOfDay::parse("246000"), None);
        assert_eq!(rmc_days((1, 1, 0)), Some(10_957));
    }
}
