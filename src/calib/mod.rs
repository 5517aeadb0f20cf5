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
    let mut gyro = Vec::new();
    let mut accel = Vec::new();
    for (i, axis) in AXES.iter().enumerate() {
        let g: Vec<f64> = samples.iter().map(|s| s.gyro_rps[i]).collect();
        let cg = allan_deviation(&g, rate_hz);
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
        let mut a: Vec<f64> = samples.iter().map(|s| s.accel_mps2[i]).collect();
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
    })
}

fn worst(v: impl Iterator<Item = f64>) -> f64 {
    v.fold(0.0, f64::max)
}

/// The table.
pub fn format_report(r: &AllanReport) -> String {
    let mut s = format!(
        "Allan deviation of {:.0} s at {} Hz\n\ngyro  ARW [deg/sqrt(h)]  bias instability [deg/h]  (minimum at tau [s])\n",
        r.duration_s, r.rate_hz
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
