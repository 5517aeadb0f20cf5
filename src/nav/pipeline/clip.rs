//! Flat tops: readings the sensor clipped. Every reading is tested for them (the
//! `clipped` flag), and a gyro axis's clipped top is rebuilt from the samples on
//! either side of it before the strapdown integrates it.
//!
//! A foot swinging fast (running) turns faster than many gyros measure: the reading
//! stays at the range's end for a few samples while the real rate goes on up and comes
//! back. Integrated as read, the swing loses that rotation (up to 10 deg a stride), the
//! attitude is wrong for the rest of the swing and gravity leaks into the distance.
//! The real rate's top is smooth, so a parabola through the readings just before and
//! just after the flat top gives it back far better than the flat reading does.

use std::collections::VecDeque;

use nalgebra::{Matrix3, Vector3};

use crate::nav::detector::Prepared;

/// A reading that repeats the previous one within `CLIP_REL_200HZ` (at 200 Hz; it
/// scales with the square of the sample period, as the change near a smooth peak
/// does) on an axis above these is flat; three flat readings in a row are clipped
/// (flat-topped). Near a smooth peak of a foot's motion a reading changes by about
/// 1 % a sample at 200 Hz; a clipped or saturated one does not change.
const CLIP_GYRO_RPS: f64 = 3.0;
const CLIP_ACCEL_MPS2: f64 = 30.0;
const CLIP_REL_200HZ: f64 = 1e-3;
/// A reading within this fraction of a gyro axis's range end is at it: a sensor that
/// compensates its output (scale, misalignment) moves a saturated axis with the other
/// axes' rates, by 1-3 % of it on the GX3s, so a clipped top is not exactly flat.
const CEILING_BAND: f64 = 0.03;
/// Readings on each side of a flat top that the parabola goes through.
const FIT_SAMPLES: usize = 2;
/// A flat top longer than this is not rebuilt (a parabola across it would be a
/// guess), s. The samples wait in the delay line for the top to end, no longer.
const MAX_TOP_S: f64 = 0.15;
/// A flat top whose parabola goes this far past it (a fraction of it) shows the
/// range's end: a natural peak's parabola through its own flanks stays within a few
/// per cent of it.
const CLIP_EVIDENCE: f64 = 0.03;
/// Readings kept for the parabola: those before a top that began two readings ago.
const HIST: usize = FIT_SAMPLES + 2;
/// A rebuilt reading is at most this many times the flat top's.
const MAX_GAIN: f64 = 2.0;

/// One gyro axis's flat top: from its first sample until `FIT_SAMPLES` after it.
#[derive(Debug, Clone, Copy)]
struct Top {
    /// +1 or -1: the end of the range it is at.
    sign: f64,
    /// |reading| at the top.
    level: f64,
    first_seq: u64,
    len: usize,
    /// (time, reading) before the top and after it.
    before: [(f64, f64); FIT_SAMPLES],
    n_before: usize,
    after: [(f64, f64); FIT_SAMPLES],
    n_after: usize,
}

/// One end of a gyro axis's range.
#[derive(Debug, Clone, Copy, Default)]
struct End {
    /// The largest reading seen, |rad/s|.
    max: f64,
    /// Where a flat top showed the range ends, |rad/s|; 0 while none has.
    clips: f64,
}

impl End {
    /// Below this a reading is at neither the largest reading nor the known end.
    fn watch(&self) -> f64 {
        let lower = if self.clips > 0.0 {
            self.clips.min(self.max)
        } else {
            self.max
        };
        (1.0 - CEILING_BAND) * lower
    }
}

#[derive(Debug, Clone)]
pub(super) struct FlatTops {
    /// `CLIP_REL_200HZ` at this rate.
    rel: f64,
    max_top: usize,
    /// The previous raw reading (gyro, accelerometer), for the flat-top test; zero
    /// before the first, which no reading is flat against.
    last_raw: (Vector3<f64>, Vector3<f64>),
    /// Consecutive readings equal to the one before (within `rel`), any axis.
    flat_run: u32,
    /// The same per gyro axis.
    axis_flat: [u32; 3],
    /// Per gyro axis and sign (+, -): where its range may end.
    ends: [[End; 2]; 3],
    tops: [Option<Top>; 3],
    /// The last compensated readings (time, gyro): a ring, `hist_len` of them ending
    /// before `hist_next`.
    hist: [(f64, Vector3<f64>); HIST],
    hist_next: usize,
    hist_len: usize,
}

impl FlatTops {
    pub fn new(rate_hz: f64) -> Self {
        Self {
            rel: CLIP_REL_200HZ * (200.0 * (1.0 / rate_hz)).powi(2),
            max_top: (MAX_TOP_S * rate_hz).round().max(1.0) as usize,
            last_raw: (Vector3::zeros(), Vector3::zeros()),
            flat_run: 0,
            axis_flat: [0; 3],
            ends: [[End::default(); 2]; 3],
            tops: [None; 3],
            hist: [(0.0, Vector3::zeros()); HIST],
            hist_next: 0,
            hist_len: 0,
        }
    }

    /// Tests the raw reading of sample `p` (`p` is its compensated form, about to join
    /// the delay line `d`), sets its `clipped` flag and returns it, and rebuilds in `d`
    /// every gyro top that this sample completes.
    pub fn on_sample(
        &mut self,
        gyro_raw: &Vector3<f64>,
        accel_raw: &Vector3<f64>,
        p: &mut Prepared,
        d: &mut VecDeque<Prepared>,
    ) -> bool {
        let rel = self.rel;
        let flat = |x: f64, x0: f64, big: f64| x.abs() > big && (x - x0).abs() <= rel * x.abs();
        let (w0, f0) = self.last_raw;
        let mut any_flat = false;
        for i in 0..3 {
            let g = flat(gyro_raw[i], w0[i], CLIP_GYRO_RPS);
            any_flat |= g;
            self.axis_flat[i] = if g { self.axis_flat[i] + 1 } else { 0 };
        }
        any_flat = any_flat || (0..3).any(|i| flat(accel_raw[i], f0[i], CLIP_ACCEL_MPS2));
        self.last_raw = (*gyro_raw, *accel_raw);
        // The top of a smooth peak has two nearly equal samples; a flat top has more.
        self.flat_run = if any_flat { self.flat_run + 1 } else { 0 };
        let clipped = self.flat_run >= 2;
        p.clipped = clipped;
        if p.gap {
            // The motion across a gap is unknown: no top spans one.
            self.tops = [None; 3];
            self.hist_len = 0;
        }
        let (t, w, seq) = (p.t_s, p.gyro_rps, p.seq);
        for i in 0..3 {
            // Most readings are nowhere near an end, with no top open: nothing to do.
            let watch = self.ends[i][usize::from(gyro_raw[i] < 0.0)].watch();
            if self.tops[i].is_some() || gyro_raw[i].abs() >= watch {
                self.track(i, gyro_raw[i], t, w[i], seq, d);
            }
        }
        self.hist[self.hist_next] = (t, w);
        self.hist_next = (self.hist_next + 1) % HIST;
        self.hist_len = (self.hist_len + 1).min(HIST);
        clipped
    }

    fn track(&mut self, i: usize, raw: f64, t: f64, x: f64, seq: u64, d: &mut VecDeque<Prepared>) {
        let (sign, side) = if raw < 0.0 { (-1.0, 1) } else { (1.0, 0) };
        let level = raw.abs();
        let end = &mut self.ends[i][side];
        if end.clips > 0.0 && level > (1.0 + CEILING_BAND) * end.clips {
            // Past what looked like the range's end: it was not.
            end.clips = 0.0;
        }
        end.max = end.max.max(level);
        // Nothing reads past the range's end, so a clipped top is at the largest
        // reading seen (within the band its compensation moves it by). A natural
        // plateau can be as flat, but below the foot's fastest turns.
        let at_max = level >= (1.0 - CEILING_BAND) * end.max;
        // The third flat reading in a row: a flat top, which began two readings ago.
        // Once one has shown the range's end, a reading there is at it, flat or not
        // (the compensation moves it).
        let start = if self.axis_flat[i] == 2 && at_max {
            Some(2)
        } else if end.clips > 0.0 && level >= (1.0 - CEILING_BAND) * end.clips {
            Some(0)
        } else {
            None
        };
        let near = |reference: f64| {
            level >= (1.0 - CEILING_BAND) * reference && level <= (1.0 + CEILING_BAND) * reference
        };
        match self.tops[i].as_mut() {
            None => {
                if let Some(back) = start {
                    self.tops[i] = Some(self.open(i, sign, seq, back, level));
                }
            }
            Some(top) if top.n_after == 0 && top.sign == sign && near(top.level) => {
                top.len += 1;
                if top.len > self.max_top {
                    self.tops[i] = None;
                }
            }
            Some(top) => {
                if top.n_after > 0 && start.is_some() {
                    // A new top before the last one's samples after it all came.
                    let done = *top;
                    self.finish_top(i, &done, d);
                    self.tops[i] = Some(self.open(i, sign, seq, 0, level));
                    return;
                }
                top.after[top.n_after] = (t, x);
                top.n_after += 1;
                if top.n_after == FIT_SAMPLES {
                    let done = *top;
                    self.finish_top(i, &done, d);
                    self.tops[i] = None;
                }
            }
        }
    }

    /// Rebuilds `top` if it is at the range's end: where an earlier top showed it is,
    /// or when the parabola goes well past it (a clipped top's flanks are steep; a
    /// natural peak's parabola stays with it).
    fn finish_top(&mut self, i: usize, top: &Top, d: &mut VecDeque<Prepared>) {
        let end = &mut self.ends[i][usize::from(top.sign < 0.0)];
        let known = end.clips > 0.0;
        let min_gain = if known {
            f64::NEG_INFINITY
        } else {
            CLIP_EVIDENCE
        };
        if rebuild(i, top, min_gain, d).is_some_and(|gain| gain > CLIP_EVIDENCE) && !known {
            end.clips = top.level;
        }
    }

    /// A top starting `back` readings before `seq`, at `level`, with the readings
    /// before it from the history.
    fn open(&self, i: usize, sign: f64, seq: u64, back: usize, level: f64) -> Top {
        // The `FIT_SAMPLES` readings before the `back` newest ones, oldest first.
        let n = self.hist_len.saturating_sub(back).min(FIT_SAMPLES);
        let newest = self.hist_next + 2 * HIST - 1 - back;
        let mut top = Top {
            sign,
            level,
            first_seq: seq.saturating_sub(back as u64),
            len: 1 + back,
            before: [(0.0, 0.0); FIT_SAMPLES],
            n_before: 0,
            after: [(0.0, 0.0); FIT_SAMPLES],
            n_after: 0,
        };
        for k in 0..n {
            let (t, w) = self.hist[(newest + 1 + k - n) % HIST];
            top.before[k] = (t, w[i]);
        }
        top.n_before = n;
        top
    }

    /// The most samples a top keeps in the delay line beyond its usual lag.
    pub fn max_hold(&self) -> usize {
        self.max_top + FIT_SAMPLES
    }

    /// The first sample that must stay in the delay line: a top not yet rebuilt.
    pub fn holds(&self) -> Option<u64> {
        self.tops.iter().flatten().map(|t| t.first_seq).min()
    }

    /// End of stream: rebuilds the tops that have any samples after them.
    pub fn flush(&mut self, d: &mut VecDeque<Prepared>) {
        for i in 0..3 {
            if let Some(top) = self.tops[i].take() {
                self.finish_top(i, &top, d);
            }
        }
    }
}

/// Puts the parabola through the readings around `top` (least squares) in place of the
/// top's readings on gyro axis `i`, where it is further out than they are.
fn rebuild(i: usize, top: &Top, min_gain: f64, d: &mut VecDeque<Prepared>) -> Option<f64> {
    if top.n_before == 0 || top.n_after == 0 || top.n_before + top.n_after < 3 {
        return None;
    }
    let start = usize::try_from(top.first_seq.checked_sub(d.front()?.seq)?).ok()?;
    let t0 = d.get(start)?.t_s;
    // Time in units of the span the points cover, for a well-conditioned fit.
    let span = top.after[top.n_after - 1].0 - top.before[0].0;
    if span <= 0.0 {
        return None;
    }
    let pts = top.before[..top.n_before]
        .iter()
        .chain(&top.after[..top.n_after]);
    let (mut a, mut b) = (Matrix3::zeros(), Vector3::zeros());
    for (t, x) in pts {
        let u = (t - t0) / span;
        let r = Vector3::new(1.0, u, u * u);
        a += r * r.transpose();
        b += r * *x;
    }
    let c = a.lu().solve(&b)?;
    let fit_at = |t: f64| {
        let u = (t - t0) / span;
        top.sign * (c[0] + c[1] * u + c[2] * u * u)
    };
    let tops = || d.range(start..).take(top.len);
    let peak = tops().map(|p| p.gyro_rps[i].abs()).fold(0.0, f64::max);
    let fit_peak = tops()
        .map(|p| fit_at(p.t_s))
        .fold(0.0, f64::max)
        .min(MAX_GAIN * peak);
    if !(peak > 0.0 && fit_peak.is_finite()) {
        return None;
    }
    let gain = fit_peak / peak - 1.0;
    if gain > min_gain {
        for p in d.range_mut(start..).take(top.len) {
            let fit = fit_at(p.t_s).min(MAX_GAIN * peak);
            if fit > top.sign * p.gyro_rps[i] {
                p.gyro_rps[i] = top.sign * fit;
            }
        }
    }
    Some(gain)
}

#[cfg(test)]
mod tests {
    use super::*;

    const RATE: f64 = 200.0;

    /// Feeds gyro y readings `w` at 200 Hz through the flat-top stage as the pipeline
    /// does (popping what it no longer holds); returns what leaves it, and how many
    /// readings were flagged clipped.
    fn run(w: &[f64]) -> (Vec<f64>, usize) {
        let mut ft = FlatTops::new(RATE);
        let mut d = VecDeque::new();
        let mut out = Vec::new();
        let mut clipped = 0;
        let f = Vector3::new(0.0, 0.0, 9.81);
        for (k, &y) in w.iter().enumerate() {
            let g = Vector3::new(0.0, y, 0.0);
            let mut p = Prepared {
                seq: k as u64,
                t_s: k as f64 / RATE,
                dt_s: 1.0 / RATE,
                gyro_rps: g,
                accel_mps2: f,
                mag_ut: None,
                gap: false,
                clipped: false,
                zupt: false,
                decided: true,
                slow: false,
                still: false,
                still_decided: true,
            };
            clipped += usize::from(ft.on_sample(&g, &f, &mut p, &mut d));
            d.push_back(p);
            // The stance detectors keep 0.125 s in the line.
            while d.len() > 25
                && d.front()
                    .is_some_and(|p| ft.holds().is_none_or(|h| p.seq < h))
            {
                out.extend(d.pop_front().map(|p| p.gyro_rps.y));
            }
        }
        ft.flush(&mut d);
        out.extend(d.iter().map(|p| p.gyro_rps.y));
        (out, clipped)
    }

    /// Swings: every 0.6 s a smooth peak of `peak` rad/s (a Gaussian, sigma 25 ms),
    /// and a second, flat-topped one (`plateau`, 40 ms flat, 20 ms flanks) 0.3 s later.
    fn swings(peak: f64, plateau: f64) -> Vec<f64> {
        (0..(4.0 * RATE) as usize)
            .map(|k| {
                let t = k as f64 / RATE;
                let u = (t % 0.6) - 0.2;
                let bump = peak * (-0.5 * (u / 0.025).powi(2)).exp();
                let v = ((t % 0.6) - 0.5).abs();
                let flat = plateau * ((0.04 - v) / 0.02 + 1.0).clamp(0.0, 1.0);
                -(bump + flat)
            })
            .collect()
    }

    /// Clipped at `range`, moved by up to 1.5 % from swing to swing (as the other axes
    /// move a compensated output's end) and drifting by up to 0.2 % within one.
    fn clip(w: &[f64], range: f64) -> Vec<f64> {
        let wander = |k: usize| {
            let swing = (k as f64 / (0.6 * RATE)).floor();
            1.0 + 0.015 * (swing * 2.0).sin() + 0.002 * (k as f64 * 0.1).sin()
        };
        let cut = |(k, x): (usize, &f64)| x.clamp(-range * wander(k), range * wander(k));
        w.iter().enumerate().map(cut).collect()
    }

    /// The rotation of each swing's top (readings beyond `above`), rad.
    fn top_angles(w: &[f64], above: f64) -> Vec<f64> {
        let mut out = Vec::new();
        let mut acc = 0.0;
        for x in w {
            if x.abs() > above {
                acc += x.abs() / RATE;
            } else if acc > 0.0 {
                out.push(std::mem::take(&mut acc));
            }
        }
        out
    }

    #[test]
    fn a_clipped_top_gets_most_of_its_rotation_back() {
        let truth = swings(12.0, 0.0);
        let read = clip(&truth, 9.2);
        let (rebuilt, clipped) = run(&read);
        assert_eq!(rebuilt.len(), truth.len());
        assert!(clipped > 7, "{clipped} readings flagged");
        let (t, r, b) = (
            top_angles(&truth, 8.0),
            top_angles(&read, 8.0),
            top_angles(&rebuilt, 8.0),
        );
        assert_eq!(t.len(), 7);
        for k in 0..t.len() {
            let (lost, left) = (t[k] - r[k], t[k] - b[k]);
            assert!(lost > 0.02, "swing {k}: clipping lost only {lost} rad");
            // The first top too: its own flanks show that it was clipped. (About three
            // quarters come back: a parabola is blunter than this peak.)
            assert!(
                left < 0.3 * lost && left > -0.1 * lost,
                "swing {k}: {left} of {lost} rad left"
            );
        }
    }

    #[test]
    fn a_natural_plateau_and_a_sensor_that_never_clips_are_left_as_read() {
        // Plateaus as flat as a clipped top, but at half the fastest turn.
        let read = swings(12.0, 6.0);
        let (out, clipped) = run(&read);
        assert!(clipped > 7, "{clipped} readings flagged");
        assert_eq!(out, read);
        // A flat top at the largest reading whose flanks do not show a cut.
        let smooth: Vec<f64> = (0..800)
            .map(|k| -8.0 * (1.0 - ((k % 120) as f64 - 60.0).powi(2) / 3600.0).max(0.0))
            .map(|x| (x * 20.0).round() / 20.0)
            .collect();
        let (out, clipped) = run(&smooth);
        assert!(clipped > 0, "the quantised top is flat");
        assert_eq!(out, smooth);
    }

    #[test]
    fn a_top_past_the_longest_is_left_and_the_line_moves_on() {
        // A reading stuck at the end for 0.5 s: no parabola across that.
        let mut read = vec![0.0; 50];
        read.extend([-3.0, -6.0, -9.0]);
        read.extend(std::iter::repeat_n(-9.2, 100));
        read.extend([-6.0, -3.0, 0.0, 0.0, 0.0]);
        assert_eq!(run(&read).0, read);
    }
}
