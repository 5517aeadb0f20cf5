//! Sensor characterisation before the IMU goes on a boot: Allan variance of a static
//! recording, and calibration fits. The results are written in the config format, so
//! the filter (`[nav.imu]`, `[nav.compensation]`) and the simulator (`[sensor]` of a
//! scenario) use them.

pub mod allan;
pub mod fit;

use serde::Serialize;

use crate::imu::stream::Spread;
use crate::nav::{ImuSample, STANDARD_GRAVITY};
use allan::{AllanAccumulator, AllanPoint, noise_terms};

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GyroAxis {
    pub axis: String,
    pub arw_deg_per_sqrt_h: f64,
    pub bias_instability_deg_per_h: f64,
    pub rate_random_walk_deg_per_h_per_sqrt_h: Option<f64>,
    pub tau_min_s: f64,
    #[serde(skip)]
    pub curve: Vec<AllanPoint>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AccelAxis {
    pub axis: String,
    pub vrw_mps_per_sqrt_h: f64,
    pub bias_instability_mg: f64,
    pub rate_random_walk_mg_per_sqrt_h: Option<f64>,
    pub tau_min_s: f64,
    #[serde(skip)]
    pub curve: Vec<AllanPoint>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AllanReport {
    pub gyro: Vec<GyroAxis>,
    pub accel: Vec<AccelAxis>,
    pub duration_s: f64,
    pub rate_hz: f64,
    /// Single samples far outside the noise (a knock, a corrupt reading), replaced by the
    /// axis median before the Allan sums.
    pub outliers: usize,
}

/// A one-second mean that departs this far from the recording's is motion.
pub const MOVED_GYRO_DEG_S: f64 = 2.0;
pub const MOVED_ACCEL_G: f64 = 0.05;
/// A sample this many robust deviations from its axis median is an outlier.
pub const OUTLIER_SIGMAS: f64 = 20.0;
/// A knock lasts at most this long; a longer run of outliers is motion, s.
pub const MAX_KNOCK_S: f64 = 0.05;
/// More outliers than this share is not noise: the IMU moved.
pub const MAX_OUTLIER_SHARE: f64 = 0.001;

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let mid = v.len() / 2;
    let (_, m, _) = v.select_nth_unstable_by(mid, f64::total_cmp);
    *m
}

const AXES: [&str; 3] = ["x", "y", "z"];
const DEG: f64 = 180.0 / std::f64::consts::PI;

/// The six series of a sample: gx gy gz ax ay az.
fn axes(s: &ImuSample) -> [f64; 6] {
    [
        s.gyro_rps.x,
        s.gyro_rps.y,
        s.gyro_rps.z,
        s.accel_mps2.x,
        s.accel_mps2.y,
        s.accel_mps2.z,
    ]
}

/// The first pass over a static recording: its length, and the centre and spread of
/// every axis (from an evenly spread sample of bounded size, so memory does not grow
/// with the recording).
#[derive(Debug, Default)]
pub struct AllanSurvey {
    spreads: [Spread; 6],
    n: usize,
    first_t: Option<f64>,
    last_t: f64,
}

impl AllanSurvey {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn add(&mut self, s: &ImuSample) {
        for (sp, x) in self.spreads.iter_mut().zip(axes(s)) {
            sp.add(x);
        }
        self.n += 1;
        self.first_t.get_or_insert(s.t_s);
        self.last_t = s.t_s;
    }

    /// The second pass's sums, or why the recording cannot be characterised.
    pub fn finish(mut self, rate_hz: f64) -> Result<AllanSums, String> {
        let t0 = self.first_t.unwrap_or(0.0);
        let dur = self.last_t - t0;
        if dur < 60.0 {
            return Err(format!(
                "the recording is {dur:.0} s long; Allan variance needs minutes to hours of the \
                 IMU lying still (bias instability shows at tens to hundreds of seconds)"
            ));
        }
        let mut centre = [0.0; 6];
        let mut sigma = [0.0; 6];
        for (k, sp) in self.spreads.iter_mut().enumerate() {
            let m = sp.median().unwrap_or(0.0);
            let mut dev: Vec<f64> = sp.values().iter().map(|x| (x - m).abs()).collect();
            centre[k] = m;
            sigma[k] = 1.4826 * median(&mut dev);
        }
        let window = (rate_hz.round() as usize).max(1);
        Ok(AllanSums {
            rate_hz,
            t0,
            duration_s: dur,
            centre,
            sigma,
            acc: std::array::from_fn(|_| AllanAccumulator::new(rate_hz)),
            max_run: ((MAX_KNOCK_S * rate_hz).ceil() as usize).max(1),
            run: 0,
            run_start_t: 0.0,
            outliers: 0,
            n: 0,
            window,
            window_sum: [0.0; 6],
            window_n: 0,
            window_start_t: t0,
            means: Vec::new(),
        })
    }
}

/// The second pass: knocks replaced by the axis centre, one-second means for the
/// motion check, and the Allan sums of every axis.
#[derive(Debug)]
pub struct AllanSums {
    rate_hz: f64,
    t0: f64,
    duration_s: f64,
    centre: [f64; 6],
    sigma: [f64; 6],
    acc: [AllanAccumulator; 6],
    max_run: usize,
    run: usize,
    run_start_t: f64,
    outliers: usize,
    n: usize,
    window: usize,
    window_sum: [f64; 6],
    window_n: usize,
    window_start_t: f64,
    /// (start, means of gx..az) of every whole second.
    means: Vec<(f64, [f64; 6])>,
}

impl AllanSums {
    pub fn add(&mut self, s: &ImuSample) -> Result<(), String> {
        let mut x = axes(s);
        let bad = (0..6).any(|k| {
            self.sigma[k] > 0.0 && (x[k] - self.centre[k]).abs() > OUTLIER_SIGMAS * self.sigma[k]
        });
        if bad {
            if self.run == 0 {
                self.run_start_t = s.t_s - self.t0;
            }
            self.run += 1;
            if self.run > self.max_run {
                return Err(format!(
                    "the IMU moved at {:.1} s (more than {} samples in a row far outside the \
                     noise): Allan variance needs it lying still; cut the recording to the \
                     still part",
                    self.run_start_t, self.max_run
                ));
            }
            self.outliers += 1;
            x = self.centre;
        } else {
            self.run = 0;
        }
        self.n += 1;
        for (k, xk) in x.iter().enumerate() {
            // Gravity is a constant: it does not change the Allan deviation, but it is
            // taken out so the sums stay well conditioned.
            let v = if k < 3 { *xk } else { xk - self.centre[k] };
            self.acc[k].add(v);
            self.window_sum[k] += xk;
        }
        self.window_n += 1;
        if self.window_n == self.window {
            let n = self.window as f64;
            self.means
                .push((self.window_start_t, self.window_sum.map(|v| v / n)));
            self.window_sum = [0.0; 6];
            self.window_n = 0;
            self.window_start_t = s.t_s + 1.0 / self.rate_hz;
        }
        Ok(())
    }

    pub fn finish(self) -> Result<AllanReport, String> {
        let n = self.n;
        if self.outliers as f64 > MAX_OUTLIER_SHARE * n as f64 {
            return Err(format!(
                "{} of {n} samples are far outside the noise: the IMU was not lying still",
                self.outliers
            ));
        }
        self.check_static()?;
        let mut gyro = Vec::new();
        let mut accel = Vec::new();
        for (i, axis) in AXES.iter().enumerate() {
            let cg = self.acc[i].curve();
            let tg = noise_terms(&cg).ok_or("too few samples for an Allan curve")?;
            gyro.push(GyroAxis {
                axis: (*axis).into(),
                arw_deg_per_sqrt_h: tg.white * DEG * 60.0,
                bias_instability_deg_per_h: tg.bias_instability * DEG * 3600.0,
                rate_random_walk_deg_per_h_per_sqrt_h: tg
                    .rate_random_walk
                    .map(|k| k * DEG * 3600.0 * 60.0),
                tau_min_s: tg.tau_min_s,
                curve: cg,
            });
            let ca = self.acc[3 + i].curve();
            let ta = noise_terms(&ca).ok_or("too few samples for an Allan curve")?;
            let mg = 1000.0 / STANDARD_GRAVITY;
            accel.push(AccelAxis {
                axis: (*axis).into(),
                vrw_mps_per_sqrt_h: ta.white * 60.0,
                bias_instability_mg: ta.bias_instability * mg,
                rate_random_walk_mg_per_sqrt_h: ta.rate_random_walk.map(|k| k * mg * 60.0),
                tau_min_s: ta.tau_min_s,
                curve: ca,
            });
        }
        Ok(AllanReport {
            gyro,
            accel,
            duration_s: self.duration_s,
            rate_hz: self.rate_hz,
            outliers: self.outliers,
        })
    }

    /// Refuses a recording in which the IMU moved: every one-second mean of the gyro
    /// and the accelerometer must stay near the median of those means.
    fn check_static(&self) -> Result<(), String> {
        if self.means.is_empty() {
            return Ok(());
        }
        let centre: [f64; 6] = std::array::from_fn(|k| {
            let mut v: Vec<f64> = self.means.iter().map(|(_, m)| m[k]).collect();
            median(&mut v)
        });
        for (t, m) in &self.means {
            let d = |k: usize| m[k] - centre[k];
            let dg = (d(0).powi(2) + d(1).powi(2) + d(2).powi(2)).sqrt() * DEG;
            let da = (d(3).powi(2) + d(4).powi(2) + d(5).powi(2)).sqrt() / STANDARD_GRAVITY;
            if dg > MOVED_GYRO_DEG_S || da > MOVED_ACCEL_G {
                let t = t - self.t0;
                return Err(format!(
                    "the IMU moved at {t:.0}-{:.0} s (that second's mean turn rate is {dg:.1} deg/s \
                     and its acceleration {da:.3} g away from the recording's): Allan variance \
                     needs it lying still; cut the recording to the still part",
                    t + self.window as f64 / self.rate_hz
                ));
            }
        }
        Ok(())
    }
}

/// Allan deviation and noise terms of every axis of a static recording in memory
/// (two passes over it, as [`characterise_file`] makes over a file).
pub fn characterise(samples: &[ImuSample], rate_hz: f64) -> Result<AllanReport, String> {
    let mut survey = AllanSurvey::new();
    for s in samples {
        survey.add(s);
    }
    let mut sums = survey.finish(rate_hz)?;
    for s in samples {
        sums.add(s)?;
    }
    sums.finish()
}

/// Why a recording could not be characterised.
#[derive(Debug, thiserror::Error)]
pub enum AllanError {
    #[error(transparent)]
    Import(#[from] crate::imu::ImportError),
    #[error("{path}: {message}")]
    Refused {
        path: std::path::PathBuf,
        message: String,
    },
}

/// Allan deviation and noise terms of a static `pdr` recording, streamed twice from
/// its file: memory does not grow with the recording.
pub fn characterise_file(path: &std::path::Path) -> Result<AllanReport, AllanError> {
    use crate::imu::{Prefetch, open_any};
    let refused = |message: String| AllanError::Refused {
        path: path.to_path_buf(),
        message,
    };
    let (header, reader) = open_any(path)?;
    let mut survey = AllanSurvey::new();
    let mut samples = Prefetch::start(reader);
    for s in samples.by_ref() {
        survey.add(&s);
    }
    samples.finish()?;
    let mut sums = survey.finish(header.rate_hz).map_err(refused)?;
    let (_, reader) = open_any(path)?;
    let mut samples = Prefetch::start(reader);
    for s in samples.by_ref() {
        sums.add(&s).map_err(refused)?;
    }
    samples.finish()?;
    sums.finish().map_err(refused)
}

fn worst(v: impl Iterator<Item = f64>) -> f64 {
    v.fold(0.0, f64::max)
}

/// The table.
pub fn format_report(r: &AllanReport) -> String {
    let mut s = format!(
        "Allan deviation of {:.0} s at {} Hz{}\n\ngyro  ARW [deg/sqrt(h)]  bias instability [deg/h]  (minimum at tau [s])\n",
        r.duration_s,
        r.rate_hz,
        if r.outliers > 0 {
            format!(
                " ({} outlying samples replaced by the axis median)",
                r.outliers
            )
        } else {
            String::new()
        }
    );
    for g in &r.gyro {
        s.push_str(&format!(
            "  {}   {:>12.3}   {:>14.2}              ({:.0}){}\n",
            g.axis,
            g.arw_deg_per_sqrt_h,
            g.bias_instability_deg_per_h,
            g.tau_min_s,
            g.rate_random_walk_deg_per_h_per_sqrt_h
                .map_or(String::new(), |k| format!("  RRW {k:.1} deg/h/sqrt(h)"))
        ));
    }
    s.push_str("\naccel VRW [m/s/sqrt(h)]  bias instability [mg]  (minimum at tau [s])\n");
    for a in &r.accel {
        s.push_str(&format!(
            "  {}   {:>12.4}   {:>14.3}              ({:.0}){}\n",
            a.axis,
            a.vrw_mps_per_sqrt_h,
            a.bias_instability_mg,
            a.tau_min_s,
            a.rate_random_walk_mg_per_sqrt_h
                .map_or(String::new(), |k| format!("  RRW {k:.3} mg/sqrt(h)"))
        ));
    }
    s
}

/// Config snippets: `[nav.imu]` for the filter (the worst axis of each triad: the
/// filter has one number per triad) and `[sensor.gyro]`/`[sensor.accel]` for a
/// simulator scenario.
pub fn report_toml(r: &AllanReport) -> String {
    let arw = worst(r.gyro.iter().map(|g| g.arw_deg_per_sqrt_h));
    let gbi = worst(r.gyro.iter().map(|g| g.bias_instability_deg_per_h));
    let vrw = worst(r.accel.iter().map(|a| a.vrw_mps_per_sqrt_h));
    let abi = worst(r.accel.iter().map(|a| a.bias_instability_mg));
    format!(
        "# From pdr allan ({:.0} s at {} Hz): the worst axis of each triad.\n\
         # For the filter (pdr.toml):\n\
         [nav.imu]\n\
         gyro_arw_deg_per_sqrt_h = {arw:.3}\n\
         gyro_bias_instability_deg_per_h = {gbi:.2}\n\
         accel_vrw_mps_per_sqrt_h = {vrw:.4}\n\
         accel_bias_instability_mg = {abi:.3}\n\n\
         # For a simulator scenario:\n\
         # [sensor.gyro]\n\
         # arw_deg_per_sqrt_h = {arw:.3}\n\
         # bias_instability_deg_per_h = {gbi:.2}\n\
         # [sensor.accel]\n\
         # vrw_mps_per_sqrt_h = {vrw:.4}\n\
         # bias_instability_mg = {abi:.3}\n",
        r.duration_s, r.rate_hz
    )
}
