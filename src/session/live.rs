//! A live session: one named thread owns the serial port, decodes the byte stream,
//! records every sample, and runs the navigation pipeline inline; the latest state is
//! published for the UI or the status lines.
//!
//! The link: blocking reads with a short timeout. A read of 0 bytes, a broken pipe, an
//! I/O error or a vanished device is a disconnect: the link goes to "lost" and the
//! same path is reopened with back-off (a USB adapter coming back). Navigation then
//! resumes with the time since the last sample as a gap, so the pipeline marks it.
//! No sample for `stale_after_s` while connected is "no data".

use std::io::Read;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use super::{
    LinkState, LinkStatus, LiveConfig, LiveState, Outbox, StateSource, is_recording,
    rate_from_timestamps, refresh_from,
};
use crate::imu::gnss_log::GnssLogWriter;
use crate::imu::protocol::Decoder;
use crate::imu::recorder::{ReservedRecording, SessionRecorder, utc_stamps};
use crate::imu::recording::{RecordingHeader, round_like_file};
use crate::nav::GnssFix;
use crate::nav::{ImuSample, NavConfig, Navigator};

/// Something that gives bytes: the serial port, or anything else in tests.
pub trait ByteSource: Send {
    fn read_bytes(&mut self, buf: &mut [u8]) -> std::io::Result<usize>;
}

impl<T: Read + Send + ?Sized> ByteSource for Box<T> {
    fn read_bytes(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        self.read(buf)
    }
}

/// Opens the byte source; called again after a disconnect.
pub type Opener = Box<dyn FnMut() -> std::io::Result<Box<dyn ByteSource>> + Send>;

/// The serial port at `cfg.port`.
pub fn serial_opener(cfg: &LiveConfig) -> Opener {
    let (port, baud, timeout) = (
        cfg.port.clone(),
        cfg.baud,
        Duration::from_millis(cfg.read_timeout_ms),
    );
    Box::new(move || {
        let p = serialport::new(&port, baud)
            .timeout(timeout)
            .open()
            .map_err(std::io::Error::from)?;
        Ok(Box::new(SerialSource(p)) as Box<dyn ByteSource>)
    })
}

struct SerialSource(Box<dyn serialport::SerialPort>);

impl ByteSource for SerialSource {
    fn read_bytes(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        self.0.read(buf)
    }
}

/// A running session; dropping it stops the thread.
pub struct LiveSession {
    shared: Arc<Mutex<LiveState>>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

/// Everything the session thread needs.
pub struct SessionSetup {
    pub live: LiveConfig,
    pub nav: NavConfig,
    pub opener: Opener,
    /// Where to record (None: no recording).
    pub record_dir: Option<PathBuf>,
    /// The team uplink, when the session transmits.
    pub uplink: Option<super::UplinkFeed>,
    /// The GNSS receiver beside the IMU, when there is one.
    pub gnss: Option<super::gnss::GnssUrl>,
    /// The no-motion alarm (`[alarm]`).
    pub alarm: crate::alarm::AlarmConfig,
    /// The walker's known points, for the post's check-in orders (None: not taken).
    pub points: Option<super::checkin::PointResolver>,
}

/// Samples whose timestamps tell the stream's rate before navigation starts.
const RATE_PROBE: usize = 64;

/// One sample into the recording (if there is one and it has not failed).
fn record(recorder: &mut Option<SessionRecorder>, link: &mut LinkStatus, s: &ImuSample) {
    if link.recording_error.is_some() {
        return;
    }
    if let Some(r) = recorder.as_mut()
        && let Err(e) = r.write(s)
    {
        recording_failed(link, &e);
        link.recorded_rows = r.durable_rows();
    }
}

/// Flushes the recording (at `Some(now)` if its last flush is `FLUSH_EVERY` old, at
/// once for `None`) and counts the rows the file holds.
fn flush_recording(
    recorder: &mut Option<SessionRecorder>,
    link: &mut LinkStatus,
    now: Option<Instant>,
) {
    let Some(r) = recorder.as_mut() else { return };
    if link.recording_error.is_none() {
        let flushed = match now {
            Some(t) => r.maybe_flush(t),
            None => r.flush(),
        };
        if let Err(e) = flushed {
            recording_failed(link, &e);
        }
    }
    link.recorded_rows = r.durable_rows();
}

/// The recording failed: said once in the log, shown until the end; the rows already
/// on disk stay counted.
fn recording_failed(link: &mut LinkStatus, e: &std::io::Error) {
    if link.recording_error.is_none() {
        tracing::error!("the recording failed: {e}");
        link.recording_error = Some(e.to_string());
    }
}

/// The fixes that came from the receiver: stamped with the IMU's time now (`now_t`;
/// none before the first sample, which has no time to stamp them with), recorded,
/// and handed to the navigation (held until it starts).
fn take_fixes(
    rx: &super::gnss::GnssReceiver,
    limiter: &mut super::gnss::FixLimiter,
    log: &mut Option<GnssLogWriter>,
    waiting: &mut Vec<GnssFix>,
    out: &mut super::Outbox,
    link: &mut LinkStatus,
    now_t: Option<f64>,
) {
    for mut f in rx.fixes() {
        let Some(t) = now_t else { continue };
        f.t_s = t;
        if !limiter.take(t) {
            continue;
        }
        if let Some(w) = log.as_mut()
            && link.recording_error.is_none()
            && let Err(e) = w.write(&f)
        {
            recording_failed(link, &e);
        }
        waiting.push(f);
    }
    if out.navigating() {
        for f in waiting.drain(..) {
            out.push_fix(f);
        }
    }
    let mut view = rx.view();
    view.recorded = log.as_ref().map_or(0, |w| w.fixes);
    view.burst_dropped = limiter.dropped;
    link.gnss = Some(view);
}

fn is_timeout(e: &std::io::Error) -> bool {
    use std::io::ErrorKind::*;
    matches!(e.kind(), TimedOut | WouldBlock | Interrupted)
}

impl LiveSession {
    pub fn start(setup: SessionSetup) -> std::io::Result<Self> {
        let SessionSetup {
            live,
            nav,
            mut opener,
            record_dir,
            uplink,
            gnss,
            alarm,
            points,
        } = setup;
        let axes = live
            .axes
            .matrix()
            .map_err(|m| std::io::Error::new(std::io::ErrorKind::InvalidInput, m))?;
        let imp = live.protocol.imp();
        let settings = live.protocol_settings();
        let mut header = RecordingHeader::new(
            live.rate_hz,
            imp.device(),
            &format!("pdr live --port {}", live.port),
        );
        header.has_mag = imp.has_mag(&settings);
        header.has_temp = imp.has_temp(&settings);
        let mut decoder: Box<dyn Decoder> = imp.decoder(&settings);
        // What a sample is rounded like (the header's columns; the rate comes later).
        let round_as = header.clone();
        let (stamp, iso) = utc_stamps(std::time::SystemTime::now());
        header.extra.push(("started".into(), iso));
        header.extra.push(("axes".into(), live.axes.0.join(",")));
        // The file is taken now; its header (with the rate the stream shows) is written
        // when the first samples have come.
        let mut reserved = match &record_dir {
            Some(d) => Some(ReservedRecording::create(d, &format!("pdr-{stamp}.csv"))?),
            None => None,
        };
        let mut recorder: Option<SessionRecorder> = None;
        // The fixes go beside the recording, on its clock, from the first one.
        let mut gnss_log = match (&gnss, &reserved) {
            (Some(_), Some(r)) => Some(GnssLogWriter::create_beside(r.path())?),
            _ => None,
        };
        let receiver = match gnss {
            Some(u) => Some(super::gnss::GnssReceiver::start(u)?),
            None => None,
        };
        // The keys, alarms and orders go beside the recording, on its clock.
        let events_log = reserved
            .as_ref()
            .map(|r| crate::imu::events_log::EventsLogWriter::beside(r.path()));
        let link = LinkStatus {
            recording: reserved.as_ref().map(|r| r.path().to_path_buf()),
            ..LinkStatus::new(LinkState::Connecting, "serial", &live.port, live.protocol)
        };
        let shared = Arc::new(Mutex::new(LiveState::new(link.clone())));
        let stop = Arc::new(AtomicBool::new(false));
        let (sh, st) = (Arc::clone(&shared), Arc::clone(&stop));
        let thread = std::thread::Builder::new()
            .name("pdr-link".into())
            .spawn(move || {
                let mut link = link;
                let mut out = Outbox::new(sh, alarm);
                out.set_uplink(uplink);
                out.set_points(points);
                if let Some(e) = events_log {
                    out.set_events_log(e);
                }
                // The first samples, until their timestamps have told the rate.
                let mut probe: Vec<ImuSample> = Vec::with_capacity(RATE_PROBE);
                let mut start = |probe: &mut Vec<ImuSample>,
                                 out: &mut Outbox,
                                 link: &mut LinkStatus,
                                 recorder: &mut Option<SessionRecorder>| {
                    let rate = match rate_from_timestamps(probe, live.rate_hz) {
                        Some(m) if (m - live.rate_hz).abs() > 0.1 * live.rate_hz => {
                            tracing::warn!(
                                "the stream runs at {m:.1} Hz, not live.rate_hz = {} Hz: navigating at {m:.1} Hz",
                                live.rate_hz
                            );
                            link.rate_mismatch = Some((m, live.rate_hz));
                            m
                        }
                        _ => live.rate_hz,
                    };
                    header.rate_hz = rate;
                    if let Some(r) = reserved.take() {
                        match r.start(header.clone()) {
                            Ok(r) => *recorder = Some(r),
                            Err(e) => recording_failed(link, &e),
                        }
                    }
                    out.start(Navigator::new(nav.clone(), rate));
                    for s in probe.drain(..) {
                        record(recorder, link, &s);
                        out.push(&s);
                    }
                };
                let mut decoded = Vec::new();
                let mut buf = vec![0u8; 4096];
                let mut backoff = live.reconnect_min_s;
                let started = Instant::now();
                let mut last_sample_host: Option<Instant> = None;
                let mut last_t_out: Option<f64> = None;
                // The device's time onto one forward timeline (reconnections, restarts).
                let mut clock = super::clock::DeviceClock::default();
                let mut timed: Vec<super::clock::Timed> = Vec::new();
                let mut connected_before = false;
                let mut gnss_waiting: Vec<GnssFix> = Vec::new();
                let mut gnss_limiter = super::gnss::FixLimiter::default();
                let stale = Duration::from_secs_f64(live.stale_after_s);
                'session: while !st.load(Ordering::Relaxed) {
                    let mut src = match opener() {
                        Ok(s) => s,
                        Err(e) => {
                            link.state = if connected_before {
                                LinkState::Lost
                            } else {
                                LinkState::Connecting
                            };
                            link.last_error = Some(format!("{}: {e}", live.port));
                            let until = Instant::now() + Duration::from_secs_f64(backoff);
                            loop {
                                // While away: the clock runs, the last sample ages, the
                                // rate is nothing.
                                link.session_s = started.elapsed().as_secs_f64();
                                link.last_sample_age_s = last_sample_host
                                    .map_or(f64::INFINITY, |h| h.elapsed().as_secs_f64());
                                link.rate_hz = 0.0;
                                out.maybe_publish(&link);
                                if st.load(Ordering::Relaxed) {
                                    break 'session;
                                }
                                if Instant::now() >= until {
                                    break;
                                }
                                std::thread::sleep(Duration::from_millis(20));
                            }
                            backoff = (backoff * 2.0).min(live.reconnect_max_s);
                            continue;
                        }
                    };
                    if connected_before {
                        link.reconnects += 1;
                        tracing::info!("{}: reconnected ({} so far)", live.port, link.reconnects);
                        decoder.restart();
                        // The clock continues from the last sample plus the time away.
                        clock.reconnected();
                    }
                    connected_before = true;
                    let connected_at = Instant::now();
                    backoff = live.reconnect_min_s;
                    link.state = LinkState::Connected;
                    link.last_error = None;
                    loop {
                        if st.load(Ordering::Relaxed) {
                            break 'session;
                        }
                        let now = Instant::now();
                        match src.read_bytes(&mut buf) {
                            Ok(0) => {
                                link.state = LinkState::Lost;
                                link.last_error = Some(format!("{}: end of stream", live.port));
                                tracing::warn!("{}: end of stream: link lost", live.port);
                                break;
                            }
                            Ok(n) => {
                                link.bytes += n as u64;
                                decoded.clear();
                                decoder.push(&buf[..n], &mut decoded);
                                let host_s = started.elapsed().as_secs_f64();
                                for d in decoded.drain(..) {
                                    let d = super::clock::Timed {
                                        sample: d.sample,
                                        saturated: d.saturated,
                                        host_s,
                                    };
                                    clock.push(d, &mut timed);
                                }
                                link.clock = clock.counters;
                                for d in timed.drain(..) {
                                    let (mut s, saturated) = (d.sample, d.saturated);
                                    s.gyro_rps = axes * s.gyro_rps;
                                    s.accel_mps2 = axes * s.accel_mps2;
                                    s.mag_ut = s.mag_ut.map(|m| axes * m);
                                    // Navigate on exactly what the recording holds, so
                                    // replaying it reproduces this track.
                                    let s = round_like_file(&s, &round_as);
                                    if out.navigating() {
                                        record(&mut recorder, &mut link, &s);
                                        out.push(&s);
                                    } else {
                                        probe.push(s);
                                        if probe.len() >= RATE_PROBE {
                                            start(&mut probe, &mut out, &mut link, &mut recorder);
                                        }
                                    }
                                    link.samples += 1;
                                    if saturated {
                                        link.saturated += 1;
                                    }
                                    last_t_out = Some(s.t_s);
                                    last_sample_host = Some(now);
                                }
                                if last_sample_host == Some(now) && link.state == LinkState::NoData
                                {
                                    link.state = LinkState::Connected;
                                }
                            }
                            Err(e) if is_timeout(&e) => {}
                            Err(e) => {
                                link.state = LinkState::Lost;
                                link.last_error = Some(format!("{}: {e}", live.port));
                                tracing::warn!("{}: {e}: link lost", live.port);
                                break;
                            }
                        }
                        let c = decoder.counters();
                        link.frames = c.frames;
                        link.bad_checksums = c.bad_checksums;
                        link.resyncs = c.resyncs;
                        link.dropped_packets = c.dropped;
                        link.garbled_lines = c.garbled;
                        link.last_sample_age_s =
                            last_sample_host.map_or(f64::INFINITY, |h| h.elapsed().as_secs_f64());
                        // Stale: nothing since the later of the last sample and the
                        // (re)connection.
                        let heard = last_sample_host.map_or(connected_at, |h| h.max(connected_at));
                        if link.state == LinkState::Connected && heard.elapsed() > stale {
                            link.state = LinkState::NoData;
                        }
                        out.update_rate(&mut link);
                        link.session_s = started.elapsed().as_secs_f64();
                        if let Some(rx) = &receiver {
                            take_fixes(
                                rx,
                                &mut gnss_limiter,
                                &mut gnss_log,
                                &mut gnss_waiting,
                                &mut out,
                                &mut link,
                                last_t_out.map(|t| {
                                    t + last_sample_host.map_or(0.0, |h| h.elapsed().as_secs_f64())
                                }),
                            );
                        }
                        flush_recording(&mut recorder, &mut link, Some(Instant::now()));
                        out.maybe_publish(&link);
                    }
                    out.publish(&link);
                }
                // Too few samples to tell the rate: the configured one.
                if !out.navigating() && !probe.is_empty() {
                    start(&mut probe, &mut out, &mut link, &mut recorder);
                }
                clock.drop_pending();
                link.clock = clock.counters;
                flush_recording(&mut recorder, &mut link, None);
                drop(recorder);
                // No sample ever came: no empty recording left behind.
                if let Some(r) = reserved.take() {
                    let p = r.path().to_path_buf();
                    drop(r);
                    if std::fs::remove_file(&p).is_ok() {
                        link.recording = None;
                    }
                    if let Some(g) = gnss_log.take() {
                        let gp = g.path().to_path_buf();
                        drop(g);
                        let _ = std::fs::remove_file(gp);
                    }
                    if let Some(e) = out.events_file() {
                        let _ = std::fs::remove_file(e);
                    }
                }
                out.finish();
                link.state = LinkState::Stopped;
                out.publish(&link);
            })?;
        Ok(Self {
            shared,
            stop,
            thread: Some(thread),
        })
    }

    /// Stops the thread (the recording is flushed) and returns the final state.
    pub fn stop(mut self) -> LiveState {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        StateSource::state(&self)
    }
}

impl Drop for LiveSession {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl StateSource for LiveSession {
    fn refresh(&self, st: &mut LiveState) {
        refresh_from(&self.shared, st);
    }
    fn recording(&self) -> bool {
        is_recording(&self.shared)
    }
    fn alarm_key(&self, k: super::AlarmKey) {
        super::push_alarm_key(&self.shared, k);
    }
    fn check_in(&self, a: super::CheckInAsk) {
        super::checkin::push_check_in(&self.shared, a);
    }
}
