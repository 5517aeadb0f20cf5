//! The SHOE stance detector with its gait adaptation.

use std::collections::VecDeque;

use nalgebra::Vector3;

use super::Prepared;
use crate::nav::config::ShoeConfig;

mod rescue;
use rescue::Held;

/// SHOE (Skog et al., "Zero-velocity detection: an algorithm evaluation", 2010): the
/// generalised likelihood ratio of "stationary" over a centred window of W samples,
///   T = 1/W sum( |w|^2 / sw^2 + |f - g u|^2 / sa^2 ),  u = mean(f)/|mean(f)|,
/// with the scales expressed as tolerances so that T < 1 reads "moving less than the
/// tolerance". Running sums (summed afresh every few thousand samples, and checked
/// against the windowed form in the tests) make it O(1) per sample.
///
/// Gait adaptation. A stance is a *valley* of T between two swings. A valley that
/// reaches the plain threshold is an ordinary stance. One that does not (running, fast
/// walking, stiff soles: the foot keeps rolling through a short stance) is *rescued*
/// as a stance, if it is over within `max_valley_s` (longer, it is a foot moving
/// slowly: dragged, lifted or lowered), when its least T is under `rescue_threshold`,
/// or when it is `SHALLOW_PROMINENCE` times quieter than the swing just before it
/// however shallow (the fastest runs; the valley ceiling rises with that swing, up
/// to `SHALLOW_CEILING` x `valley_threshold`), unless it is a lull of the swing,
/// which shows in its timing and in what follows it:
/// - a lull just after toe-off begins sooner than `min_swing_fraction` of the typical
///   swing (the median of the last few measured) after the previous stance;
/// - the foot slowing before heel strike makes a brief valley shortly before the real
///   stance: a rescued valley is held for `lull_merge_s`, and a deeper valley starting
///   within that time takes its place.
///
/// The stance core. Under the threshold the foot may still be moving slowly: lowered
/// onto the heel, rolled onto the toe, dragged (crawling), lifted slowly. Within an
/// ordinary stance the updates go where the foot is at rest, turning under 10 deg/s
/// (the same statistic with that gyro tolerance, the accelerometer's unchanged; and
/// within half the window of such a sample, as the window smears its edges); a
/// stance with no such sample (running: the foot rolls through it) takes them where
/// the statistic is under the threshold, if it is over within `MAX_ROLLING_STANCE_S`
/// (a foot moving slowly for longer, with no rest, is crawling or kneeling). The
/// stance is decided when it ends (or each `max_valley_s` of a long one, once it has
/// a core; `MAX_ROLLING_STANCE_S` if not), which adds its length to the look-ahead.
///
/// Nothing here depends on the navigation solution, so a missed stance cannot make the
/// next one harder to accept: after a miss the next valley is later than usual, and
/// the timing test passes; and the "swing" across a miss is not measured as one (see
/// `measure_swing`), so it does not raise the typical swing either.
#[derive(Debug, Clone)]
pub struct ShoeDetector {
    w: usize,
    half: usize,
    inv_gtol2: f64,
    inv_atol2: f64,
    /// The same for the stance core (the accelerometer's tolerance is the same).
    inv_core_gtol2: f64,
    threshold: f64,
    valley: f64,
    rescue: f64,
    rescue_factor: f64,
    max_pending: usize,
    /// `MAX_ROLLING_STANCE_S`, samples.
    max_rolling: usize,
    min_swing_fraction: f64,
    prior_swing_s: f64,
    lull_merge_s: f64,
    g: f64,
    /// The last W samples (specific force, rate), decided or not.
    ring: VecDeque<(Vector3<f64>, Vector3<f64>)>,
    /// Running sums over the ring: sum f, sum |f|^2, sum |w|^2 (recomputed now and
    /// then, so rounding does not accumulate).
    sums: (Vector3<f64>, f64, f64),
    pushes: usize,
    /// What has been added to and taken from the sums since they were last summed
    /// afresh (|f|^2 + |w|^2): their rounding error is about epsilon times this.
    churn: f64,
    /// Samples of the current valley not yet decided.
    pending: Vec<Candidate>,
    /// Samples of the current ordinary stance, decided when it ends (or every
    /// `max_valley_s` of a long one with a core, `MAX_ROLLING_STANCE_S` of one with
    /// none): its core, if it has one, takes the updates.
    stance: Vec<Candidate>,
    /// Some sample of `stance` is in a core.
    stance_core: bool,
    /// Part of the current ordinary stance has been decided already.
    stance_continued: bool,
    /// ... and that part was a slow motion (no rest for `MAX_ROLLING_STANCE_S`).
    stance_slow: bool,
    /// The current valley has gone on for `max_valley_s` over the threshold.
    valley_too_long: bool,
    /// Some sample of the current valley was under the threshold.
    satisfied: bool,
    /// A rescued valley waiting for its look-ahead.
    held: Option<Held>,
    /// First and last zero-velocity sample of the current valley, s.
    valley_zupt: Option<(f64, f64)>,
    /// End of the previous stance (its last zero-velocity sample), s.
    last_stance_end_t: Option<f64>,
    /// Recent swing durations (previous stance end to the next stance start), s.
    swings: VecDeque<f64>,
    /// Swings in a row too long to be one (see `measure_swing`), s.
    long_swings: Vec<f64>,
    /// Least statistic of the current valley so far.
    valley_min: f64,
    /// Least statistic of the last few stances.
    depths: VecDeque<f64>,
    depth_factor: f64,
    /// The plain threshold for this walker now (see `update_plain`).
    plain: f64,
    /// In a swing (the statistic above the valley ceiling), and the samples of its
    /// last `SWING_PEAK_S` that can still be its peak (time, statistic): a sliding
    /// maximum, kept through the valley after it.
    in_swing: bool,
    recent_swing: VecDeque<(f64, f64)>,
    /// The valley ceiling now: `valley_threshold`, or higher after a violent swing.
    valley_now: f64,
}

/// A sample of a valley: sequence number, statistic, time.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    seq: u64,
    stat: f64,
    /// The same window's statistic against the stance-core tolerances.
    core: f64,
    t_s: f64,
}

/// Swings measured for the median (a longer history follows a change of gait later).
const SWING_HISTORY: usize = 5;
/// A "swing" longer than this is a pause, not a stride's swing, s.
const MAX_SWING_S: f64 = 2.0;
/// A swing more than this many times the typical one spans a missed stance: a
/// stride's swing varies by a few tens of percent within a gait, and one spanning a
/// miss is two swings and a stance.
const MISSED_STANCE_SWING: f64 = 1.6;
/// A valley this many times quieter than the swing before it is a stance however
/// shallow it is: the fastest runners' feet keep rolling through a stance under a
/// swing two or three orders of magnitude more violent, and a lull in the swing is a
/// few times quieter than the swing around it, not twenty.
const SHALLOW_PROMINENCE: f64 = 20.0;
/// The swing just before the valley, s: a valley after a violent swing that has
/// since calmed (a foot shaken, a slow drag) is measured against the calm.
const SWING_PEAK_S: f64 = 0.15;
/// ... up to this many times the valley threshold: a "stance" rolling faster than
/// that is no rest.
const SHALLOW_CEILING: f64 = 3.0;
/// The stance core: the foot at rest, turning under 10 deg/s (a foot turning at
/// 10 deg/s about a contact 10 cm from the sensor moves at under 2 cm/s, the
/// zero-velocity update's own noise).
const CORE_GYRO_RPS: f64 = 10.0 * std::f64::consts::PI / 180.0;
/// A stance with no core is one the foot rolls through (running, or a rolling
/// walker's heel-to-toe) only if it is over within this, s: a walker's stance phase
/// lasts well under a second. One going on longer without the foot coming to rest is
/// a foot moving slowly (dragged, lifted, lowered: crawling, kneeling).
const MAX_ROLLING_STANCE_S: f64 = 1.0;
/// This many such swings in a row are the gait slowing down instead.
const SLOWER_GAIT_SWINGS: usize = 3;
/// The running sums are summed afresh this often, samples, and when more than this
/// many times their size has passed through them.
const RESUM_EVERY: usize = 4096;
const RESUM_CHURN: f64 = 64.0;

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
            inv_core_gtol2: 1.0 / (CORE_GYRO_RPS * CORE_GYRO_RPS),
            threshold: cfg.threshold,
            valley: cfg.valley_threshold,
            rescue: cfg.rescue_threshold,
            rescue_factor: cfg.rescue_factor,
            max_pending: (cfg.max_valley_s * rate_hz).ceil().max(1.0) as usize,
            max_rolling: (MAX_ROLLING_STANCE_S * rate_hz).ceil() as usize,
            min_swing_fraction: cfg.min_swing_fraction,
            prior_swing_s: cfg.prior_swing_s,
            lull_merge_s: cfg.lull_merge_s,
            g: gravity_mps2,
            ring: VecDeque::with_capacity(w + 1),
            sums: (Vector3::zeros(), 0.0, 0.0),
            pushes: 0,
            churn: 0.0,
            pending: Vec::new(),
            stance: Vec::new(),
            stance_core: false,
            stance_continued: false,
            stance_slow: false,
            valley_too_long: false,
            satisfied: false,
            held: None,
            valley_zupt: None,
            last_stance_end_t: None,
            swings: VecDeque::with_capacity(SWING_HISTORY + 1),
            long_swings: Vec::with_capacity(SLOWER_GAIT_SWINGS),
            valley_min: f64::INFINITY,
            depths: VecDeque::with_capacity(SWING_HISTORY + 1),
            depth_factor: cfg.depth_factor,
            plain: cfg.threshold,
            in_swing: false,
            recent_swing: VecDeque::new(),
            valley_now: cfg.valley_threshold,
        }
    }

    /// Look-ahead of the statistic window, samples. A rescued valley adds its own
    /// duration (bounded by `max_valley_s`) and `lull_merge_s` to the delay.
    pub fn lag(&self) -> usize {
        self.half
    }

    /// The sums of ring entries `lo..hi`: sum f, sum |f|^2, sum |w|^2.
    fn window_sums(&self, lo: usize, hi: usize) -> (Vector3<f64>, f64, f64) {
        let mut sf = Vector3::zeros();
        let mut sf2 = 0.0;
        let mut sw2 = 0.0;
        for (f, w) in self.ring.range(lo..hi) {
            sf += f;
            sf2 += f.norm_squared();
            sw2 += w.norm_squared();
        }
        (sf, sf2, sw2)
    }

    /// The statistic and the core statistic over ring entries `lo..hi`, summed afresh.
    fn statistics(&self, lo: usize, hi: usize) -> (f64, f64) {
        self.statistics_of(self.window_sums(lo, hi), hi.saturating_sub(lo))
    }

    /// The normalised statistic of `n` samples with these sums, and the same against
    /// the stance-core tolerances.
    fn statistics_of(&self, (sf, sf2, sw2): (Vector3<f64>, f64, f64), n: usize) -> (f64, f64) {
        if n == 0 {
            return (f64::INFINITY, f64::INFINITY);
        }
        let nf = n as f64;
        // sum |f_k - g u|^2 = sum|f|^2 - 2 g |sum f| + n g^2
        let acc = (sf2 - 2.0 * self.g * sf.norm() + nf * self.g * self.g).max(0.0);
        (
            (sw2 * self.inv_gtol2 + acc * self.inv_atol2) / nf,
            (sw2 * self.inv_core_gtol2 + acc * self.inv_atol2) / nf,
        )
    }

    fn entry(d: &mut VecDeque<Prepared>, seq: u64) -> Option<&mut Prepared> {
        let i = seq.checked_sub(d.front()?.seq)?;
        d.get_mut(usize::try_from(i).ok()?)
    }

    fn mark(d: &mut VecDeque<Prepared>, seq: u64, zupt: bool) {
        if let Some(e) = Self::entry(d, seq) {
            e.zupt = zupt;
            e.decided = true;
        }
    }

    /// Marks a sample as the foot moving slowly under the stance test (no update).
    fn mark_slow(d: &mut VecDeque<Prepared>, seq: u64) {
        if let Some(e) = Self::entry(d, seq) {
            e.zupt = false;
            e.slow = true;
            e.decided = true;
        }
    }

    /// Marks a sample of the current valley.
    fn mark_current(&mut self, d: &mut VecDeque<Prepared>, c: Candidate, zupt: bool) {
        Self::mark(d, c.seq, zupt);
        if zupt {
            let first = self.valley_zupt.map_or(c.t_s, |(a, _)| a);
            self.valley_zupt = Some((first, c.t_s));
        }
    }

    /// The peak of the statistic over the last `SWING_PEAK_S` of the swing now or the
    /// one before the current valley.
    fn swing_peak(&self) -> f64 {
        self.recent_swing.front().map_or(0.0, |f| f.1)
    }

    /// A sample of a swing: keeps its peak over the last `SWING_PEAK_S` (a sliding
    /// maximum) and the valley ceiling that peak sets.
    fn swing_sample(&mut self, c: Candidate) {
        if !self.in_swing {
            self.in_swing = true;
            self.recent_swing.clear();
        }
        while self.recent_swing.back().is_some_and(|b| b.1 <= c.stat) {
            self.recent_swing.pop_back();
        }
        self.recent_swing.push_back((c.t_s, c.stat));
        while self
            .recent_swing
            .front()
            .is_some_and(|f| f.0 < c.t_s - SWING_PEAK_S)
        {
            self.recent_swing.pop_front();
        }
        self.valley_now = (self.swing_peak() / SHALLOW_PROMINENCE)
            .clamp(self.valley, SHALLOW_CEILING * self.valley);
    }

    /// The typical swing now: the median of the last few measured, s.
    fn typical_swing_s(&self) -> Option<f64> {
        let mut v: Vec<f64> = self.swings.iter().copied().collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        Some(v[v.len() / 2])
    }

    /// The least gap between the previous stance's end and a valley that can be a
    /// stance, s.
    fn min_swing_s(&self) -> f64 {
        self.min_swing_fraction * self.typical_swing_s().unwrap_or(self.prior_swing_s)
    }

    /// Measures a swing (the previous stance's end to this one's start). A "swing"
    /// far longer than the typical one spans a stance that was missed: it is not
    /// the walker's swing, and kept, it would raise the typical swing until the next
    /// real stances, which come sooner, read as lulls and are missed too. Only when
    /// several in a row are that long has the gait slowed, and they start the
    /// history afresh.
    fn measure_swing(&mut self, swing: f64) {
        if !(swing > 0.0 && swing < MAX_SWING_S) {
            return;
        }
        if let Some(typical) = self.typical_swing_s()
            && swing > MISSED_STANCE_SWING * typical
        {
            self.long_swings.push(swing);
            if self.long_swings.len() >= SLOWER_GAIT_SWINGS {
                self.swings.clear();
                self.swings.extend(self.long_swings.drain(..));
            }
            return;
        }
        self.long_swings.clear();
        if self.swings.len() == SWING_HISTORY {
            self.swings.pop_front();
        }
        self.swings.push_back(swing);
    }

    /// The plain threshold for this walker now, after each stance: a walker whose
    /// recent stances were all far quieter than the threshold (crawling, kneeling: the
    /// foot lies still on the floor between slow drags) gets a tighter one, so a slow
    /// drag is no plain stance; a runner, whose stances barely reach it, keeps it.
    fn update_plain(&mut self) {
        self.plain = if self.depths.len() < SWING_HISTORY {
            self.threshold
        } else {
            let mut v: Vec<f64> = self.depths.iter().copied().collect();
            v.sort_by(f64::total_cmp);
            (v[v.len() / 2] * self.depth_factor).clamp(0.3 * self.threshold, self.threshold)
        };
    }

    /// A stance from `first` to `last` (its zero-velocity samples) is over: it
    /// measures the swing before it.
    fn stance_done(&mut self, first: f64, last: f64, depth: f64) {
        if self.depths.len() == SWING_HISTORY {
            self.depths.pop_front();
        }
        self.depths.push_back(depth);
        self.update_plain();
        if let Some(end) = self.last_stance_end_t {
            self.measure_swing(first - end);
        }
        self.last_stance_end_t = Some(last);
    }

    /// The current valley has ended (a swing began, or the stream ended).
    fn end_valley(&mut self) {
        self.valley_too_long = false;
        let depth = std::mem::replace(&mut self.valley_min, f64::INFINITY);
        if let Some((first, last)) = self.valley_zupt.take() {
            self.stance_done(first, last, depth);
        }
    }

    /// Decides the buffered samples of an ordinary stance. Where the foot comes to
    /// rest in it (its core), the updates are there and only there: a foot lowered,
    /// rolled or dragged at the stance's ends is not at rest though its statistic is
    /// under the threshold. A stance with no core (running: the foot rolls through
    /// it) takes its updates where the statistic is under the threshold, if it is
    /// short (the whole stance, over within `MAX_ROLLING_STANCE_S`).
    /// `ends`: the stance is over (else this is a part of a long one).
    fn decide_stance(&mut self, d: &mut VecDeque<Prepared>, ends: bool) {
        let samples = std::mem::take(&mut self.stance);
        let rolled = !self.stance_continued && samples.len() < self.max_rolling;
        self.stance_core = false;
        self.stance_continued = !ends && !samples.is_empty();
        // The window smears the core's edges by half its width: a sample that near a
        // core sample is part of the core.
        let n = samples.len();
        let in_core: Vec<bool> = (0..n)
            .map(|i| {
                let lo = i.saturating_sub(self.half);
                let hi = (i + self.half + 1).min(n);
                samples[lo..hi].iter().any(|c| c.core < 1.0)
            })
            .collect();
        let has_core = in_core.contains(&true);
        // A slow motion: no rest for `MAX_ROLLING_STANCE_S`, and what follows it
        // until the foot rests.
        let slow = !has_core && (n >= self.max_rolling || self.stance_slow);
        self.stance_slow = !ends && slow;
        for (c, core) in samples.into_iter().zip(in_core) {
            let under = c.stat < self.threshold;
            if under && slow {
                Self::mark_slow(d, c.seq);
            } else {
                self.mark_current(d, c, under && (core || (!has_core && rolled)));
            }
        }
    }

    fn classify(&mut self, d: &mut VecDeque<Prepared>, c: Candidate) {
        // The held valley is a stance once the look-ahead has passed with no valley
        // begun inside it (a valley that began inside it decides, when it is decided).
        if let Some(h) = &self.held {
            let next_start = self.pending.first().map_or(c.t_s, |p| p.t_s);
            if next_start - h.end_t > self.lull_merge_s {
                self.release_held(d, true);
            }
        }
        let plain = self.plain;
        if c.stat >= self.valley_now {
            if !self.pending.is_empty() {
                self.close_valley(d, false);
            }
            self.decide_stance(d, true);
            self.end_valley();
            self.swing_sample(c);
            self.satisfied = false;
            self.mark_current(d, c, false);
            return;
        }
        self.in_swing = false;
        self.valley_min = self.valley_min.min(c.stat);
        if c.stat < plain && !self.satisfied {
            self.satisfied = true;
            let start = self.pending.first().map_or(c.t_s, |p| p.t_s);
            self.next_valley_at(d, start, 0.0);
            // The valley is an ordinary stance: its earlier samples are part of it.
            let earlier = std::mem::take(&mut self.pending);
            self.stance_core = earlier.iter().any(|p| p.core < 1.0);
            self.stance.extend(earlier);
        }
        if self.satisfied {
            self.stance.push(c);
            self.stance_core |= c.core < 1.0;
            let n = self.stance.len();
            // A long stance is decided in parts; one with no core yet waits to see
            // whether it is a short one rolled through.
            if n >= self.max_pending && (self.stance_core || n >= self.max_rolling) {
                self.decide_stance(d, false);
            }
        } else {
            self.pending.push(c);
            if self.pending.len() >= self.max_pending {
                self.close_valley(d, true);
            }
        }
    }

    pub(crate) fn on_push(&mut self, d: &mut VecDeque<Prepared>) {
        let Some(last) = d.back() else { return };
        if self.ring.len() == self.w
            && let Some((f0, w0)) = self.ring.pop_front()
        {
            let (f2, w2) = (f0.norm_squared(), w0.norm_squared());
            self.sums.0 -= f0;
            self.sums.1 -= f2;
            self.sums.2 -= w2;
            self.churn += f2 + w2;
        }
        let (f, w) = (last.accel_mps2, last.gyro_rps);
        let (f2, w2) = (f.norm_squared(), w.norm_squared());
        self.ring.push_back((f, w));
        self.sums.0 += f;
        self.sums.1 += f2;
        self.sums.2 += w2;
        self.churn += f2 + w2;
        self.pushes += 1;
        // Summed afresh when a swing's large values have passed through the sums
        // (what is left is small beside them) and every few thousand samples.
        if self.churn > RESUM_CHURN * (self.sums.1 + self.sums.2)
            || self.pushes.is_multiple_of(RESUM_EVERY)
        {
            self.sums = self.window_sums(0, self.ring.len());
            self.churn = 0.0;
        }
        let (n, r) = (d.len(), self.ring.len());
        if n > self.half && r > self.half {
            // The window centred on the sample `half` back is the whole ring (fewer at
            // the start of the stream): the running sums are its sums.
            let (stat, core) = self.statistics_of(self.sums, r);
            let p = &d[n - 1 - self.half];
            let c = Candidate {
                seq: p.seq,
                stat,
                core,
                t_s: p.t_s,
            };
            self.classify(d, c);
        }
    }

    /// End of stream: decide the remaining samples with the window they have.
    pub(crate) fn flush(&mut self, d: &mut VecDeque<Prepared>) {
        let (n, r) = (d.len(), self.ring.len());
        for i in 0..n {
            let undecided = !d[i].decided
                && !self.pending.iter().any(|p| p.seq == d[i].seq)
                && !self
                    .held
                    .as_ref()
                    .is_some_and(|h| h.samples.iter().any(|p| p.seq == d[i].seq));
            if undecided && r + i >= n {
                let ri = r + i - n;
                let lo = ri.saturating_sub(self.half);
                let hi = (ri + self.half + 1).min(r);
                let (stat, core) = self.statistics(lo, hi);
                let c = Candidate {
                    seq: d[i].seq,
                    stat,
                    core,
                    t_s: d[i].t_s,
                };
                self.classify(d, c);
            }
        }
        if !self.pending.is_empty() {
            self.close_valley(d, false);
        }
        self.decide_stance(d, true);
        self.release_held(d, true);
        self.end_valley();
        for p in d.iter_mut() {
            p.decided = true;
        }
    }
}

#[cfg(test)]
mod tests;
