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
    /// Device restarts and corrupt sample times the session's clock mended.
    pub clock: super::clock::ClockCounters,
    /// Seconds since the last sample arrived (wall clock).
    pub last_sample_age_s: f64,
    pub last_error: Option<String>,
    pub recording: Option<PathBuf>,
    /// Rows known to be in the recording file (flushed).
    pub recorded_rows: u64,
    pub recording_error: Option<String>,
    /// Frames decoded (checksums good).
    pub frames: u64,
    /// Wall-clock seconds since the session started (the screen's clock runs on it
    /// while no data comes).
    pub session_s: f64,
    /// The rate the stream's timestamps show, and `live.rate_hz`, when they disagree
    /// by more than 10 % (navigation then runs at the measured rate).
    pub rate_mismatch: Option<(f64, f64)>,
    /// The team uplink, when the session transmits.
    pub uplink: Option<crate::uplink::UplinkView>,
    /// The CoT link to the TAK map, when the session sends to it.
    pub cot: Option<crate::uplink::cot::CotView>,
    /// The GNSS receiver, when the session reads one.
    pub gnss: Option<super::gnss::GnssView>,
}

impl LinkStatus {
    /// Whether the source is being heard, as the drift word tells it: a serial port
    /// heard from nothing yet is waiting, one gone quiet makes the word stale.
    pub fn heard(&self) -> crate::nav::drift::SourceHeard {
        use crate::nav::drift::SourceHeard;
        if self.source != "serial" {
            SourceHeard::Flowing
        } else if self.samples == 0 {
            SourceHeard::Waiting(self.port.clone())
        } else if matches!(self.state, LinkState::Lost | LinkState::NoData) {
            SourceHeard::Quiet
        } else {
            SourceHeard::Flowing
        }
    }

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
            clock: Default::default(),
            last_sample_age_s: f64::INFINITY,
            last_error: None,
            recording: None,
            recorded_rows: 0,
            recording_error: None,
            frames: 0,
            session_s: 0.0,
            rate_mismatch: None,
            uplink: None,
            cot: None,
            gnss: None,
        }
    }
}

impl Default for LinkStatus {
    /// Nothing heard of yet.
    fn default() -> Self {
        Self::new(LinkState::Connecting, "", "", Protocol::Csv)
    }
}

/// Something about the link or the recording the walker must be told, in red.
#[derive(Debug, Clone, PartialEq)]
pub enum LinkAlert {
    /// The recording stopped being written (disk full, an I/O error).
    RecordingFailed { error: String, rows_on_disk: u64 },
    /// The stream's timestamps disagree with `live.rate_hz`.
    RateMismatch {
        measured_hz: f64,
        configured_hz: f64,
    },
    /// Too many frames fail their checksum or cannot be read.
    Degraded { bad_share: f64 },
    /// Readings at the end of the sensor's range.
    Saturated { share: f64 },
}

/// A bad-frame share above this is LINK DEGRADED.
pub const DEGRADED_SHARE: f64 = 0.02;

impl std::fmt::Display for LinkAlert {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LinkAlert::RecordingFailed {
                error,
                rows_on_disk,
            } => write!(f, "RECORDING FAILED: {error} ({rows_on_disk} rows on disk)"),
            LinkAlert::RateMismatch {
                measured_hz,
                configured_hz,
            } => write!(
                f,
                "RATE {measured_hz:.0} Hz, not live.rate_hz {configured_hz} Hz: navigating at {measured_hz:.0} Hz"
            ),
            LinkAlert::Degraded { bad_share } => {
                write!(f, "LINK DEGRADED: {:.1} % of frames bad", 100.0 * bad_share)
            }
            LinkAlert::Saturated { share } => write!(
                f,
                "SATURATED: {:.2} % of samples at full scale: distance and heading unreliable",
                100.0 * share
            ),
        }
    }
}

impl LinkStatus {
    /// What is wrong with the link or the recording, worst first.
    pub fn alerts(&self) -> Vec<LinkAlert> {
        let mut a = Vec::new();
        if let Some(e) = &self.recording_error {
            a.push(LinkAlert::RecordingFailed {
                error: e.clone(),
                rows_on_disk: self.recorded_rows,
            });
        }
        if let Some((m, c)) = self.rate_mismatch {
            a.push(LinkAlert::RateMismatch {
                measured_hz: m,
                configured_hz: c,
            });
        }
        let bad = self.bad_checksums + self.garbled_lines;
        let total = bad + self.frames;
        if bad >= 10 && bad as f64 > DEGRADED_SHARE * total as f64 {
            a.push(LinkAlert::Degraded {
                bad_share: bad as f64 / total as f64,
            });
        }
        if self.saturated > 0 && self.samples > 0 {
            a.push(LinkAlert::Saturated {
                share: self.saturated as f64 / self.samples as f64,
            });
        }
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alerts_say_what_is_wrong() {
        let mut l = LinkStatus::default();
        assert!(l.alerts().is_empty());
        l.frames = 900;
        l.garbled_lines = 100;
        l.samples = 900;
        l.saturated = 9;
        l.recording_error = Some("No space left on device".into());
        l.recorded_rows = 491;
        l.rate_mismatch = Some((200.0, 400.0));
        let words: Vec<String> = l.alerts().iter().map(|a| a.to_string()).collect();
        assert_eq!(words.len(), 4, "{words:?}");
        assert!(words[0].contains("RECORDING FAILED") && words[0].contains("491 rows on disk"));
        assert!(words[1].contains("200 Hz") && words[1].contains("400 Hz"));
        assert!(words[2].contains("LINK DEGRADED: 10.0 %"));
        assert!(words[3].contains("SATURATED: 1.00 %"));
    }
}
