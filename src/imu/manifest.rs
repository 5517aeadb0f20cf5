//! The recording manifest (its schema: the README, "Manifest schema").

use std::path::{Path, PathBuf};

use serde::Deserialize;

/// The highest column index a manifest may name.
pub const MAX_COLUMN: usize = 1023;

/// A manifest's error: it names the file, and the recording or key.
pub type ManifestError = crate::error::FileError;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
pub enum TimeUnit {
    #[serde(rename = "s")]
    S,
    #[serde(rename = "ms")]
    Ms,
    #[serde(rename = "us")]
    Us,
}

impl TimeUnit {
    pub fn to_seconds(self) -> f64 {
        match self {
            TimeUnit::S => 1.0,
            TimeUnit::Ms => 1e-3,
            TimeUnit::Us => 1e-6,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
pub enum GyroUnit {
    #[serde(rename = "rad/s")]
    RadPerS,
    #[serde(rename = "deg/s")]
    DegPerS,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
pub enum AccelUnit {
    #[serde(rename = "m/s^2")]
    MPerS2,
    #[serde(rename = "g")]
    G,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
pub enum MagUnit {
    #[serde(rename = "gauss")]
    Gauss,
    #[serde(rename = "uT")]
    MicroTesla,
    #[serde(rename = "nT")]
    NanoTesla,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeSpec {
    pub column: usize,
    pub unit: TimeUnit,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VecSpec<U> {
    pub columns: [usize; 3],
    pub unit: U,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "kind", deny_unknown_fields)]
pub enum Truth {
    #[serde(rename = "closed-loop")]
    ClosedLoop {
        tolerance_m: Option<f64>,
        path_m: Option<f64>,
        note: Option<String>,
    },
    #[serde(rename = "waypoints")]
    Waypoints { file: PathBuf, note: Option<String> },
    #[serde(rename = "distance")]
    Distance {
        meters: f64,
        from_s: f64,
        to_s: f64,
        steps: Option<u64>,
        note: Option<String>,
    },
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordingSpec {
    pub name: String,
    pub file: PathBuf,
    pub source: Option<String>,
    pub sensor: Option<String>,
    pub rate_hz: f64,
    #[serde(default = "default_delimiter")]
    pub delimiter: String,
    #[serde(default)]
    pub skip_lines: usize,
    pub min_fields: Option<usize>,
    pub time: Option<TimeSpec>,
    pub gyro: VecSpec<GyroUnit>,
    pub accel: VecSpec<AccelUnit>,
    pub mag: Option<VecSpec<MagUnit>>,
    /// Optional sensor temperature column in degC (not in the shared schema's table,
    /// but recordings made by `pdr` carry it).
    pub temperature: Option<usize>,
    pub truth: Option<Truth>,
}

fn default_delimiter() -> String {
    ",".to_string()
}

/// How fields of a row are separated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Delimiter {
    Char(char),
    Whitespace,
}

impl RecordingSpec {
    pub fn delimiter(&self) -> Result<Delimiter, String> {
        match self.delimiter.as_str() {
            "whitespace" => Ok(Delimiter::Whitespace),
            "," => Ok(Delimiter::Char(',')),
            ";" => Ok(Delimiter::Char(';')),
            "\t" => Ok(Delimiter::Char('\t')),
            other => Err(format!(
                "delimiter {other:?} is not one of \",\", \";\", \"\\t\" or \"whitespace\""
            )),
        }
    }

    /// The highest column index any value is read from.
    pub fn max_column(&self) -> usize {
        let mut m = self
            .gyro
            .columns
            .iter()
            .chain(&self.accel.columns)
            .copied()
            .max()
            .unwrap_or(0);
        if let Some(t) = &self.time {
            m = m.max(t.column);
        }
        if let Some(mag) = &self.mag {
            m = m.max(mag.columns.iter().copied().max().unwrap_or(0));
        }
        if let Some(c) = self.temperature {
            m = m.max(c);
        }
        m
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct ManifestFile {
    #[serde(default)]
    recording: Vec<RecordingSpec>,
}

/// Entries past this many are read a `[[recording]]` at a time: a TOML document is
/// held in memory at tens of times its size while it is parsed, and a manifest of
/// 60 000 entries (12 MB) would take half a gigabyte to read for one of them.
const WHOLE_PARSE_ENTRIES: usize = 64;

/// The manifest's entries. A long one is parsed a `[[recording]]` table at a time (a
/// manifest holds nothing else, so each such part is a document of its own); any error
/// is that of the whole text, so its line numbers are the file's.
fn parse_entries(text: &str) -> Result<ManifestFile, toml::de::Error> {
    let mut starts = Vec::new();
    let mut at = 0;
    for line in text.split_inclusive('\n') {
        if line.trim() == "[[recording]]" {
            starts.push(at);
        }
        at += line.len();
    }
    if starts.len() <= WHOLE_PARSE_ENTRIES {
        return toml::from_str(text);
    }
    starts.push(text.len());
    let mut file: ManifestFile = toml::from_str(&text[..starts[0]])?;
    for w in starts.windows(2) {
        match toml::from_str::<ManifestFile>(&text[w[0]..w[1]]) {
            Ok(part) => file.recording.extend(part.recording),
            Err(_) => return toml::from_str(text),
        }
    }
    Ok(file)
}

/// A parsed manifest; recording paths are resolved against its folder.
#[derive(Debug, Clone, PartialEq)]
pub struct Manifest {
    pub path: PathBuf,
    pub dir: PathBuf,
    pub recordings: Vec<RecordingSpec>,
    /// Files may be anywhere (`--allow-outside`); otherwise inside [`Manifest::dir`].
    pub allow_outside: bool,
}

impl Manifest {
    pub fn load(path: &Path) -> Result<Self, ManifestError> {
        let text = crate::files::read_settings(path).map_err(|source| ManifestError::Io {
            what: "manifest",
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    pub fn parse(text: &str, path: &Path) -> Result<Self, ManifestError> {
        let file = parse_entries(text).map_err(|e| ManifestError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        let mut seen = std::collections::HashSet::new();
        for r in &file.recording {
            let invalid = |message: String| ManifestError::Entry {
                path: path.to_path_buf(),
                entry: format!("recording {:?}", r.name),
                message,
            };
            if !seen.insert(r.name.clone()) {
                return Err(invalid("the name is used twice".into()));
            }
            if !crate::nav::validate::RATE_RANGE_HZ.contains(&r.rate_hz) {
                return Err(invalid(format!(
                    "rate_hz must be within 1..10000 Hz, got {}",
                    crate::nav::validate::num(r.rate_hz)
                )));
            }
            if r.max_column() > MAX_COLUMN || r.min_fields.is_some_and(|m| m > MAX_COLUMN + 1) {
                return Err(invalid(format!(
                    "a column index (or min_fields) is over {MAX_COLUMN}: no recording is that wide"
                )));
            }
            r.delimiter().map_err(invalid)?;
            if let Some(Truth::Distance {
                meters,
                from_s,
                to_s,
                ..
            }) = &r.truth
                && !(*meters > 0.0 && to_s > from_s)
            {
                return Err(invalid(
                    "distance truth needs meters > 0 and to_s > from_s".into(),
                ));
            }
        }
        Ok(Self {
            path: path.to_path_buf(),
            dir,
            recordings: file.recording,
            allow_outside: false,
        })
    }

    /// A file the manifest names, relative to its folder. It may not leave that folder
    /// (an absolute path, `..`, or a symbolic link out of it) unless `allow_outside`
    /// (`--allow-outside`): a manifest from elsewhere must not read what it likes.
    pub fn resolve(&self, p: &Path) -> Result<PathBuf, ManifestError> {
        let full = if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.dir.join(p)
        };
        if self.allow_outside {
            return Ok(full);
        }
        let outside = |why: &str| ManifestError::Entry {
            path: self.path.clone(),
            entry: format!("file {:?}", p.display().to_string()),
            message: format!("{why} leaves the manifest's folder (--allow-outside allows it)"),
        };
        if p.is_absolute() {
            return Err(outside("an absolute path"));
        }
        if p.components()
            .any(|c| matches!(c, std::path::Component::ParentDir))
        {
            return Err(outside("a path through `..`"));
        }
        if let (Ok(f), Ok(d)) = (full.canonicalize(), self.dir.canonicalize())
            && !f.starts_with(&d)
        {
            return Err(outside("a symbolic link that"));
        }
        Ok(full)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry(k: usize) -> String {
        format!(
            "[[recording]]\nname = \"w{k}\"\nfile = \"walk.csv\"\nrate_hz = 200.0\n\
             gyro = {{ columns = [1, 2, 3], unit = \"rad/s\" }}\n\
             accel = {{ columns = [4, 5, 6], unit = \"m/s^2\" }}\n\
             [recording.truth]\nkind = \"closed-loop\"\n"
        )
    }

    #[test]
    fn a_long_manifest_reads_a_table_at_a_time_as_the_whole_would() {
        let text: String = (0..200).map(entry).collect();
        let parts = parse_entries(&text).unwrap();
        let whole: ManifestFile = toml::from_str(&text).unwrap();
        assert_eq!(parts, whole);
        assert_eq!(parts.recording.len(), 200);
        // An error in entry 150 is the whole text's, with the file's line number.
        let bad = text.replacen("name = \"w150\"", "name = ", 1);
        let e = parse_entries(&bad).unwrap_err().to_string();
        let line = bad.lines().position(|l| l == "name = ").unwrap() + 1;
        assert!(e.contains(&format!("line {line}")), "{e}");
    }
}
