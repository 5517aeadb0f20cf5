//! Any recording a command can use: a `pdr` recording (`walk.csv`), or one that a
//! manifest describes (`MANIFEST#NAME`: a vendor's CSV, read with the manifest's
//! columns, units and rate), streamed the same way. The second is what lets `replay`,
//! `export`, `plot`, `loops` and `allan` read a SensorConnect log or a dataset's file
//! without converting it first (`pdr import` converts it when a copy is wanted).

use std::path::{Path, PathBuf};

use super::import::ImportError;
use super::lines::{MAX_RECORDING_BYTES, open_file};
use super::manifest::{Manifest, RecordingSpec};
use super::recording::{FileReader, RecordingHeader, open_pdr_recording};
use super::stream::SampleReader;

/// `MANIFEST#NAME` split, when `path` is one: a file of that exact name (a `#` in a
/// file name) is a recording, not a reference.
pub fn manifest_ref(path: &Path) -> Option<(PathBuf, String)> {
    let s = path.to_str()?;
    let (m, name) = s.rsplit_once('#')?;
    if name.is_empty() || m.is_empty() || path.exists() {
        return None;
    }
    Some((PathBuf::from(m), name.to_string()))
}

/// The recording `name` of the manifest at `manifest`, with the file it names
/// (checked to stay in the manifest's folder).
pub fn manifest_entry(
    manifest: &Path,
    name: &str,
) -> Result<(RecordingSpec, PathBuf), ImportError> {
    let err = |message: String| ImportError::File {
        path: manifest.to_path_buf(),
        message,
    };
    let m = Manifest::load(manifest)?;
    let Some(spec) = m.recordings.iter().find(|r| r.name == name) else {
        let names: Vec<&str> = m
            .recordings
            .iter()
            .map(|r| r.name.as_str())
            .take(20)
            .collect();
        return Err(err(format!(
            "no recording named {} (it has: {})",
            crate::files::quote(name),
            if names.is_empty() {
                "none".to_string()
            } else {
                names.join(", ")
            }
        )));
    };
    let file = m.resolve(&spec.file)?;
    Ok((spec.clone(), file))
}

/// The header a manifest entry stands for: its rate, sensor and source, and the
/// columns it has.
pub fn header_for(spec: &RecordingSpec) -> RecordingHeader {
    let mut h = RecordingHeader::new(
        spec.rate_hz,
        spec.sensor.as_deref().unwrap_or("unknown sensor"),
        spec.source.as_deref().unwrap_or(&spec.name),
    );
    h.has_mag = spec.mag.is_some();
    h.has_temp = spec.temperature.is_some();
    h
}

/// Opens a recording for streaming: `path` is a `pdr` recording, or `MANIFEST#NAME`.
pub fn open_any(path: &Path) -> Result<(RecordingHeader, FileReader), ImportError> {
    match manifest_ref(path) {
        None => open_pdr_recording(path),
        Some((manifest, name)) => {
            let (spec, file) = manifest_entry(&manifest, &name)?;
            let input = open_file(&file, MAX_RECORDING_BYTES)?;
            Ok((header_for(&spec), SampleReader::new(&spec, input, &file)?))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn references_are_told_from_files() {
        assert_eq!(
            manifest_ref(Path::new("d/manifest.toml#walk-1")),
            Some((PathBuf::from("d/manifest.toml"), "walk-1".to_string()))
        );
        assert_eq!(manifest_ref(Path::new("walk.csv")), None);
        assert_eq!(manifest_ref(Path::new("m.toml#")), None);
        assert_eq!(manifest_ref(Path::new("#x")), None);
        // A file whose name holds '#' is that file.
        let d = std::env::temp_dir().join(format!("pdr-src-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let f = d.join("walk#2.csv");
        std::fs::write(&f, "x").unwrap();
        assert_eq!(manifest_ref(&f), None);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn an_unknown_name_lists_the_manifest_s_recordings() {
        let d = std::env::temp_dir().join(format!("pdr-src-names-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let m = d.join("manifest.toml");
        std::fs::write(
            &m,
            "[[recording]]\nname = \"a\"\nfile = \"a.csv\"\nrate_hz = 100.0\n\
             gyro = { columns = [1, 2, 3], unit = \"rad/s\" }\n\
             accel = { columns = [4, 5, 6], unit = \"g\" }\n",
        )
        .unwrap();
        let e = open_any(&PathBuf::from(format!("{}#b", m.display())))
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("no recording named \"b\" (it has: a)"), "{e}");
        let e = open_any(&PathBuf::from(format!("{}#a", m.display())))
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("a.csv"), "{e}");
        std::fs::remove_dir_all(&d).unwrap();
    }
}
