//! Scenario files (TOML): what a simulated walk is. Every key is checked; an unknown
//! or bad key is an error naming the file and the key. See `config/scenarios/`.

use std::path::{Path as FsPath, PathBuf};

use nalgebra::{Rotation3, Vector3};
use serde::Deserialize;

use super::noise::Xorshift64;
use super::path::{Leg, Path};
use super::sensor::{PROFILE_NAMES, SensorModel, SensorProfile};
use super::walk::{FootMotion, Gait, WalkPlan};
use crate::nav::ImuSample;

mod build;
use build::*;

/// The longest walk a scenario may describe, hours.
pub const MAX_WALK_H: f64 = 48.0;

/// A scenario file's error: it names the file, and the key.
pub type ScenarioError = crate::error::FileError;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Direction {
    Ccw,
    Cw,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Shape {
    Rectangle,
    Line,
    OutAndBack,
    FigureEight,
    Legs,
}

/// One leg of a custom path: `{ straight_m = 40 }`, `{ straight_m = 12, rise_m = 2 }`,
/// `{ straight_m = 4, rise_m = 2.5, stairs = true }`, `{ turn_deg = 90, radius_m = 2 }`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LegSpec {
    pub straight_m: Option<f64>,
    pub turn_deg: Option<f64>,
    pub radius_m: Option<f64>,
    pub rise_m: Option<f64>,
    pub stairs: Option<bool>,
    pub tread_m: Option<f64>,
    /// `{ stand_s = 30 }`: stand still here (on the way out only, for there-and-back).
    pub stand_s: Option<f64>,
    /// Under open sky (a simulated GNSS receiver fixes here; see `[gnss]`).
    pub outdoors: Option<bool>,
    /// `{ lift_m = 6 }`: ride a lift this far up (down when negative), standing.
    pub lift_m: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PathSpec {
    pub shape: Shape,
    pub width_m: Option<f64>,
    pub height_m: Option<f64>,
    pub corner_radius_m: Option<f64>,
    pub length_m: Option<f64>,
    pub rise_m: Option<f64>,
    pub stairs: Option<bool>,
    pub tread_m: Option<f64>,
    pub turn_radius_m: Option<f64>,
    pub radius_m: Option<f64>,
    pub legs: Option<Vec<LegSpec>>,
    /// For `legs`: walk them, turn round, and walk them back to the start.
    pub there_and_back: Option<bool>,
    /// With `there_and_back`: the far end goes round a cul-de-sac's bulb of this
    /// radius along its curb, instead of a U-turn, m.
    pub bulb_radius_m: Option<f64>,
}

/// Optional changes to the gait a speed implies (see [`Gait::for_speed`]).
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GaitSpec {
    pub stance_fraction: Option<f64>,
    pub clearance_m: Option<f64>,
    pub toe_off_pitch_deg: Option<f64>,
    pub heel_strike_pitch_deg: Option<f64>,
    pub swing_roll_deg: Option<f64>,
    pub toe_out_deg: Option<f64>,
    pub foot_offset_m: Option<f64>,
    pub timing_jitter: Option<f64>,
    pub placement_jitter_m: Option<f64>,
    pub heading_jitter_deg: Option<f64>,
}

/// How the sensor sits on the boot (sensor to boot, Z-Y-X Euler angles, deg).
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MountingSpec {
    pub roll_deg: f64,
    pub pitch_deg: f64,
    pub yaw_deg: f64,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    name: Option<String>,
    description: Option<String>,
    seed: Option<u64>,
    rate_hz: Option<f64>,
    direction: Option<Direction>,
    loops: Option<usize>,
    speed_mps: Option<f64>,
    cadence_spm: Option<f64>,
    start_still_s: Option<f64>,
    loop_still_s: Option<f64>,
    path: PathSpec,
    #[serde(default)]
    gait: GaitSpec,
    #[serde(default)]
    mounting: MountingSpec,
    sensor: Option<toml::Table>,
    gnss: Option<super::gnss::GnssSpec>,
}

/// A validated scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    pub name: String,
    pub description: String,
    pub source: PathBuf,
    pub seed: u64,
    pub rate_hz: f64,
    pub direction: Direction,
    pub loops: usize,
    pub start_still_s: f64,
    pub loop_still_s: f64,
    pub path: Path,
    pub gait: Gait,
    pub mounting: MountingSpec,
    pub sensor: SensorProfile,
    /// The simulated GNSS receiver, and which legs of the path are under open sky.
    pub gnss: Option<super::gnss::GnssSim>,
    pub outdoors: Vec<bool>,
}

/// A simulated walk: the sensor's samples and the truth they came from.
#[derive(Debug, Clone)]
pub struct SimWalk {
    pub scenario: Scenario,
    pub seed: u64,
    pub motion: FootMotion,
    pub samples: Vec<ImuSample>,
    pub saturated_samples: u64,
    /// The path ends where it starts.
    pub closed: bool,
    /// The simulated receiver's fixes (none without a `[gnss]` section).
    pub fixes: Vec<crate::nav::GnssFix>,
}

impl SimWalk {
    /// Footprints (time, x, y, z) in the walk's frame, the start included.
    pub fn footprints(&self) -> Vec<(f64, Vector3<f64>)> {
        self.motion.footprints()
    }
}

impl Scenario {
    pub fn load(path: &FsPath) -> Result<Self, ScenarioError> {
        let text = crate::files::read_settings(path).map_err(|source| ScenarioError::Io {
            what: "scenario",
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    pub fn parse(text: &str, file: &FsPath) -> Result<Self, ScenarioError> {
        let f: ScenarioFile = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            path: file.to_path_buf(),
            message: e.to_string(),
        })?;
        let rate_hz = positive(file, "rate_hz", f.rate_hz.unwrap_or(200.0))?;
        if !(50.0..=2000.0).contains(&rate_hz) {
            return Err(invalid(file, "rate_hz", "must be within 50..2000 Hz"));
        }
        let speed = positive(file, "speed_mps", f.speed_mps.unwrap_or(1.2))?;
        if speed > 5.0 {
            return Err(invalid(
                file,
                "speed_mps",
                "over 5 m/s is a sprint the foot model does not cover",
            ));
        }
        let direction = f.direction.unwrap_or(Direction::Ccw);
        let loops = f.loops.unwrap_or(1);
        if loops == 0 || loops > 1000 {
            return Err(invalid(file, "loops", "must be within 1..1000"));
        }
        let mut gait = Gait::for_speed(speed);
        if let Some(c) = f.cadence_spm {
            gait.cadence_spm = positive(file, "cadence_spm", c)?;
            if !(40.0..=200.0).contains(&c) {
                return Err(invalid(
                    file,
                    "cadence_spm",
                    "must be within 40..200 steps/min",
                ));
            }
        }
        let g = &f.gait;
        let set = |key: &str, v: Option<f64>, to: &mut f64| -> Result<(), ScenarioError> {
            if let Some(v) = v {
                *to = nonneg(file, &format!("gait.{key}"), v)?;
            }
            Ok(())
        };
        set(
            "stance_fraction",
            g.stance_fraction,
            &mut gait.stance_fraction,
        )?;
        if !(0.05..=0.7).contains(&gait.stance_fraction) {
            return Err(invalid(
                file,
                "gait.stance_fraction",
                "must be within 0.05..0.7",
            ));
        }
        set("clearance_m", g.clearance_m, &mut gait.clearance_m)?;
        set(
            "toe_off_pitch_deg",
            g.toe_off_pitch_deg,
            &mut gait.toe_off_pitch_deg,
        )?;
        set(
            "heel_strike_pitch_deg",
            g.heel_strike_pitch_deg,
            &mut gait.heel_strike_pitch_deg,
        )?;
        set("swing_roll_deg", g.swing_roll_deg, &mut gait.swing_roll_deg)?;
        if let Some(v) = g.toe_out_deg {
            gait.toe_out_deg = v;
        }
        if let Some(v) = g.foot_offset_m {
            gait.foot_offset_m = v;
        }
        set("timing_jitter", g.timing_jitter, &mut gait.timing_jitter)?;
        set(
            "placement_jitter_m",
            g.placement_jitter_m,
            &mut gait.placement_jitter_m,
        )?;
        set(
            "heading_jitter_deg",
            g.heading_jitter_deg,
            &mut gait.heading_jitter_deg,
        )?;
        let start_still_s = nonneg(file, "start_still_s", f.start_still_s.unwrap_or(5.0))?;
        let loop_still_s = nonneg(file, "loop_still_s", f.loop_still_s.unwrap_or(3.0))?;
        let (path, outdoors) = build_path(file, &f.path, direction)?;
        let gnss = f
            .gnss
            .as_ref()
            .map(super::gnss::GnssSim::from_spec)
            .transpose()
            .map_err(|(k, m)| invalid(file, &k, m))?;
        // The walk's length in time (standstills included) bounds the samples to make.
        let hours =
            (path.length_m() * loops as f64 / speed + start_still_s + loop_still_s * loops as f64)
                / 3600.0;
        if hours > MAX_WALK_H {
            return Err(invalid(
                file,
                "loops",
                format!(
                    "the walk would last {hours:.0} h ({:.0} m x {loops} loops at {speed} m/s, and the standstills); at most {MAX_WALK_H} h",
                    path.length_m()
                ),
            ));
        }
        let sensor = build_sensor(file, f.sensor.as_ref())?;
        let name = f.name.unwrap_or_else(|| {
            file.file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "scenario".into())
        });
        Ok(Self {
            name,
            description: f.description.unwrap_or_default(),
            source: file.to_path_buf(),
            seed: f.seed.unwrap_or(1),
            rate_hz,
            direction,
            loops,
            start_still_s,
            loop_still_s,
            path,
            gait,
            mounting: f.mounting,
            sensor,
            gnss,
            outdoors,
        })
    }

    pub fn mount_bs(&self) -> Rotation3<f64> {
        let m = &self.mounting;
        Rotation3::from_euler_angles(
            m.roll_deg.to_radians(),
            m.pitch_deg.to_radians(),
            m.yaw_deg.to_radians(),
        )
    }

    /// The foot's motion for a seed (the walker's variation; the sensor uses the same
    /// seed for its own draws).
    pub fn motion(&self, seed: u64) -> FootMotion {
        let plan = WalkPlan {
            path: self.path.clone(),
            loops: self.loops,
            start_still_s: self.start_still_s,
            loop_still_s: self.loop_still_s,
        };
        FootMotion::plan(
            &plan,
            &self.gait,
            self.mount_bs(),
            &mut Xorshift64::new(seed),
        )
    }

    /// Simulates the walk with the scenario's seed, or `seed` when given.
    pub fn simulate(&self, seed: Option<u64>) -> SimWalk {
        let seed = seed.unwrap_or(self.seed);
        let motion = self.motion(seed);
        let mut sensor = SensorModel::new(&self.sensor, self.rate_hz, seed);
        let n = (motion.duration_s() * self.rate_hz).floor() as usize + 1;
        let samples = (0..n)
            .map(|k| sensor.measure(&motion.state_at(k as f64 / self.rate_hz)))
            .collect();
        let fixes = self.gnss.as_ref().map_or_else(Vec::new, |g| {
            g.fixes(&self.path, &self.outdoors, &motion, seed)
        });
        SimWalk {
            fixes,
            closed: self.path.is_closed(),
            scenario: self.clone(),
            seed,
            motion,
            samples,
            saturated_samples: sensor.saturated_samples(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const RECT: &str = r#"
seed = 3
rate_hz = 100
loops = 2
speed_mps = 1.2
direction = "cw"
[path]
shape = "rectangle"
width_m = 12
height_m = 8
[sensor]
profile = "nimu"
[sensor.gyro]
arw_deg_per_sqrt_h = 1.0
"#;

    #[test]
    fn parses_with_profile_overrides() {
        let s = Scenario::parse(RECT, FsPath::new("r.toml")).unwrap();
        assert_eq!(s.name, "r");
        assert_eq!(s.sensor.name, "nimu");
        assert_eq!(s.sensor.gyro.arw_deg_per_sqrt_h, 1.0);
        assert_eq!(s.sensor.gyro.range_deg_s, 1200.0);
        assert!(s.path.end().heading_rad < 0.0, "clockwise turns right");
    }

    #[test]
    fn bad_keys_name_the_file_and_key() {
        let cases = [
            (RECT.replace("loops = 2", "laps = 2"), "laps"),
            (
                RECT.replace("width_m = 12", "width_m = 12\nradius_m = 3"),
                "path.radius_m",
            ),
            (RECT.replace("arw_deg_per_sqrt_h", "arw"), "arw"),
            (RECT.replace("\"nimu\"", "\"mpu6050\""), "sensor.profile"),
            (RECT.replace("rate_hz = 100", "rate_hz = -5"), "rate_hz"),
            (
                RECT.replace("arw_deg_per_sqrt_h = 1.0", "arw_deg_per_sqrt_h = -1.0"),
                "sensor.gyro.arw_deg_per_sqrt_h",
            ),
            (RECT.replace("height_m = 8", ""), "path.height_m"),
        ];
        for (text, key) in cases {
            let e = Scenario::parse(&text, FsPath::new("bad.toml"))
                .unwrap_err()
                .to_string();
            assert!(e.contains("bad.toml") && e.contains(key), "{key}: {e}");
        }
    }

    #[test]
    fn custom_legs_and_stairs() {
        let text = r#"
[path]
shape = "legs"
there_and_back = true
legs = [
  { straight_m = 10 },
  { turn_deg = 90, radius_m = 2 },
  { straight_m = 3.36, rise_m = 2.04, stairs = true },
  { straight_m = 5 },
]
"#;
        let s = Scenario::parse(text, FsPath::new("legs.toml")).unwrap();
        assert!(s.path.is_closed());
        let m = s.motion(1);
        // Six strides of two treads each up the stairs, the foot rising 0.34 m per stride.
        let climbs = m
            .strides()
            .iter()
            .filter(|st| (st.to.position.z - st.from.position.z - 0.34).abs() < 1e-9)
            .count();
        assert_eq!(climbs, 6);
    }

    #[test]
    fn same_seed_bit_identical() {
        let s = Scenario::parse(RECT, FsPath::new("r.toml")).unwrap();
        let (a, b, c) = (s.simulate(None), s.simulate(None), s.simulate(Some(4)));
        assert_eq!(a.samples, b.samples);
        assert_ne!(a.samples, c.samples);
    }
}
