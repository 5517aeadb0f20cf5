//! Stance (zero-velocity) detectors. Both work on the pipeline's delay line: a sample's
//! stance flag may depend on a few samples after it, so the pipeline processes each
//! sample `lag()` samples late. Nothing ever looks further ahead than that, which keeps
//! the whole pipeline causal.

use std::collections::VecDeque;

use nalgebra::Vector3;

use super::config::{SegmentConfig, ShoeConfig};

/// A validated, compensated sample waiting in the delay line.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Prepared {
    pub seq: u64,
    pub t_s: f64,
    /// Time since the previous accepted sample, s.
    pub dt_s: f64,
    pub gyro_rps: Vector3<f64>,
    pub accel_mps2: Vector3<f64>,
    /// Magnetometer reading, uT, where the IMU has one.
    pub mag_ut: Option<Vector3<f64>>,
    /// The step before this sample was a gap.
    pub gap: bool,
    /// Set by the detector: apply a zero-velocity update at this sample.
    pub zupt: bool,
    /// The stance was rescued from a valley that never met the plain threshold: the
    /// navigation confirms it against its own velocity before using it.
    pub weak: bool,
    /// The detector has decided this sample's flag.
    pub decided: bool,
    /// Set by the [`StillDetector`]: no motion at all around this sample.
    pub still: bool,
    pub still_decided: bool,
}

/// Standing-still test over a centred window (look-ahead included, so the onset of a
/// heel-off is seen before it reaches the sample): the mean rate is small, and the rate
/// and specific force barely vary beyond the sensor's own noise. Bias-tolerant: the mean
/// rate limit is well above any foot IMU's turn-on bias.
#[derive(Debug, Clone)]
pub struct StillDetector {
    w: usize,
    half: usize,
    ring: VecDeque<(Vector3<f64>, Vector3<f64>)>,
    sum_w: Vector3<f64>,
    sum_w2: f64,
    sum_f: Vector3<f64>,
    sum_f2: f64,
    pushes: usize,
    max_mean_w2: f64,
    max_var_w: f64,
    max_var_f: f64,
    last_verdict: bool,
}

impl StillDetector {
    /// `window_s`: centred window; `gyro_rps`: allowed mean rate and rate spread beyond
    /// noise; `noise_w`, `noise_f`: per-sample 1-sigma noise (per axis) of the sensor.
    pub fn new(window_s: f64, rate_hz: f64, gyro_rps: f64, noise_w: f64, noise_f: f64) -> Self {
        let mut w = (window_s * rate_hz).round().max(5.0) as usize;
        if w.is_multiple_of(2) {
            w += 1;
        }
        // Variance of |x - mean|^2 summed over three axes: 3 sigma^2 for pure noise.
        Self {
            w,
            half: w / 2,
            ring: VecDeque::with_capacity(w + 1),
            sum_w: Vector3::zeros(),
            sum_w2: 0.0,
            sum_f: Vector3::zeros(),
            sum_f2: 0.0,
            pushes: 0,
            max_mean_w2: gyro_rps * gyro_rps,
            max_var_w: 3.0 * (2.0 * noise_w).powi(2) + (0.5 * gyro_rps).powi(2),
            max_var_f: 3.0 * (2.0 * noise_f).powi(2) + 0.2f64.powi(2),
            last_verdict: false,
        }
    }

    pub fn lag(&self) -> usize {
        self.half
    }

    fn resum(&mut self) {
        self.sum_w = Vector3::zeros();
        self.sum_f = Vector3::zeros();
        self.sum_w2 = 0.0;
        self.sum_f2 = 0.0;
        for (f, w) in &self.ring {
            self.sum_w += w;
            self.sum_f += f;
            self.sum_w2 += w.norm_squared();
            self.sum_f2 += f.norm_squared();
        }
    }

    fn still_now(&self) -> bool {
        let n = self.ring.len().max(1) as f64;
        let mw = self.sum_w / n;
        let mf = self.sum_f / n;
        let var_w = self.sum_w2 / n - mw.norm_squared();
        let var_f = self.sum_f2 / n - mf.norm_squared();
        mw.norm_squared() < self.max_mean_w2 && var_w < self.max_var_w && var_f < self.max_var_f
    }

    pub(crate) fn on_push(&mut self, d: &mut VecDeque<Prepared>) {
        let Some(last) = d.back() else { return };
        let (f, w) = (last.accel_mps2, last.gyro_rps);
        if self.ring.len() == self.w
            && let Some((f0, w0)) = self.ring.pop_front()
        {
            self.sum_w -= w0;
            self.sum_f -= f0;
            self.sum_w2 -= w0.norm_squared();
            self.sum_f2 -= f0.norm_squared();
        }
        self.ring.push_back((f, w));
        self.sum_w += w;
        self.sum_f += f;
        self.sum_w2 += w.norm_squared();
        self.sum_f2 += f.norm_squared();
        self.pushes += 1;
        // Running sums drift by rounding: recompute them now and then.
        if self.pushes.is_multiple_of(4096) {
            self.resum();
        }
        let n = d.len();
        if n > self.half {
            let full = self.ring.len() == self.w;
            let e = &mut d[n - 1 - self.half];
            // Until the window is full (start of stream) nothing is called still.
            e.still = full && self.still_now();
            e.still_decided = true;
            self.last_verdict = e.still;
        }
    }

    pub(crate) fn flush(&mut self, d: &mut VecDeque<Prepared>) {
        // The end of the stream: no look-ahead left; the last verdict stands.
        for p in d.iter_mut() {
            if !p.still_decided {
                p.still = self.last_verdict;
                p.still_decided = true;
            }
        }
    }
}

/// SHOE (Skog et al., "Zero-velocity detection: an algorithm evaluation", 2010): the
/// generalised likelihood ratio of "stationary" over a centred window of W samples,
///   T = 1/W sum( |w|^2 / sw^2 + |f - g u|^2 / sa^2 ),  u = mean(f)/|mean(f)|,
/// with the scales expressed as tolerances so that T < 1 reads "moving less than the
/// tolerance". Running sums make it O(W) per sample with tiny W.
#[derive(Debug, Clone)]
pub struct ShoeDetector {
    w: usize,
    half: usize,
    inv_gtol2: f64,
    inv_atol2: f64,
    threshold: f64,
    valley: f64,
    rescue: f64,
    rescue_factor: f64,
    max_pending: usize,
    g: f64,
    /// The last W samples (specific force, rate), decided or not.
    ring: VecDeque<(Vector3<f64>, Vector3<f64>)>,
    /// Samples of the current valley not yet decided: (seq, statistic).
    pending: Vec<(u64, f64)>,
    /// Some sample of the current valley was under the threshold.
    satisfied: bool,
}

impl ShoeDetector {
    pub fn new(cfg: &ShoeConfig, rate_hz: f64, gravity_mps2: f64) -> Self {
        let mut w = (cfg.window_s * rate_hz).round().max(3.0) as usize;
        if w.is_multiple_of(2) {
            w += 1;
        }
        Self {
            w,
            half: w / 2,
            inv_gtol2: 1.0 / (cfg.gyro_tol_rps * cfg.gyro_tol_rps),
            inv_atol2: 1.0 / (cfg.accel_tol_mps2 * cfg.accel_tol_mps2),
            threshold: cfg.threshold,
            valley: cfg.valley_threshold,
            rescue: cfg.rescue_threshold,
            rescue_factor: cfg.rescue_factor,
            max_pending: (cfg.max_valley_s * rate_hz).ceil().max(1.0) as usize,
            g: gravity_mps2,
            ring: VecDeque::with_capacity(w + 1),
            pending: Vec::new(),
            satisfied: false,
        }
    }

    /// Look-ahead of the statistic window, samples. A rescued valley adds its own
    /// duration (bounded by `max_valley_s`) to the delay.
    pub fn lag(&self) -> usize {
        self.half
    }

    /// The normalised statistic over ring entries `lo..hi`.
    fn statistic(&self, lo: usize, hi: usize) -> f64 {
        let mut sf = Vector3::zeros();
        let mut sf2 = 0.0;
        let mut sw2 = 0.0;
        for (f, w) in self.ring.range(lo..hi) {
            sf += f;
            sf2 += f.norm_squared();
            sw2 += w.norm_squared();
        }
        let n = hi.saturating_sub(lo);
        if n == 0 {
            return f64::INFINITY;
        }
        let nf = n as f64;
        // sum |f_k - g u|^2 = sum|f|^2 - 2 g |sum f| + n g^2
        let acc = (sf2 - 2.0 * self.g * sf.norm() + nf * self.g * self.g).max(0.0);
        (sw2 * self.inv_gtol2 + acc * self.inv_atol2) / nf
    }

    fn mark(d: &mut VecDeque<Prepared>, seq: u64, zupt: bool, weak: bool) {
        let Some(front) = d.front() else { return };
        if let Some(i) = seq.checked_sub(front.seq)
            && let Some(e) = d.get_mut(i as usize)
        {
            e.zupt = zupt;
            e.weak = weak && zupt;
            e.decided = true;
        }
    }

    /// Decides the pending samples of a valley that never went under the threshold:
    /// when its least statistic is under the rescue threshold the valley is a stance
    /// too stiff for the fixed threshold (fast walking, a sensor on the shoe upper),
    /// and the samples close to its minimum get zero-velocity updates.
    fn close_valley(&mut self, d: &mut VecDeque<Prepared>) {
        let tmin = self
            .pending
            .iter()
            .map(|p| p.1)
            .fold(f64::INFINITY, f64::min);
        let thr = if tmin < self.rescue {
            (tmin * self.rescue_factor).min(self.valley)
        } else {
            f64::NEG_INFINITY
        };
        for (seq, t) in std::mem::take(&mut self.pending) {
            Self::mark(d, seq, t <= thr, true);
        }
    }

    fn classify(&mut self, d: &mut VecDeque<Prepared>, seq: u64, t: f64) {
        if t >= self.valley {
            if !self.pending.is_empty() {
                self.close_valley(d);
            }
            self.satisfied = false;
            Self::mark(d, seq, false, false);
            return;
        }
        if t < self.threshold && !self.satisfied {
            self.satisfied = true;
            // The valley is an ordinary stance: its earlier samples follow the plain
            // threshold.
            for (sq, tt) in std::mem::take(&mut self.pending) {
                Self::mark(d, sq, tt < self.threshold, false);
            }
        }
        if self.satisfied {
            Self::mark(d, seq, t < self.threshold, false);
        } else {
            self.pending.push((seq, t));
            if self.pending.len() >= self.max_pending {
                self.close_valley(d);
            }
        }
    }

    pub(crate) fn on_push(&mut self, d: &mut VecDeque<Prepared>) {
        let Some(last) = d.back() else { return };
        if self.ring.len() == self.w {
            self.ring.pop_front();
        }
        self.ring.push_back((last.accel_mps2, last.gyro_rps));
        let (n, r) = (d.len(), self.ring.len());
        if n > self.half && r > self.half {
            let ri = r - 1 - self.half;
            let lo = ri.saturating_sub(self.half);
            let t = self.statistic(lo, r);
            let seq = d[n - 1 - self.half].seq;
            self.classify(d, seq, t);
        }
    }

    /// End of stream: decide the remaining samples with the window they have.
    pub(crate) fn flush(&mut self, d: &mut VecDeque<Prepared>) {
        let (n, r) = (d.len(), self.ring.len());
        for c in 0..n {
            if !d[c].decided && r + c >= n && !self.pending.iter().any(|p| p.0 == d[c].seq) {
                let ri = r + c - n;
                let lo = ri.saturating_sub(self.half);
                let hi = (ri + self.half + 1).min(r);
                let t = self.statistic(lo, hi);
                let seq = d[c].seq;
                self.classify(d, seq, t);
            }
        }
        if !self.pending.is_empty() {
            self.close_valley(d);
        }
        for p in d.iter_mut() {
            p.decided = true;
        }
    }
}

/// The seed paper's detector: in each segment of `segment_s`, the sample of least
/// |omega| marks the footfall instant if it is under the threshold; with
/// `accel_confirm` the specific force around it must also be close to gravity, which
/// rejects the mid-air minima of |omega| that the paper reports as false footfalls.
#[derive(Debug, Clone)]
pub struct SegmentDetector {
    cfg: SegmentConfig,
    g: f64,
    lag: usize,
    seg_start_t: Option<f64>,
    min_w: f64,
    min_seq: u64,
}

impl SegmentDetector {
    pub fn new(cfg: &SegmentConfig, rate_hz: f64, gravity_mps2: f64) -> Self {
        Self {
            cfg: cfg.clone(),
            g: gravity_mps2,
            lag: (cfg.segment_s * rate_hz * 1.5).ceil() as usize + 3,
            seg_start_t: None,
            min_w: f64::INFINITY,
            min_seq: 0,
        }
    }

    pub fn lag(&self) -> usize {
        self.lag
    }

    fn close_segment(&mut self, d: &mut VecDeque<Prepared>) {
        if self.min_w >= self.cfg.gyro_threshold_rps {
            return;
        }
        let Some(front) = d.front() else { return };
        let Some(idx) = self.min_seq.checked_sub(front.seq) else {
            return;
        };
        let idx = idx as usize;
        if idx >= d.len() {
            return;
        }
        if self.cfg.accel_confirm {
            let lo = idx.saturating_sub(2);
            let hi = (idx + 3).min(d.len());
            let mut dev = 0.0;
            for p in d.range(lo..hi) {
                dev += (p.accel_mps2.norm() - self.g).abs();
            }
            dev /= (hi - lo) as f64;
            if dev > self.cfg.accel_tol_mps2 {
                return;
            }
        }
        d[idx].zupt = true;
    }

    pub(crate) fn on_push(&mut self, d: &mut VecDeque<Prepared>) {
        let Some(last) = d.back().copied() else {
            return;
        };
        let start = *self.seg_start_t.get_or_insert(last.t_s);
        if last.t_s - start >= self.cfg.segment_s {
            self.close_segment(d);
            self.seg_start_t = Some(last.t_s);
            self.min_w = f64::INFINITY;
        }
        let w = last.gyro_rps.norm();
        if w < self.min_w {
            self.min_w = w;
            self.min_seq = last.seq;
        }
        // Everything older than the segment start is final.
        let seg_start = self.seg_start_t.unwrap_or(last.t_s);
        for p in d.iter_mut() {
            if p.t_s >= seg_start {
                break;
            }
            p.decided = true;
        }
    }

    pub(crate) fn flush(&mut self, d: &mut VecDeque<Prepared>) {
        self.close_segment(d);
        self.min_w = f64::INFINITY;
        for p in d.iter_mut() {
            p.decided = true;
        }
    }
}

#[derive(Debug, Clone)]
pub(crate) enum Detector {
    Shoe(ShoeDetector),
    Segment(SegmentDetector),
}

impl Detector {
    pub fn lag(&self) -> usize {
        match self {
            Detector::Shoe(d) => d.lag(),
            Detector::Segment(d) => d.lag(),
        }
    }
    pub fn on_push(&mut self, d: &mut VecDeque<Prepared>) {
        match self {
            Detector::Shoe(x) => x.on_push(d),
            Detector::Segment(x) => x.on_push(d),
        }
    }
    pub fn flush(&mut self, d: &mut VecDeque<Prepared>) {
        match self {
            Detector::Shoe(x) => x.flush(d),
            Detector::Segment(x) => x.flush(d),
        }
    }
    /// Each flagged sample is a whole stance (the segment method marks single instants).
    pub fn marks_instants(&self) -> bool {
        matches!(self, Detector::Segment(_))
    }
}
