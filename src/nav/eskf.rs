//! The 15-state error-state Kalman filter: position, velocity, attitude, gyro bias,
//! accelerometer bias (3 each, blocks 0..5 in that order).
//!
//! The covariance is stored as a 5x5 grid of 3x3 blocks, so the propagation can skip
//! the zero blocks of the transition matrix: F = I + N with only four non-zero blocks
//!   N[p][v] = dt I,  N[v][th] = -[f_n x] dt,  N[v][ba] = -C dt,  N[th][bg] = -C dt
//! (its heading row zero while a standstill holds the heading).
//! `F P F^T` then costs about twenty 3x3 products instead of two dense 15x15 ones.
//! [`Cov15::propagate_dense`] is the plain reference it is tested against.

// Block-matrix code reads best with explicit block indices.
#![allow(clippy::needless_range_loop)]

use nalgebra::{Matrix3, SMatrix, Vector3};

pub const P: usize = 0;
pub const V: usize = 1;
pub const TH: usize = 2;
pub const BG: usize = 3;
pub const BA: usize = 4;

/// Symmetric 15x15 covariance as 3x3 blocks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cov15 {
    pub b: [[Matrix3<f64>; 5]; 5],
}

/// The non-zero blocks of N = F - I.
#[derive(Debug, Clone, Copy)]
pub struct Transition {
    pub dt: f64,
    /// -[f_n x] dt
    pub v_th: Matrix3<f64>,
    /// -C_nb dt (used for both the velocity/accel-bias and attitude/gyro-bias blocks;
    /// the latter without its heading row while the heading is held)
    pub neg_c_dt: Matrix3<f64>,
}

impl Transition {
    pub fn new(c_nb: &Matrix3<f64>, f_n: &Vector3<f64>, dt: f64) -> Self {
        Self {
            dt,
            v_th: -f_n.cross_matrix() * dt,
            neg_c_dt: -c_nb * dt,
        }
    }

    /// The attitude/gyro-bias block; `yaw_held`: a standstill's heading hold sets the
    /// solution's heading each sample, so its error stays what it was.
    #[inline]
    fn th_bg(&self, yaw_held: bool) -> Matrix3<f64> {
        let mut m = self.neg_c_dt;
        if yaw_held {
            m.row_mut(2).fill(0.0);
        }
        m
    }

    pub fn dense(&self, yaw_held: bool) -> SMatrix<f64, 15, 15> {
        let mut f = SMatrix::<f64, 15, 15>::identity();
        f.fixed_view_mut::<3, 3>(3 * P, 3 * V)
            .copy_from(&(Matrix3::identity() * self.dt));
        f.fixed_view_mut::<3, 3>(3 * V, 3 * TH)
            .copy_from(&self.v_th);
        f.fixed_view_mut::<3, 3>(3 * V, 3 * BA)
            .copy_from(&self.neg_c_dt);
        f.fixed_view_mut::<3, 3>(3 * TH, 3 * BG)
            .copy_from(&self.th_bg(yaw_held));
        f
    }
}

impl Cov15 {
    pub fn zeros() -> Self {
        Self {
            b: [[Matrix3::zeros(); 5]; 5],
        }
    }

    pub fn from_diagonal_blocks(d: [f64; 5]) -> Self {
        let mut c = Self::zeros();
        for (i, v) in d.iter().enumerate() {
            c.b[i][i] = Matrix3::identity() * *v;
        }
        c
    }

    pub fn to_dense(&self) -> SMatrix<f64, 15, 15> {
        let mut m = SMatrix::<f64, 15, 15>::zeros();
        for i in 0..5 {
            for j in 0..5 {
                m.fixed_view_mut::<3, 3>(3 * i, 3 * j)
                    .copy_from(&self.b[i][j]);
            }
        }
        m
    }

    pub fn from_dense(m: &SMatrix<f64, 15, 15>) -> Self {
        let mut c = Self::zeros();
        for i in 0..5 {
            for j in 0..5 {
                c.b[i][j] = m.fixed_view::<3, 3>(3 * i, 3 * j).into_owned();
            }
        }
        c
    }

    /// P <- F P F^T + Q, with Q block-diagonal (isotropic per block, variances per step).
    pub fn propagate(&mut self, t: &Transition, q: &[f64; 5]) {
        self.propagate_as::<false>(t, q);
    }

    /// The same step with the heading held: its error neither grows from the gyro
    /// bias nor takes in the gyro's noise.
    pub fn propagate_yaw_held(&mut self, t: &Transition, q: &[f64; 5]) {
        self.propagate_as::<true>(t, q);
    }

    #[inline(always)]
    fn propagate_as<const YAW_HELD: bool>(&mut self, t: &Transition, q: &[f64; 5]) {
        // In place (no copy of the 1.8 KB covariance): the same sums, in the same
        // order, as G = F P then P' = G F^T, so the result is bit for bit the same.
        let b = &mut self.b;
        let dt = t.dt;
        let th_bg = t.th_bg(YAW_HELD);
        // G = F P: only rows p, v, th change. Row p reads the old row v, row v the old
        // row th, row th the (unchanged) row bg: updated in that order.
        // Only the upper triangle (j >= i) of G is read below (the lower one is
        // mirrored at the end), so the blocks left of the diagonal are skipped; the
        // rows still read the old blocks they read before.
        for j in 0..5 {
            b[P][j] += b[V][j] * dt;
            if j >= V {
                b[V][j] = b[V][j] + skew_mul(&t.v_th, &b[TH][j]) + t.neg_c_dt * b[BA][j];
            }
            if j >= TH {
                b[TH][j] += th_bg * b[BG][j];
            }
        }
        // P' = G F^T: only columns p, v, th change; the upper triangle, in the order
        // p (reads the old column v), v (the old column th), th; then mirrored.
        let v_th_t = t.v_th.transpose();
        let nc_t = t.neg_c_dt.transpose();
        let th_bg_t = th_bg.transpose();
        for i in 0..5 {
            if i == P {
                b[i][P] += b[i][V] * dt;
            }
            if i <= V {
                b[i][V] = b[i][V] + mul_skew(&b[i][TH], &v_th_t) + b[i][BA] * nc_t;
            }
            if i <= TH {
                b[i][TH] += b[i][BG] * th_bg_t;
            }
        }
        for i in 0..5 {
            for j in 0..i {
                b[i][j] = b[j][i].transpose();
            }
        }
        for (i, qi) in q.iter().enumerate() {
            b[i][i][(0, 0)] += qi;
            b[i][i][(1, 1)] += qi;
            if !(YAW_HELD && i == TH) {
                b[i][i][(2, 2)] += qi;
            }
        }
    }

    /// Plain dense reference of [`Cov15::propagate`] (and, `yaw_held`, of
    /// [`Cov15::propagate_yaw_held`]).
    pub fn propagate_dense(&mut self, t: &Transition, q: &[f64; 5], yaw_held: bool) {
        let f = t.dense(yaw_held);
        let mut p = f * self.to_dense() * f.transpose();
        for (i, qi) in q.iter().enumerate() {
            for k in 0..3 {
                if !(yaw_held && i == TH && k == 2) {
                    p[(3 * i + k, 3 * i + k)] += qi;
                }
            }
        }
        *self = Self::from_dense(&p);
    }

    /// Measurement of one whole block, `y = x[h] + noise`, noise covariance `r` (3x3).
    /// Returns the error-state correction, or None when the innovation covariance is
    /// not invertible (the update is skipped).
    pub fn update_block(
        &mut self,
        h: usize,
        y: &Vector3<f64>,
        r: &Matrix3<f64>,
    ) -> Option<[Vector3<f64>; 5]> {
        let s = self.b[h][h] + r;
        let s_inv = s.try_inverse()?;
        // M_i = P[i][h]; K_i = M_i S^-1; P_ij -= K_i M_j^T.
        let m: [Matrix3<f64>; 5] = std::array::from_fn(|i| self.b[i][h]);
        let k: [Matrix3<f64>; 5] = std::array::from_fn(|i| m[i] * s_inv);
        let dx: [Vector3<f64>; 5] = std::array::from_fn(|i| k[i] * y);
        self.subtract_gain(&k, &m);
        Some(dx)
    }

    /// A component held to a value the caller sets (a pseudo-measurement of it alone,
    /// with a gain of one for it and zero for every other state: a consider update):
    /// it keeps no correlation with the rest, and its variance becomes `var`.
    pub fn hold_component(&mut self, h: usize, c: usize, var: f64) {
        for j in 0..5 {
            self.b[h][j].row_mut(c).fill(0.0);
            self.b[j][h].column_mut(c).fill(0.0);
        }
        self.b[h][h][(c, c)] = var.max(0.0);
    }

    /// Scalar measurement of one component: `y = x[h][c] + noise`, variance `r`.
    pub fn update_scalar(
        &mut self,
        h: usize,
        c: usize,
        y: f64,
        r: f64,
    ) -> Option<[Vector3<f64>; 5]> {
        let s = self.b[h][h][(c, c)] + r;
        if !(s > 0.0 && s.is_finite()) {
            return None;
        }
        let m: [Vector3<f64>; 5] = std::array::from_fn(|i| self.b[i][h].column(c).into_owned());
        let k: [Vector3<f64>; 5] = std::array::from_fn(|i| m[i] / s);
        let dx: [Vector3<f64>; 5] = std::array::from_fn(|i| k[i] * y);
        self.subtract_gain(&k, &m);
        Some(dx)
    }

    /// The covariance part of an update: `P_ij -= K_i M_j^T` on the upper triangle,
    /// mirrored, with the diagonal blocks kept exactly symmetric.
    fn subtract_gain<const C: usize>(
        &mut self,
        k: &[SMatrix<f64, 3, C>; 5],
        m: &[SMatrix<f64, 3, C>; 5],
    ) {
        for i in 0..5 {
            for j in i..5 {
                let d = k[i] * m[j].transpose();
                self.b[i][j] -= d;
                if i != j {
                    self.b[j][i] = self.b[i][j].transpose();
                }
            }
            let bii = self.b[i][i];
            self.b[i][i] = (bii + bii.transpose()) * 0.5;
        }
    }
}

/// `s * m` for a skew-symmetric `s` (zero diagonal): the product without the terms
/// of the zero diagonal, otherwise the same sums in the same order as the full product.
#[inline]
fn skew_mul(s: &Matrix3<f64>, m: &Matrix3<f64>) -> Matrix3<f64> {
    let (s01, s02, s10, s12, s20, s21) = (
        s[(0, 1)],
        s[(0, 2)],
        s[(1, 0)],
        s[(1, 2)],
        s[(2, 0)],
        s[(2, 1)],
    );
    Matrix3::from_fn(|r, c| match r {
        0 => s01 * m[(1, c)] + s02 * m[(2, c)],
        1 => s10 * m[(0, c)] + s12 * m[(2, c)],
        _ => s20 * m[(0, c)] + s21 * m[(1, c)],
    })
}

/// `m * s` for a skew-symmetric `s` (zero diagonal), likewise.
#[inline]
fn mul_skew(m: &Matrix3<f64>, s: &Matrix3<f64>) -> Matrix3<f64> {
    let (s01, s02, s10, s12, s20, s21) = (
        s[(0, 1)],
        s[(0, 2)],
        s[(1, 0)],
        s[(1, 2)],
        s[(2, 0)],
        s[(2, 1)],
    );
    Matrix3::from_fn(|r, c| match c {
        0 => m[(r, 1)] * s10 + m[(r, 2)] * s20,
        1 => m[(r, 0)] * s01 + m[(r, 2)] * s21,
        _ => m[(r, 0)] * s02 + m[(r, 1)] * s12,
    })
}

/// The filter: covariance plus the per-step process noise.
#[derive(Debug, Clone)]
pub struct ErrorStateFilter {
    pub cov: Cov15,
    /// Continuous noise densities (variance per second) per block.
    pub q_rate: [f64; 5],
}

impl ErrorStateFilter {
    pub fn new(cov: Cov15, q_rate: [f64; 5]) -> Self {
        Self { cov, q_rate }
    }

    #[inline]
    pub fn predict(&mut self, t: &Transition) {
        let q = self.step_noise(t.dt);
        self.cov.propagate(t, &q);
    }

    /// [`ErrorStateFilter::predict`] with the heading held.
    #[inline]
    pub fn predict_yaw_held(&mut self, t: &Transition) {
        let q = self.step_noise(t.dt);
        self.cov.propagate_yaw_held(t, &q);
    }

    /// The process noise of a step of `dt`, per block.
    #[inline]
    fn step_noise(&self, dt: f64) -> [f64; 5] {
        self.q_rate.map(|v| v * dt)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    fn random_spd(seed: u64) -> Cov15 {
        // Deterministic pseudo-random SPD matrix A A^T + I.
        let mut rng = crate::nav::testing::Lcg::new(seed);
        let mut next = || rng.uniform() - 0.5;
        let a = SMatrix::<f64, 15, 15>::from_fn(|_, _| next());
        Cov15::from_dense(&(a * a.transpose() + SMatrix::<f64, 15, 15>::identity()))
    }

    /// One step of a tilted, turning, accelerating foot, and its process noise.
    fn a_step() -> (Transition, [f64; 5]) {
        let q_nb = UnitQuaternion::from_euler_angles(0.3, -1.1, 2.0);
        let c = q_nb.to_rotation_matrix().into_inner();
        let t = Transition::new(&c, &Vector3::new(1.5, -3.0, 9.0), 0.004);
        (t, [1e-6, 2e-5, 3e-7, 1e-9, 1e-8])
    }

    #[test]
    fn structured_propagation_matches_dense() {
        let (t, q) = a_step();
        for seed in 1..5 {
            let mut a = random_spd(seed);
            let mut b = a;
            a.propagate(&t, &q);
            b.propagate_dense(&t, &q, false);
            let d = (a.to_dense() - b.to_dense()).abs().max();
            assert!(d < 1e-12, "max difference {d}");
        }
    }

    /// With the heading held, the structured step still matches the dense one, and the
    /// heading error's variance and its covariance with everything else are what they
    /// were: no growth from the gyro bias, no gyro noise.
    #[test]
    fn a_held_heading_keeps_its_covariance() {
        let (t, q) = a_step();
        let mut a = random_spd(3);
        let before = a;
        let mut b = a;
        a.propagate_yaw_held(&t, &q);
        b.propagate_dense(&t, &q, true);
        assert!((a.to_dense() - b.to_dense()).abs().max() < 1e-12);
        let yaw = 3 * TH + 2;
        let (p0, p1) = (before.to_dense(), a.to_dense());
        assert_eq!(p1[(yaw, yaw)], p0[(yaw, yaw)]);
        // Its covariance with the states that do not move in the step (the biases).
        for k in 3 * BG..15 {
            assert_eq!(p1[(yaw, k)], p0[(yaw, k)], "column {k}");
        }
        // Without the hold, it grows.
        let mut free = before;
        free.propagate(&t, &q);
        assert!(free.to_dense()[(yaw, yaw)] > p0[(yaw, yaw)]);
    }

    #[test]
    fn block_update_matches_textbook_kalman() {
        let p0 = random_spd(7);
        let r = Matrix3::from_diagonal(&Vector3::new(0.01, 0.02, 0.03));
        let y = Vector3::new(0.1, -0.2, 0.05);
        let mut p = p0;
        let dx = p.update_block(V, &y, &r).unwrap();
        // Textbook: H = [0 I 0 0 0].
        let mut h = SMatrix::<f64, 3, 15>::zeros();
        h.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&Matrix3::identity());
        let pd = p0.to_dense();
        let s = h * pd * h.transpose() + r;
        let k = pd * h.transpose() * s.try_inverse().unwrap();
        let dx_ref = k * y;
        let p_ref = (SMatrix::<f64, 15, 15>::identity() - k * h) * pd;
        for i in 0..5 {
            for c in 0..3 {
                assert!((dx[i][c] - dx_ref[3 * i + c]).abs() < 1e-12);
            }
        }
        assert!((p.to_dense() - p_ref).abs().max() < 1e-10);
    }

    /// Known answer: a scalar random constant observed repeatedly. With prior variance
    /// p0 and n measurements of variance r, the posterior variance is 1/(1/p0 + n/r) and
    /// the estimate the precision-weighted mean.
    #[test]
    fn repeated_measurements_of_a_constant() {
        let mut cov = Cov15::from_diagonal_blocks([1.0, 1.0, 1.0, 4.0, 1.0]);
        let r = 0.25;
        let meas = [1.1, 0.9, 1.05, 0.95, 1.0, 1.2, 0.8];
        let mut x = 0.0;
        for m in meas {
            let dx = cov.update_scalar(BG, 1, m - x, r).unwrap();
            x += dx[BG][1];
        }
        let n = meas.len() as f64;
        let post = 1.0 / (1.0 / 4.0 + n / r);
        assert!((cov.b[BG][BG][(1, 1)] - post).abs() < 1e-12);
        let mean_w = (meas.iter().sum::<f64>() / r) * post;
        assert!((x - mean_w).abs() < 1e-12);
    }
}
