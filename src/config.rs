//! The application config file (TOML). Every field is optional; unknown keys are errors
//! that name the file and the key.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::live::LiveConfig;
use crate::nav::NavConfig;
use crate::tui::TuiConfig;
use crate::walk::export::ExportConfig;

#[derive(Debug, Error)]
pub enum ConfigError {
    #[error("{path}: cannot read the config: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("{path}: key `{key}` {message}")]
    Invalid {
        path: PathBuf,
        key: String,
        message: String,
    },
}

#[derive(Debug, Clone, Default, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct AppConfig {
    pub nav: NavConfig,
    pub live: LiveConfig,
    pub tui: TuiConfig,
    pub export: ExportConfig,
}

impl AppConfig {
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    pub fn parse(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let cfg: AppConfig = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        cfg.validate(path)?;
        Ok(cfg)
    }

    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let invalid = |(key, message): (String, String)| ConfigError::Invalid {
            path: path.to_path_buf(),
            key,
            message,
        };
        self.nav.validate().map_err(invalid)?;
        self.live.validate().map_err(invalid)?;
        self.tui.validate().map_err(invalid)?;
        self.export.validate().map_err(invalid)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_key_names_file_and_key() {
        let e = AppConfig::parse("[nav]\ngravity = 9.8\n", Path::new("my.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("my.toml") && e.contains("gravity"), "{e}");
    }

    #[test]
    fn bad_value_names_key() {
        let e = AppConfig::parse("[nav.shoe]\nwindow_s = -1.0\n", Path::new("c.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("nav.shoe.window_s"), "{e}");
    }

    #[test]
    fn committed_sample_config_parses_to_the_defaults() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/pdr.toml");
        let cfg = AppConfig::load(&path).unwrap();
        assert_eq!(cfg, AppConfig::default());
    }
}
