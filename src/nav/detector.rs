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
    /// The step before this sample was a gap.
    pub gap: bool,
    /// Set by the detector: apply a zero-velocity update at this sample.
    pub zupt: bool,
    /// The detector has decided this sample's flag.
    pub decided: bool,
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
    g: f64,
    /// The last W samples (specific force, rate), decided or not.
    ring: VecDeque<(Vector3<f64>, Vector3<f64>)>,
}

impl ShoeDetector {
    pub fn new(cfg: &ShoeConfig, rate_hz: f64, gravity_mps2: f64) -> Self {
        let mut w = (cfg.window_s * rate_hz).round().max(3.0) as usize;
        if w % 2 == 0 {
            w += 1;
        }
        Self {
            w,
            half: w / 2,
            inv_gtol2: 1.0 / (cfg.gyro_tol_rps * cfg.gyro_tol_rps),
            inv_atol2: 1.0 / (cfg.accel_tol_mps2 * cfg.accel_tol_mps2),
            threshold: cfg.threshold,
            g: gravity_mps2,
            ring: VecDeque::with_capacity(w + 1),
        }
    }

    pub fn lag(&self) -> usize {
        self.half
    }

    /// The normalised statistic over ring entries `lo..hi`.
    pub fn statistic(&self, lo: usize, hi: usize) -> f64 {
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

    /// Decides pending sample `c` of `d`, whose ring index is `ri`.
    fn decide(&self, d: &mut VecDeque<Prepared>, c: usize, ri: usize) {
        let lo = ri.saturating_sub(self.half);
        let hi = (ri + self.half + 1).min(self.ring.len());
        let t = self.statistic(lo, hi);
        let e = &mut d[c];
        e.zupt = t < self.threshold;
        e.decided = true;
    }

    pub(crate) fn on_push(&mut self, d: &mut VecDeque<Prepared>) {
        let Some(last) = d.back() else { return };
        if self.ring.len() == self.w {
            self.ring.pop_front();
        }
        self.ring.push_back((last.accel_mps2, last.gyro_rps));
        let (n, r) = (d.len(), self.ring.len());
        if n > self.half && r > self.half {
            self.decide(d, n - 1 - self.half, r - 1 - self.half);
        }
    }

    /// End of stream: decide the remaining samples with the window they have.
    pub(crate) fn flush(&mut self, d: &mut VecDeque<Prepared>) {
        let (n, r) = (d.len(), self.ring.len());
        for c in 0..n {
            if !d[c].decided && r + c >= n {
                self.decide(d, c, r + c - n);
            }
            d[c].decided = true;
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
