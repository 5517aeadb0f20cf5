//! The application config file (TOML). Every field is optional; unknown keys are errors
//! that name the file and the key.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::Invalid;
use crate::live::LiveConfig;
use crate::nav::NavConfig;
use crate::tui::TuiConfig;
use crate::walk::export::ExportConfig;

/// The config file's error: it names the file, and the key.
pub type ConfigError = crate::error::FileError;

#[derive(Debug, Clone, Default, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct AppConfig {
    pub nav: NavConfig,
    pub live: LiveConfig,
    pub tui: TuiConfig,
    pub export: ExportConfig,
    pub uplink: crate::uplink::UplinkConfig,
    pub team: crate::uplink::team::TeamConfig,
    pub cot: crate::uplink::cot::CotConfig,
    pub gnss: crate::session::gnss::GnssSourceConfig,
    /// `[alarm]`: the no-motion alarm (not a certified PASS device).
    pub alarm: crate::alarm::AlarmConfig,
    /// `[checkin]`: the known points the walker checks in at.
    pub checkin: crate::walk::points::CheckInConfig,
    /// `[floors]`: the storeys, the same keys as `[nav.floors]` (either, not both).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub floors: Option<crate::nav::FloorConfig>,
}

impl AppConfig {
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        Self::parse(&read_config(path)?, path)
    }

    pub fn parse(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let table: toml::Table = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        if table.contains_key("heading") {
            return Err(ConfigError::invalid(
                path,
                Invalid::new("heading", "has moved: the heading aids are `[nav.heading]`"),
            ));
        }
        let nav_floors = table.get("nav").and_then(|n| n.get("floors")).is_some();
        if table.contains_key("floors") && nav_floors {
            return Err(ConfigError::invalid(
                path,
                Invalid::new(
                    "floors",
                    "is set twice: as `[floors]` and as `[nav.floors]` (keep one)",
                ),
            ));
        }
        let mut cfg: AppConfig = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        if let Some(f) = cfg.floors.take() {
            // Checked under the name the file gave it.
            f.validate()
                .map_err(|e| ConfigError::invalid(path, e.within("floors")))?;
            cfg.nav.floors = f;
        }
        if !cfg.nav.imu.profile.is_empty() {
            // The keys the file sets win over the profile's numbers.
            let given: Vec<String> = table
                .get("nav")
                .and_then(|n| n.get("imu")?.as_table())
                .map(|t| t.keys().cloned().collect())
                .unwrap_or_default();
            apply_imu_profile(&mut cfg.nav.imu, &given).map_err(|message| {
                ConfigError::invalid(path, Invalid::new("nav.imu.profile", message))
            })?;
        }
        cfg.validate(path)?;
        Ok(cfg)
    }

    /// Turns HDE on (`--building`).
    pub fn set_building(&mut self) {
        self.nav.heading.mode = crate::nav::HeadingMode::Building;
    }

    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let invalid = |e: Invalid| ConfigError::invalid(path, e);
        self.nav.validate().map_err(invalid)?;
        self.live.validate().map_err(invalid)?;
        self.tui.validate().map_err(invalid)?;
        self.export.validate().map_err(invalid)?;
        self.uplink.validate().map_err(invalid)?;
        self.team.validate().map_err(invalid)?;
        self.cot.validate().map_err(invalid)?;
        self.alarm.validate().map_err(invalid)?;
        self.gnss.validate().map_err(invalid)
    }
}

/// A config file's text.
fn read_config(path: &Path) -> Result<String, ConfigError> {
    crate::files::read_settings(path).map_err(|source| ConfigError::Io {
        what: "config",
        path: path.to_path_buf(),
        source,
    })
}

/// Where the config was found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ConfigOrigin {
    /// `--config FILE`.
    Flag(PathBuf),
    /// `$PDR_CONFIG`.
    Env(PathBuf),
    /// The user's config file (`$XDG_CONFIG_HOME/pdr/pdr.toml`).
    User(PathBuf),
    /// None: the built-in defaults.
    Defaults,
}

impl ConfigOrigin {
    pub fn path(&self) -> Option<&Path> {
        match self {
            ConfigOrigin::Flag(p) | ConfigOrigin::Env(p) | ConfigOrigin::User(p) => Some(p),
            ConfigOrigin::Defaults => None,
        }
    }

    /// In words: "/home/x/.config/pdr/pdr.toml ($XDG_CONFIG_HOME)".
    pub fn describe(&self) -> String {
        match self {
            ConfigOrigin::Flag(p) => format!("{} (--config)", p.display()),
            ConfigOrigin::Env(p) => format!("{} ($PDR_CONFIG)", p.display()),
            ConfigOrigin::User(p) => format!("{} (the user's config file)", p.display()),
            ConfigOrigin::Defaults => "the built-in defaults (no config file)".into(),
        }
    }
}

/// The user's config file: `$XDG_CONFIG_HOME/pdr/pdr.toml`, else `~/.config/pdr/pdr.toml`.
pub fn user_config_path() -> Option<PathBuf> {
    let non_empty = |k: &str| std::env::var_os(k).filter(|v| !v.is_empty());
    if let Some(x) = non_empty("XDG_CONFIG_HOME") {
        return Some(PathBuf::from(x).join("pdr/pdr.toml"));
    }
    non_empty("HOME").map(|h| PathBuf::from(h).join(".config/pdr/pdr.toml"))
}

/// Which config applies: `--config`, else `$PDR_CONFIG`, else the user's config file if
/// it exists, else the defaults.
pub fn locate(explicit: Option<&Path>) -> ConfigOrigin {
    if let Some(p) = explicit {
        return ConfigOrigin::Flag(p.to_path_buf());
    }
    if let Some(p) = std::env::var_os("PDR_CONFIG").filter(|v| !v.is_empty()) {
        return ConfigOrigin::Env(PathBuf::from(p));
    }
    match user_config_path() {
        Some(p) if p.exists() => ConfigOrigin::User(p),
        _ => ConfigOrigin::Defaults,
    }
}

impl AppConfig {
    /// The config `origin` names (the defaults for none).
    pub fn load_from(origin: &ConfigOrigin) -> Result<Self, ConfigError> {
        match origin.path() {
            Some(p) => Self::load(p),
            None => Ok(Self::default()),
        }
    }

    /// The config `origin` names, as TOML, each section preceded by where it came from
    /// (the file is read once: its keys say which values it set).
    pub fn explain(origin: &ConfigOrigin) -> Result<String, ConfigError> {
        let (cfg, set) = match origin.path() {
            Some(p) => {
                let text = read_config(p)?;
                let cfg = Self::parse(&text, p)?;
                // `parse` has read it as TOML already: this cannot fail.
                let set: toml::Table = toml::from_str(&text).unwrap_or_default();
                (cfg, Some(set))
            }
            None => (Self::default(), None),
        };
        let mut shown = cfg.clone();
        // A secret is not printed: that it is set is enough.
        if !shown.uplink.password.is_empty() {
            shown.uplink.password = "(set, not shown)".into();
        }
        for k in [&mut shown.uplink.order_key, &mut shown.team.order_key] {
            if !k.is_empty() {
                *k = "(set, not shown)".into();
            }
        }
        // The directory actually used, not the empty "default" it stands for.
        if shown.live.data_dir.is_empty() {
            shown.live.data_dir = cfg.live.data_dir().display().to_string();
        }
        let table = toml::Table::try_from(&shown).map_err(|e| ConfigError::Parse {
            path: origin.path().map(Path::to_path_buf).unwrap_or_default(),
            message: e.to_string(),
        })?;
        let mut out = format!("# The effective config, read from {}.\n", origin.describe());
        fn sections(
            t: &toml::Table,
            set: Option<&toml::Table>,
            prefix: &str,
            origin: &ConfigOrigin,
            out: &mut String,
        ) {
            let leaves: toml::Table = t
                .iter()
                .filter(|(_, v)| !v.is_table())
                .map(|(k, v)| (k.clone(), v.clone()))
                .collect();
            if !prefix.is_empty() && !leaves.is_empty() {
                let given: Vec<&String> = leaves
                    .keys()
                    .filter(|k| set.is_some_and(|s| s.contains_key(*k)))
                    .collect();
                let from = match (origin.path(), given.is_empty()) {
                    (Some(p), false) => format!(
                        "{} ({}); the rest defaults",
                        p.display(),
                        given
                            .iter()
                            .map(|k| k.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                    _ => "defaults".into(),
                };
                out.push_str(&format!("\n# [{prefix}]: {from}\n[{prefix}]\n"));
                out.push_str(&toml::to_string(&leaves).unwrap_or_default());
            }
            for (k, v) in t {
                if let toml::Value::Table(sub) = v {
                    let key = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    let sub_set = set.and_then(|s| s.get(k)).and_then(|v| v.as_table());
                    sections(sub, sub_set, &key, origin, out);
                }
            }
        }
        sections(&table, set.as_ref(), "", origin, &mut out);
        Ok(out)
    }
}

/// Fills the filter's noise model from a named IMU's datasheet numbers (the
/// profiles of `imu::profile`), except for the keys in `given`.
pub fn apply_imu_profile(imu: &mut crate::nav::ImuNoise, given: &[String]) -> Result<(), String> {
    let p = crate::imu::SensorProfile::by_name(&imu.profile).ok_or_else(|| {
        format!(
            "{:?} is not one of {}",
            imu.profile,
            crate::imu::profile::PROFILE_NAMES.join(", ")
        )
    })?;
    let from = crate::imu::profile::nav_config_for(&p, &crate::nav::NavConfig::default()).imu;
    let keep = |k: &str| given.iter().any(|g| g == k);
    if !keep("gyro_arw_deg_per_sqrt_h") {
        imu.gyro_arw_deg_per_sqrt_h = from.gyro_arw_deg_per_sqrt_h;
    }
    if !keep("accel_vrw_mps_per_sqrt_h") {
        imu.accel_vrw_mps_per_sqrt_h = from.accel_vrw_mps_per_sqrt_h;
    }
    if !keep("gyro_bias_instability_deg_per_h") {
        imu.gyro_bias_instability_deg_per_h = from.gyro_bias_instability_deg_per_h;
    }
    if !keep("accel_bias_instability_mg") {
        imu.accel_bias_instability_mg = from.accel_bias_instability_mg;
    }
    if !keep("initial_accel_bias_mg") {
        imu.initial_accel_bias_mg = from.initial_accel_bias_mg;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_imu_profile_fills_the_keys_not_given() {
        let c = AppConfig::parse(
            "[nav.imu]\nprofile = \"nimu\"\naccel_vrw_mps_per_sqrt_h = 0.5\n",
            Path::new("p.toml"),
        )
        .unwrap();
        assert_eq!(c.nav.imu.gyro_arw_deg_per_sqrt_h, 4.4);
        assert_eq!(c.nav.imu.gyro_bias_instability_deg_per_h, 80.0);
        assert_eq!(c.nav.imu.accel_vrw_mps_per_sqrt_h, 0.5);
        let e = AppConfig::parse("[nav.imu]\nprofile = \"mpu\"\n", Path::new("p.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("nav.imu.profile") && e.contains("p.toml"), "{e}");
    }

    #[test]
    fn heading_aids_have_one_home() {
        let c =
            AppConfig::parse("[nav.heading]\nmode = \"building\"\n", Path::new("h.toml")).unwrap();
        assert_eq!(c.nav.heading.mode, crate::nav::HeadingMode::Building);
        let e = AppConfig::parse("[heading]\nmode = \"building\"\n", Path::new("h.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("h.toml") && e.contains("[nav.heading]"), "{e}");
        let e = AppConfig::parse("[nav.heading]\nstraight_strides = 1\n", Path::new("h.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("nav.heading.straight_strides"), "{e}");
    }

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
