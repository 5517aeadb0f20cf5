//! A recording's companion files (its GNSS fixes, its events): where they lie, their
//! lines (a first line naming the kind, comments, a columns line), and the error of
//! one that cannot be read.

use std::path::{Path, PathBuf};

/// A recording's companion file: `walk.csv` -> `walk-WHAT.csv` beside it.
pub fn beside(recording: &Path, what: &str) -> PathBuf {
    let stem = recording
        .file_stem()
        .map_or_else(|| "recording".into(), |s| s.to_string_lossy().into_owned());
    recording.with_file_name(format!("{stem}-{what}.csv"))
}

/// A recording's companion file (fixes, events) that cannot be read: where, and why.
#[derive(Debug, thiserror::Error)]
pub enum CompanionError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}:{line}: {message}", path.display())]
    Bad {
        path: PathBuf,
        line: usize,
        message: String,
    },
}

/// A companion file's data line: its number, its text, whether it is a last one cut.
pub type CompanionLine<'a> = (usize, &'a str, bool);

/// The data lines of one of pdr's companion files (a recording's fixes, its events):
/// its first line must be `magic`, comments and blank lines are skipped, the first
/// other line must be `columns`. Each data line comes with its line number and whether
/// it is a last line cut short (no newline after it: a crash while writing). The error
/// is the line number and what is wrong there.
pub fn companion_lines<'a>(
    text: &'a str,
    magic: &str,
    columns: &str,
    what: &str,
) -> Result<Vec<CompanionLine<'a>>, (usize, String)> {
    let complete = text.ends_with('\n');
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::new();
    let mut header_seen = false;
    for (i, raw) in lines.iter().enumerate() {
        let n = i + 1;
        let line = raw.trim_end_matches('\r');
        if i == 0 && line.trim() != magic {
            return Err((
                n,
                format!("not a pdr {what} file (the first line must be {magic:?})"),
            ));
        }
        if line.starts_with('#') || line.trim().is_empty() {
            continue;
        }
        if !header_seen {
            if line.trim() != columns {
                return Err((n, format!("the columns must be {columns}")));
            }
            header_seen = true;
            continue;
        }
        out.push((n, line, !complete && i + 1 == lines.len()));
    }
    Ok(out)
}
