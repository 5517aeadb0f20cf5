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
}
