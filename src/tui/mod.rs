//! The tablet screen: app state, keys, and the render functions that read only the
//! latest published state. The pipeline runs in its own thread (a [`StateSource`]);
//! this side draws at a fixed rate.

pub mod effects;
pub mod render;
pub mod run;
pub mod team;

use nalgebra::{Vector2, Vector3};
use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use serde::{Deserialize, Serialize};

pub use effects::Action;

use crate::live::{LiveState, StateSource};
use crate::nav::drift::DriftThresholds;
pub use crate::nav::drift::{Level, level};
use crate::nav::validate::{Invalid, check_range};

/// Frames a second the screen may draw at (`tui.fps`).
pub const FPS_RANGE: std::ops::RangeInclusive<f64> = 10.0..=30.0;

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
        let d = DriftThresholds::default();
        Self {
            fps: 15.0,
            heading_sigma_warn_deg: d.heading_sigma_warn_deg,
            heading_sigma_alarm_deg: d.heading_sigma_alarm_deg,
            position_sigma_warn_m: d.position_sigma_warn_m,
            position_sigma_alarm_m: d.position_sigma_alarm_m,
            bias_age_warn_s: d.bias_age_warn_s,
            bias_age_alarm_s: d.bias_age_alarm_s,
            log_file: String::new(),
        }
    }
}

impl TuiConfig {
    /// The drift word's thresholds.
    pub fn drift(&self) -> DriftThresholds {
        DriftThresholds {
            heading_sigma_warn_deg: self.heading_sigma_warn_deg,
            heading_sigma_alarm_deg: self.heading_sigma_alarm_deg,
            position_sigma_warn_m: self.position_sigma_warn_m,
            position_sigma_alarm_m: self.position_sigma_alarm_m,
            bias_age_warn_s: self.bias_age_warn_s,
            bias_age_alarm_s: self.bias_age_alarm_s,
        }
    }

    pub fn validate(&self) -> Result<(), Invalid> {
        check_range("tui.fps", self.fps, FPS_RANGE)?;
        for (wk, w, ak, a) in [
            (
                "heading_sigma_warn_deg",
                self.heading_sigma_warn_deg,
                "heading_sigma_alarm_deg",
                self.heading_sigma_alarm_deg,
            ),
            (
                "position_sigma_warn_m",
                self.position_sigma_warn_m,
                "position_sigma_alarm_m",
                self.position_sigma_alarm_m,
            ),
            (
                "bias_age_warn_s",
                self.bias_age_warn_s,
                "bias_age_alarm_s",
                self.bias_age_alarm_s,
            ),
        ] {
            check_range(wk, w, 1e-6..=1e9).map_err(|e| e.within("tui"))?;
            check_range(ak, a, w..=1e9).map_err(|e| e.within("tui"))?;
        }
        Ok(())
    }
}

/// A question waiting for y/n.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Confirm {
    Quit,
    ResetOrigin,
    /// `!`: a mayday, confirmed with `!` again (or `y`).
    Mayday,
    /// `x` in an alarm or a mayday: cancel it.
    CancelAlarm,
}

/// A point the user marked with `m`: marks in pairs are closed calibration loops.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mark {
    pub t_s: f64,
    pub position_n: Vector3<f64>,
    pub distance_m: f64,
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
    /// The session's recording (marks, the loop table and exports go beside it).
    pub recording: Option<std::path::PathBuf>,
    /// Closed loops of this session (pairs of marks).
    pub loops: Vec<crate::walk::loops::LoopResult>,
    pub show_loops: bool,
    /// The navigation settings (to export the recording).
    pub nav: crate::nav::NavConfig,
    /// `[export]`: what `e` writes.
    pub export: crate::walk::export::ExportConfig,
    /// The known points to check in at (`i`).
    pub points: Vec<crate::walk::points::KnownPoint>,
    /// The check-in menu while it is open: the nearest points, numbered from 1.
    pub check_in_menu: Option<Vec<crate::live::CheckInAsk>>,
    /// The way back while it is on (`w`): the footfalls of the trail it follows (those
    /// walked before it was asked for).
    pub way_from: Option<usize>,
    /// The post's way to a walker that the walker turned off (its order id).
    pub way_to_off: Option<String>,
}

/// The way on the screen: its name ("WAY BACK", "WAY TO w1"), where it ends, the way.
pub struct ShownWay {
    pub title: String,
    pub end: String,
    pub way: crate::way::Way,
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
            recording: None,
            loops: Vec::new(),
            show_loops: false,
            nav: crate::nav::NavConfig::default(),
            export: crate::walk::export::ExportConfig::default(),
            points: Vec::new(),
            check_in_menu: None,
            way_from: None,
            way_to_off: None,
        }
    }

    /// The way on the screen: the post's way to a walker while it is on (it comes on
    /// when it arrives), else the way back while that is on.
    pub fn shown_way(&self, st: &LiveState) -> Option<ShownWay> {
        if let Some(to) = st
            .way_to
            .as_ref()
            .filter(|w| self.way_to_off.as_ref() != Some(&w.order_id))
        {
            let sn = &st.snapshot;
            if !sn.aligned {
                return None;
            }
            let here = crate::way::here_now(&st.footfalls, sn);
            let name = crate::files::printable(&to.walker).into_owned();
            return Some(ShownWay {
                // The downed walker's own uncertainty at its end; the shared start
                // said, as it is an assumption.
                title: format!(
                    "WAY TO {name} +-{:.0} m{}",
                    to.end_ce95_m,
                    if to.shared_start {
                        ", shared start"
                    } else {
                        ""
                    }
                ),
                end: name,
                way: crate::way::way_to_walker(to, here),
            });
        }
        self.way_back(st).map(|way| ShownWay {
            title: "WAY BACK".into(),
            end: "the entry".into(),
            way,
        })
    }

    /// `w`: the way to a walker (when the post sent one), then the way back, then off.
    fn cycle_way(&mut self, st: &LiveState) {
        let to = st.way_to.as_ref();
        let to_on = to.is_some_and(|w| self.way_to_off.as_ref() != Some(&w.order_id));
        self.message = Some(if to_on {
            self.way_to_off = to.map(|w| w.order_id.clone());
            self.way_from = Some(st.footfalls.len());
            "WAY BACK on: the trail so far, to the start (w: off)".into()
        } else if self.way_from.is_some() {
            self.way_from = None;
            "way back off".into()
        } else if let Some(w) = to {
            self.way_to_off = None;
            format!(
                "WAY TO {} on: the post's way (w: the way back)",
                crate::files::printable(&w.walker)
            )
        } else {
            self.way_from = Some(st.footfalls.len());
            "WAY BACK on: the trail so far, to the start (w: off)".into()
        });
    }

    /// The way back from where the walker is now to the start, along the trail walked
    /// before it was asked for (re-planned from here at every frame), when it is on.
    pub fn way_back(&self, st: &LiveState) -> Option<crate::way::Way> {
        let n = self.way_from?.min(st.footfalls.len());
        let sn = &st.snapshot;
        if !sn.aligned {
            return None;
        }
        let trail_ff = &st.footfalls[..n];
        let entry = crate::way::TrailPoint {
            t_s: f64::NEG_INFINITY,
            p: nalgebra::Vector3::zeros(),
            floor: trail_ff.first().map_or(0, |f| f.floor),
        };
        let trail = crate::way::trail(trail_ff, entry, f64::INFINITY);
        let here = crate::way::here_now(&st.footfalls, sn);
        Some(crate::way::way_to_entry(&trail, here))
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

    /// Handles a key: the screen's own state changes here (`source` gets pause and
    /// resume); what it asks of the disk comes back as actions for the effects worker.
    pub fn on_key(
        &mut self,
        key: KeyEvent,
        st: &LiveState,
        source: &dyn StateSource,
    ) -> Vec<Action> {
        if key.modifiers.contains(KeyModifiers::CONTROL) && key.code == KeyCode::Char('c') {
            self.ask_quit(source);
            return Vec::new();
        }
        if let Some(c) = self.confirm {
            let again = c == Confirm::Mayday && key.code == KeyCode::Char('!');
            match key.code {
                KeyCode::Char('y') | KeyCode::Char('Y') | KeyCode::Enter => {
                    self.confirmed(c, st, source);
                }
                _ if again => self.confirmed(c, st, source),
                _ => {
                    self.confirm = None;
                    self.message = Some("cancelled".into());
                }
            }
            return Vec::new();
        }
        if self.help {
            self.help = false;
            if key.code != KeyCode::Char('q') {
                return Vec::new();
            }
        }
        self.message = None;
        // The check-in menu: a number chooses a point, any other key closes it.
        if let Some(menu) = self.check_in_menu.take() {
            let chosen = match key.code {
                KeyCode::Char(c) => c
                    .to_digit(10)
                    .and_then(|d| menu.get((d as usize).checked_sub(1)?)),
                _ => None,
            };
            self.message = Some(match chosen {
                Some(a) => {
                    source.check_in(a.clone());
                    format!("checked in at {}", a.name)
                }
                None => "no check-in".into(),
            });
            return Vec::new();
        }
        // A pre-alarm: any key says the walker is fine (as a PASS device's button).
        if st.alarm.level == crate::alarm::AlarmLevel::PreAlarm {
            source.alarm_key(crate::live::AlarmKey::Fine);
            self.message = Some("pre-alarm ended: you are fine".into());
            return Vec::new();
        }
        match key.code {
            KeyCode::Char('!') => self.confirm = Some(Confirm::Mayday),
            KeyCode::Char('p') => {
                source.alarm_key(crate::live::AlarmKey::Answer);
                self.message = Some("answered the roll call".into());
            }
            KeyCode::Char('k') => {
                source.alarm_key(crate::live::AlarmKey::AckOrders);
                self.message = Some("acknowledged the post's orders".into());
            }
            KeyCode::Char('x') if st.alarm.level.is_distress() => {
                self.confirm = Some(Confirm::CancelAlarm)
            }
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
            KeyCode::Char('i') => self.open_check_in(st),
            KeyCode::Char('m') => return self.mark(st),
            KeyCode::Char('l') => self.show_loops = !self.show_loops,
            KeyCode::Char('w') => self.cycle_way(st),
            KeyCode::Char('e') => return self.export().into_iter().collect(),
            KeyCode::Char('r') => self.confirm = Some(Confirm::ResetOrigin),
            _ => {}
        }
        Vec::new()
    }

    /// `i`: the known points nearest the walker's estimate, numbered, on the status line.
    fn open_check_in(&mut self, st: &LiveState) {
        let origin = self
            .export
            .origin()
            .or(st.snapshot.gnss.georef.map(|g| g.origin));
        let near = crate::walk::points::nearest(
            &self.points,
            st.snapshot.position_n.xy(),
            origin.as_ref(),
            9,
        );
        if near.is_empty() {
            self.message = Some(if self.points.is_empty() {
                "no known points to check in at ([checkin] points in the config)".into()
            } else {
                "no known point can be placed (they need an origin: --origin)".into()
            });
            return;
        }
        let words: Vec<String> = near
            .iter()
            .enumerate()
            .map(|(i, (p, _, d))| format!("{} {} ({d:.0} m)", i + 1, p.name))
            .collect();
        self.message = Some(format!(
            "CHECK IN at: {}  (number; any other key: none)",
            words.join("  ")
        ));
        self.check_in_menu = Some(
            near.iter()
                .map(|(p, at, _)| crate::live::CheckInAsk {
                    name: p.name.clone(),
                    x_m: at.x,
                    y_m: at.y,
                    sigma_m: p.sigma_m,
                    floor: p.floor,
                })
                .collect(),
        );
    }

    /// What a confirmed question does.
    fn confirmed(&mut self, c: Confirm, st: &LiveState, source: &dyn StateSource) {
        self.confirm = None;
        match c {
            Confirm::Quit => self.quit = true,
            Confirm::ResetOrigin => {
                self.origin = st.snapshot.position_n;
                self.center = None;
                self.message = Some("origin reset to the current position".into());
            }
            Confirm::Mayday => {
                source.alarm_key(crate::live::AlarmKey::Mayday);
                self.message = Some("MAYDAY called".into());
            }
            Confirm::CancelAlarm => {
                source.alarm_key(crate::live::AlarmKey::Cancel);
                self.message = Some("alarm cancelled".into());
            }
        }
    }

    /// `m`: a mark; every second one closes a calibration loop started at the one
    /// before, which goes into the session table (and the CSV beside the recording).
    fn mark(&mut self, st: &LiveState) -> Vec<Action> {
        let sn = &st.snapshot;
        if !sn.aligned {
            self.message = Some("not navigating yet: stand still to align".into());
            return Vec::new();
        }
        let m = Mark {
            t_s: sn.t_s,
            position_n: sn.position_n,
            distance_m: sn.distance_m,
        };
        self.marks.push(m);
        let mut actions = Vec::new();
        if let Some(r) = &self.recording {
            let label = if self.marks.len() % 2 == 1 {
                "loop start"
            } else {
                "loop end"
            };
            actions.push(Action::SaveMark {
                recording: r.clone(),
                mark: crate::walk::Mark {
                    t_s: m.t_s,
                    label: label.into(),
                },
            });
        }
        let n = self.marks.len();
        if n % 2 == 1 {
            let p = m.position_n - self.origin;
            self.message = Some(format!(
                "mark {n}: loop start at ({:.1}, {:.1}) m; walk the loop and press m here again",
                p.x, p.y
            ));
            return actions;
        }
        let a = self.marks[n - 2];
        let path: Vec<nalgebra::Vector2<f64>> = st
            .footfalls
            .iter()
            .filter(|f| f.t_s >= a.t_s && f.t_s <= m.t_s)
            .map(|f| f.position_n.xy())
            .collect();
        let l = crate::walk::loops::loop_result(
            a.t_s,
            m.t_s,
            a.position_n,
            m.position_n,
            &path,
            m.distance_m - a.distance_m,
        );
        self.message = Some(format!(
            "loop {} closed ({}): E_a {:.2} m, E_r {:.2} % of {:.1} m  (l: table)",
            self.loops.len() + 1,
            match l.direction {
                crate::walk::loops::Turn::Cw => "CW",
                crate::walk::loops::Turn::Ccw => "CCW",
            },
            l.e_a_m,
            l.e_r_pct,
            l.d_m
        ));
        self.loops.push(l);
        self.show_loops = true;
        if let Some(r) = &self.recording {
            actions.push(Action::SaveLoops {
                recording: r.clone(),
                csv: crate::walk::loops::loops_csv(&self.loops),
            });
        }
        actions
    }

    /// `e`: exports the session's recording (so far) to the local-frame format beside
    /// it, with the `[export]` settings.
    fn export(&mut self) -> Option<Action> {
        let Some(r) = self.recording.clone() else {
            self.message =
                Some("nothing recorded to export (use pdr export on a recording)".into());
            return None;
        };
        self.message = Some(format!(
            "exporting to {} ...",
            effects::export_path(&r).display()
        ));
        Some(Action::Export {
            recording: r,
            nav: Box::new(self.nav.clone()),
            export: self.export.clone(),
        })
    }

    fn ask_quit(&mut self, source: &dyn StateSource) {
        if source.recording() {
            self.confirm = Some(Confirm::Quit);
        } else {
            self.quit = true;
        }
    }
}
