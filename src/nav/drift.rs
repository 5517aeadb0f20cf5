//! How far the track can be trusted, in one word: the drift levels of the filter's
//! heading and position 1-sigma and of the age of the last bias update, by configured
//! thresholds, and the drift word ("DRIFT OK", "TRACK UNRELIABLE: ...") that the
//! screen shows and the team uplink sends. A property of the navigation state (and of
//! whether its source is being heard), not of any widget.

use super::NavSnapshot;

/// Green, amber, red.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Level {
    Ok,
    Warn,
    Alarm,
}

/// A value's level: amber from `warn`, red from `alarm` (and for a value that is not
/// a number).
pub fn level(v: f64, warn: f64, alarm: f64) -> Level {
    if !v.is_finite() || v >= alarm {
        Level::Alarm
    } else if v >= warn {
        Level::Warn
    } else {
        Level::Ok
    }
}

/// The drift thresholds (the config file keeps them in `[tui]`, where users set them).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriftThresholds {
    pub heading_sigma_warn_deg: f64,
    pub heading_sigma_alarm_deg: f64,
    pub position_sigma_warn_m: f64,
    pub position_sigma_alarm_m: f64,
    /// Seconds since the gyro bias was last re-estimated (standing still).
    pub bias_age_warn_s: f64,
    pub bias_age_alarm_s: f64,
}

impl Default for DriftThresholds {
    fn default() -> Self {
        Self {
            heading_sigma_warn_deg: 3.0,
            heading_sigma_alarm_deg: 10.0,
            position_sigma_warn_m: 2.0,
            position_sigma_alarm_m: 5.0,
            bias_age_warn_s: 300.0,
            bias_age_alarm_s: 900.0,
        }
    }
}

/// Whether the samples' source is being heard, as far as the drift word cares.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum SourceHeard {
    /// Samples arrive (or the source is a recording).
    #[default]
    Flowing,
    /// Nothing heard yet from this port.
    Waiting(String),
    /// Heard before, silent or lost now: the word is stale.
    Quiet,
}

/// How bad the heading sigma, the position sigma and the age of the last bias update
/// are.
pub fn drift_levels(sn: &NavSnapshot, th: &DriftThresholds) -> [Level; 3] {
    [
        level(
            sn.drift.heading_sigma_rad.to_degrees(),
            th.heading_sigma_warn_deg,
            th.heading_sigma_alarm_deg,
        ),
        level(
            sn.drift.position_sigma_m,
            th.position_sigma_warn_m,
            th.position_sigma_alarm_m,
        ),
        level(
            sn.drift.since_bias_update_s,
            th.bias_age_warn_s,
            th.bias_age_alarm_s,
        ),
    ]
}

/// The drift word for a state ("DRIFT OK", "TRACK UNRELIABLE: ...", "STALE: ..."),
/// and how bad it is.
pub fn drift_word(sn: &NavSnapshot, heard: &SourceHeard, th: &DriftThresholds) -> (String, Level) {
    let [lh, lp, la] = drift_levels(sn, th);
    let unreliable = sn.drift.unreliable.filter(|_| sn.aligned);
    let mut worst = if unreliable.is_some() {
        Level::Alarm
    } else if sn.aligned {
        lh.max(lp).max(la)
    } else {
        Level::Warn
    };
    // The source decides first: nothing heard yet is not aligning, and a source that
    // went quiet makes the word stale.
    let mut word = match (heard, sn.aligned, unreliable, worst) {
        (SourceHeard::Waiting(port), ..) => format!("WAITING FOR DATA on {port}"),
        (_, false, _, _) => "ALIGNING: STAND STILL".to_string(),
        (_, true, Some(u), _) => format!("TRACK UNRELIABLE: {u}"),
        (_, true, None, Level::Ok) => "DRIFT OK".to_string(),
        (_, true, None, Level::Warn) => "DRIFT: CHECK".to_string(),
        (_, true, None, Level::Alarm) => "DRIFT: POOR".to_string(),
    };
    if *heard == SourceHeard::Quiet {
        word = format!("STALE: {word}");
        worst = worst.max(Level::Warn);
    }
    (word, worst)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_word_follows_the_source_then_the_levels() {
        let th = DriftThresholds::default();
        let mut sn = NavSnapshot::default();
        let w = |sn: &NavSnapshot, h: SourceHeard| drift_word(sn, &h, &th);
        assert_eq!(
            w(&sn, SourceHeard::Waiting("/dev/x".into())).0,
            "WAITING FOR DATA on /dev/x"
        );
        assert_eq!(
            w(&sn, SourceHeard::Flowing),
            ("ALIGNING: STAND STILL".into(), Level::Warn)
        );
        sn.aligned = true;
        assert_eq!(w(&sn, SourceHeard::Flowing), ("DRIFT OK".into(), Level::Ok));
        assert_eq!(
            w(&sn, SourceHeard::Quiet),
            ("STALE: DRIFT OK".into(), Level::Warn)
        );
        sn.drift.position_sigma_m = 6.0;
        assert_eq!(
            w(&sn, SourceHeard::Flowing),
            ("DRIFT: POOR".into(), Level::Alarm)
        );
        sn.drift.position_sigma_m = f64::NAN;
        assert_eq!(drift_levels(&sn, &th)[1], Level::Alarm);
    }
}
