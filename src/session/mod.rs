//! Sessions: a source of samples (the serial port, a recording) on a thread of its
//! own, through the one navigation loop, publishing the latest state for the screen or
//! the status lines. Live and replay sessions differ only in their source.

mod checkin;
pub mod clock;
mod config;
pub mod gnss;
mod link;
mod live;
mod replay;
mod rescue;

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

pub use crate::imu::protocol::Protocol;
use crate::nav::{Footfall, ImuSample, NavSnapshot, Navigator};
pub use checkin::{CheckInAsk, CheckedInAt, PointResolver, recorded_check_ins};
pub use config::LiveConfig;
pub use link::{DEGRADED_SHARE, LinkAlert, LinkState, LinkStatus};
pub use live::{ByteSource, LiveSession, Opener, SessionSetup, serial_opener};
pub use replay::{ReplaySession, ReplayWith};
pub use rescue::way_to_of;

/// The latest state of a session.
#[derive(Debug, Clone, Default)]
pub struct LiveState {
    pub snapshot: NavSnapshot,
    pub link: LinkStatus,
    /// Footfalls so far (the track at stride resolution).
    pub footfalls: Vec<Footfall>,
    /// Gaps marked by the pipeline (reconnections, dropped packets).
    pub gaps: u64,
    /// The no-motion alarm and the mayday, from the raw samples.
    pub alarm: crate::alarm::AlarmState,
    /// What the alarm did, in order (the screen's log, the summary).
    pub alarm_events: Vec<crate::alarm::AlarmEvent>,
    /// The walker's alarm keys, waiting for the session's thread.
    pub alarm_keys: Vec<AlarmKey>,
    /// The post's orders the walker has answered or acknowledged (their ids).
    pub orders_done: Vec<String>,
    /// Check-ins asked for, waiting for the session's thread.
    pub check_ins: Vec<CheckInAsk>,
    /// Check-ins made, in order.
    pub checked_in: Vec<CheckedInAt>,
    /// The way to a walker who is down, as the post sent it (the latest).
    pub way_to: Option<crate::way::WayTo>,
}

impl LiveState {
    /// The post's orders still to be shown to the walker: those not yet answered or
    /// acknowledged.
    pub fn open_orders(&self) -> Vec<&crate::uplink::message::OrderMessage> {
        self.orders()
            .iter()
            .filter(|o| !self.orders_done.contains(&o.id))
            .collect()
    }

    /// Every order of the post the walker holds.
    pub fn orders(&self) -> &[crate::uplink::message::OrderMessage] {
        self.link
            .uplink
            .as_ref()
            .map_or(&[], |u| u.orders.orders.as_slice())
    }
}

/// What the walker says to the alarm (a key on the screen, a signal or a line on
/// standard input without it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AlarmKey {
    /// "I am fine": a pre-alarm ends.
    Fine,
    /// The walker calls a mayday.
    Mayday,
    /// The walker cancels a full alarm or a mayday.
    Cancel,
    /// The walker answers the post's roll call (PAR).
    Answer,
    /// The walker acknowledges the post's orders on the screen.
    AckOrders,
}

impl AlarmKey {
    const ALL: [AlarmKey; 5] = [
        AlarmKey::Fine,
        AlarmKey::Mayday,
        AlarmKey::Cancel,
        AlarmKey::Answer,
        AlarmKey::AckOrders,
    ];

    /// Its name in a recording's events file (the `--no-tui` input line's word).
    pub fn name(self) -> &'static str {
        match self {
            AlarmKey::Fine => "fine",
            AlarmKey::Mayday => "mayday",
            AlarmKey::Cancel => "cancel",
            AlarmKey::Answer => "answer",
            AlarmKey::AckOrders => "ack",
        }
    }

    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == s)
    }
}

/// A recorded key at `key_t_s` is due once the sample at `t_s` has been taken (the
/// file keeps times to 0.1 ms).
pub fn key_due(key_t_s: f64, t_s: f64) -> bool {
    key_t_s <= t_s + 5e-5
}

/// The keys a recording's events file says the walker pressed, at their times: a
/// replay presses them again at the same moments of the walk.
pub fn recorded_keys(events: &[crate::imu::events_log::WalkerEvent]) -> Vec<(f64, AlarmKey)> {
    events
        .iter()
        .filter(|e| e.kind == crate::imu::events_log::EventKind::Key)
        .filter_map(|e| AlarmKey::from_name(&e.what).map(|k| (e.t_s, k)))
        .collect()
}

/// A walker's key, taken: the alarm's keys go to `alarm`; an answer goes to the post's
/// `open` orders it is for (a roll call for [`AlarmKey::Answer`], every other order for
/// [`AlarmKey::AckOrders`]), sent through `composer` (a MAYDAY acknowledged needs no
/// answer). The orders answered are returned, for the caller to close.
pub fn take_key(
    k: AlarmKey,
    alarm: &mut crate::alarm::NoMotionAlarm,
    open: &[crate::uplink::message::OrderMessage],
    mut composer: Option<&mut crate::uplink::Composer>,
) -> Vec<crate::uplink::message::OrderMessage> {
    match k {
        AlarmKey::Fine => alarm.fine(),
        AlarmKey::Mayday => alarm.mayday(),
        AlarmKey::Cancel => alarm.cancel(),
        AlarmKey::Answer | AlarmKey::AckOrders => {
            let answered: Vec<_> = open
                .iter()
                .filter(|o| (o.order == "roll-call") == (k == AlarmKey::Answer))
                .cloned()
                .collect();
            for o in &answered {
                if o.order != "ack-mayday"
                    && let Some(c) = composer.as_deref_mut()
                {
                    c.answer(&o.id);
                }
                tracing::info!("answered the post's {} ({})", o.order, o.id);
            }
            return answered;
        }
    }
    Vec::new()
}

/// An order from the post as the status lines say it, with what answers it.
pub fn order_line(t_s: f64, o: &crate::uplink::message::OrderMessage) -> String {
    let how = match o.order.as_str() {
        "roll-call" => " (`par` on standard input answers)",
        "evacuate" => " (`ack` on standard input acknowledges)",
        _ => "",
    };
    format!(
        "{t_s:6.1} s  ORDER from the post: {}{how}\u{7}",
        crate::files::printable(&o.words())
    )
}

/// Hands a key to a session's thread (it takes it within 50 ms).
pub(crate) fn push_alarm_key(shared: &Mutex<LiveState>, k: AlarmKey) {
    lock(shared).alarm_keys.push(k);
}

impl LiveState {
    /// A session that has produced nothing yet.
    pub fn new(link: LinkStatus) -> Self {
        Self {
            snapshot: NavSnapshot::default(),
            link,
            footfalls: Vec::new(),
            gaps: 0,
            alarm: Default::default(),
            alarm_events: Vec::new(),
            alarm_keys: Vec::new(),
            orders_done: Vec::new(),
            check_ins: Vec::new(),
            checked_in: Vec::new(),
            way_to: None,
        }
    }
}

/// What a screen or a status printer reads: the latest state, and a few controls.
pub trait StateSource {
    /// Brings `st` up to date: the latest snapshot and link status, and the footfalls
    /// after those `st` already holds (the stride log only grows, so a screen that
    /// keeps its copy takes only what is new each frame).
    fn refresh(&self, st: &mut LiveState);
    /// A copy of the whole state.
    fn state(&self) -> LiveState {
        let mut st = LiveState::default();
        self.refresh(&mut st);
        st
    }
    /// Pause or resume (a replay; a live link cannot be paused).
    fn set_paused(&self, _paused: bool) {}
    fn can_pause(&self) -> bool {
        false
    }
    /// A session is being recorded (quitting asks first).
    fn recording(&self) -> bool {
        false
    }
    /// The walker's key for the alarm.
    fn alarm_key(&self, _k: AlarmKey) {}
    /// The walker is at a known point.
    fn check_in(&self, _a: CheckInAsk) {}
}

/// Brings `st` up to date from the published state: the small parts are copied, the
/// footfalls appended.
pub(crate) fn refresh_from(shared: &Mutex<LiveState>, st: &mut LiveState) {
    let g = lock(shared);
    st.snapshot = g.snapshot;
    st.link.clone_from(&g.link);
    st.gaps = g.gaps;
    st.alarm = g.alarm;
    st.orders_done.clone_from(&g.orders_done);
    st.checked_in.clone_from(&g.checked_in);
    if st.way_to.as_ref().map(|w| &w.order_id) != g.way_to.as_ref().map(|w| &w.order_id) {
        st.way_to.clone_from(&g.way_to);
    }
    match g.alarm_events.get(st.alarm_events.len()..) {
        Some(new) => st.alarm_events.extend_from_slice(new),
        None => st.alarm_events.clone_from(&g.alarm_events),
    }
    match g.footfalls.get(st.footfalls.len()..) {
        Some(new) => st.footfalls.extend_from_slice(new),
        None => st.footfalls.clone_from(&g.footfalls),
    }
}

/// Whether the published state names a recording.
pub(crate) fn is_recording(shared: &Mutex<LiveState>) -> bool {
    lock(shared).link.recording.is_some()
}

/// The published state, locked (a poisoned lock still holds the last good one).
fn lock(shared: &Mutex<LiveState>) -> std::sync::MutexGuard<'_, LiveState> {
    match shared.lock() {
        Ok(g) => g,
        Err(p) => p.into_inner(),
    }
}

/// What a session thread hands to the screen: the pipeline's footfalls and gaps since
/// the last publication, the measured rate, and the latest state every 50 ms. Its
/// navigator starts when the sample rate is known (see [`Outbox::start`]).
pub(crate) struct Outbox {
    shared: Arc<Mutex<LiveState>>,
    nav: Option<Navigator>,
    alarm: crate::alarm::NoMotionAlarm,
    uplink: Option<UplinkFeed>,
    /// The events file beside the recording (a live session that records).
    events: Option<crate::imu::events_log::EventsLogWriter>,
    /// The post's orders already written there (their ids).
    orders_logged: Vec<String>,
    /// The walker's known points, for the post's check-in orders.
    points: Option<checkin::PointResolver>,
    /// When the session started (UTC, s): an order sent long before is an old one.
    started_epoch_s: f64,
    last_publish: Instant,
    rate_window: (Instant, u64),
}

impl Outbox {
    pub(crate) fn new(shared: Arc<Mutex<LiveState>>, alarm: crate::alarm::AlarmConfig) -> Self {
        Self {
            shared,
            nav: None,
            alarm: crate::alarm::NoMotionAlarm::new(alarm),
            uplink: None,
            events: None,
            orders_logged: Vec::new(),
            points: None,
            started_epoch_s: crate::uplink::now_epoch_s(),
            last_publish: Instant::now(),
            rate_window: (Instant::now(), 0),
        }
    }

    /// Navigation starts (the rate it runs at is known).
    pub(crate) fn start(&mut self, nav: Navigator) {
        self.nav = Some(nav);
    }

    pub(crate) fn navigating(&self) -> bool {
        self.nav.is_some()
    }

    /// The session's keys, alarms, orders and answers go to `log` (beside its
    /// recording).
    pub(crate) fn set_events_log(&mut self, log: crate::imu::events_log::EventsLogWriter) {
        self.events = Some(log);
    }

    /// The events file, once written to (a recording removed takes it along).
    pub(crate) fn events_file(&self) -> Option<&std::path::Path> {
        self.events
            .as_ref()
            .filter(|e| e.events > 0)
            .map(|e| e.path())
    }

    /// A key pressed at this moment of the walk (a replay's recorded one, now due).
    pub(crate) fn key(&mut self, k: AlarmKey) {
        push_alarm_key(&self.shared, k);
    }

    fn log_event(&mut self, kind: crate::imu::events_log::EventKind, what: &str, detail: &str) {
        if let Some(w) = self.events.as_mut() {
            w.write(&crate::imu::events_log::WalkerEvent {
                t_s: self.alarm.state().t_s,
                kind,
                what: what.to_string(),
                detail: detail.to_string(),
            });
        }
    }

    pub(crate) fn has_uplink(&self) -> bool {
        self.uplink.is_some()
    }

    /// The session transmits to the team: each sample's events go to the uplink.
    pub(crate) fn set_uplink(&mut self, feed: Option<UplinkFeed>) {
        self.uplink = feed;
    }

    /// One sample through the navigation loop (and the alarm, which sees it raw).
    pub(crate) fn push(&mut self, s: &ImuSample) {
        self.alarm.push(s);
        if let Some(n) = self.nav.as_mut() {
            n.push(s);
            for e in n.last_events() {
                match e {
                    crate::nav::NavEvent::Georeferenced { t_s, georef: g } => tracing::info!(
                        "{t_s:.1} s: GNSS placed the walk at {} (+-{:.1} m, heading +-{:.1} deg)",
                        g.origin.to_arg(),
                        g.position_sigma_m,
                        g.heading_sigma_deg
                    ),
                    crate::nav::NavEvent::GnssCorrection { t_s, shift_m } => tracing::warn!(
                        "{t_s:.1} s: GNSS regained far off: the position corrected by {shift_m:.1} m"
                    ),
                    crate::nav::NavEvent::Lift { t_s, dz_m, floor } => {
                        tracing::info!("{t_s:.1} s: a lift ride of {dz_m:+.1} m, to floor {floor}")
                    }
                    _ => {}
                }
            }
            if let Some(u) = self.uplink.as_mut() {
                u.composer.set_alarm(self.alarm.level());
                u.on_sample(n.last_events(), n.pipeline());
            }
        }
    }

    /// A GNSS fix, stamped on the samples' clock.
    pub(crate) fn push_fix(&mut self, f: crate::nav::GnssFix) {
        if let Some(n) = self.nav.as_mut() {
            n.push_fix(f);
        }
    }

    /// The end of the input: the last footfalls.
    pub(crate) fn finish(&mut self) {
        if let Some(n) = self.nav.as_mut() {
            n.finish();
            if let Some(u) = self.uplink.as_mut() {
                u.on_sample(n.last_events(), n.pipeline());
            }
        }
    }

    /// The sample rate over the last second, once a second.
    pub(crate) fn update_rate(&mut self, link: &mut LinkStatus) {
        let dt = self.rate_window.0.elapsed().as_secs_f64();
        if dt >= 1.0 {
            link.rate_hz = (link.samples - self.rate_window.1) as f64 / dt;
            self.rate_window = (Instant::now(), link.samples);
        }
    }

    pub(crate) fn maybe_publish(&mut self, link: &LinkStatus) {
        if self.last_publish.elapsed() >= Duration::from_millis(50) {
            self.publish(link);
        }
    }

    pub(crate) fn publish(&mut self, link: &LinkStatus) {
        use crate::imu::events_log::EventKind;
        let shared = Arc::clone(&self.shared);
        let mut g = lock(&shared);
        for k in std::mem::take(&mut g.alarm_keys) {
            let open: Vec<crate::uplink::message::OrderMessage> =
                g.open_orders().into_iter().cloned().collect();
            self.log_event(EventKind::Key, k.name(), "");
            let composer = self.uplink.as_mut().map(|u| &mut u.composer);
            for o in take_key(k, &mut self.alarm, &open, composer) {
                self.log_event(EventKind::Answer, &o.order, &o.id);
                g.orders_done.push(o.id);
            }
        }
        self.take_check_ins(&mut g);
        for e in self.alarm.take_events() {
            let says = crate::alarm::describe(&e);
            if e.level == crate::alarm::AlarmLevel::Quiet {
                tracing::info!("{:.1} s: {says}", e.t_s);
            } else {
                tracing::warn!("{:.1} s: {says}", e.t_s);
            }
            self.log_event(EventKind::Alarm, e.level.label(), &says);
            g.alarm_events.push(e);
        }
        g.alarm = self.alarm.state();
        if let Some(n) = self.nav.as_mut() {
            g.snapshot = n.pipeline().snapshot();
            g.footfalls.append(&mut n.take_footfalls());
            g.gaps = n.gaps;
        }
        g.link = link.clone();
        if let Some(u) = self.uplink.as_mut() {
            u.composer.set_link(link.state.label(), link.heard());
            let (up, cot) = u.views();
            u.composer.set_queued(up.as_ref().map_or(0, |v| v.queued));
            g.link.uplink = up;
            g.link.cot = cot;
        }
        // The post's orders, as they arrive.
        let new: Vec<crate::uplink::message::OrderMessage> = g
            .orders()
            .iter()
            .filter(|o| !self.orders_logged.contains(&o.id))
            .cloned()
            .collect();
        for o in new {
            self.orders_logged.push(o.id.clone());
            self.log_event(
                EventKind::Order,
                &o.order,
                &format!("{} {}", o.id, o.words()),
            );
            match o.order.as_str() {
                "check-in" => self.check_in_order(&mut g, &o),
                "way" => self.way_order(&mut g, &o),
                _ => {}
            }
        }
        self.last_publish = Instant::now();
    }
}

/// A session's feed to the team: the composer of its state messages, and where they
/// go: the team uplink, and the TAK map as CoT events (either or both; shared: whoever
/// started the session stops them after it).
pub struct UplinkFeed {
    pub composer: crate::uplink::Composer,
    pub uplink: Option<Arc<crate::uplink::Uplink>>,
    pub cot: Option<CotFeed>,
}

/// The CoT side of a feed: which state messages become events, and the link.
pub struct CotFeed {
    pub emitter: crate::uplink::cot::CotEmitter,
    pub sender: Arc<crate::uplink::cot::CotSender>,
}

impl UplinkFeed {
    /// A sample's events: the messages they call for, handed over without waiting.
    pub fn on_sample(&mut self, events: &[crate::nav::NavEvent], p: &crate::nav::Pipeline) {
        let (up, cot) = (&self.uplink, &mut self.cot);
        self.composer.on_sample(events, p, &mut |m| {
            if let Some(u) = up {
                u.send(&m);
            }
            if let Some(c) = cot.as_mut() {
                if let Some(ev) = c.emitter.on_state(&m, true) {
                    c.sender.send(ev);
                }
                // The distress as ATAK's own emergency (and its cancel).
                if let Some(ev) = c.emitter.on_alarm(&m, true) {
                    c.sender.send(ev);
                }
            }
        });
    }

    /// The links' views, for the screen.
    pub fn views(
        &self,
    ) -> (
        Option<crate::uplink::UplinkView>,
        Option<crate::uplink::cot::CotView>,
    ) {
        (
            self.uplink.as_ref().map(|u| u.view()),
            self.cot.as_ref().map(|c| c.sender.view()),
        )
    }
}

/// The sample rate the timestamps of a stream's first samples say, if they say one
/// (measured as recordings are: [`crate::imu::import::IntervalRate`]). A nominal rate
/// over ten times off leaves every interval a "gap": then all of them count.
pub(crate) fn rate_from_timestamps(samples: &[ImuSample], nominal_hz: f64) -> Option<f64> {
    let measure = |nominal: f64| {
        let mut rate = crate::imu::import::IntervalRate::default();
        for w in samples.windows(2) {
            let dt = w[1].t_s - w[0].t_s;
            if dt.is_finite() && dt >= 0.0 {
                rate.add(dt, nominal);
            }
        }
        rate.rate_hz(samples.len() as u64 / 2)
    };
    measure(nominal_hz).or_else(|| measure(f64::MIN_POSITIVE))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nav::Footfall;

    #[test]
    fn the_rate_of_a_host_stamped_stream_is_its_mean() {
        // Rows batched in pairs by a host clock: 0 ms, then 10 ms, at 200 Hz on average.
        let at = |t: f64| ImuSample {
            t_s: t,
            gyro_rps: Default::default(),
            accel_mps2: Default::default(),
            mag_ut: None,
            temp_c: None,
        };
        let s: Vec<ImuSample> = (0..64).map(|k| at((k / 2) as f64 * 0.01)).collect();
        let r = rate_from_timestamps(&s, 200.0).unwrap();
        assert!((r - 200.0).abs() < 5.0, "{r}");
        // Configured ten times off (2000 Hz): the intervals still count.
        let r = rate_from_timestamps(&s, 4000.0).unwrap();
        assert!((r - 200.0).abs() < 5.0, "{r}");
        assert!(rate_from_timestamps(&[at(0.0); 64], 200.0).is_none());
    }

    #[test]
    fn a_refresh_appends_only_the_new_footfalls() {
        let shared = Mutex::new(LiveState::default());
        let ff = |t: f64| Footfall {
            step: 1,
            t_s: t,
            position_n: Default::default(),
            stride_n: Default::default(),
            stride_length_m: 0.0,
            stride_time_s: 0.0,
            motion: Default::default(),
            floor: 0,
            uncertainty: Default::default(),
        };
        shared.lock().unwrap().footfalls = vec![ff(1.0), ff(2.0)];
        let mut st = LiveState::default();
        refresh_from(&shared, &mut st);
        assert_eq!(st.footfalls.len(), 2);
        // The screen's copy keeps what it has; only the third comes across.
        st.footfalls[0].t_s = -1.0;
        shared.lock().unwrap().footfalls.push(ff(3.0));
        shared.lock().unwrap().snapshot.steps = 3;
        refresh_from(&shared, &mut st);
        let t: Vec<f64> = st.footfalls.iter().map(|f| f.t_s).collect();
        assert_eq!(t, [-1.0, 2.0, 3.0]);
        assert_eq!(st.snapshot.steps, 3);
        // A shorter log (a new session) replaces the copy.
        shared.lock().unwrap().footfalls = vec![ff(9.0)];
        refresh_from(&shared, &mut st);
        assert_eq!(st.footfalls.len(), 1);
    }
}
