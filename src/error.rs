//! The error of a settings file (the config, a scenario, a manifest): it names the
//! file, and the key or entry where it went wrong.

use std::path::PathBuf;

pub use crate::nav::validate::Invalid;

#[derive(Debug, thiserror::Error)]
pub enum FileError {
    #[error("{path}: cannot read the {what}: {source}")]
    Io {
        /// "config", "scenario", "manifest".
        what: &'static str,
        path: PathBuf,
        source: std::io::Error,
    },
    /// Not TOML, a type error, an unknown key (the parser's message with line and column).
    #[error("{path}: {message}")]
    Parse { path: PathBuf, message: String },
    /// A key whose value fails its check.
    #[error("{path}: {source}")]
    Invalid { path: PathBuf, source: Invalid },
    /// An entry (a manifest's recording) that is wrong as a whole.
    #[error("{path}: {entry}: {message}")]
    Entry {
        path: PathBuf,
        entry: String,
        message: String,
    },
}

impl FileError {
    /// A failed check of a key in the file at `path`.
    pub fn invalid(path: &std::path::Path, source: Invalid) -> Self {
        FileError::Invalid {
            path: path.to_path_buf(),
            source,
        }
    }
}
