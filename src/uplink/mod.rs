//! The team uplink: each walker's state through an MQTT broker to a command post.
//!
//! Off unless a broker is configured (`--publish URL` or `[uplink] broker`): pdr is
//! passive and opens no network connection without one. When on, a message goes out
//! per footfall and a heartbeat each second while the walker stands, on
//! `pdr/v1/TEAM/WALKER/state` (JSON, [`StateMessage`]), QoS 1, with a retained
//! `pdr/v1/TEAM/WALKER/status` (`online` with the session's origin and start, and a
//! last will `offline`). Every message is first appended to a queue on disk
//! ([`queue::DiskQueue`]), so a broker outage, a radio dropout or a restart of pdr
//! loses nothing: the queue is delivered in order when the link returns. The client
//! runs on its own thread ([`client::Uplink`]); navigation only hands it messages
//! without waiting.
//!
//! The command post ([`team`]) subscribes to a team's topics and keeps every walker's
//! track, steps and drift word, de-duplicated by `(session, seq)`.

pub mod client;
pub mod queue;
pub mod team;

use serde::{Deserialize, Serialize};

use crate::nav::validate::{Invalid, check_range};
use crate::nav::{NavEvent, NavSnapshot, Pipeline};

pub use client::{Uplink, UplinkState, UplinkView};

/// The topic prefix and version of the message schema.
pub const TOPIC_ROOT: &str = "pdr/v1";

/// `[uplink]` in the config file.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct UplinkConfig {
    /// `mqtt://HOST:PORT` or `mqtts://HOST:PORT`; empty: no uplink (the default: pdr
    /// transmits nothing).
    pub broker: String,
    pub team: String,
    pub walker: String,
    /// Username and password (sent only over the connection to the broker; use
    /// mqtts:// off the local machine).
    pub username: String,
    pub password: String,
    /// PEM file of the certificate authority that signed the broker's certificate;
    /// empty: the system's roots.
    pub ca_file: String,
    /// PEM certificate and key of this walker, for certificate authentication.
    pub client_cert: String,
    pub client_key: String,
    /// Messages the queue on disk holds while the broker cannot be reached; when full
    /// the oldest are dropped (and counted on the screen): the newest state matters
    /// most to a command post.
    pub queue_max: u64,
    /// Heartbeat while no footfall comes, s.
    pub heartbeat_s: f64,
    /// MQTT keep-alive, s: a dead link is noticed within about 1.5 times this.
    pub keepalive_s: f64,
    /// After a replay, how long to wait for the broker to take what is queued, s (what
    /// is left stays on disk for the next session).
    pub drain_s: f64,
}

impl Default for UplinkConfig {
    fn default() -> Self {
        Self {
            broker: String::new(),
            team: String::new(),
            walker: String::new(),
            username: String::new(),
            password: String::new(),
            ca_file: String::new(),
            client_cert: String::new(),
            client_key: String::new(),
            queue_max: 100_000,
            heartbeat_s: 1.0,
            keepalive_s: 5.0,
            drain_s: 30.0,
        }
    }
}

/// A topic level: what MQTT and a file name both take.
fn check_name(key: &str, v: &str) -> Result<(), Invalid> {
    let ok = !v.is_empty()
        && v.len() <= 64
        && v.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
        && !v.starts_with('.');
    if ok {
        Ok(())
    } else {
        Err(Invalid::new(
            key,
            format!(
                "must be 1-64 letters, digits, '-', '_' or '.' (a topic level and a file name), got {}",
                crate::files::quote(v)
            ),
        ))
    }
}

impl UplinkConfig {
    pub fn enabled(&self) -> bool {
        !self.broker.is_empty()
    }

    pub fn validate(&self) -> Result<(), Invalid> {
        let up = |e: Invalid| e.within("uplink");
        check_range("heartbeat_s", self.heartbeat_s, 0.1..=3600.0).map_err(up)?;
        check_range("keepalive_s", self.keepalive_s, 1.0..=3600.0).map_err(up)?;
        check_range("drain_s", self.drain_s, 0.0..=86_400.0).map_err(up)?;
        if !(10..=100_000_000).contains(&self.queue_max) {
            return Err(Invalid::new(
                "uplink.queue_max",
                format!("must be within 10..100000000, got {}", self.queue_max),
            ));
        }
        if self.enabled() {
            BrokerUrl::parse(&self.broker).map_err(|m| Invalid::new("uplink.broker", m))?;
            check_name("team", &self.team).map_err(up)?;
            check_name("walker", &self.walker).map_err(up)?;
            if self.client_cert.is_empty() != self.client_key.is_empty() {
                return Err(Invalid::new(
                    "uplink.client_cert",
                    "client_cert and client_key go together",
                ));
            }
        } else {
            for (k, v) in [("team", &self.team), ("walker", &self.walker)] {
                if !v.is_empty() {
                    check_name(k, v).map_err(up)?;
                }
            }
        }
        Ok(())
    }

    pub fn state_topic(&self) -> String {
        state_topic(&self.team, &self.walker)
    }

    pub fn status_topic(&self) -> String {
        format!("{TOPIC_ROOT}/{}/{}/status", self.team, self.walker)
    }
}

pub fn state_topic(team: &str, walker: &str) -> String {
    format!("{TOPIC_ROOT}/{team}/{walker}/state")
}

/// A broker address: `mqtt://HOST[:PORT]` (1883) or `mqtts://HOST[:PORT]` (TLS, 8883).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BrokerUrl {
    pub host: String,
    pub port: u16,
    pub tls: bool,
}

impl BrokerUrl {
    pub fn parse(url: &str) -> Result<Self, String> {
        let (tls, rest) = if let Some(r) = url.strip_prefix("mqtts://") {
            (true, r)
        } else if let Some(r) = url.strip_prefix("mqtt://") {
            (false, r)
        } else {
            return Err(format!(
                "{} is not mqtt://HOST:PORT or mqtts://HOST:PORT",
                crate::files::quote(url)
            ));
        };
        let rest = rest.trim_end_matches('/');
        if rest.is_empty() || rest.starts_with(':') {
            return Err(format!("{} has no host", crate::files::quote(url)));
        }
        let (host, port) = match rest.rsplit_once(':') {
            Some((h, p)) if !h.is_empty() => (
                h,
                p.parse::<u16>()
                    .ok()
                    .filter(|p| *p > 0)
                    .ok_or_else(|| format!("port {} is not 1-65535", crate::files::quote(p)))?,
            ),
            _ => (rest, if tls { 8883 } else { 1883 }),
        };
        if host.is_empty() || host.contains('/') {
            return Err(format!("{} has no host", crate::files::quote(url)));
        }
        Ok(Self {
            host: host.trim_start_matches('[').trim_end_matches(']').into(),
            port,
            tls,
        })
    }
}

/// One walker's state, as sent on `pdr/v1/TEAM/WALKER/state`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StateMessage {
    pub walker: String,
    pub team: String,
    /// The session this message belongs to (its start, UTC, and the process): a
    /// restarted pdr is a new session, and `seq` starts again.
    pub session: String,
    /// Strictly increasing within the session, from 1.
    pub seq: u64,
    /// Why it was sent: "footfall" or "heartbeat".
    pub kind: String,
    pub t_utc: String,
    /// Time on the walk's clock, s.
    pub t_s: f64,
    pub steps: u64,
    pub distance_m: f64,
    pub x_m: f64,
    pub y_m: f64,
    pub z_m: f64,
    pub heading_deg: f64,
    pub pos_sigma_m: f64,
    /// The screen's drift word.
    pub drift: String,
    pub motion: String,
    pub link: String,
    /// Messages waiting in this walker's queue when this one was made.
    pub queued: u64,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub lat: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub lon: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub alt_m: Option<f64>,
}

/// The retained `pdr/v1/TEAM/WALKER/status`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StatusMessage {
    pub walker: String,
    pub team: String,
    /// "online"; "signed-off" when the session ended; "offline" (the last will) when
    /// the walker's pdr vanished without one.
    pub state: String,
    pub session: String,
    pub started_utc: String,
    /// "LAT,LON,ALT_M,HEADING_DEG" of the walk's start, when one is set.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub origin: Option<String>,
}

/// Turns the navigation loop's events into uplink messages: one per footfall, and a
/// heartbeat each `heartbeat_s` of the walk's clock without one. Pure: it reads the
/// pipeline and hands what it composes to `send`.
pub struct Composer {
    cfg: UplinkConfig,
    drift: crate::nav::drift::DriftThresholds,
    origin: Option<crate::walk::geo::Origin>,
    session: String,
    started_epoch_s: f64,
    /// The walk clock's first time, s (the UTC time of a message is the session's
    /// start plus the walk time since it).
    t0: Option<f64>,
    seq: u64,
    last_sent_t: f64,
    link_label: String,
    heard: crate::nav::drift::SourceHeard,
    queued: u64,
}

impl Composer {
    pub fn new(
        cfg: &UplinkConfig,
        drift: &crate::nav::drift::DriftThresholds,
        origin: Option<crate::walk::geo::Origin>,
        session: &str,
        started_epoch_s: f64,
    ) -> Self {
        Self {
            cfg: cfg.clone(),
            drift: *drift,
            origin,
            session: session.into(),
            started_epoch_s,
            t0: None,
            seq: 0,
            last_sent_t: f64::NEG_INFINITY,
            link_label: "connecting".into(),
            heard: Default::default(),
            queued: 0,
        }
    }

    /// How the session's link stands: its state's label, and whether the source is
    /// heard (the drift word says so, as on the screen).
    pub fn set_link(&mut self, label: &str, heard: crate::nav::drift::SourceHeard) {
        label.clone_into(&mut self.link_label);
        self.heard = heard;
    }

    /// The queue's length, reported in the messages.
    pub fn set_queued(&mut self, n: u64) {
        self.queued = n;
    }

    pub fn status(&self, state: &str) -> StatusMessage {
        StatusMessage {
            walker: self.cfg.walker.clone(),
            team: self.cfg.team.clone(),
            state: state.into(),
            session: self.session.clone(),
            started_utc: crate::walk::export::iso_ms(self.started_epoch_s),
            origin: self
                .origin
                .map(|o| format!("{},{},{},{}", o.lat_deg, o.lon_deg, o.alt_m, o.heading_deg)),
        }
    }

    /// After each sample: the messages its events (and the walk's clock) call for.
    pub fn on_sample(
        &mut self,
        events: &[NavEvent],
        p: &Pipeline,
        send: &mut dyn FnMut(StateMessage),
    ) {
        if !p.aligned() {
            return;
        }
        let mut footfalls = events
            .iter()
            .filter_map(|e| match e {
                NavEvent::Footfall(f) => Some(*f),
                _ => None,
            })
            .peekable();
        if footfalls.peek().is_some() {
            let sn = p.snapshot();
            let mut distance = sn.distance_m;
            let all: Vec<_> = footfalls.collect();
            // The odometer after each footfall of this sample (the last is the
            // snapshot's).
            let mut at = Vec::with_capacity(all.len());
            for f in all.iter().rev() {
                at.push(distance);
                distance -= f.stride_length_m;
            }
            at.reverse();
            for (f, d) in all.iter().zip(at) {
                let m = self.message(&sn, "footfall", f.t_s, f.step, d, &f.position_n);
                self.last_sent_t = f.t_s;
                send(m);
            }
            return;
        }
        let t = p.time_s();
        if t - self.last_sent_t >= self.cfg.heartbeat_s {
            let sn = p.snapshot();
            let m = self.message(&sn, "heartbeat", t, sn.steps, sn.distance_m, &sn.position_n);
            self.last_sent_t = t;
            send(m);
        }
    }

    fn message(
        &mut self,
        sn: &NavSnapshot,
        kind: &str,
        t_s: f64,
        steps: u64,
        distance_m: f64,
        p: &nalgebra::Vector3<f64>,
    ) -> StateMessage {
        self.seq += 1;
        let t0 = *self.t0.get_or_insert(sn.start_t_s);
        let (word, _) = crate::nav::drift::drift_word(sn, &self.heard, &self.drift);
        // The navigation frame starts at the walk's start: positions are relative to it.
        let rel = *p;
        let geo = self.origin.map(|o| o.geodetic(&rel));
        StateMessage {
            walker: self.cfg.walker.clone(),
            team: self.cfg.team.clone(),
            session: self.session.clone(),
            seq: self.seq,
            kind: kind.into(),
            t_utc: crate::walk::export::iso_ms(self.started_epoch_s + (t_s - t0).max(0.0)),
            t_s,
            steps,
            distance_m,
            x_m: rel.x,
            y_m: rel.y,
            z_m: rel.z,
            heading_deg: sn.heading_rad.to_degrees(),
            pos_sigma_m: sn.drift.position_sigma_m,
            drift: word,
            motion: sn.motion.to_string(),
            link: self.link_label.clone(),
            queued: self.queued,
            lat: geo.map(|g| g.0),
            lon: geo.map(|g| g.1),
            alt_m: geo.map(|g| g.2),
        }
    }
}

/// A session's name: its start (UTC, to the millisecond) and the process.
pub fn session_id(started_epoch_s: f64) -> String {
    format!(
        "{}-{}",
        crate::walk::export::iso_ms(started_epoch_s).replace([':', '.'], ""),
        std::process::id()
    )
}

/// Seconds since the Unix epoch now.
pub fn now_epoch_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn broker_urls() {
        let u = BrokerUrl::parse("mqtt://127.0.0.1:1884").unwrap();
        assert_eq!((u.host.as_str(), u.port, u.tls), ("127.0.0.1", 1884, false));
        let u = BrokerUrl::parse("mqtts://broker.example").unwrap();
        assert_eq!((u.port, u.tls), (8883, true));
        assert!(BrokerUrl::parse("http://x").is_err());
        assert!(BrokerUrl::parse("mqtt://x:0").is_err());
        assert!(BrokerUrl::parse("mqtt://:80").is_err());
    }

    #[test]
    fn names_are_topic_levels() {
        assert!(check_name("team", "alpha-1").is_ok());
        for bad in ["", "a/b", "+", "#", "..", "a b"] {
            assert!(check_name("team", bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn a_message_per_footfall_and_heartbeats_while_standing() {
        let (h, rec) = crate::imu::recording::parse_pdr_recording(
            include_str!("../../assets/demo/walk.csv"),
            std::path::Path::new("demo.csv"),
        )
        .unwrap();
        let cfg = UplinkConfig {
            broker: "mqtt://127.0.0.1:1".into(),
            team: "t".into(),
            walker: "w".into(),
            ..UplinkConfig::default()
        };
        let mut c = Composer::new(&cfg, &Default::default(), None, "s", 0.0);
        let mut nav = crate::nav::Navigator::new(Default::default(), h.rate_hz);
        let mut out = Vec::new();
        for s in &rec.samples {
            let ev = nav.push(s).to_vec();
            c.on_sample(&ev, nav.pipeline(), &mut |m| out.push(m));
        }
        let ev = nav.finish().to_vec();
        c.on_sample(&ev, nav.pipeline(), &mut |m| out.push(m));
        let steps = nav.pipeline().steps();
        let falls: Vec<_> = out.iter().filter(|m| m.kind == "footfall").collect();
        assert_eq!(falls.len() as u64, steps);
        assert!(falls.windows(2).all(|w| w[1].steps == w[0].steps + 1));
        assert!(out.windows(2).all(|w| w[1].seq == w[0].seq + 1));
        assert_eq!(out[0].seq, 1);
        // The demo stands 10 s between laps: heartbeats then, about one a second.
        let beats = out.iter().filter(|m| m.kind == "heartbeat").count();
        assert!(beats >= 15, "{beats} heartbeats");
        let last = falls.last().unwrap();
        assert!((last.distance_m - nav.pipeline().distance_m()).abs() < 1e-9);
    }
}
