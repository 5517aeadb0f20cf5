//! Which storey the walker is on: from the height at each footfall, the stairs and the
//! lifts. Pure, like the rest of `nav`.
//!
//! The floor is the nearest storey to the height, counted from the start's floor, with
//! the height's slow drift taken out each time the walker is on a long level stretch
//! near a floor's level (a corridor, a room). A ramp or a slope moves the height, never
//! the storey by itself: the height must come near another floor's level. The storey
//! height is `storey_m` until the first clear flight of stairs (between two level
//! stretches) measures it.

use serde::{Deserialize, Serialize};

use super::validate::Invalid;

/// The floors pdr counts (and a message may carry): a thousand storeys either way.
pub const FLOOR_RANGE: std::ops::RangeInclusive<i32> = -1000..=1000;

/// `[nav.floors]`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct FloorConfig {
    /// The storey height, m (until the stairs measure it, when `learn_storey`).
    pub storey_m: f64,
    /// Measure the storey height from the first clear flight of stairs.
    pub learn_storey: bool,
    /// The floor the walk starts on (0: floors are counted from the start).
    pub start_floor: i32,
    /// Hold the height to the floor's on level stretches.
    pub hold_height: bool,
}

impl Default for FloorConfig {
    fn default() -> Self {
        Self {
            storey_m: 3.0,
            learn_storey: true,
            start_floor: 0,
            hold_height: true,
        }
    }
}

impl FloorConfig {
    pub fn validate(&self) -> Result<(), Invalid> {
        super::validate::check_range("storey_m", self.storey_m, 2.0..=10.0)?;
        if !(-200..=500).contains(&self.start_floor) {
            return Err(Invalid::new(
                "start_floor",
                format!("{} is not a floor (-200..500)", self.start_floor),
            ));
        }
        Ok(())
    }
}

/// A stride is level when it rises less than this, m ...
const LEVEL_RISE_M: f64 = 0.06;
/// ... and a stair stride when it rises at least this much, and this steeply (steeper
/// than any ramp or street: ramps are 1:12 at most, steep slopes about 1:5).
const STAIR_RISE_M: f64 = 0.10;
const STAIR_GRADE: f64 = 0.3;
/// This many level strides in a row are a level stretch (a landing has one or two).
const LEVEL_STRETCH: usize = 4;
/// A level stretch rising more than this a stride on average is a slope (a street):
/// it is no floor, and its height is not held, m.
const MAX_LEVEL_RISE_M: f64 = 0.01;
/// A held level is left when its last `SLOPE_STRIDES` strides rose more than
/// `HELD_MAX_RISE_M` a stride on average, at a grade over `HELD_MAX_GRADE` (the foot
/// of a ramp or a slope; a floor's strides rise only by the height's noise and drift).
const SLOPE_STRIDES: usize = 3;
const HELD_MAX_RISE_M: f64 = 0.02;
const HELD_MAX_GRADE: f64 = 0.04;
/// A level stretch this near a level already walked is that level again (the height's
/// drift since is taken out), m; farther, it is a new level (another floor, or a
/// ramp's top on the same floor).
const SAME_LEVEL_M: f64 = 0.35;
/// A height this near half way between two floors (in storeys: about the height's
/// error over a flight) is half way.
const HALF_WAY: f64 = 0.03;
/// A clear flight between two level stretches measures the storey when it rose within
/// these, m, over at least this many stair strides.
const LEARN_RANGE_M: (f64, f64) = (2.2, 5.5);
const LEARN_MIN_STAIRS: usize = 4;

/// A level walked: its floor and its height (the filter's, when first walked), m.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Level {
    floor: i32,
    z: f64,
    /// The height's 1-sigma then, m.
    sigma: f64,
}

/// The storey tracker: the levels walked so far (a floor may hold several: a ramp's
/// top is a level of its floor), the one the walker was last on, and the storey height.
#[derive(Debug, Clone)]
pub struct FloorTracker {
    cfg: FloorConfig,
    storey_m: f64,
    /// The storeys the clear flights measured (sum, count).
    learned_sum: f64,
    learned_n: u32,
    levels: Vec<Level>,
    /// The level the walker was last on (an index into `levels`).
    last: Option<usize>,
    /// (height, rise) of the level strides in a row now.
    level_run: Vec<(f64, f64)>,
    /// (rise, length) of the last strides on the held level.
    held_recent: std::collections::VecDeque<(f64, f64)>,
    /// The level this run is on, once it is long enough.
    run_level: Option<usize>,
    stairs_since_level: usize,
    floor: i32,
    /// Lift rides found, and the stair strides.
    pub lifts: u32,
    pub stair_strides: u64,
}

impl FloorTracker {
    pub fn new(cfg: &FloorConfig) -> Self {
        Self {
            storey_m: cfg.storey_m,
            cfg: cfg.clone(),
            learned_sum: 0.0,
            learned_n: 0,
            levels: Vec::new(),
            last: None,
            level_run: Vec::new(),
            held_recent: Default::default(),
            run_level: None,
            stairs_since_level: 0,
            floor: cfg.start_floor,
            lifts: 0,
            stair_strides: 0,
        }
    }

    /// The storey height in use, m, and whether the stairs measured it.
    pub fn storey_m(&self) -> (f64, bool) {
        (self.storey_m, self.learned_n > 0)
    }

    pub fn floor(&self) -> i32 {
        self.floor
    }

    /// The walker is on floor `f` (a check-in at a point of that floor): the count is
    /// moved to it, every level walked so far with it (their order and storeys kept).
    pub fn set_floor(&mut self, f: i32) {
        let d = f - self.floor;
        for l in &mut self.levels {
            l.floor += d;
        }
        self.floor = f;
    }

    /// The start: the walker stands on the start floor at height `z`.
    fn start_at(&mut self, z: f64) {
        if self.levels.is_empty() {
            self.levels.push(Level {
                floor: self.cfg.start_floor,
                z,
                sigma: 0.0,
            });
            self.last = Some(0);
        }
    }

    /// A footfall at height `z` (1-sigma `z_sigma`) after a stride that rose `rise_m`
    /// over `length_m` horizontally: the floor it is on.
    pub fn on_footfall(&mut self, z: f64, z_sigma: f64, rise_m: f64, length_m: f64) -> i32 {
        self.start_at(z - rise_m);
        let stair = rise_m.abs() >= STAIR_RISE_M && rise_m.abs() >= STAIR_GRADE * length_m;
        if stair {
            self.stair_strides += 1;
            self.stairs_since_level += 1;
            self.end_run();
        } else if rise_m.abs() < LEVEL_RISE_M {
            // On a held level a stride that rises (the foot of a ramp, a slope) ends
            // it: a floor's strides rise only by the height's noise.
            if self.run_level.is_some() && self.leaves_level(rise_m, length_m) {
                self.end_run();
            }
            self.level_run.push((z, rise_m));
            if self.level_run.len() >= LEVEL_STRETCH && self.run_level.is_none() {
                self.on_level(z_sigma);
            }
        } else {
            // A ramp or a slope: neither a stair nor level.
            self.end_run();
        }
        self.floor = match self.run_level {
            Some(i) => self.levels[i].floor,
            None => self.nearest(z),
        };
        self.floor
    }

    /// A lift ride's displacement integrated from the accelerometer, snapped to a whole
    /// number of storeys when it is within a quarter storey of one (lifts stop at
    /// floors; a ride between floors of another height keeps its own).
    pub fn snap_ride(&self, dz_m: f64) -> f64 {
        let k = (dz_m / self.storey_m).round();
        let snapped = k * self.storey_m;
        if k != 0.0 && (dz_m - snapped).abs() <= 0.25 * self.storey_m {
            snapped
        } else {
            dz_m
        }
    }

    /// A lift ride moved the walker to height `z_after`.
    pub fn on_lift(&mut self, z_after: f64) -> i32 {
        self.lifts += 1;
        self.end_run();
        self.stairs_since_level = 0;
        self.floor = self.nearest(z_after);
        self.floor
    }

    /// On a level floor, the height to hold the walker at and its 1-sigma: the level's
    /// (when walked before, the drift since is taken out). None on stairs, ramps and
    /// slopes.
    pub fn hold_height(&self) -> Option<(f64, f64)> {
        if !self.cfg.hold_height {
            return None;
        }
        self.run_level
            .map(|i| (self.levels[i].z, self.levels[i].sigma))
    }

    /// On a held level: whether the strides have begun to climb (a ramp, a slope).
    fn leaves_level(&mut self, rise_m: f64, length_m: f64) -> bool {
        self.held_recent.push_back((rise_m, length_m));
        if self.held_recent.len() > SLOPE_STRIDES {
            self.held_recent.pop_front();
        }
        if self.held_recent.len() < SLOPE_STRIDES {
            return false;
        }
        let n = SLOPE_STRIDES as f64;
        let rise = self.held_recent.iter().map(|r| r.0).sum::<f64>() / n;
        let len = self.held_recent.iter().map(|r| r.1).sum::<f64>() / n;
        rise.abs() > HELD_MAX_RISE_M && rise.abs() > HELD_MAX_GRADE * len
    }

    fn end_run(&mut self) {
        self.held_recent.clear();
        if let Some(i) = self.run_level.take() {
            self.last = Some(i);
        }
        self.level_run.clear();
    }

    /// The floor at height `z` off a level: counted in storeys from the level the
    /// walker was last on. A height half way between two floors (a half landing, to
    /// within `HALF_WAY` storeys) is on the one farther from the start's, as rounding
    /// the height in storeys has it, not on whichever side the height's error puts it.
    fn nearest(&self, z: f64) -> i32 {
        let Some(l) = self.last.map(|i| self.levels[i]) else {
            return self.cfg.start_floor;
        };
        let rel = (z - l.z) / self.storey_m + f64::from(l.floor - self.cfg.start_floor);
        if !rel.is_finite() {
            return l.floor;
        }
        let a = rel.abs();
        let k = if (a - a.floor() - 0.5).abs() < HALF_WAY {
            rel.signum() * (a.floor() + 1.0)
        } else {
            rel.round()
        };
        self.cfg.start_floor + k.clamp(-1000.0, 1000.0) as i32
    }

    /// A level stretch began: the level walked before that it is on, or a new one.
    fn on_level(&mut self, z_sigma: f64) {
        let n = self.level_run.len() as f64;
        let h = self.level_run.iter().map(|r| r.0).sum::<f64>() / n;
        let rise: f64 = self.level_run.iter().map(|r| r.1).sum::<f64>() / n;
        if rise.abs() > MAX_LEVEL_RISE_M {
            // A slope: no floor. Another stride may make it level.
            self.level_run.remove(0);
            return;
        }
        // The first clear flight from a level measures the storey.
        if let Some(prev) = self.last.map(|i| self.levels[i].z)
            && self.cfg.learn_storey
            && self.stairs_since_level >= LEARN_MIN_STAIRS
        {
            // One storey (not two or more at once), within the range a storey can be.
            let dh = (h - prev).abs();
            if dh < 1.5 * self.storey_m && (LEARN_RANGE_M.0..=LEARN_RANGE_M.1).contains(&dh) {
                self.learned_sum += dh;
                self.learned_n += 1;
                self.storey_m = self.learned_sum / f64::from(self.learned_n);
            }
        }
        self.stairs_since_level = 0;
        let floor = self.nearest(h);
        // The nearest level walked before, of that floor.
        let known = self
            .levels
            .iter()
            .enumerate()
            .filter(|(_, l)| l.floor == floor)
            .map(|(i, l)| (i, (l.z - h).abs()))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .filter(|(_, d)| *d <= SAME_LEVEL_M)
            .map(|(i, _)| i);
        let i = known.unwrap_or_else(|| {
            self.levels.push(Level {
                floor,
                z: h,
                sigma: z_sigma,
            });
            self.levels.len() - 1
        });
        self.run_level = Some(i);
        self.last = Some(i);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_check_in_sets_the_floor_count_and_the_levels_keep_their_order() {
        let mut t = FloorTracker::new(&FloorConfig::default());
        let mut z = 0.0;
        let go = |t: &mut FloorTracker, z: &mut f64, rise: f64, len: f64, n: usize| {
            for _ in 0..n {
                *z += rise;
                t.on_footfall(*z, 0.01, rise, len);
            }
        };
        go(&mut t, &mut z, 0.0, 1.3, 6);
        go(&mut t, &mut z, 0.33, 0.56, 9);
        go(&mut t, &mut z, 0.0, 1.3, 6);
        assert_eq!(t.floor(), 1);
        // The point says this is floor 3 (the walk began on floor 2, not 0).
        t.set_floor(3);
        go(&mut t, &mut z, 0.0, 1.3, 3);
        assert_eq!(t.floor(), 3);
        go(&mut t, &mut z, -0.33, 0.56, 9);
        go(&mut t, &mut z, 0.0, 1.3, 6);
        assert_eq!(t.floor(), 2, "the start's level is floor 2 now");
    }

    #[test]
    fn stairs_up_and_a_ramp() {
        let mut t = FloorTracker::new(&FloorConfig::default());
        let mut z = 0.0;
        let mut floors = Vec::new();
        let mut go = |t: &mut FloorTracker, z: &mut f64, rise: f64, len: f64, n: usize| {
            for _ in 0..n {
                *z += rise;
                floors.push(t.on_footfall(*z, 0.01, rise, len));
            }
        };
        go(&mut t, &mut z, 0.0, 1.3, 6); // corridor
        go(&mut t, &mut z, 0.33, 0.56, 9); // a storey of 2.97 m up
        go(&mut t, &mut z, 0.0, 1.3, 6);
        assert_eq!(t.floor(), 1);
        assert!(t.storey_m().1 && (t.storey_m().0 - 2.97).abs() < 1e-9);
        assert!((t.hold_height().unwrap().0 - 2.97).abs() < 1e-9);
        go(&mut t, &mut z, 0.06, 1.0, 10); // a 0.6 m ramp up: no floor
        go(&mut t, &mut z, 0.0, 1.3, 6);
        assert_eq!(t.floor(), 1);
        go(&mut t, &mut z, -0.33, 0.56, 9); // down a storey
        go(&mut t, &mut z, 0.0, 1.3, 6);
        assert_eq!(t.floor(), 0);
        assert_eq!(t.stair_strides, 18);
        // A half landing on the way up is the floor above it; on the way down too.
        let half = |t: &mut FloorTracker, z: &mut f64, sign: f64| {
            for rise in [0.33, 0.33, 0.33, 0.33, 0.165] {
                *z += sign * rise;
                t.on_footfall(*z, 0.01, sign * rise, 0.56);
            }
            *z += 0.02 * sign;
            t.on_footfall(*z, 0.01, 0.02 * sign, 0.9)
        };
        assert_eq!(half(&mut t, &mut z, 1.0), 1);
        assert_eq!(half(&mut t, &mut z, 1.0), 1);
        go(&mut t, &mut z, 0.0, 1.3, 6);
        assert_eq!(t.floor(), 1);
        assert_eq!(half(&mut t, &mut z, -1.0), 1);
        assert_eq!(half(&mut t, &mut z, -1.0), 0);
        go(&mut t, &mut z, 0.0, 1.3, 6);
        assert_eq!(t.floor(), 0);
        // A ride integrated to 6.2 m is two storeys; one of 1.3 m is its own.
        let storey = t.storey_m().0;
        assert!((2.97..3.02).contains(&storey), "{storey}");
        assert!((t.snap_ride(6.2) - 2.0 * storey).abs() < 1e-9);
        assert!((t.snap_ride(-3.1) + storey).abs() < 1e-9);
        assert_eq!(t.snap_ride(1.3), 1.3);
    }
}
