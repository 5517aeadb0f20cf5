//! Sensor characterisation before the IMU goes on a boot: Allan variance of a static
//! recording, and calibration fits. The results are written in the config format, so
//! the filter (`[nav.imu]`, `[nav.compensation]`) and the simulator (`[sensor]` of a
//! scenario) use them.

pub mod allan;
pub mod fit;

use serde::Serialize;

use crate::nav::{ImuSample, STANDARD_GRAVITY};
use allan::{AllanPoint, allan_deviation, noise_terms};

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
    let mid = v.len() / 2;
    let (_, m, _) = v.select_nth_unstable_by(mid, f64::total_cmp);
    *m
}

/// The moment of a recording, as a message says it: seconds from its start.
fn at(samples: &[ImuSample], k: usize) -> f64 {
    let t0 = samples.first().map_or(0.0, |s| s.t_s);
    samples.get(k).map_or(0.0, |s| s.t_s - t0)
}

/// Refuses a recording in which the IMU moved: every one-second mean of the gyro and
/// the accelerometer (`series`: gx gy gz ax ay az) must stay near the median of those
/// means.
fn check_static(series: &[Vec<f64>], samples: &[ImuSample], rate_hz: f64) -> Result<(), String> {
    let n = (rate_hz.round() as usize).max(1);
    let len = series.first().map_or(0, Vec::len);
    let windows = len / n;
    if windows == 0 {
        return Ok(());
    }
    let means: Vec<Vec<f64>> = series
        .iter()
        .map(|s| {
            s.chunks_exact(n)
                .map(|c| c.iter().sum::<f64>() / n as f64)
                .collect()
        })
        .collect();
    let centre: Vec<f64> = means.iter().map(|m| median(&mut m.clone())).collect();
    #[allow(clippy::needless_range_loop)] // one window across the six series
    for w in 0..windows {
        let d = |k: usize| means[k][w] - centre[k];
        let dg = (d(0).powi(2) + d(1).powi(2) + d(2).powi(2)).sqrt() * DEG;
        let da = (d(3).powi(2) + d(4).powi(2) + d(5).powi(2)).sqrt() / STANDARD_GRAVITY;
        if dg > MOVED_GYRO_DEG_S || da > MOVED_ACCEL_G {
            let t = at(samples, w * n);
            return Err(format!(
                "the IMU moved at {t:.0}-{:.0} s (that second's mean turn rate is {dg:.1} deg/s \
                 and its acceleration {da:.3} g away from the recording's): Allan variance \
                 needs it lying still; cut the recording to the still part",
                t + n as f64 / rate_hz
            ));
        }
    }
    Ok(())
}

/// Replaces single knocks (runs of at most [`MAX_KNOCK_S`] with a sample far outside
/// its axis's noise) by the axis median, and counts them; a longer run is motion.
fn drop_outliers(
    series: &mut [Vec<f64>],
    samples: &[ImuSample],
    rate_hz: f64,
) -> Result<usize, String> {
    let n = series.first().map_or(0, Vec::len);
    let mut bad = vec![false; n];
    let mut centre = Vec::new();
    for s in series.iter() {
        let mut v = s.clone();
        let m = median(&mut v);
        let mut dev: Vec<f64> = s.iter().map(|x| (x - m).abs()).collect();
        let sigma = 1.4826 * median(&mut dev);
        centre.push(m);
        if sigma > 0.0 {
            for (b, x) in bad.iter_mut().zip(s) {
                if (x - m).abs() > OUTLIER_SIGMAS * sigma {
                    *b = true;
                }
            }
        }
    }
    let max_run = ((MAX_KNOCK_S * rate_hz).ceil() as usize).max(1);
    let mut k = 0;
    while k < n {
        if bad[k] {
            let run = bad[k..].iter().take_while(|b| **b).count();
            if run > max_run {
                return Err(format!(
                    "the IMU moved at {:.1} s ({run} samples in a row far outside the noise): \
                     Allan variance needs it lying still; cut the recording to the still part",
                    at(samples, k)
                ));
            }
            k += run;
        } else {
            k += 1;
        }
    }
    let count = bad.iter().filter(|b| **b).count();
    if count as f64 > MAX_OUTLIER_SHARE * n as f64 {
        return Err(format!(
            "{count} of {n} samples are far outside the noise: the IMU was not lying still"
        ));
    }
    for (s, m) in series.iter_mut().zip(centre) {
        for (x, b) in s.iter_mut().zip(&bad) {
            if *b {
                *x = m;
            }
        }
    }
    Ok(count)
}

const AXES: [&str; 3] = ["x", "y", "z"];
const DEG: f64 = 180.0 / std::f64::consts::PI;

/// Allan deviation and noise terms of every axis of a static recording.
pub fn characterise(samples: &[ImuSample], rate_hz: f64) -> Result<AllanReport, String> {
    let dur = match (samples.first(), samples.last()) {
        (Some(a), Some(b)) => b.t_s - a.t_s,
        _ => 0.0,
    };
    if dur < 60.0 {
        return Err(format!(
            "the recording is {dur:.0} s long; Allan variance needs minutes to hours of the \
             IMU lying still (bias instability shows at tens to hundreds of seconds)"
        ));
    }
    let mut series: Vec<Vec<f64>> = (0..6)
        .map(|k| {
            samples
                .iter()
                .map(|s| {
                    if k < 3 {
                        s.gyro_rps[k]
                    } else {
                        s.accel_mps2[k - 3]
                    }
                })
                .collect()
        })
        .collect();
    let outliers = drop_outliers(&mut series, samples, rate_hz)?;
    check_static(&series, samples, rate_hz)?;
    let mut gyro = Vec::new();
    let mut accel = Vec::new();
    for (i, axis) in AXES.iter().enumerate() {
        let g = &series[i];
        let cg = allan_deviation(g, rate_hz);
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
        let mut a = series[3 + i].clone();
        // Gravity is a constant: it does not change the Allan deviation, but the mean
        // is taken out so the sums stay well conditioned.
        let mean = a.iter().sum::<f64>() / a.len() as f64;
        a.iter_mut().for_each(|v| *v -= mean);
        let ca = allan_deviation(&a, rate_hz);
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
        duration_s: dur,
        rate_hz,
        outliers,
    })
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
