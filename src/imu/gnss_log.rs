//! GNSS fixes beside a recording: `RECORDING-gnss.csv` next to `RECORDING.csv`, one
//! fix a line, its time on the recording's own clock, so a replay applies each fix
//! exactly where the live session did.
//!
//! ```text
//! # pdr gnss v1
//! t_s,utc_s,lat_deg,lon_deg,height_m,eph_m,epv_m,hdop,mode,sats
//! 31.250,1797540626.000,48.13712345,11.57543210,521.300,1.800,3.100,0.90,3,9
//! ```
//! `utc_s` is the receiver's UTC (seconds since 1970), `height_m` above the WGS84
//! ellipsoid, `eph_m`/`epv_m` the 1-sigma accuracy estimates, `mode` 0 unknown, 1 no
//! fix, 2 2-D, 3 3-D; an empty field is a value the receiver did not give.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::nav::{FixMode, GnssFix};

pub const GNSS_MAGIC: &str = "# pdr gnss v1";
pub const GNSS_COLUMNS: &str = "t_s,utc_s,lat_deg,lon_deg,height_m,eph_m,epv_m,hdop,mode,sats";

/// A fixes file that cannot be read: the place and what is wrong there.
pub use super::companion::CompanionError as GnssLogError;

/// The fixes file of a recording: `walk.csv` -> `walk-gnss.csv`.
pub fn gnss_path_for(recording: &Path) -> PathBuf {
    super::companion::beside(recording, "gnss")
}

/// The fixes beside `recording`, if it has a fixes file (`None` when it has none). Bad
/// rows are skipped, each said as a warning naming its file and line.
pub fn read_fixes_beside(recording: &Path) -> Result<Option<Vec<GnssFix>>, GnssLogError> {
    let p = gnss_path_for(recording);
    if !p.is_file() {
        return Ok(None);
    }
    read_fixes(&p).map(Some)
}

/// The most skipped rows said one by one; the rest are counted.
const SKIPPED_SAID: usize = 5;

/// Reads a fixes file; bad rows are skipped and said (see [`read_fixes_counted`]).
pub fn read_fixes(path: &Path) -> Result<Vec<GnssFix>, GnssLogError> {
    let f = read_fixes_counted(path)?;
    for m in &f.skipped {
        tracing::warn!("{m}: skipped");
    }
    if f.skipped_rows > f.skipped.len() {
        tracing::warn!(
            "{}: {} bad rows skipped in all",
            path.display(),
            f.skipped_rows
        );
    }
    Ok(f.fixes)
}

/// A fixes file as read: its fixes, and the rows that were not.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FixesFile {
    pub fixes: Vec<GnssFix>,
    /// Rows skipped (bad values, cut short, wrong field count).
    pub skipped_rows: usize,
    /// The first few of them, each as `FILE:LINE: what is wrong`.
    pub skipped: Vec<String>,
}

/// Reads a fixes file. One bad row never makes the walk unreadable: it is skipped and
/// counted, named by file and line; a file that is not a fixes file at all (its first
/// line or its columns) is an error.
pub fn read_fixes_counted(path: &Path) -> Result<FixesFile, GnssLogError> {
    let text = crate::files::read_regular(path, 1 << 30).map_err(|source| GnssLogError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_fixes(&String::from_utf8_lossy(&text), path)
}

pub fn parse_fixes(text: &str, path: &Path) -> Result<FixesFile, GnssLogError> {
    let bad = |line: usize, message: String| GnssLogError::Bad {
        path: path.to_path_buf(),
        line,
        message,
    };
    let rows = super::companion::companion_lines(text, GNSS_MAGIC, GNSS_COLUMNS, "GNSS")
        .map_err(|(n, m)| bad(n, m))?;
    let mut out = FixesFile::default();
    for (n, line, cut) in rows {
        match parse_row(line) {
            Ok(f) => out.fixes.push(f),
            // Cut short by a crash: the last line, with no newline after it.
            Err(_) if cut => {}
            Err(m) => {
                out.skipped_rows += 1;
                if out.skipped.len() < SKIPPED_SAID {
                    out.skipped.push(bad(n, m).to_string());
                }
            }
        }
    }
    Ok(out)
}

/// A field as a message quotes it: at most 24 characters.
fn clip(field: &str) -> String {
    match field.char_indices().nth(24) {
        Some((i, _)) => format!(
            "{:?}... ({} characters)",
            &field[..i],
            field.chars().count()
        ),
        None => format!("{field:?}"),
    }
}

fn parse_row(line: &str) -> Result<GnssFix, String> {
    let f: Vec<&str> = line.split(',').map(str::trim).collect();
    if f.len() != 10 {
        return Err(format!(
            "{} fields, the columns are 10 ({GNSS_COLUMNS})",
            f.len()
        ));
    }
    let num = |k: usize, name: &str| -> Result<Option<f64>, String> {
        if f[k].is_empty() {
            return Ok(None);
        }
        let v: f64 = f[k]
            .parse()
            .map_err(|_| format!("{name} {} is not a number", clip(f[k])))?;
        if v.is_finite() {
            Ok(Some(v))
        } else {
            Err(format!("{name} {} is not a finite number", clip(f[k])))
        }
    };
    let need = |k: usize, name: &str| num(k, name)?.ok_or_else(|| format!("{name} is empty"));
    let t_s = need(0, "t_s")?;
    let lat_deg = need(2, "lat_deg")?;
    let lon_deg = need(3, "lon_deg")?;
    let mode = match num(8, "mode")? {
        None => FixMode::Unknown,
        Some(m) if (0.0..=3.0).contains(&m) && m.fract() == 0.0 => FixMode::from_number(m as i64),
        Some(m) => return Err(format!("mode {m} is not 0..3")),
    };
    let sats = match num(9, "sats")? {
        None => None,
        Some(s)
            if (0.0..=f64::from(crate::nav::gnss::MAX_SATS)).contains(&s) && s.fract() == 0.0 =>
        {
            Some(s as u32)
        }
        Some(s) => return Err(format!("sats {s} is not a count")),
    };
    let fix = GnssFix {
        t_s,
        utc_s: num(1, "utc_s")?,
        lat_deg,
        lon_deg,
        height_m: num(4, "height_m")?,
        eph_m: num(5, "eph_m")?,
        epv_m: num(6, "epv_m")?,
        hdop: num(7, "hdop")?,
        mode,
        sats,
    };
    fix.check()?;
    Ok(fix)
}

/// One fix as a line of the file (with its newline).
pub fn format_fix(f: &GnssFix) -> String {
    let o = |v: Option<f64>, d: usize| v.map_or(String::new(), |x| format!("{x:.d$}"));
    format!(
        "{:.4},{},{:.9},{:.9},{},{},{},{},{},{}\n",
        f.t_s,
        o(f.utc_s, 3),
        f.lat_deg,
        f.lon_deg,
        o(f.height_m, 3),
        o(f.eph_m, 3),
        o(f.epv_m, 3),
        o(f.hdop, 2),
        f.mode.number(),
        f.sats.map_or(String::new(), |s| s.to_string()),
    )
}

/// The whole file for a list of fixes.
pub fn fixes_text(fixes: &[GnssFix]) -> String {
    let mut s = format!("{GNSS_MAGIC}\n{GNSS_COLUMNS}\n");
    for f in fixes {
        s.push_str(&format_fix(f));
    }
    s
}

/// Writes fixes as they arrive, each flushed to the file at once (a fix a second:
/// nothing recorded is lost to a crash).
pub struct GnssLogWriter {
    path: PathBuf,
    w: BufWriter<File>,
    pub fixes: u64,
}

impl GnssLogWriter {
    /// Creates the fixes file beside `recording` (never overwriting one).
    pub fn create_beside(recording: &Path) -> std::io::Result<Self> {
        let path = gnss_path_for(recording);
        let file = File::options().write(true).create_new(true).open(&path)?;
        let mut w = BufWriter::new(file);
        write!(w, "{GNSS_MAGIC}\n{GNSS_COLUMNS}\n")?;
        w.flush()?;
        Ok(Self { path, w, fixes: 0 })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn write(&mut self, f: &GnssFix) -> std::io::Result<()> {
        self.w.write_all(format_fix(f).as_bytes())?;
        self.w.flush()?;
        self.fixes += 1;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fix(t: f64) -> GnssFix {
        GnssFix {
            t_s: t,
            utc_s: Some(1.7e9 + t),
            lat_deg: 48.137_123_45,
            lon_deg: -11.575_432_1,
            height_m: Some(521.3),
            eph_m: Some(1.8),
            epv_m: None,
            hdop: Some(0.9),
            mode: FixMode::ThreeD,
            sats: Some(9),
        }
    }

    #[test]
    fn round_trip_and_a_cut_last_line() {
        let fixes = vec![fix(1.0), fix(2.0)];
        let text = fixes_text(&fixes);
        let p = Path::new("walk-gnss.csv");
        assert_eq!(parse_fixes(&text, p).unwrap().fixes, fixes);
        let cut = format!("{text}3.0,17000");
        let read = parse_fixes(&cut, p).unwrap();
        assert_eq!((read.fixes, read.skipped_rows), (fixes.clone(), 0));
        assert!(parse_fixes("t_s\n", p).is_err());
        assert!(parse_fixes(&format!("{GNSS_MAGIC}\nt_s\n"), p).is_err());
    }

    #[test]
    fn a_bad_row_is_skipped_and_named_never_fatal() {
        let fixes = vec![fix(1.0), fix(2.0), fix(3.0)];
        let p = Path::new("walk-gnss.csv");
        let text = fixes_text(&fixes);
        // Row 2 (line 4) made bad in each way a receiver or a hand edit could.
        for (from, to, says) in [
            ("48.137123450", "4x.137", "lat_deg"),
            ("48.137123450", "95.5", "not a latitude"),
            ("-11.575432100", &"9".repeat(309), "309 characters"),
            (",3,9\n", ",3,5001\n", "not a count"),
            (",3,9\n", ",7,9\n", "mode"),
            ("1.800", "-1", "eph"),
        ] {
            let mut lines: Vec<String> = text.lines().map(String::from).collect();
            let row = format!("{}\n", lines[3]).replacen(from, to, 1);
            lines[3] = row.trim_end().to_string();
            let bad = lines.join("\n") + "\n";
            let read = parse_fixes(&bad, p).unwrap();
            assert_eq!(read.fixes, vec![fix(1.0), fix(3.0)], "{to}");
            assert_eq!(read.skipped_rows, 1);
            assert!(
                read.skipped[0].starts_with("walk-gnss.csv:4: ") && read.skipped[0].contains(says),
                "{:?}",
                read.skipped
            );
            assert!(read.skipped[0].len() < 200, "{:?}", read.skipped);
        }
        assert_eq!(
            gnss_path_for(Path::new("/d/walk.csv")),
            Path::new("/d/walk-gnss.csv")
        );
    }
}
