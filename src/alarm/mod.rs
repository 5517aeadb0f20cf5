//! The no-motion alarm and the manual mayday: from the raw gyro and accelerometer (not
//! the navigation solution, which a standstill holds still by design), on the samples'
//! own clock, so a replay at any speed alarms at the same moment of the walk as the
//! live session did. Pure: samples and key presses in, a level and events out.
//!
//! This is not a certified PASS device (NFPA 1982): it follows what one does (a
//! pre-alarm after `pre_alarm_s` without motion, the full alarm at `alarm_s`), from a
//! boot-mounted IMU whose link, battery and software no one has certified. A responder
//! keeps wearing the PASS device their service issues.
//!
//! Motion is a turn of the boot faster than `motion_gyro_dps`, or a change of the
//! specific force's magnitude of more than `motion_accel_mps2` within half a second:
//! a crawl, a kneel, a foot dragged or lifted is motion; standing still on purpose (a
//! standstill for the bias, waiting at a door) and lying with breathing-level motion
//! are not, and pre-alarm as a PASS device does.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

use crate::nav::ImuSample;
use crate::nav::validate::{Invalid, check_range};

/// The window over which the specific force's change is measured, s.
const ACCEL_WINDOW_S: f64 = 0.5;
/// A gap in the samples longer than this tells nothing of motion: the stillness timer
/// starts again after it, s.
const MAX_GAP_S: f64 = 1.0;

/// `[alarm]`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct AlarmConfig {
    /// The no-motion alarm at all (the manual mayday works either way).
    pub enabled: bool,
    /// Without motion this long: the pre-alarm, s.
    pub pre_alarm_s: f64,
    /// Without motion this long: the full alarm (latched until the walker cancels it), s.
    pub alarm_s: f64,
    /// A turn of the boot faster than this is motion, deg/s.
    pub motion_gyro_dps: f64,
    /// A change of the specific force along any axis larger than this within half a
    /// second is motion, m/s^2.
    pub motion_accel_mps2: f64,
}

impl Default for AlarmConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            pre_alarm_s: 20.0,
            alarm_s: 30.0,
            motion_gyro_dps: 15.0,
            motion_accel_mps2: 0.6,
        }
    }
}

impl AlarmConfig {
    pub fn validate(&self) -> Result<(), Invalid> {
        let c = |e: Invalid| e.within("alarm");
        check_range("pre_alarm_s", self.pre_alarm_s, 5.0..=600.0).map_err(c)?;
        check_range("alarm_s", self.alarm_s, 5.0..=3600.0).map_err(c)?;
        if self.alarm_s <= self.pre_alarm_s {
            return Err(c(Invalid::new(
                "alarm_s",
                "must be longer than pre_alarm_s (the pre-alarm comes first)",
            )));
        }
        check_range("motion_gyro_dps", self.motion_gyro_dps, 1.0..=200.0).map_err(c)?;
        check_range("motion_accel_mps2", self.motion_accel_mps2, 0.05..=20.0).map_err(c)
    }
}

/// How the walker stands, as the alarm sees it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub enum AlarmLevel {
    #[default]
    Quiet,
    /// No motion for `pre_alarm_s`: moving or a key cancels it.
    PreAlarm,
    /// No motion for `alarm_s`: latched until the walker cancels it.
    Alarm,
    /// The walker called it (the mayday key or signal): latched until cancelled.
    Mayday,
}

impl AlarmLevel {
    pub fn label(self) -> &'static str {
        match self {
            AlarmLevel::Quiet => "quiet",
            AlarmLevel::PreAlarm => "PRE-ALARM",
            AlarmLevel::Alarm => "ALARM",
            AlarmLevel::Mayday => "MAYDAY",
        }
    }

    /// A level the post and the TAK map are told of (a pre-alarm stays on the boot).
    pub fn is_distress(self) -> bool {
        matches!(self, AlarmLevel::Alarm | AlarmLevel::Mayday)
    }
}

/// What changed, on the samples' clock.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AlarmEvent {
    pub t_s: f64,
    pub level: AlarmLevel,
    /// Why the level is what it is now.
    pub cause: AlarmCause,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum AlarmCause {
    /// No motion for the time the level names.
    NoMotion,
    /// The walker moved (a pre-alarm ends).
    Moved,
    /// The walker pressed the key that says they are fine (a pre-alarm ends).
    Key,
    /// The walker called a mayday.
    Called,
    /// The walker cancelled the alarm or the mayday.
    Cancelled,
}

/// An event in words: "PRE-ALARM: no motion for 20 s", "mayday cancelled".
pub fn describe(e: &AlarmEvent) -> String {
    match (e.level, e.cause) {
        (AlarmLevel::PreAlarm, _) => "PRE-ALARM: no motion (move, or say you are fine)".into(),
        (AlarmLevel::Alarm, _) => "ALARM: no motion (latched until cancelled)".into(),
        (AlarmLevel::Mayday, _) => "MAYDAY called".into(),
        (AlarmLevel::Quiet, AlarmCause::Moved) => "pre-alarm ended: moving".into(),
        (AlarmLevel::Quiet, AlarmCause::Key) => "pre-alarm ended: the walker is fine".into(),
        (AlarmLevel::Quiet, _) => "alarm cancelled by the walker".into(),
    }
}

/// An event as a status line says it: its time, its words, and the terminal bell when
/// the alarm rises.
pub fn event_line(e: &AlarmEvent) -> String {
    let bell = if e.level == AlarmLevel::Quiet {
        ""
    } else {
        "\u{7}"
    };
    format!("{:6.1} s  {}{bell}", e.t_s, describe(e))
}

/// The alarm on a status line: "ALARM since 71.2 s (no motion for 3 s)".
pub fn status_word(a: &AlarmState) -> String {
    format!(
        "{} since {:.1} s (no motion for {:.0} s)",
        a.level.label(),
        a.since_t_s.unwrap_or(a.t_s),
        a.still_s
    )
}

/// Sliding minimum and maximum of one axis of the specific force.
#[derive(Debug, Clone, Default)]
struct Extremes {
    min: VecDeque<(f64, f64)>,
    max: VecDeque<(f64, f64)>,
}

impl Extremes {
    fn push(&mut self, t: f64, v: f64) -> f64 {
        while self.min.back().is_some_and(|b| b.1 >= v) {
            self.min.pop_back();
        }
        self.min.push_back((t, v));
        while self.max.back().is_some_and(|b| b.1 <= v) {
            self.max.pop_back();
        }
        self.max.push_back((t, v));
        for q in [&mut self.min, &mut self.max] {
            while q.front().is_some_and(|f| f.0 < t - ACCEL_WINDOW_S) {
                q.pop_front();
            }
        }
        match (self.max.front(), self.min.front()) {
            (Some(hi), Some(lo)) => hi.1 - lo.1,
            _ => 0.0,
        }
    }

    fn clear(&mut self) {
        self.min.clear();
        self.max.clear();
    }
}

/// The alarm: see the module.
#[derive(Debug, Clone)]
pub struct NoMotionAlarm {
    cfg: AlarmConfig,
    gyro_rps: f64,
    level: AlarmLevel,
    /// Since when the boot has not moved (None: it is moving, or nothing is known).
    still_since: Option<f64>,
    last_t: Option<f64>,
    /// When the level was entered.
    level_since: Option<f64>,
    accel: [Extremes; 3],
    events: Vec<AlarmEvent>,
}

/// The alarm's state for a screen or a message.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct AlarmState {
    pub level: AlarmLevel,
    /// How long the boot has not moved, s (0 while it moves).
    pub still_s: f64,
    /// When the level was entered, on the samples' clock.
    pub since_t_s: Option<f64>,
    /// The samples' time now.
    pub t_s: f64,
}

impl NoMotionAlarm {
    pub fn new(cfg: AlarmConfig) -> Self {
        Self {
            gyro_rps: cfg.motion_gyro_dps.to_radians(),
            cfg,
            level: AlarmLevel::Quiet,
            still_since: None,
            last_t: None,
            level_since: None,
            accel: Default::default(),
            events: Vec::new(),
        }
    }

    fn set(&mut self, t_s: f64, level: AlarmLevel, cause: AlarmCause) {
        if level != self.level {
            self.level = level;
            self.level_since = Some(t_s);
            self.events.push(AlarmEvent { t_s, level, cause });
        }
    }

    /// One raw sample (before any compensation: the alarm trusts no model).
    pub fn push(&mut self, s: &ImuSample) {
        let t = s.t_s;
        if !t.is_finite()
            || !s
                .gyro_rps
                .iter()
                .chain(s.accel_mps2.iter())
                .all(|v| v.is_finite())
        {
            return;
        }
        match self.last_t {
            Some(t0) if t <= t0 => return,
            Some(t0) if t - t0 > MAX_GAP_S => {
                self.still_since = None;
                self.accel.iter_mut().for_each(Extremes::clear);
            }
            _ => {}
        }
        self.last_t = Some(t);
        let mut spread = 0.0f64;
        for (k, e) in self.accel.iter_mut().enumerate() {
            spread = spread.max(e.push(t, s.accel_mps2[k]));
        }
        let moving = s.gyro_rps.norm() > self.gyro_rps || spread > self.cfg.motion_accel_mps2;
        if moving {
            self.still_since = None;
            if self.level == AlarmLevel::PreAlarm {
                self.set(t, AlarmLevel::Quiet, AlarmCause::Moved);
            }
            return;
        }
        let since = *self.still_since.get_or_insert(t);
        if !self.cfg.enabled {
            return;
        }
        let still = t - since;
        if still >= self.cfg.alarm_s
            && matches!(self.level, AlarmLevel::Quiet | AlarmLevel::PreAlarm)
        {
            self.set(t, AlarmLevel::Alarm, AlarmCause::NoMotion);
        } else if still >= self.cfg.pre_alarm_s && self.level == AlarmLevel::Quiet {
            self.set(t, AlarmLevel::PreAlarm, AlarmCause::NoMotion);
        }
    }

    /// The walker's "I am fine" key: a pre-alarm ends and the stillness timer starts
    /// again. A full alarm or a mayday is cancelled only by [`NoMotionAlarm::cancel`].
    pub fn fine(&mut self) {
        if self.level == AlarmLevel::PreAlarm {
            let t = self.last_t.unwrap_or(0.0);
            self.still_since = self.still_since.map(|_| t);
            self.set(t, AlarmLevel::Quiet, AlarmCause::Key);
        } else if self.level == AlarmLevel::Quiet {
            self.still_since = self.still_since.map(|_| self.last_t.unwrap_or(0.0));
        }
    }

    /// The walker calls a mayday.
    pub fn mayday(&mut self) {
        let t = self.last_t.unwrap_or(0.0);
        self.set(t, AlarmLevel::Mayday, AlarmCause::Called);
    }

    /// The walker cancels a full alarm or a mayday (a deliberate act: the caller asks
    /// for it twice, or with a confirming key). The stillness timer starts again.
    pub fn cancel(&mut self) {
        let t = self.last_t.unwrap_or(0.0);
        self.still_since = self.still_since.map(|_| t);
        self.set(t, AlarmLevel::Quiet, AlarmCause::Cancelled);
    }

    pub fn level(&self) -> AlarmLevel {
        self.level
    }

    pub fn state(&self) -> AlarmState {
        let t = self.last_t.unwrap_or(0.0);
        AlarmState {
            level: self.level,
            still_s: self.still_since.map_or(0.0, |s| (t - s).max(0.0)),
            since_t_s: self.level_since.filter(|_| self.level != AlarmLevel::Quiet),
            t_s: t,
        }
    }

    /// The events since the last call.
    pub fn take_events(&mut self) -> Vec<AlarmEvent> {
        std::mem::take(&mut self.events)
    }
}

#[cfg(test)]
mod tests;
