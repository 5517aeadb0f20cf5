//! The device's clock onto the session's: one timeline that only goes forward, so what
//! is recorded is what is navigated and a replay reproduces the live track.
//!
//! Three things break a device's clock, and each is mended here, before a sample is
//! recorded or navigated:
//! - a reconnection (the device, or its USB adapter, came back): the first sample
//!   continues from the last one plus the time away;
//! - a restart of the device (a reset mid-walk: its time goes from 4.0 s back to 1.3 s):
//!   once [`CONFIRM_SAMPLES`] samples in a row go on from the new time, they continue
//!   the session's timeline after the time the restart took (a gap, as a
//!   reconnection's);
//! - a sample with a corrupt time (far back, or far ahead, and the next ones where the
//!   clock was): dropped and counted.
//!
//! Samples wait here only after a jump, until it is decided: at most
//! [`CONFIRM_SAMPLES`] of them; those still waiting when the link or the session ends
//! are dropped and counted.

use crate::nav::ImuSample;

/// Samples in a row on a new time that make it the device's clock (a restart, or a
/// long pause in its stream); fewer are corrupt times.
pub const CONFIRM_SAMPLES: usize = 8;
/// A step forward longer than this is a jump to be confirmed, s (a stream paused that
/// long is rare; a step of a few samples' time is dropped packets).
const FORWARD_JUMP_S: f64 = 1.0;

/// A sample from the decoder, with what the session keeps beside it.
#[derive(Debug, Clone, Copy)]
pub struct Timed {
    pub sample: ImuSample,
    pub saturated: bool,
    /// When it came, on the host's clock (s since the session started).
    pub host_s: f64,
}

/// What the clock has mended so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct ClockCounters {
    /// Device restarts: the time went back and went on from there.
    pub restarts: u64,
    /// Samples dropped for a corrupt time.
    pub bad_times: u64,
}

/// See the module.
#[derive(Debug, Clone, Default)]
pub struct DeviceClock {
    /// Added to the device's time.
    offset: f64,
    /// The last sample let through: its device time, its session time, its host time.
    last: Option<(f64, f64, f64)>,
    /// After a reconnection: the next sample continues from the last one plus the time
    /// away.
    rebase: bool,
    /// Samples after a jump, waiting for it to be decided.
    pending: Vec<Timed>,
    pub counters: ClockCounters,
}

impl DeviceClock {
    /// The source was opened again: the device's clock may start anywhere.
    pub fn reconnected(&mut self) {
        self.rebase = true;
        self.drop_pending();
    }

    /// One sample from the device; the samples now on the session's timeline (in
    /// order) are appended to `out`.
    pub fn push(&mut self, s: Timed, out: &mut Vec<Timed>) {
        let Some((last_dev, _, _)) = self.last else {
            self.offset = 0.0;
            self.emit(s, out);
            return;
        };
        if self.rebase {
            self.rebase = false;
            self.continue_after_gap(&s);
            self.emit(s, out);
            return;
        }
        let t = s.sample.t_s;
        let follows = |prev: f64| t >= prev && t - prev <= FORWARD_JUMP_S;
        if self.pending.is_empty() {
            if follows(last_dev) || !t.is_finite() {
                // A non-finite time is the pipeline's to count and drop.
                self.emit(s, out);
            } else {
                self.pending.push(s);
            }
            return;
        }
        if follows(last_dev) {
            // The clock is where it was: what waited had corrupt times.
            self.counters.bad_times += self.pending.len() as u64;
            self.pending.clear();
            self.emit(s, out);
            return;
        }
        let pending_last = self.pending.last().map_or(t, |p| p.sample.t_s);
        if !follows(pending_last) {
            // Neither: the earlier waiting samples are dropped, this one waits.
            self.counters.bad_times += self.pending.len() as u64;
            self.pending.clear();
            self.pending.push(s);
            return;
        }
        self.pending.push(s);
        if self.pending.len() >= CONFIRM_SAMPLES {
            self.take_pending(out);
        }
    }

    /// The stream ended (or the link did) with samples still waiting on a jump: they
    /// never showed a clock, and are dropped and counted as bad times.
    pub fn drop_pending(&mut self) {
        self.counters.bad_times += self.pending.len() as u64;
        self.pending.clear();
    }

    /// The waiting samples are the device's clock now.
    fn take_pending(&mut self, out: &mut Vec<Timed>) {
        let pending = std::mem::take(&mut self.pending);
        let Some(first) = pending.first() else { return };
        let (last_dev, _, _) = self.last.unwrap_or((first.sample.t_s, 0.0, 0.0));
        if first.sample.t_s < last_dev {
            // Back: the device restarted. Forward: a pause in its stream, kept as the
            // gap it is.
            self.counters.restarts += 1;
            self.continue_after_gap(first);
        }
        for p in pending {
            self.emit(p, out);
        }
    }

    /// `s` continues the session's timeline from the last sample plus the host time
    /// since it (at least a moment: the samples stay in order).
    fn continue_after_gap(&mut self, s: &Timed) {
        if let Some((_, last_session, last_host)) = self.last {
            let away = (s.host_s - last_host).max(1e-3);
            self.offset = last_session + away - s.sample.t_s;
        }
    }

    fn emit(&mut self, mut s: Timed, out: &mut Vec<Timed>) {
        let dev = s.sample.t_s;
        s.sample.t_s += self.offset;
        if dev.is_finite() {
            self.last = Some((dev, s.sample.t_s, s.host_s));
        }
        out.push(s);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(t: f64, host: f64) -> Timed {
        Timed {
            sample: ImuSample {
                t_s: t,
                gyro_rps: Default::default(),
                accel_mps2: Default::default(),
                mag_ut: None,
                temp_c: None,
            },
            saturated: false,
            host_s: host,
        }
    }

    fn run(c: &mut DeviceClock, times: &[(f64, f64)]) -> Vec<f64> {
        let mut out = Vec::new();
        for &(t, h) in times {
            c.push(at(t, h), &mut out);
        }
        c.drop_pending();
        out.iter().map(|s| s.sample.t_s).collect()
    }

    fn monotonic(t: &[f64]) -> bool {
        t.windows(2).all(|w| w[1] > w[0])
    }

    #[test]
    fn a_device_that_restarts_continues_the_timeline_after_the_restart() {
        let mut c = DeviceClock::default();
        // 4.0 s of samples at 100 Hz, a restart taking 0.5 s, then 1.3 s on.
        let mut times: Vec<(f64, f64)> = (0..=400)
            .map(|k| (k as f64 * 0.01, k as f64 * 0.01))
            .collect();
        times.extend((0..300).map(|k| (1.3 + k as f64 * 0.01, 4.5 + k as f64 * 0.01)));
        let t = run(&mut c, &times);
        assert_eq!(t.len(), 701);
        assert!(monotonic(&t));
        assert!((t[401] - 4.5).abs() < 1e-9, "{}", t[401]);
        assert!((t[700] - 7.49).abs() < 1e-9);
        assert_eq!(
            c.counters,
            ClockCounters {
                restarts: 1,
                bad_times: 0
            }
        );
    }

    #[test]
    fn a_corrupt_time_back_or_ahead_is_dropped_and_the_clock_kept() {
        let mut c = DeviceClock::default();
        let mut times: Vec<(f64, f64)> = (0..100)
            .map(|k| (k as f64 * 0.01, k as f64 * 0.01))
            .collect();
        times[50].0 = 0.1;
        times[70].0 = 5000.0;
        times[71].0 = 5000.01;
        let t = run(&mut c, &times);
        assert_eq!(t.len(), 97);
        assert!(monotonic(&t));
        assert_eq!(
            c.counters,
            ClockCounters {
                restarts: 0,
                bad_times: 3
            }
        );
        assert!((t[96] - 0.99).abs() < 1e-12);
    }

    #[test]
    fn a_pause_in_the_stream_is_kept_as_a_gap_and_a_reconnection_continues() {
        let mut c = DeviceClock::default();
        let mut times: Vec<(f64, f64)> = (0..50)
            .map(|k| (k as f64 * 0.01, k as f64 * 0.01))
            .collect();
        times.extend((0..50).map(|k| (30.0 + k as f64 * 0.01, 30.0 + k as f64 * 0.01)));
        let t = run(&mut c, &times);
        assert_eq!(t.len(), 100);
        assert!((t[50] - 30.0).abs() < 1e-12);
        assert_eq!(c.counters.restarts, 0);
        // After a reconnection the device starts at 0 again: 2 s away on the host.
        c.reconnected();
        let mut out = Vec::new();
        c.push(at(0.0, 32.49), &mut out);
        c.push(at(0.01, 32.5), &mut out);
        assert!((out[0].sample.t_s - 32.49).abs() < 1e-9 && out[1].sample.t_s > out[0].sample.t_s);
    }
}
