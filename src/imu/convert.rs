//! `pdr import`: recordings a manifest describes, written in the project's format (SI
//! units, the manifest's rate, sensor and source in the header; every value with the
//! digits it needs to read back bit for bit), streamed row by row
//! with the same checks and messages as `pdr eval`, and a manifest of the converted
//! files with their truth (a waypoints file is copied beside them).

use std::path::{Path, PathBuf};

use super::import::{ImportError, ImportStats};
use super::lines::{MAX_RECORDING_BYTES, open_file};
use super::manifest::{Manifest, RecordingSpec, Truth};
use super::recording::RecordingWriter;
use super::source::header_for;
use super::stream::SampleReader;

/// One converted recording.
#[derive(Debug, Clone)]
pub struct Converted {
    pub name: String,
    pub file: PathBuf,
    pub stats: ImportStats,
}

fn toml_str(s: &str) -> String {
    toml::Value::String(s.to_string()).to_string()
}

fn toml_opt(key: &str, v: Option<f64>) -> String {
    v.map_or(String::new(), |v| format!(", {key} = {v}"))
}

fn note(n: &Option<String>) -> String {
    n.as_deref()
        .map_or(String::new(), |n| format!(", note = {}", toml_str(n)))
}

/// A file name for a recording's name: what a file system and a shell take.
fn file_stem(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') {
                c
            } else {
                '_'
            }
        })
        .collect();
    let s = s.trim_start_matches('.').to_string();
    if s.is_empty() { "recording".into() } else { s }
}

/// The truth line of a converted entry (a waypoints file copied into `out_dir`).
fn truth_line(
    m: &Manifest,
    spec: &RecordingSpec,
    stem: &str,
    out_dir: &Path,
) -> Result<String, ImportError> {
    let Some(t) = &spec.truth else {
        return Ok(String::new());
    };
    Ok(match t {
        Truth::ClosedLoop {
            tolerance_m,
            path_m,
            note: n,
        } => format!(
            "truth = {{ kind = \"closed-loop\"{}{}{} }}\n",
            toml_opt("tolerance_m", *tolerance_m),
            toml_opt("path_m", *path_m),
            note(n)
        ),
        Truth::Distance {
            meters,
            from_s,
            to_s,
            steps,
            note: n,
        } => format!(
            "truth = {{ kind = \"distance\", meters = {meters}, from_s = {from_s}, to_s = {to_s}{}{} }}\n",
            steps.map_or(String::new(), |s| format!(", steps = {s}")),
            note(n)
        ),
        Truth::Waypoints { file, note: n } => {
            let from = m.resolve(file)?;
            let to_name = format!("{stem}_waypoints.csv");
            let to = out_dir.join(&to_name);
            let mut input = open_file(&from, 1 << 30)?;
            crate::files::write_output(&to, |w| std::io::copy(&mut input, w).map(|_| ())).map_err(
                |source| ImportError::Write {
                    path: to.clone(),
                    source,
                },
            )?;
            format!(
                "truth = {{ kind = \"waypoints\", file = {}{} }}\n",
                toml_str(&to_name),
                note(n)
            )
        }
    })
}

/// Converts the recordings of `manifest` (only `name`, when given) into `out_dir`, and
/// writes `out_dir/manifest.toml` describing them. Each is streamed: memory does not
/// grow with a recording. A recording that cannot be read stops the import with its
/// file and line (nothing half-written is left under its name).
pub fn import_manifest(
    manifest: &Path,
    name: Option<&str>,
    allow_outside: bool,
    out_dir: &Path,
) -> Result<Vec<Converted>, ImportError> {
    let mut m = Manifest::load(manifest)?;
    m.allow_outside = allow_outside;
    let specs: Vec<&RecordingSpec> = match name {
        Some(n) => {
            let found: Vec<&RecordingSpec> = m.recordings.iter().filter(|r| r.name == n).collect();
            if found.is_empty() {
                return Err(ImportError::File {
                    path: manifest.to_path_buf(),
                    message: format!("no recording named {}", crate::files::quote(n)),
                });
            }
            found
        }
        None => m.recordings.iter().collect(),
    };
    // Before anything is written: every input is known (so no output replaces one,
    // even one not read yet), and no two outputs share a name.
    crate::files::declare_input(manifest);
    let mut names: std::collections::BTreeMap<String, &str> = std::collections::BTreeMap::new();
    names.insert("manifest.toml".into(), "the manifest");
    for spec in &specs {
        crate::files::declare_input(&m.resolve(&spec.file)?);
        if let Some(Truth::Waypoints { file, .. }) = &spec.truth {
            crate::files::declare_input(&m.resolve(file)?);
        }
        let stem = file_stem(&spec.name);
        let mut outs = vec![format!("{stem}.csv")];
        if matches!(spec.truth, Some(Truth::Waypoints { .. })) {
            outs.push(format!("{stem}_waypoints.csv"));
        }
        for o in outs {
            if let Some(other) = names.insert(o.clone(), &spec.name) {
                return Err(ImportError::File {
                    path: manifest.to_path_buf(),
                    message: format!(
                        "recordings {} and {} would both be written to {}: rename one",
                        crate::files::quote(other),
                        crate::files::quote(&spec.name),
                        out_dir.join(&o).display()
                    ),
                });
            }
        }
    }
    std::fs::create_dir_all(out_dir).map_err(|source| ImportError::Write {
        path: out_dir.to_path_buf(),
        source,
    })?;
    let mut entries = format!(
        "# Written by `pdr import {}`: the recordings in the project's format (SI units).\n",
        manifest.display()
    );
    let mut out = Vec::new();
    for spec in specs {
        let file = m.resolve(&spec.file)?;
        let stem = file_stem(&spec.name);
        let to_name = format!("{stem}.csv");
        let to = out_dir.join(&to_name);
        let header = header_for(spec);
        let mut reader = SampleReader::new(spec, open_file(&file, MAX_RECORDING_BYTES)?, &file)?;
        let mut stats = None;
        let mut read_err = None;
        crate::files::write_output(&to, |w| {
            let mut rw = RecordingWriter::new(w, header.clone())?.exact();
            for s in reader.by_ref() {
                rw.write(&s)?;
            }
            rw.flush()?;
            match reader.finish() {
                Ok(s) => {
                    stats = Some(s);
                    Ok(())
                }
                Err(e) => {
                    read_err = Some(e);
                    Err(std::io::Error::other("the recording could not be read"))
                }
            }
        })
        .map_err(|source| match read_err.take() {
            Some(e) => e,
            None => ImportError::Write {
                path: to.clone(),
                source,
            },
        })?;
        entries.push('\n');
        entries.push_str(&header.manifest_entry(&spec.name, &to_name));
        entries.push_str(&truth_line(&m, spec, &stem, out_dir)?);
        out.push(Converted {
            name: spec.name.clone(),
            file: to,
            stats: stats.unwrap_or_default(),
        });
    }
    let mpath = out_dir.join("manifest.toml");
    crate::files::write_output(&mpath, |w| w.write_all(entries.as_bytes())).map_err(|source| {
        ImportError::Write {
            path: mpath.clone(),
            source,
        }
    })?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_vendor_csv_becomes_a_recording_with_its_truth() {
        let d = std::env::temp_dir().join(format!("pdr-convert-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        // Degrees a second and g, a header line, a time column in ms.
        let mut csv = String::from("t_ms,gx,gy,gz,ax,ay,az\n");
        for k in 0..400 {
            csv.push_str(&format!(
                "{},{},0,0,0,0,1\n",
                k * 10,
                if k > 200 { 90.0 } else { 0.0 }
            ));
        }
        std::fs::write(d.join("log.csv"), csv).unwrap();
        std::fs::write(d.join("wp.csv"), "time_s,x_m,y_m\n0,0,0\n3,1,0\n").unwrap();
        std::fs::write(
            d.join("manifest.toml"),
            "[[recording]]\nname = \"my log/1\"\nfile = \"log.csv\"\nsensor = \"X\"\nrate_hz = 100.0\n\
             skip_lines = 1\ntime = { column = 0, unit = \"ms\" }\n\
             gyro = { columns = [1, 2, 3], unit = \"deg/s\" }\n\
             accel = { columns = [4, 5, 6], unit = \"g\" }\n\
             truth = { kind = \"waypoints\", file = \"wp.csv\", note = \"n\" }\n",
        )
        .unwrap();
        let out = d.join("out");
        let c = import_manifest(&d.join("manifest.toml"), None, false, &out).unwrap();
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].file, out.join("my_log_1.csv"));
        assert_eq!(c[0].stats.rows, 400);
        let (h, rec) = crate::imu::read_recording(&c[0].file).unwrap();
        assert_eq!((h.rate_hz, h.sensor.as_str()), (100.0, "X"));
        let last = rec.samples.last().unwrap();
        assert!((last.gyro_rps.x - 90f64.to_radians()).abs() < 1e-6);
        assert!((last.accel_mps2.z - crate::nav::STANDARD_GRAVITY).abs() < 1e-5);
        assert!((last.t_s - 3.99).abs() < 1e-9);
        // The new manifest reads back, with its truth beside it.
        let m = Manifest::load(&out.join("manifest.toml")).unwrap();
        assert_eq!(m.recordings[0].name, "my log/1");
        assert!(
            matches!(&m.recordings[0].truth, Some(Truth::Waypoints { file, .. }) if file == Path::new("my_log_1_waypoints.csv"))
        );
        assert!(out.join("my_log_1_waypoints.csv").exists());
        // A bad row stops the import with its line, and leaves no file of that name.
        std::fs::write(
            d.join("log.csv"),
            "t_ms,gx,gy,gz,ax,ay,az\n0,0,0,0,0,0,1\n10,x,0,0,0,0,1\n",
        )
        .unwrap();
        let _ = std::fs::remove_dir_all(&out);
        let e = import_manifest(&d.join("manifest.toml"), Some("my log/1"), false, &out)
            .err()
            .unwrap();
        assert!(e.to_string().contains("log.csv:3"), "{e}");
        assert!(!out.join("my_log_1.csv").exists());
        std::fs::remove_dir_all(&d).unwrap();
    }
}
