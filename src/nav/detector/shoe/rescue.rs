//! The rescue of a valley that never reaches the plain threshold (see the detector's
//! comment): held for its look-ahead, then a stance or a lull.

use std::collections::VecDeque;

use super::{Candidate, SHALLOW_PROMINENCE, ShoeDetector};
use crate::nav::detector::Prepared;

#[derive(Debug, Clone)]
pub(super) struct Held {
    pub(super) samples: Vec<Candidate>,
    /// Zero-velocity updates where the statistic is at most this.
    thr: f64,
    tmin: f64,
    pub(super) end_t: f64,
}

impl ShoeDetector {
    /// Decides the held valley: a stance (`accept`) or a lull.
    pub(super) fn release_held(&mut self, d: &mut VecDeque<Prepared>, accept: bool) {
        let Some(h) = self.held.take() else { return };
        let mut span: Option<(f64, f64)> = None;
        for c in &h.samples {
            let z = accept && c.stat <= h.thr;
            Self::mark(d, c.seq, z);
            if z {
                span = Some((span.map_or(c.t_s, |s| s.0), c.t_s));
            }
        }
        if accept && let Some((a, b)) = span {
            self.stance_done(a, b, h.tmin);
        }
    }

    /// A valley of least statistic `tmin` begins at `t` while one is held. Within the
    /// look-ahead the deeper of the two is the stance and the other a lull (the foot
    /// slowing before heel strike); later, the held one was a stance of its own.
    /// Returns true when the held valley won.
    pub(super) fn next_valley_at(&mut self, d: &mut VecDeque<Prepared>, t: f64, tmin: f64) -> bool {
        let Some(h) = &self.held else { return false };
        let held_wins = t - h.end_t > self.lull_merge_s || tmin >= h.tmin;
        let within = t - h.end_t <= self.lull_merge_s;
        self.release_held(d, held_wins);
        held_wins && within
    }

    /// Decides the pending samples of a valley that never went under the threshold.
    /// `too_long`: the valley has gone on for `max_valley_s` without reaching the
    /// threshold. That is no stance rolled through (a runner's lasts a fraction of
    /// that) but a foot moving slowly: dragged, lifted or lowered (crawling,
    /// kneeling). It is no stance, nor is the rest of the valley over the threshold.
    pub(super) fn close_valley(&mut self, d: &mut VecDeque<Prepared>, too_long: bool) {
        self.valley_too_long |= too_long;
        let too_long = self.valley_too_long;
        let pending = std::mem::take(&mut self.pending);
        let tmin = pending.iter().map(|p| p.stat).fold(f64::INFINITY, f64::min);
        let thr = (tmin * self.rescue_factor).min(self.valley_now);
        let rescued = tmin < self.rescue || tmin * SHALLOW_PROMINENCE <= self.swing_peak();
        let mut stance = rescued && !too_long;
        if stance {
            let first = pending
                .iter()
                .find(|p| p.stat <= thr)
                .map_or(0.0, |p| p.t_s);
            if let Some(end) = self.last_stance_end_t
                && first - end < self.min_swing_s()
                && self.held.is_none()
            {
                stance = false;
            }
        }
        if stance
            && let Some(t0) = pending.first().map(|p| p.t_s)
            && !self.next_valley_at(d, t0, tmin)
        {
            let end_t = pending.last().map_or(t0, |p| p.t_s);
            self.held = Some(Held {
                samples: pending,
                thr,
                tmin,
                end_t,
            });
            return;
        }
        // No stance, or a lull beside a deeper held valley, or a slow motion.
        for c in pending {
            if too_long && rescued && c.stat <= thr {
                Self::mark_slow(d, c.seq);
            } else {
                self.mark_current(d, c, false);
            }
        }
    }
}
