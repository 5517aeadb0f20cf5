//! Second-order forward-mode differentiation: a value with its first and second time
//! derivatives. The foot trajectory is written once as a function of time in `Jet`s,
//! so its angular rate and acceleration are exact, not finite differences.

use std::ops::{Add, Mul, Neg, Sub};

#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Jet {
    pub v: f64,
    pub d: f64,
    pub dd: f64,
}

impl Jet {
    pub const fn constant(v: f64) -> Self {
        Self { v, d: 0.0, dd: 0.0 }
    }

    /// The affine function of time `v0 + rate * (t - t0)` at t = t0.
    pub const fn linear(v: f64, rate: f64) -> Self {
        Self {
            v,
            d: rate,
            dd: 0.0,
        }
    }

    pub fn sin(self) -> Self {
        let (s, c) = self.v.sin_cos();
        Self {
            v: s,
            d: c * self.d,
            dd: -s * self.d * self.d + c * self.dd,
        }
    }

    pub fn cos(self) -> Self {
        let (s, c) = self.v.sin_cos();
        Self {
            v: c,
            d: -s * self.d,
            dd: -c * self.d * self.d - s * self.dd,
        }
    }

    pub fn square(self) -> Self {
        self * self
    }
}

impl Add for Jet {
    type Output = Jet;
    fn add(self, o: Jet) -> Jet {
        Jet {
            v: self.v + o.v,
            d: self.d + o.d,
            dd: self.dd + o.dd,
        }
    }
}

impl Sub for Jet {
    type Output = Jet;
    fn sub(self, o: Jet) -> Jet {
        Jet {
            v: self.v - o.v,
            d: self.d - o.d,
            dd: self.dd - o.dd,
        }
    }
}

impl Neg for Jet {
    type Output = Jet;
    fn neg(self) -> Jet {
        Jet {
            v: -self.v,
            d: -self.d,
            dd: -self.dd,
        }
    }
}

impl Mul for Jet {
    type Output = Jet;
    fn mul(self, o: Jet) -> Jet {
        Jet {
            v: self.v * o.v,
            d: self.d * o.v + self.v * o.d,
            dd: self.dd * o.v + 2.0 * self.d * o.d + self.v * o.dd,
        }
    }
}

impl Add<f64> for Jet {
    type Output = Jet;
    fn add(self, o: f64) -> Jet {
        Jet {
            v: self.v + o,
            ..self
        }
    }
}

impl Sub<f64> for Jet {
    type Output = Jet;
    fn sub(self, o: f64) -> Jet {
        Jet {
            v: self.v - o,
            ..self
        }
    }
}

impl Mul<f64> for Jet {
    type Output = Jet;
    fn mul(self, k: f64) -> Jet {
        Jet {
            v: self.v * k,
            d: self.d * k,
            dd: self.dd * k,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivatives_match_finite_differences() {
        // f(t) = sin(2t)^2 * (1 + 3t) at t = 0.7.
        let f = |t: Jet| (t * 2.0).sin().square() * (t * 3.0 + 1.0);
        let t0 = 0.7;
        let j = f(Jet::linear(t0, 1.0));
        let g = |t: f64| f(Jet::constant(t)).v;
        let h = 1e-4;
        let d = (g(t0 + h) - g(t0 - h)) / (2.0 * h);
        let dd = (g(t0 + h) - 2.0 * g(t0) + g(t0 - h)) / (h * h);
        assert!((j.v - g(t0)).abs() < 1e-15);
        assert!((j.d - d).abs() < 1e-6, "{} {d}", j.d);
        assert!((j.dd - dd).abs() < 1e-4, "{} {dd}", j.dd);
    }
}
