//! Overlapping Allan deviation and the noise terms read from it (IEEE Std 952 style):
//! white noise (angle or velocity random walk) from the -1/2 slope at tau = 1 s, bias
//! instability from the flat minimum divided by 0.664, rate random walk from a +1/2
//! slope beyond the minimum, where there is one.

use serde::Serialize;

/// One point of an Allan deviation curve.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AllanPoint {
    pub tau_s: f64,
    pub adev: f64,
    /// Independent clusters behind it (its uncertainty is about 1/sqrt(2 clusters)).
    pub clusters: f64,
}

/// Overlapping Allan deviation of rate samples at octave-spaced cluster times (1, 2,
/// 4, ... samples, up to a quarter of the record). O(n) per cluster time through the
/// cumulative sum.
pub fn allan_deviation(x: &[f64], rate_hz: f64) -> Vec<AllanPoint> {
    let n = x.len();
    if n < 8 {
        return Vec::new();
    }
    // Cumulative sum of the rate times dt: the integrated angle (or velocity).
    let dt = 1.0 / rate_hz;
    let mut theta = Vec::with_capacity(n + 1);
    theta.push(0.0);
    let mut acc = 0.0;
    for v in x {
        acc += v * dt;
        theta.push(acc);
    }
    let mut out = Vec::new();
    let mut m = 1usize;
    while 2 * m < n / 2 {
        let tau = m as f64 * dt;
        let k = n + 1 - 2 * m;
        let mut s = 0.0;
        for i in 0..k {
            let d = theta[i + 2 * m] - 2.0 * theta[i + m] + theta[i];
            s += d * d;
        }
        let avar = s / (2.0 * tau * tau * k as f64);
        out.push(AllanPoint {
            tau_s: tau,
            adev: avar.sqrt(),
            clusters: n as f64 / m as f64,
        });
        m *= 2;
    }
    out
}

/// Cluster times up to this many samples use every overlapping cluster; longer ones
/// start a cluster every `m / DECIMATED_SPAN` samples (partially overlapping: the
/// same expectation, barely more spread, with bounded memory).
pub const EXACT_UP_TO: usize = 4096;
const DECIMATED_SPAN: usize = 256;

/// The overlapping Allan sums of one axis, fed a sample at a time, in memory that does
/// not grow with the record: a ring of the integrated signal for the short cluster
/// times, and a decimated ring per octave beyond. For cluster times up to
/// [`EXACT_UP_TO`] samples the curve is [`allan_deviation`]'s.
#[derive(Debug, Clone)]
pub struct AllanAccumulator {
    dt: f64,
    /// Integrated signal so far, and samples seen.
    theta: f64,
    n: usize,
    /// The last 2 * EXACT_UP_TO + 1 values of theta (theta[0] = 0 first).
    ring: Vec<f64>,
    /// Octaves 1, 2, 4, ... EXACT_UP_TO: sum of squared second differences, count.
    exact: Vec<(f64, usize)>,
    /// Longer octaves: (m, stride, ring of theta every stride, sum, count).
    long: Vec<LongOctave>,
}

#[derive(Debug, Clone)]
struct LongOctave {
    m: usize,
    /// A power of two: theta is kept at the multiples of it.
    stride: usize,
    ring: Vec<f64>,
    sum: f64,
    count: usize,
}

/// Octaves beyond the exact ones, up to clusters of 2^30 samples.
const LONG_OCTAVES: u32 = 30 - EXACT_UP_TO.trailing_zeros();

impl AllanAccumulator {
    pub fn new(rate_hz: f64) -> Self {
        let octaves = EXACT_UP_TO.trailing_zeros() as usize + 1;
        let long = (1..=LONG_OCTAVES)
            .map(|k| {
                let m = EXACT_UP_TO << k;
                LongOctave {
                    m,
                    stride: m / DECIMATED_SPAN,
                    ring: vec![0.0; 2 * DECIMATED_SPAN + 1],
                    sum: 0.0,
                    count: 0,
                }
            })
            .collect();
        let mut a = Self {
            dt: 1.0 / rate_hz,
            theta: 0.0,
            n: 0,
            ring: vec![0.0; 2 * EXACT_UP_TO + 1],
            exact: vec![(0.0, 0); octaves],
            long,
        };
        a.push_theta();
        a
    }

    fn push_theta(&mut self) {
        // theta index j = self.n (after n samples); theta[0] = 0.
        let j = self.n;
        let len = self.ring.len();
        let theta = self.theta;
        self.ring[j % len] = theta;
        for (o, acc) in self.exact.iter_mut().enumerate() {
            let m = 1usize << o;
            if j < 2 * m {
                break;
            }
            let d = theta - 2.0 * self.ring[(j - m) % len] + self.ring[(j - 2 * m) % len];
            acc.0 += d * d;
            acc.1 += 1;
        }
        let smallest = EXACT_UP_TO * 2 / DECIMATED_SPAN;
        if j.is_multiple_of(smallest) {
            for oct in &mut self.long {
                if !j.is_multiple_of(oct.stride) {
                    break;
                }
                oct.push(j, theta);
            }
        }
    }

    /// One sample of the signal.
    #[inline]
    pub fn add(&mut self, x: f64) {
        self.theta += x * self.dt;
        self.n += 1;
        self.push_theta();
    }

    /// The curve: octave-spaced cluster times up to a quarter of the record.
    pub fn curve(&self) -> Vec<AllanPoint> {
        let n = self.n;
        let mut out = Vec::new();
        if n < 8 {
            return out;
        }
        let exact = self
            .exact
            .iter()
            .enumerate()
            .map(|(o, (sum, count))| (1usize << o, *sum, *count));
        let long = self.long.iter().map(|o| (o.m, o.sum, o.count));
        for (m, sum, count) in exact.chain(long) {
            if 2 * m >= n / 2 || count == 0 {
                break;
            }
            let tau = m as f64 * self.dt;
            let avar = sum / (2.0 * tau * tau * count as f64);
            out.push(AllanPoint {
                tau_s: tau,
                adev: avar.sqrt(),
                clusters: n as f64 / m as f64,
            });
        }
        out
    }
}

impl LongOctave {
    /// theta at index `j` (a multiple of the stride).
    fn push(&mut self, j: usize, theta: f64) {
        let len = self.ring.len();
        let i = j / self.stride;
        self.ring[i % len] = theta;
        if j >= 2 * self.m {
            let a = self.ring[(i - DECIMATED_SPAN) % len];
            let b = self.ring[(i - 2 * DECIMATED_SPAN) % len];
            let d = theta - 2.0 * a + b;
            self.sum += d * d;
            self.count += 1;
        }
    }
}

/// The noise terms of one axis, in the curve's units (rate units x sqrt(s) for the
/// white noise, rate units for the bias instability, rate units / sqrt(s) for the
/// rate random walk).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct NoiseTerms {
    pub white: f64,
    pub bias_instability: f64,
    pub rate_random_walk: Option<f64>,
    /// Cluster time of the minimum, s.
    pub tau_min_s: f64,
}

/// Reads the noise terms from a curve.
pub fn noise_terms(curve: &[AllanPoint]) -> Option<NoiseTerms> {
    if curve.len() < 3 {
        return None;
    }
    // Smooth over three neighbouring octaves so the minimum is not one noisy point.
    let smooth: Vec<f64> = (0..curve.len())
        .map(|i| {
            let lo = i.saturating_sub(1);
            let hi = (i + 1).min(curve.len() - 1);
            let logs: f64 = (lo..=hi).map(|j| curve[j].adev.ln()).sum();
            (logs / (hi - lo + 1) as f64).exp()
        })
        .collect();
    // Only points with enough clusters count for the minimum.
    let usable = |i: usize| curve[i].clusters >= 16.0;
    let imin = (0..curve.len())
        .filter(|&i| usable(i))
        .min_by(|&a, &b| smooth[a].total_cmp(&smooth[b]))?;
    let floor = smooth[imin];
    let tau_min = curve[imin].tau_s;
    // White noise: on the -1/2 slope, well left of the minimum, sigma * sqrt(tau) is
    // the density; its value at tau = 1 s is the random walk coefficient. Points
    // where the white noise is at least 4x the floor are on the slope.
    let mut whites: Vec<f64> = curve
        .iter()
        .take(imin + 1)
        .filter(|p| p.adev > 4.0 * floor)
        .map(|p| p.adev * p.tau_s.sqrt())
        .collect();
    if whites.is_empty() {
        whites = curve
            .iter()
            .take(2)
            .map(|p| p.adev * p.tau_s.sqrt())
            .collect();
    }
    // The largest cluster times on the slope are least affected by the bandwidth and
    // by quantisation at the shortest ones: take the median of the upper half.
    whites.sort_by(f64::total_cmp);
    let white = whites[whites.len() / 2..].iter().copied().sum::<f64>()
        / whites[whites.len() / 2..].len() as f64;
    // The flicker floor: over the flat part of the curve (within 1.5x of the minimum,
    // with enough clusters), what is left after the white noise, averaged with
    // inverse-variance weights, so that one noisy octave does not set it.
    let (mut sw, mut sv) = (0.0, 0.0);
    for (i, p) in curve.iter().enumerate() {
        if usable(i) && smooth[i] <= 2.0 * floor {
            let white_here = white * white / p.tau_s;
            let total = p.adev * p.adev;
            let f2 = (total - white_here).max(0.0);
            // Inverse variance: an Allan variance from c clusters is uncertain by about
            // total / sqrt(c), all of which lands on the floor left after the white
            // noise is taken out.
            let w = p.clusters * (f2 / total).powi(2);
            sw += w;
            sv += w * f2;
        }
    }
    let w_at_min = white / tau_min.sqrt();
    let flicker = if sw > 0.0 {
        (sv / sw).sqrt()
    } else {
        (floor * floor - w_at_min * w_at_min)
            .max(0.25 * floor * floor)
            .sqrt()
    };
    // Rate random walk: a rise with slope about +1/2 well right of the minimum.
    let rrw: Vec<f64> = curve
        .iter()
        .enumerate()
        .skip(imin + 2)
        .filter(|(i, p)| usable(*i) && p.adev > 2.0 * floor)
        .map(|(_, p)| p.adev * (3.0 / p.tau_s).sqrt())
        .collect();
    Some(NoiseTerms {
        white,
        bias_instability: flicker / 0.664,
        rate_random_walk: if rrw.is_empty() {
            None
        } else {
            Some(rrw.iter().sum::<f64>() / rrw.len() as f64)
        },
        tau_min_s: tau_min,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::Xorshift64;

    #[test]
    fn white_noise_has_slope_minus_half() {
        let mut r = Xorshift64::new(3);
        let rate = 100.0;
        let density = 0.01; // units/sqrt(s)
        let x: Vec<f64> = (0..200_000)
            .map(|_| r.gauss() * density * rate_sqrt(rate))
            .collect();
        let c = allan_deviation(&x, rate);
        for p in c.iter().filter(|p| p.clusters > 100.0) {
            let want = density / p.tau_s.sqrt();
            assert!((p.adev / want - 1.0).abs() < 0.15, "{p:?} vs {want}");
        }
    }

    fn rate_sqrt(r: f64) -> f64 {
        r.sqrt()
    }

    /// The streaming sums give the whole-record curve where every cluster is used,
    /// and agree within the estimator's spread where clusters are decimated.
    #[test]
    fn the_accumulator_gives_the_whole_record_curve() {
        let mut r = Xorshift64::new(5);
        let rate: f64 = 400.0;
        let mut bias = 0.0;
        let x: Vec<f64> = (0..3_000_000)
            .map(|_| {
                bias += r.gauss() * 1e-5;
                r.gauss() * 0.01 * rate.sqrt() + bias
            })
            .collect();
        let whole = allan_deviation(&x, rate);
        let mut acc = AllanAccumulator::new(rate);
        for v in &x {
            acc.add(*v);
        }
        let streamed = acc.curve();
        assert_eq!(whole.len(), streamed.len());
        for (a, b) in whole.iter().zip(&streamed) {
            assert_eq!(a.tau_s, b.tau_s);
            let m = (a.tau_s * rate).round() as usize;
            let rel = (a.adev / b.adev - 1.0).abs();
            if m <= EXACT_UP_TO {
                assert!(rel < 1e-9, "tau {} s: {} vs {}", a.tau_s, a.adev, b.adev);
            } else {
                // Within the curve's own uncertainty, about 1/sqrt(2 clusters).
                let spread = 1.0 / (2.0 * a.clusters).sqrt();
                assert!(
                    rel < spread,
                    "tau {} s: {} vs {} ({rel})",
                    a.tau_s,
                    a.adev,
                    b.adev
                );
            }
        }
    }
}
