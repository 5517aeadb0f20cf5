//! A recording played back through the pipeline, in a thread, with pause.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use super::{LinkState, LinkStatus, LiveState, Outbox, Protocol, StateSource, refresh_from};
use crate::nav::{ImuSample, NavConfig, Navigator};

/// What goes with a replay's samples: the uplink it transmits to, the GNSS fixes
/// recorded beside it, the alarm's settings, the walker's keys recorded beside it
/// (pressed again at their moments of the walk: [`super::recorded_keys`]).
#[derive(Default)]
pub struct ReplayWith {
    pub uplink: Option<super::UplinkFeed>,
    pub fixes: Vec<crate::nav::GnssFix>,
    pub alarm: crate::alarm::AlarmConfig,
    pub keys: Vec<(f64, super::AlarmKey)>,
    /// The check-ins recorded beside it (made again at their moments).
    pub check_ins: Vec<(f64, super::CheckInAsk)>,
}

/// A recording played back through the pipeline at its own pace (times `speed`; 0 is
/// as fast as possible), in a thread, with pause.
pub struct ReplaySession {
    shared: Arc<Mutex<LiveState>>,
    stop: Arc<AtomicBool>,
    paused: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl ReplaySession {
    /// Plays `samples` (a vector, or a streaming reader: nothing is kept but the
    /// screen's state).
    pub fn start<S>(
        samples: S,
        rate_hz: f64,
        nav: NavConfig,
        speed: f64,
        label: &str,
        with: ReplayWith,
    ) -> std::io::Result<Self>
    where
        S: IntoIterator<Item = ImuSample>,
        S::IntoIter: Send + 'static,
    {
        let ReplayWith {
            uplink,
            fixes,
            alarm,
            keys,
            check_ins,
        } = with;
        let samples = samples.into_iter();
        let link = LinkStatus {
            last_sample_age_s: 0.0,
            ..LinkStatus::new(LinkState::Connected, "replay", label, Protocol::Csv)
        };
        let shared = Arc::new(Mutex::new(LiveState::new(link.clone())));
        let stop = Arc::new(AtomicBool::new(false));
        let paused = Arc::new(AtomicBool::new(false));
        let (sh, st, pa) = (Arc::clone(&shared), Arc::clone(&stop), Arc::clone(&paused));
        let thread = std::thread::Builder::new()
            .name("pdr-replay".into())
            .spawn(move || {
                let mut link = link;
                let mut out = Outbox::new(sh, alarm);
                out.set_uplink(uplink);
                out.start(Navigator::new(nav, rate_hz));
                let mut t0 = None;
                let mut fixes = fixes.into_iter().peekable();
                let mut keys = keys.into_iter().peekable();
                let mut check_ins = check_ins.into_iter().peekable();
                // Wall-clock time corresponding to t0 (moved on while paused).
                let mut epoch = Instant::now();
                for s in samples {
                    let t0 = *t0.get_or_insert(s.t_s);
                    if st.load(Ordering::Relaxed) {
                        break;
                    }
                    while pa.load(Ordering::Relaxed) && !st.load(Ordering::Relaxed) {
                        let before = Instant::now();
                        std::thread::sleep(Duration::from_millis(20));
                        epoch += before.elapsed();
                        out.maybe_publish(&link);
                    }
                    if speed > 0.0 {
                        let due = Duration::from_secs_f64(((s.t_s - t0) / speed).max(0.0));
                        if let Some(w) = due.checked_sub(epoch.elapsed()) {
                            std::thread::sleep(w);
                        }
                    }
                    while let Some(f) = fixes.next_if(|f| f.t_s <= s.t_s) {
                        out.push_fix(f);
                    }
                    out.push(&s);
                    // A key the live session took after this sample: taken now too.
                    let mut pressed = false;
                    while let Some((_, k)) = keys.next_if(|(t, _)| super::key_due(*t, s.t_s)) {
                        out.key(k);
                        pressed = true;
                    }
                    while let Some((_, a)) = check_ins.next_if(|(t, _)| super::key_due(*t, s.t_s)) {
                        out.check_in(a);
                        pressed = true;
                    }
                    if pressed {
                        out.publish(&link);
                    }
                    link.samples += 1;
                    out.update_rate(&mut link);
                    out.maybe_publish(&link);
                }
                out.finish();
                link.state = LinkState::Stopped;
                link.rate_hz = 0.0;
                out.publish(&link);
                // The uplink's view keeps changing after the end (the queue drains).
                while !st.load(Ordering::Relaxed) && out.has_uplink() {
                    std::thread::sleep(Duration::from_millis(100));
                    out.publish(&link);
                }
            })?;
        Ok(Self {
            shared,
            stop,
            paused,
            thread: Some(thread),
        })
    }
}

impl StateSource for ReplaySession {
    fn refresh(&self, st: &mut LiveState) {
        refresh_from(&self.shared, st);
    }
    fn set_paused(&self, paused: bool) {
        self.paused.store(paused, Ordering::Relaxed);
    }
    fn can_pause(&self) -> bool {
        true
    }
    fn alarm_key(&self, k: super::AlarmKey) {
        super::push_alarm_key(&self.shared, k);
    }
    fn check_in(&self, a: super::CheckInAsk) {
        super::checkin::push_check_in(&self.shared, a);
    }
}

impl Drop for ReplaySession {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        self.paused.store(false, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
