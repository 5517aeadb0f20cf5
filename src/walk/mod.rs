//! The recorded walk: a recording navigated once, with its track, footfalls, marks and
//! final drift status; exports, closed-loop calibration results and debrief plots.

mod csv;
pub mod export;
pub mod geo;
pub mod geometry;
pub mod kml;
pub mod loops;
mod navigate;
mod options;
pub mod plot;
pub mod points;
pub mod time;
pub mod track;
pub mod xml;

pub use navigate::{
    TrackKeep, navigate, navigate_checked, navigate_stream, navigate_with_fixes, odometer_at,
};

use std::io::Write;
use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use thiserror::Error;

use crate::imu::recording::RecordingHeader;
use crate::imu::{ImportError, open_any};
use crate::nav::{Footfall, NavConfig, NavSnapshot};

#[derive(Debug, Error)]
pub enum WalkError {
    #[error(transparent)]
    Import(#[from] ImportError),
    #[error("{path}: {message}")]
    File { path: PathBuf, message: String },
    /// A companion file (the fixes, the events) that cannot be read.
    #[error(transparent)]
    Companion(#[from] crate::imu::companion::CompanionError),
    #[error("{path}: cannot write: {err}")]
    Write { path: PathBuf, err: std::io::Error },
}

/// A user mark (the `m` key): time on the recording's clock.
#[derive(Debug, Clone, PartialEq)]
pub struct Mark {
    pub t_s: f64,
    pub label: String,
}

#[derive(Debug, Clone)]
pub struct Walk {
    pub recording: PathBuf,
    pub header: RecordingHeader,
    pub samples: usize,
    /// Time of the first sample, and from it to the last, s.
    pub first_sample_t_s: f64,
    pub duration_s: f64,
    /// (time, position) of the navigated samples: all of them, or at most
    /// `track_rate_hz` a second (the first and last always).
    pub track: Vec<(f64, Vector3<f64>)>,
    pub track_rate_hz: Option<f64>,
    /// Exact positions at the times asked for (sorted by time): see [`TrackKeep`].
    pub exact: Vec<(f64, Vector3<f64>)>,
    pub footfalls: Vec<Footfall>,
    pub marks: Vec<Mark>,
    /// What happened to the walker (alarms, the post's orders, answers), from the
    /// events file beside the recording: see [`crate::imu::events_log`].
    pub events: Vec<crate::imu::events_log::WalkerEvent>,
    pub final_state: NavSnapshot,
    /// What sensor compensation was applied (from the config).
    pub calibration: String,
    pub standstills: usize,
    /// Time spent in standstills, s.
    pub standstill_s: f64,
    pub gaps: usize,
    /// Why the walk never aligned, when it did not.
    pub unaligned_reason: Option<String>,
    /// The honest uncertainty at the start (the point's own: see
    /// [`crate::nav::UncertaintyConfig::point_sigma_m`]).
    pub start_uncertainty: crate::nav::Uncertainty,
}

/// A one-line description of the configured sensor compensation.
pub fn describe_compensation(nav: &NavConfig) -> String {
    use crate::nav::SensorCompensation;
    let c = &nav.compensation;
    let d = SensorCompensation::default();
    if *c == d {
        return "none (identity compensation)".into();
    }
    let mut parts = Vec::new();
    let (g, dg) = (&c.gyro, &d.gyro);
    if g.bias_rps != dg.bias_rps {
        parts.push("gyro bias");
    }
    if g.scale_rate != dg.scale_rate || g.scale_temp != dg.scale_temp {
        parts.push("gyro scale factor");
    }
    if g.misalignment != dg.misalignment {
        parts.push("gyro misalignment");
    }
    if g.g_sensitivity != dg.g_sensitivity {
        parts.push("gyro g-sensitivity");
    }
    if c.accel != d.accel {
        parts.push("accelerometer");
    }
    format!("configured: {}", parts.join(", "))
}

/// The marks file beside a recording: `walk.csv` -> `walk-marks.csv`.
pub fn marks_path(recording: &Path) -> PathBuf {
    crate::imu::companion::beside(recording, "marks")
}

/// The loop table beside a recording: `walk.csv` -> `walk-loops.csv`.
pub fn loops_path(recording: &Path) -> PathBuf {
    crate::imu::companion::beside(recording, "loops")
}

/// Reads a marks file (`t_s,label`, a header line allowed); a missing file is no marks.
pub fn load_marks(path: &Path) -> Result<Vec<Mark>, WalkError> {
    let text = match crate::files::read_settings(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => {
            return Err(WalkError::File {
                path: path.to_path_buf(),
                message: e.to_string(),
            });
        }
    };
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let (t, label) = line.split_once(',').unwrap_or((line, ""));
        match t.trim().parse::<f64>() {
            Ok(t_s) if t_s.is_finite() => out.push(Mark {
                t_s,
                label: label.trim().to_string(),
            }),
            _ if i == 0 => continue,
            _ => {
                return Err(WalkError::File {
                    path: path.to_path_buf(),
                    message: format!(
                        "line {}: expected t_s,label, got {}",
                        i + 1,
                        crate::files::quote(line)
                    ),
                });
            }
        }
    }
    Ok(out)
}

/// Appends a mark to the marks file (creating it with a header).
pub fn append_mark(path: &Path, m: &Mark) -> std::io::Result<()> {
    let new = !path.exists();
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)?;
    if new {
        writeln!(f, "t_s,label")?;
    }
    writeln!(f, "{:.5},{}", m.t_s, m.label.replace([',', '\n'], " "))?;
    f.sync_data()
}

impl Walk {
    /// Navigates a recording (and reads its marks file, if any), streaming it: the
    /// track kept at `track_rate_hz` points a second (`None`: every sample), the marks'
    /// positions exact.
    pub fn load(
        recording: &Path,
        nav: &NavConfig,
        track_rate_hz: Option<f64>,
    ) -> Result<Self, WalkError> {
        Self::load_each(recording, nav, track_rate_hz, &mut |_, _| {})
    }

    /// [`Walk::load`], with every navigated position (time, position) passed to `each`
    /// as it comes.
    pub fn load_each(
        recording: &Path,
        nav: &NavConfig,
        track_rate_hz: Option<f64>,
        each: &mut dyn FnMut(f64, &Vector3<f64>),
    ) -> Result<Self, WalkError> {
        let marks = load_marks(&marks_path(recording))?;
        let events = crate::imu::events_log::read_events_beside(recording)?;
        let (header, reader) = open_any(recording)?;
        let mut at: Vec<f64> = marks.iter().map(|m| m.t_s).collect();
        at.extend(events.iter().map(|e| e.t_s));
        let keep = TrackKeep {
            rate_hz: track_rate_hz,
            at,
        };
        let fixes = crate::imu::gnss_log::read_fixes_beside(recording)?.unwrap_or_default();
        // The walker's check-ins, where the live session made them (the track before
        // each moves with its correction).
        let check_ins = crate::imu::events_log::check_ins(&events);
        let mut samples = crate::imu::Prefetch::start(reader);
        let mut w = navigate_checked(
            &mut samples,
            &fixes,
            &check_ins,
            nav,
            header.rate_hz,
            &keep,
            each,
        );
        samples.finish()?;
        if let Some(reason) = &w.unaligned_reason {
            return Err(WalkError::File {
                path: recording.to_path_buf(),
                message: format!("navigation never started: {reason}"),
            });
        }
        w.recording = recording.to_path_buf();
        w.header = header;
        w.marks = marks;
        w.events = events;
        Ok(w)
    }

    /// Where the walk is on the earth: fitted from its GNSS fixes, when it had enough.
    pub fn georef(&self) -> Option<crate::nav::Georef> {
        self.final_state.gnss.georef
    }

    /// The walker's events that are points on a map (alarms, orders, answers; not the
    /// keys themselves), each with its name.
    pub fn event_points(
        &self,
    ) -> impl Iterator<Item = (&crate::imu::events_log::WalkerEvent, String)> {
        self.events.iter().filter_map(|e| e.label().map(|l| (e, l)))
    }

    /// The honest uncertainty at `t` (local frame). A stride's error is made while the
    /// foot is in the air, so between two footfalls it grows from the one before to the
    /// one after (in variance, with the time); before the first stride it is the
    /// start's, and the first grows over one stride's time before its footfall.
    pub fn uncertainty_at(&self, t: f64) -> crate::nav::Uncertainty {
        let i = self.footfalls.partition_point(|f| f.t_s <= t);
        let before = i
            .checked_sub(1)
            .map(|k| (self.footfalls[k].t_s, self.footfalls[k].uncertainty));
        let Some(next) = self.footfalls.get(i) else {
            return before.map_or(self.start_uncertainty, |b| b.1);
        };
        let stride_s = std::iter::once(next)
            .chain(self.footfalls.get(i + 1))
            .map(|f| f.stride_time_s)
            .find(|s| *s > 0.0)
            .unwrap_or(1.0);
        let (t_a, a) = before.unwrap_or((f64::NEG_INFINITY, self.start_uncertainty));
        let from = t_a.max(next.t_s - stride_s);
        let f = if next.t_s > from {
            ((t - from) / (next.t_s - from)).clamp(0.0, 1.0)
        } else {
            1.0
        };
        let b = next.uncertainty;
        let mix = |x: f64, y: f64| (x * x + f * (y * y - x * x)).max(0.0).sqrt();
        crate::nav::Uncertainty {
            h_drms_m: mix(a.h_drms_m, b.h_drms_m),
            v_sigma_m: mix(a.v_sigma_m, b.v_sigma_m),
            heading_sigma_rad: mix(a.heading_sigma_rad, b.heading_sigma_rad),
            from_start_m: a.from_start_m + f * (b.from_start_m - a.from_start_m),
        }
    }

    pub fn start(&self) -> Vector3<f64> {
        self.track.first().map_or(Vector3::zeros(), |(_, p)| *p)
    }

    /// The track thinned to at most `rate_hz` points a second (always keeping the last):
    /// the kept track itself when it was kept at that rate.
    pub fn thinned(&self, rate_hz: f64) -> Vec<(f64, Vector3<f64>)> {
        if self.track_rate_hz == Some(rate_hz) {
            return self.track.clone();
        }
        navigate::thin(&self.track, rate_hz)
    }

    /// The recording's start time (ISO 8601 UTC) from its header, if it has one.
    pub fn started_utc(&self) -> Option<&str> {
        self.header
            .extra
            .iter()
            .find(|(k, _)| k == "started")
            .map(|(_, v)| v.as_str())
    }
}

/// [`crate::files::write_output`] (`-` is standard output), with the file named in the
/// error.
pub fn write_output(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<(), WalkError> {
    crate::files::write_output(path, write).map_err(|err| WalkError::Write {
        path: path.to_path_buf(),
        err,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_interrupted_write_leaves_no_file() {
        let d = std::env::temp_dir().join(format!("pdr-atomic-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let p = d.join("out.gpx");
        let r = write_output(&p, |w| {
            w.write_all(b"<gpx>half")?;
            Err(std::io::Error::other("disk full"))
        });
        assert!(r.is_err());
        assert!(!p.exists() && !d.join("out.gpx.tmp").exists());
        // An existing file is not touched by a failed rewrite.
        std::fs::write(&p, "old").unwrap();
        let _ = write_output(&p, |_| Err(std::io::Error::other("no")));
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "old");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn marks_round_trip() {
        let d = std::env::temp_dir().join(format!("pdr-marks-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let p = marks_path(&d.join("walk.csv"));
        assert!(p.ends_with("walk-marks.csv"));
        assert!(load_marks(&p).unwrap().is_empty());
        for (t, l) in [(10.0, "start"), (120.5, "loop, 1")] {
            append_mark(
                &p,
                &Mark {
                    t_s: t,
                    label: l.into(),
                },
            )
            .unwrap();
        }
        let m = load_marks(&p).unwrap();
        assert_eq!(m.len(), 2);
        assert_eq!(m[1].label, "loop  1");
        std::fs::write(&p, "t_s,label\nabc,x\n").unwrap();
        assert!(load_marks(&p).unwrap_err().to_string().contains("line 2"));
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn the_uncertainty_grows_over_the_stride_in_the_air() {
        let cfg = NavConfig::default();
        let mut w = navigate::navigate(&[], &cfg, 100.0);
        let fall = |t_s: f64, stride_time_s: f64, h: f64| crate::nav::Footfall {
            step: 1,
            t_s,
            position_n: Vector3::zeros(),
            stride_n: Vector3::zeros(),
            stride_length_m: 1.0,
            stride_time_s,
            motion: crate::nav::MotionClass::Walk,
            floor: 0,
            uncertainty: crate::nav::Uncertainty {
                h_drms_m: h,
                ..Default::default()
            },
        };
        w.footfalls = vec![fall(10.0, 0.0, 0.3), fall(11.0, 1.0, 0.5)];
        let h = |t: f64| w.uncertainty_at(t).h_drms_m;
        // Standing before the first stride: the start's (the point's own, never zero).
        assert_eq!(h(2.0), cfg.uncertainty.point_sigma_m);
        assert!(h(2.0) > 0.0);
        // The first stride takes its successor's time; variance grows with the time.
        let mid: f64 = (0.02f64.powi(2) + 0.5 * (0.09 - 0.02f64.powi(2))).sqrt();
        assert!((h(9.5) - mid).abs() < 1e-12, "{}", h(9.5));
        assert!((h(10.5) - (0.5f64 * (0.09 + 0.25)).sqrt()).abs() < 1e-12);
        assert_eq!(h(11.0), 0.5);
        assert_eq!(h(30.0), 0.5);
    }
}
