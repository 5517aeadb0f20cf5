//! The tablet screen: app state, keys, and the render functions that read only the
//! latest published state. The pipeline runs in its own thread (a [`StateSource`]);
//! this side draws at a fixed rate.

pub mod render;
pub mod run;

use nalgebra::{Vector2, Vector3};
use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use serde::{Deserialize, Serialize};

use crate::live::{LiveState, StateSource};

/// `[tui]` in the config file.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct TuiConfig {
    /// Frames per second (10-30).
    pub fps: f64,
    /// Drift status colours: amber from the first, red from the second threshold.
    pub heading_sigma_warn_deg: f64,
    pub heading_sigma_alarm_deg: f64,
    pub position_sigma_warn_m: f64,
    pub position_sigma_alarm_m: f64,
    /// Seconds since the gyro bias was last re-estimated (standing still).
    pub bias_age_warn_s: f64,
    pub bias_age_alarm_s: f64,
    /// Log file; empty: `pdr.log` in the live data directory.
    pub log_file: String,
}

impl Default for TuiConfig {
    fn default() -> Self {
        Self {
            fps: 15.0,
            heading_sigma_warn_deg: 3.0,
            heading_sigma_alarm_deg: 10.0,
            position_sigma_warn_m: 2.0,
            position_sigma_alarm_m: 5.0,
            bias_age_warn_s: 300.0,
            bias_age_alarm_s: 900.0,
            log_file: String::new(),
        }
    }
}

impl TuiConfig {
    pub fn validate(&self) -> Result<(), (String, String)> {
        if !(10.0..=30.0).contains(&self.fps) {
            return Err((
                "tui.fps".into(),
                format!("must be within 10..30, got {}", self.fps),
            ));
        }
        for (k, w, a) in [
            (
                "heading_sigma",
                self.heading_sigma_warn_deg,
                self.heading_sigma_alarm_deg,
            ),
            (
                "position_sigma",
                self.position_sigma_warn_m,
                self.position_sigma_alarm_m,
            ),
            ("bias_age", self.bias_age_warn_s, self.bias_age_alarm_s),
        ] {
            if !(w.is_finite() && a.is_finite() && w > 0.0 && a >= w) {
                return Err((
                    format!("tui.{k}_alarm"),
                    format!("thresholds must be positive with warn <= alarm (got {w}, {a})"),
                ));
            }
        }
        Ok(())
    }
}

/// Green, amber, red.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Level {
    Ok,
    Warn,
    Alarm,
}

pub fn level(v: f64, warn: f64, alarm: f64) -> Level {
    if !v.is_finite() || v >= alarm {
        Level::Alarm
    } else if v >= warn {
        Level::Warn
    } else {
        Level::Ok
    }
}

/// A question waiting for y/n.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Confirm {
    Quit,
    ResetOrigin,
}

/// A point the user marked with `m` (the calibration walks use them).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mark {
    pub t_s: f64,
    pub position_n: Vector3<f64>,
}

/// What the screen shows and how.
#[derive(Debug, Clone, PartialEq)]
pub struct App {
    pub cfg: TuiConfig,
    pub color: bool,
    pub help: bool,
    pub confirm: Option<Confirm>,
    pub paused: bool,
    pub quit: bool,
    /// 1 = fit the whole track; 2 = twice as close.
    pub zoom: f64,
    /// Centre of the view in metres (None: the track's centre).
    pub center: Option<Vector2<f64>>,
    /// Keep the current position in the middle.
    pub follow: bool,
    /// Displayed positions are relative to this (r resets it to the current position).
    pub origin: Vector3<f64>,
    pub marks: Vec<Mark>,
    /// A short message in the status line (e.g. "mark 2 at ...").
    pub message: Option<String>,
}

impl App {
    pub fn new(cfg: TuiConfig, color: bool) -> Self {
        Self {
            cfg,
            color,
            help: false,
            confirm: None,
            paused: false,
            quit: false,
            zoom: 1.0,
            center: None,
            follow: false,
            origin: Vector3::zeros(),
            marks: Vec::new(),
            message: None,
        }
    }

    /// Colour unless NO_COLOR is set (https://no-color.org).
    pub fn color_from_env() -> bool {
        std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty())
    }

    /// The span the view pans by per key press, m (set by the renderer).
    fn pan_step(&self, st: &LiveState) -> f64 {
        let (lo, hi) = render::track_bounds(self, st);
        ((hi - lo).max() / self.zoom / 8.0).max(0.5)
    }

    /// Handles a key; `source` gets pause and resume.
    pub fn on_key(&mut self, key: KeyEvent, st: &LiveState, source: &dyn StateSource) {
        if key.modifiers.contains(KeyModifiers::CONTROL) && key.code == KeyCode::Char('c') {
            self.ask_quit(source);
            return;
        }
        if let Some(c) = self.confirm {
            match key.code {
                KeyCode::Char('y') | KeyCode::Char('Y') | KeyCode::Enter => {
                    self.confirm = None;
                    match c {
                        Confirm::Quit => self.quit = true,
                        Confirm::ResetOrigin => {
                            self.origin = st.snapshot.position_n;
                            self.center = None;
                            self.message = Some("origin reset to the current position".into());
                        }
                    }
                }
                _ => {
                    self.confirm = None;
                    self.message = Some("cancelled".into());
                }
            }
            return;
        }
        if self.help {
            self.help = false;
            if key.code != KeyCode::Char('q') {
                return;
            }
        }
        self.message = None;
        match key.code {
            KeyCode::Char('q') | KeyCode::Esc => self.ask_quit(source),
            KeyCode::Char('?') | KeyCode::Char('h') => self.help = true,
            KeyCode::Char(' ') => {
                if source.can_pause() {
                    self.paused = !self.paused;
                    source.set_paused(self.paused);
                } else {
                    self.message = Some("a live link cannot be paused".into());
                }
            }
            KeyCode::Char('+') | KeyCode::Char('=') => self.zoom = (self.zoom * 1.5).min(1000.0),
            KeyCode::Char('-') | KeyCode::Char('_') => self.zoom = (self.zoom / 1.5).max(0.05),
            KeyCode::Left | KeyCode::Right | KeyCode::Up | KeyCode::Down => {
                let step = self.pan_step(st);
                let c = self.center.unwrap_or_else(|| render::view_center(self, st));
                let d = match key.code {
                    KeyCode::Left => Vector2::new(-step, 0.0),
                    KeyCode::Right => Vector2::new(step, 0.0),
                    KeyCode::Up => Vector2::new(0.0, step),
                    _ => Vector2::new(0.0, -step),
                };
                self.follow = false;
                self.center = Some(c + d);
            }
            KeyCode::Char('f') => {
                self.zoom = 1.0;
                self.center = None;
                self.follow = false;
            }
            KeyCode::Char('c') => {
                self.follow = true;
                self.center = None;
            }
            KeyCode::Char('m') => {
                let m = Mark {
                    t_s: st.snapshot.t_s,
                    position_n: st.snapshot.position_n,
                };
                self.marks.push(m);
                let p = m.position_n - self.origin;
                self.message = Some(format!(
                    "mark {} at ({:.1}, {:.1}) m, {:.1} m walked",
                    self.marks.len(),
                    p.x,
                    p.y,
                    st.snapshot.distance_m
                ));
            }
            KeyCode::Char('r') => self.confirm = Some(Confirm::ResetOrigin),
            _ => {}
        }
    }

    fn ask_quit(&mut self, source: &dyn StateSource) {
        if source.recording() {
            self.confirm = Some(Confirm::Quit);
        } else {
            self.quit = true;
        }
    }
}
