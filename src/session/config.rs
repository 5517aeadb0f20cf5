//! `[live]`: the serial link's settings.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::Protocol;
use crate::imu::axes::AxisMap;
use crate::imu::csvline::CsvFormat;
use crate::imu::memsense::MemsenseConfig;
use crate::imu::mip::MipConfig;
use crate::imu::protocol::Settings;
use crate::imu::recorder::default_data_dir;
use crate::nav::validate::{Invalid, RATE_RANGE_HZ, check_count, check_range};

/// `[live]` in the config file.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct LiveConfig {
    pub port: String,
    pub baud: u32,
    pub protocol: Protocol,
    /// Nominal sample rate of the IMU, Hz (detector windows; the header of recordings).
    pub rate_hz: f64,
    /// Boot axes in sensor axes (see [`AxisMap`]).
    pub axes: AxisMap,
    /// Record every session.
    pub record: bool,
    /// Where recordings go; empty: `$XDG_DATA_HOME/pdr` or `~/.local/share/pdr`.
    pub data_dir: String,
    pub read_timeout_ms: u64,
    /// No sample this long while connected: "no data".
    pub stale_after_s: f64,
    /// Reconnection back-off: first and longest wait, s.
    pub reconnect_min_s: f64,
    pub reconnect_max_s: f64,
    pub memsense: MemsenseConfig,
    pub csv: CsvFormat,
    pub mip: MipConfig,
}

impl Default for LiveConfig {
    fn default() -> Self {
        Self {
            port: "/dev/ttyUSB0".into(),
            baud: 115_200,
            protocol: Protocol::Memsense,
            rate_hz: 200.0,
            axes: AxisMap::default(),
            record: true,
            data_dir: String::new(),
            read_timeout_ms: 50,
            stale_after_s: 0.5,
            reconnect_min_s: 0.1,
            reconnect_max_s: 2.0,
            memsense: MemsenseConfig::default(),
            csv: CsvFormat::default(),
            mip: MipConfig::default(),
        }
    }
}

impl LiveConfig {
    pub fn validate(&self) -> Result<(), Invalid> {
        let live = |e: Invalid| e.within("live");
        for (k, v, range) in [
            ("rate_hz", self.rate_hz, RATE_RANGE_HZ),
            ("stale_after_s", self.stale_after_s, 0.01..=3600.0),
            ("reconnect_min_s", self.reconnect_min_s, 0.01..=3600.0),
            ("reconnect_max_s", self.reconnect_max_s, 0.01..=3600.0),
        ] {
            check_range(k, v, range).map_err(live)?;
        }
        if self.reconnect_max_s < self.reconnect_min_s {
            return Err(Invalid::new(
                "live.reconnect_max_s",
                format!(
                    "must be at least reconnect_min_s ({}), got {}",
                    self.reconnect_min_s, self.reconnect_max_s
                ),
            ));
        }
        check_count("baud", self.baud, 50..=16_000_000).map_err(live)?;
        check_count("read_timeout_ms", self.read_timeout_ms, 1..=1000).map_err(live)?;
        self.axes
            .matrix()
            .map_err(|m| Invalid::new("live.axes", m))?;
        self.memsense
            .validate()
            .map_err(|e| e.within("live.memsense"))?;
        self.csv.validate().map_err(|e| e.within("live.csv"))?;
        self.mip.validate().map_err(|e| e.within("live.mip"))?;
        Ok(())
    }

    /// What the protocols need of this section.
    pub fn protocol_settings(&self) -> Settings<'_> {
        Settings {
            rate_hz: self.rate_hz,
            memsense: &self.memsense,
            csv: &self.csv,
            mip: &self.mip,
        }
    }

    pub fn data_dir(&self) -> PathBuf {
        if self.data_dir.is_empty() {
            default_data_dir()
        } else {
            PathBuf::from(&self.data_dir)
        }
    }
}
