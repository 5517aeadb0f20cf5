//! What the link looks like, for the screen and the status lines.

use std::path::PathBuf;

use serde::Serialize;

use super::Protocol;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum LinkState {
    /// Opening the port (the first time).
    Connecting,
    Connected,
    /// Connected, but no sample for a while.
    NoData,
    /// The port went away; reopening it.
    Lost,
    Stopped,
}

impl LinkState {
    pub fn label(self) -> &'static str {
        match self {
            LinkState::Connecting => "connecting",
            LinkState::Connected => "ok",
            LinkState::NoData => "NO DATA",
            LinkState::Lost => "LOST",
            LinkState::Stopped => "stopped",
        }
    }
}

/// What the link looks like, for the screen.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LinkStatus {
    pub state: LinkState,
    /// "serial", or "replay" for a recording played back.
    pub source: String,
    /// The serial port, or the recording's path.
    pub port: String,
    pub protocol: Protocol,
    pub samples: u64,
    /// Measured sample rate over the last second, Hz.
    pub rate_hz: f64,
    pub bytes: u64,
    pub bad_checksums: u64,
    pub resyncs: u64,
    pub dropped_packets: u64,
    pub saturated: u64,
    pub garbled_lines: u64,
    pub reconnects: u64,
    /// Seconds since the last sample arrived (wall clock).
    pub last_sample_age_s: f64,
    pub last_error: Option<String>,
    pub recording: Option<PathBuf>,
    pub recorded_rows: u64,
    pub recording_error: Option<String>,
}

impl LinkStatus {
    /// A link with nothing counted yet.
    pub fn new(state: LinkState, source: &str, port: &str, protocol: Protocol) -> Self {
        Self {
            state,
            source: source.into(),
            port: port.into(),
            protocol,
            samples: 0,
            rate_hz: 0.0,
            bytes: 0,
            bad_checksums: 0,
            resyncs: 0,
            dropped_packets: 0,
            saturated: 0,
            garbled_lines: 0,
            reconnects: 0,
            last_sample_age_s: f64::INFINITY,
            last_error: None,
            recording: None,
            recorded_rows: 0,
            recording_error: None,
        }
    }
}

impl Default for LinkStatus {
    /// Nothing heard of yet.
    fn default() -> Self {
        Self::new(LinkState::Connecting, "", "", Protocol::Csv)
    }
}
