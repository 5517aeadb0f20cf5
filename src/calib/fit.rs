//! Calibration fits written in the config format:
//! - a static multi-pose recording (the IMU held still in six or more orientations)
//!   gives the accelerometer bias and scale factors (gravity is the known
//!   acceleration: every pose must read 1 g) and the gyro g-sensitivity matrix (the
//!   gyro's mean in each pose against the specific force it feels, as the seed found
//!   B_gx);
//! - a rate-table or temperature-sweep table (reference rate, measured rate,
//!   temperature) gives per-axis cubic scale-factor polynomials in temperature (the
//!   seed's Fig. 2).

use nalgebra::{DMatrix, DVector, Matrix3, SMatrix, SVector, Vector3};
use serde::Serialize;

use crate::nav::ImuSample;

/// One held pose: mean rate and specific force.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub from_s: f64,
    pub to_s: f64,
    pub gyro_rps: Vector3<f64>,
    pub accel_mps2: Vector3<f64>,
}

/// Static stretches of at least `min_s`, split where the attitude changes.
pub fn find_poses(samples: &[ImuSample], rate_hz: f64, min_s: f64) -> Vec<Pose> {
    let win = ((rate_hz * 0.5).round() as usize).max(4);
    let means: Vec<(f64, Vector3<f64>, Vector3<f64>, f64)> = samples
        .chunks(win)
        .filter(|c| c.len() == win)
        .map(|c| {
            let n = c.len() as f64;
            let f = c.iter().map(|s| s.accel_mps2).sum::<Vector3<f64>>() / n;
            let w = c.iter().map(|s| s.gyro_rps).sum::<Vector3<f64>>() / n;
            let spread = c
                .iter()
                .map(|s| (s.accel_mps2 - f).norm_squared())
                .sum::<f64>()
                / n;
            (c[0].t_s, f, w, spread.sqrt())
        })
        .collect();
    // The quietest windows set the noise level; a window is still when its spread is
    // within 3x of that and its mean agrees with the previous one.
    let mut spreads: Vec<f64> = means.iter().map(|m| m.3).collect();
    spreads.sort_by(f64::total_cmp);
    let quiet = spreads
        .get(spreads.len() / 10)
        .copied()
        .unwrap_or(0.0)
        .max(1e-4);
    let mut poses = Vec::new();
    let mut run: Vec<&(f64, Vector3<f64>, Vector3<f64>, f64)> = Vec::new();
    let flush = |run: &mut Vec<&(f64, Vector3<f64>, Vector3<f64>, f64)>, poses: &mut Vec<Pose>| {
        // Drop a window at each end (the hand settling).
        if run.len() >= 3 && (run.len() - 2) as f64 * win as f64 / rate_hz >= min_s {
            let inner = &run[1..run.len() - 1];
            let n = inner.len() as f64;
            poses.push(Pose {
                from_s: inner[0].0,
                to_s: inner[inner.len() - 1].0 + win as f64 / rate_hz,
                accel_mps2: inner.iter().map(|m| m.1).sum::<Vector3<f64>>() / n,
                gyro_rps: inner.iter().map(|m| m.2).sum::<Vector3<f64>>() / n,
            });
        }
        run.clear();
    };
    for m in &means {
        let still = m.3 < 3.0 * quiet + 0.02;
        let same = run
            .last()
            .is_none_or(|p| (p.1 - m.1).norm() < 0.05 + 3.0 * quiet / (win as f64).sqrt());
        if still && same {
            run.push(m);
        } else {
            flush(&mut run, &mut poses);
            if still {
                run.push(m);
            }
        }
    }
    flush(&mut run, &mut poses);
    poses
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PoseFit {
    pub poses: usize,
    pub accel_bias_mps2: [f64; 3],
    /// Scale-factor errors (measured = (1 + s) true + b).
    pub accel_scale: [f64; 3],
    /// RMS of |compensated| - g over the poses, m/s^2.
    pub accel_residual_mps2: f64,
    /// rad/s per m/s^2, rows = gyro axes.
    pub gyro_g_sensitivity: [[f64; 3]; 3],
    /// The gyro bias during the calibration (it changes at every turn-on).
    pub gyro_bias_rps: [f64; 3],
    pub gyro_residual_rps: f64,
}

/// Fits accelerometer bias and scale, and the gyro's g-sensitivity, from poses.
pub fn fit_poses(poses: &[Pose], gravity: f64) -> Result<PoseFit, String> {
    if poses.len() < 6 {
        return Err(format!(
            "found {} static poses; the fit needs at least 6 (hold the IMU still for 5 s \
             with each face up and down in turn)",
            poses.len()
        ));
    }
    // The poses must point gravity along every axis both ways, or the fit is blind.
    for axis in 0..3 {
        let (lo, hi) = poses
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                (a.min(p.accel_mps2[axis]), b.max(p.accel_mps2[axis]))
            });
        if hi < 0.5 * gravity || lo > -0.5 * gravity {
            return Err(format!(
                "the poses never put gravity along {} and -{} (each face up and down is needed)",
                ["x", "y", "z"][axis],
                ["x", "y", "z"][axis]
            ));
        }
    }
    // Gauss-Newton on |(f - b) / (1 + s)| = g.
    let mut p = SVector::<f64, 6>::zeros();
    for _ in 0..30 {
        let mut jtj = SMatrix::<f64, 6, 6>::zeros();
        let mut jtr = SVector::<f64, 6>::zeros();
        for q in poses {
            let u = Vector3::from_fn(|i, _| (q.accel_mps2[i] - p[i]) / (1.0 + p[3 + i]));
            let n = u.norm();
            let r = n - gravity;
            let mut j = SVector::<f64, 6>::zeros();
            for i in 0..3 {
                j[i] = -(u[i] / n) / (1.0 + p[3 + i]);
                j[3 + i] = -(u[i] / n) * u[i] / (1.0 + p[3 + i]);
            }
            jtj += j * j.transpose();
            jtr += j * r;
        }
        let Some(step) = jtj.lu().solve(&(-jtr)) else {
            return Err("the poses do not determine the accelerometer (too few distinct)".into());
        };
        p += step;
        if step.norm() < 1e-12 {
            break;
        }
    }
    let comp = |f: &Vector3<f64>| Vector3::from_fn(|i, _| (f[i] - p[i]) / (1.0 + p[3 + i]));
    let res_a = (poses
        .iter()
        .map(|q| (comp(&q.accel_mps2).norm() - gravity).powi(2))
        .sum::<f64>()
        / poses.len() as f64)
        .sqrt();
    // Gyro: w = b + G f, per axis, least squares.
    let a = DMatrix::from_fn(poses.len(), 4, |k, c| {
        if c == 0 {
            1.0
        } else {
            comp(&poses[k].accel_mps2)[c - 1]
        }
    });
    let mut g = [[0.0; 3]; 3];
    let mut b = [0.0; 3];
    let mut ss = 0.0;
    for i in 0..3 {
        let y = DVector::from_fn(poses.len(), |k, _| poses[k].gyro_rps[i]);
        let x = (a.transpose() * &a)
            .lu()
            .solve(&(a.transpose() * &y))
            .ok_or("the poses do not determine the gyro g-sensitivity")?;
        b[i] = x[0];
        for j in 0..3 {
            g[i][j] = x[1 + j];
        }
        ss += (&a * &x - &y).norm_squared();
    }
    Ok(PoseFit {
        poses: poses.len(),
        accel_bias_mps2: [p[0], p[1], p[2]],
        accel_scale: [p[3], p[4], p[5]],
        accel_residual_mps2: res_a,
        gyro_g_sensitivity: g,
        gyro_bias_rps: b,
        gyro_residual_rps: (ss / (3 * poses.len()) as f64).sqrt(),
    })
}

/// One row of a rate-table or temperature sweep.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweepRow {
    pub axis: usize,
    pub reference_dps: f64,
    pub measured_dps: f64,
    pub temp_c: f64,
}

/// Reads `axis,reference_dps,measured_dps,temp_c` (axis x/y/z or 0/1/2; a header line
/// allowed); errors name the line.
/// The columns of a sweep file, in order.
pub const SWEEP_COLUMNS: [&str; 4] = ["axis", "reference_dps", "measured_dps", "temp_c"];

pub fn parse_sweep(text: &str) -> Result<Vec<SweepRow>, String> {
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        if rows.is_empty()
            && f.first()
                .is_some_and(|a| !matches!(*a, "x" | "y" | "z" | "0" | "1" | "2"))
        {
            // The header: it must name the columns this reader takes, in order.
            if f != SWEEP_COLUMNS {
                return Err(format!(
                    "line {}: the header is {}, not {}",
                    i + 1,
                    crate::files::quote(line),
                    SWEEP_COLUMNS.join(",")
                ));
            }
            continue;
        }
        let axis = match f.first().copied() {
            Some("x" | "0") => 0,
            Some("y" | "1") => 1,
            Some("z" | "2") => 2,
            other => return Err(format!("line {}: axis {other:?} is not x, y or z", i + 1)),
        };
        let num = |k: usize, what: &str| -> Result<f64, String> {
            f.get(k)
                .and_then(|v| v.parse::<f64>().ok())
                .filter(|v| v.is_finite())
                .ok_or_else(|| format!("line {}: {what} is not a number", i + 1))
        };
        rows.push(SweepRow {
            axis,
            reference_dps: num(1, "reference_dps")?,
            measured_dps: num(2, "measured_dps")?,
            temp_c: num(3, "temp_c")?,
        });
    }
    Ok(rows)
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SweepFit {
    /// measured = bias + reference (k0 + k1 dT + k2 dT^2 + k3 dT^3), dT = T - temp_ref.
    pub temp_ref_c: f64,
    pub axes: Vec<AxisSweep>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AxisSweep {
    pub axis: String,
    pub rows: usize,
    pub bias_dps: f64,
    /// 1 + the constant scale-factor error.
    pub k0: f64,
    /// Per degC, degC^2, degC^3.
    pub k: [f64; 3],
    pub residual_dps: f64,
}

/// Per-axis cubic scale factor in temperature, with a bias.
pub fn fit_sweep(rows: &[SweepRow], temp_ref_c: f64) -> Result<SweepFit, String> {
    let mut axes = Vec::new();
    for axis in 0..3 {
        let r: Vec<&SweepRow> = rows.iter().filter(|r| r.axis == axis).collect();
        if r.is_empty() {
            continue;
        }
        let temps: Vec<f64> = r.iter().map(|x| x.temp_c).collect();
        let span = temps.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
            - temps.iter().cloned().fold(f64::INFINITY, f64::min);
        if r.len() < 8 || span < 5.0 {
            return Err(format!(
                "axis {}: {} rows over {span:.1} degC; a cubic fit needs at least 8 rows at \
                 4 or more temperatures over 5 degC or more, each at two or more rates",
                ["x", "y", "z"][axis],
                r.len()
            ));
        }
        let a = DMatrix::from_fn(r.len(), 5, |k, c| {
            let dt = r[k].temp_c - temp_ref_c;
            match c {
                0 => 1.0,
                _ => r[k].reference_dps * dt.powi(c as i32 - 1),
            }
        });
        let y = DVector::from_fn(r.len(), |k, _| r[k].measured_dps);
        let x = (a.transpose() * &a)
            .lu()
            .solve(&(a.transpose() * &y))
            .ok_or_else(|| {
                format!(
                    "axis {}: the sweep does not determine a cubic",
                    ["x", "y", "z"][axis]
                )
            })?;
        let res = ((&a * &x - &y).norm_squared() / r.len() as f64).sqrt();
        axes.push(AxisSweep {
            axis: ["x", "y", "z"][axis].into(),
            rows: r.len(),
            bias_dps: x[0],
            k0: x[1],
            k: [x[2], x[3], x[4]],
            residual_dps: res,
        });
    }
    if axes.is_empty() {
        return Err("no rows".into());
    }
    Ok(SweepFit { temp_ref_c, axes })
}

fn arr(v: &[f64]) -> String {
    let s: Vec<String> = v.iter().map(|x| format!("{x:.6e}")).collect();
    format!("[{}]", s.join(", "))
}

fn rows3(m: &[[f64; 3]; 3]) -> String {
    format!("[{}, {}, {}]", arr(&m[0]), arr(&m[1]), arr(&m[2]))
}

/// The pose fit as a config snippet.
pub fn pose_toml(f: &PoseFit) -> String {
    format!(
        "# From {} static poses: |f| matches 1 g to {:.4} m/s^2 RMS after compensation;\n\
         # the gyro fits w = b + G f to {:.5} deg/s RMS.\n\
         [nav.compensation.accel]\n\
         bias_mps2 = {}\n\
         scale = {}\n\n\
         [nav.compensation.gyro]\n\
         g_sensitivity = {}     # rad/s per m/s^2\n\
         # the gyro bias while calibrating was {} rad/s: it changes at every turn-on and\n\
         # the filter estimates it standing still, so it is not set here.\n",
        f.poses,
        f.accel_residual_mps2,
        f.gyro_residual_rps.to_degrees(),
        arr(&f.accel_bias_mps2),
        arr(&f.accel_scale),
        rows3(&f.gyro_g_sensitivity),
        arr(&f.gyro_bias_rps)
    )
}

/// The sweep fit as a config snippet: the temperature polynomial normalised by the
/// constant scale (which goes on the misalignment matrix's diagonal), so that the
/// compensation divides by exactly the fitted scale factor.
pub fn sweep_toml(f: &SweepFit) -> String {
    let mut temp = [[0.0; 3]; 3];
    let mut mis = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let mut bias = [0.0; 3];
    let mut notes = String::new();
    for a in &f.axes {
        let i = match a.axis.as_str() {
            "x" => 0,
            "y" => 1,
            _ => 2,
        };
        temp[i] = a.k.map(|k| k / a.k0);
        mis[i][i] = 1.0 / a.k0;
        bias[i] = a.bias_dps.to_radians();
        notes.push_str(&format!(
            "# axis {}: {} rows, scale {:.6} at {} degC, residual {:.4} deg/s, bias {:.4} deg/s\n",
            a.axis, a.rows, a.k0, f.temp_ref_c, a.residual_dps, a.bias_dps
        ));
    }
    format!(
        "{notes}[nav.compensation.gyro]\n\
         bias_rps = [{:.8}, {:.8}, {:.8}]\n\
         temp_ref_c = {}\n\
         scale_temp = {}     # per degC, degC^2, degC^3\n\
         misalignment = {}   # the diagonal takes out the constant scale\n",
        bias[0],
        bias[1],
        bias[2],
        f.temp_ref_c,
        rows3(&temp),
        rows3(&mis)
    )
}

/// Gyro misalignment matrix to nalgebra (for tests).
pub fn matrix(m: &[[f64; 3]; 3]) -> Matrix3<f64> {
    Matrix3::from_fn(|r, c| m[r][c])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_poses_give_exact_fits() {
        let g = 9.80665;
        let b = Vector3::new(0.05, -0.1, 0.02);
        let s = Vector3::new(0.002, -0.003, 0.001);
        let gs = Matrix3::new(1e-4, 2e-4, 3e-4, -1e-4, 5e-5, 0.0, 2e-5, -3e-4, 1e-4);
        let bg = Vector3::new(0.01, 0.02, -0.01);
        let dirs = [
            Vector3::x(),
            -Vector3::x(),
            Vector3::y(),
            -Vector3::y(),
            Vector3::z(),
            -Vector3::z(),
            Vector3::new(1.0, 1.0, 1.0).normalize(),
            Vector3::new(-1.0, 2.0, 0.5).normalize(),
        ];
        let poses: Vec<Pose> = dirs
            .iter()
            .map(|d| {
                let f = d * g;
                Pose {
                    from_s: 0.0,
                    to_s: 1.0,
                    accel_mps2: f.component_mul(&s.add_scalar(1.0)) + b,
                    gyro_rps: bg + gs * f,
                }
            })
            .collect();
        let fit = fit_poses(&poses, g).unwrap();
        for i in 0..3 {
            assert!((fit.accel_bias_mps2[i] - b[i]).abs() < 1e-9, "{fit:?}");
            assert!((fit.accel_scale[i] - s[i]).abs() < 1e-9, "{fit:?}");
            for j in 0..3 {
                assert!(
                    (fit.gyro_g_sensitivity[i][j] - gs[(i, j)]).abs() < 1e-9,
                    "{fit:?}"
                );
            }
        }
    }
}
