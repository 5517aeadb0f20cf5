//! Strapdown mechanisation after Savage ("Strapdown Inertial Navigation Integration
//! Algorithm Design", 1998), for point-sampled rate and specific-force data.
//!
//! Between two samples the rate and specific force are taken as linear in time. Then
//! the attitude rotation vector over the interval is, to second order,
//!   phi = (w0 + w1)/2 dt + (w0 x w1) dt^2 / 12          (the coning term)
//! and the body-frame velocity increment including rotation and sculling is
//!   dv_b = (f0 + f1)/2 dt + int_0^dt alpha(t) x f(t) dt
//! which for linear w and f integrates in closed form (see [`velocity_increment`]).
//! The navigation frame is local and non-rotating (earth rate is below every foot IMU's
//! bias stability over a walk, and is absorbed in the standstill bias estimate).

use nalgebra::{UnitQuaternion, Vector3};

/// Attitude rotation vector over one interval (coning-corrected).
#[inline]
pub fn rotation_vector(w0: &Vector3<f64>, w1: &Vector3<f64>, dt: f64) -> Vector3<f64> {
    (w0 + w1) * (0.5 * dt) + w0.cross(w1) * (dt * dt / 12.0)
}

/// Body-frame velocity increment over one interval, rotation and sculling included,
/// expressed in the body frame at the start of the interval.
#[inline]
pub fn velocity_increment(
    w0: &Vector3<f64>,
    w1: &Vector3<f64>,
    f0: &Vector3<f64>,
    f1: &Vector3<f64>,
    dt: f64,
) -> Vector3<f64> {
    let dw = w1 - w0;
    let df = f1 - f0;
    let lin = (f0 + f1) * (0.5 * dt);
    let rot = w0.cross(f0) * 0.5 + w0.cross(&df) / 3.0 + dw.cross(f0) / 6.0 + dw.cross(&df) / 8.0;
    lin + rot * (dt * dt)
}

/// Quaternion of a rotation vector, exact (not the small-angle form).
#[inline]
pub fn quat_from_rotation_vector(phi: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::from_scaled_axis(*phi)
}

/// Navigation state propagated by the mechanisation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Strapdown {
    pub q_nb: UnitQuaternion<f64>,
    pub v_n: Vector3<f64>,
    pub p_n: Vector3<f64>,
    /// Gravity in the navigation frame (pointing down: [0, 0, -g]).
    pub g_n: Vector3<f64>,
}

impl Strapdown {
    pub fn new(q_nb: UnitQuaternion<f64>, gravity_mps2: f64) -> Self {
        Self {
            q_nb,
            v_n: Vector3::zeros(),
            p_n: Vector3::zeros(),
            g_n: Vector3::new(0.0, 0.0, -gravity_mps2),
        }
    }

    /// One interval from sample 0 to sample 1 (bias-corrected rate and specific force).
    /// Returns the specific force of sample 1 in the navigation frame (the filter's
    /// transition matrix needs it).
    #[inline]
    pub fn step(
        &mut self,
        w0: &Vector3<f64>,
        w1: &Vector3<f64>,
        f0: &Vector3<f64>,
        f1: &Vector3<f64>,
        dt: f64,
    ) -> Vector3<f64> {
        let dv_b = velocity_increment(w0, w1, f0, f1, dt);
        let dv_n = self.q_nb * dv_b + self.g_n * dt;
        let v_old = self.v_n;
        self.v_n += dv_n;
        self.p_n += (v_old + self.v_n) * (0.5 * dt);
        let phi = rotation_vector(w0, w1, dt);
        self.q_nb *= quat_from_rotation_vector(&phi);
        // Keep the quaternion on the unit sphere against rounding drift.
        self.q_nb.renormalize_fast();
        self.q_nb * f1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const G: f64 = 9.80665;

    #[test]
    fn constant_rotation_is_exact() {
        let w = Vector3::new(0.3, -1.2, 2.0);
        let dt = 0.0025;
        let mut s = Strapdown::new(UnitQuaternion::identity(), G);
        let n = 4000;
        for _ in 0..n {
            s.step(&w, &w, &Vector3::zeros(), &Vector3::zeros(), dt);
        }
        let truth = UnitQuaternion::from_scaled_axis(w * (n as f64 * dt));
        assert!(
            s.q_nb.angle_to(&truth) < 1e-9,
            "{}",
            s.q_nb.angle_to(&truth)
        );
    }

    #[test]
    fn pure_translation_constant_accel() {
        // Level, accelerating 1 m/s^2 along x: the sensor reads [1, 0, g].
        let f = Vector3::new(1.0, 0.0, G);
        let mut s = Strapdown::new(UnitQuaternion::identity(), G);
        let dt = 0.01;
        for _ in 0..1000 {
            s.step(&Vector3::zeros(), &Vector3::zeros(), &f, &f, dt);
        }
        // t = 10 s: v = 10, p = 50
        assert!((s.v_n - Vector3::new(10.0, 0.0, 0.0)).norm() < 1e-9);
        assert!((s.p_n - Vector3::new(50.0, 0.0, 0.0)).norm() < 1e-8);
    }

    /// Classical coning: w(t) = [0, -a W sin(W t), a W cos(W t)] ... exact attitude is
    /// known in closed form; the coning term must make the error much smaller.
    #[test]
    fn coning_motion() {
        let a: f64 = 0.05; // half-cone angle, rad
        let om: f64 = 2.0 * std::f64::consts::PI * 5.0; // coning frequency
        // Body rate for q(t) = qz(W t) * qx(a) * qz(-W t) (attitude of a coning body).
        let truth = |t: f64| {
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), om * t)
                * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), a)
                * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -om * t)
        };
        // Body rate by finite difference of the exact attitude, fine resolution.
        let rate = |t: f64| {
            let h = 1e-6;
            let dq = truth(t - h).inverse() * truth(t + h);
            dq.scaled_axis() / (2.0 * h)
        };
        let dt = 0.002;
        let n = 5000; // 10 s
        let run = |coning: bool| {
            let mut q = truth(0.0);
            let mut w0 = rate(0.0);
            for k in 1..=n {
                let w1 = rate(k as f64 * dt);
                let mut phi = (w0 + w1) * (0.5 * dt);
                if coning {
                    phi += w0.cross(&w1) * (dt * dt / 12.0);
                }
                q *= quat_from_rotation_vector(&phi);
                w0 = w1;
            }
            q.angle_to(&truth(n as f64 * dt))
        };
        let with = run(true);
        let without = run(false);
        eprintln!("coning: with {with} without {without}");
        assert!(with < 5e-4, "coning-corrected error {with}");
        assert!(with < 0.6 * without, "with {with} without {without}");
    }

    #[test]
    fn rotating_sensor_at_rest_stays_put() {
        // A sensor spinning about the vertical at rest reads gravity along its z.
        let w = Vector3::new(0.0, 0.0, 3.0);
        let f = Vector3::new(0.0, 0.0, G);
        let mut s = Strapdown::new(UnitQuaternion::identity(), G);
        for _ in 0..4000 {
            s.step(&w, &w, &f, &f, 0.0025);
        }
        assert!(s.p_n.norm() < 1e-9 && s.v_n.norm() < 1e-10);
    }

    #[test]
    fn tumbling_at_rest_with_sculling_terms() {
        // Rotation about x at 2 rad/s with the sensor at rest: f_b = C_bn [0,0,g].
        let w = Vector3::new(2.0, 0.0, 0.0);
        let dt = 0.0025;
        let fb =
            |t: f64| UnitQuaternion::from_scaled_axis(w * t).inverse() * Vector3::new(0.0, 0.0, G);
        let mut s = Strapdown::new(UnitQuaternion::identity(), G);
        let n = 2000;
        for k in 0..n {
            let t0 = k as f64 * dt;
            s.step(&w, &w, &fb(t0), &fb(t0 + dt), dt);
        }
        // 5 s of tumbling: velocity drift from the second-order scheme stays tiny.
        assert!(s.v_n.norm() < 5e-4, "{}", s.v_n.norm());
        assert!(s.p_n.norm() < 1e-3, "{}", s.p_n.norm());
    }
}
