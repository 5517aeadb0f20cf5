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
mod connect;
pub mod cot;
mod events;
pub mod message;
pub mod orders;
pub mod queue;
pub mod team;

use serde::{Deserialize, Serialize};

use crate::nav::validate::{Invalid, check_range};
use crate::nav::{NavEvent, NavSnapshot, Pipeline};

pub use client::{Uplink, UplinkState, UplinkView};
pub use message::{MAX_MESSAGE_BYTES, Refusal, StateMessage, StatusMessage, check_name};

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

    /// The retained alert topic: the walker's last distress (or its clearing).
    pub fn alert_topic(&self) -> String {
        format!("{TOPIC_ROOT}/{}/{}/alert", self.team, self.walker)
    }
}

pub fn state_topic(team: &str, walker: &str) -> String {
    format!("{TOPIC_ROOT}/{team}/{walker}/state")
}

/// A broker address: `mqtt://[USER[:PASSWORD]@]HOST[:PORT]` (1883) or `mqtts://...`
/// (TLS, 8883). HOST is an IPv4 address, an IPv6 address in brackets, or a DNS name;
/// anything else is refused at once (never retried, never looked up).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BrokerUrl {
    pub host: String,
    pub port: u16,
    pub tls: bool,
    /// From the address's user information (percent-decoded), if it has any.
    pub username: Option<String>,
    pub password: Option<String>,
}

/// `%XX` decoded (user information may carry `@`, `:` and `/` so).
fn percent_decode(s: &str) -> Result<String, String> {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' {
            let hex = s
                .get(i + 1..i + 3)
                .and_then(|h| u8::from_str_radix(h, 16).ok())
                .ok_or("a % not followed by two hex digits")?;
            out.push(hex);
            i += 3;
        } else {
            out.push(b[i]);
            i += 1;
        }
    }
    String::from_utf8(out).map_err(|_| "not UTF-8 once decoded".to_string())
}

/// A DNS name: labels of letters, digits and '-', 1-63 characters each, 253 in all.
fn is_dns_name(h: &str) -> bool {
    h.len() <= 253
        && h.split('.').all(|l| {
            !l.is_empty()
                && l.len() <= 63
                && !l.starts_with('-')
                && !l.ends_with('-')
                && l.bytes().all(|c| c.is_ascii_alphanumeric() || c == b'-')
        })
}

impl BrokerUrl {
    pub fn parse(url: &str) -> Result<Self, String> {
        let q = || crate::files::quote(url);
        let (tls, rest) = if let Some(r) = url.strip_prefix("mqtts://") {
            (true, r)
        } else if let Some(r) = url.strip_prefix("mqtt://") {
            (false, r)
        } else {
            return Err(format!(
                "{} is not mqtt://HOST:PORT or mqtts://HOST:PORT",
                q()
            ));
        };
        let rest = rest.strip_suffix('/').unwrap_or(rest);
        if rest.contains(['/', '?', '#']) {
            return Err(format!("{} has a path: give mqtt://HOST:PORT", q()));
        }
        let (userinfo, hostport) = match rest.rsplit_once('@') {
            Some((u, h)) => (Some(u), h),
            None => (None, rest),
        };
        let (username, password) = match userinfo {
            Some(u) => {
                let (name, pw) = match u.split_once(':') {
                    Some((n, p)) => (n, Some(p)),
                    None => (u, None),
                };
                let dec = |x: &str| {
                    percent_decode(x).map_err(|e| format!("{}: the user information is {e}", q()))
                };
                let name = dec(name)?;
                if name.is_empty() {
                    return Err(format!("{} has an empty user name before '@'", q()));
                }
                (Some(name), pw.map(dec).transpose()?)
            }
            None => (None, None),
        };
        let default_port = if tls { 8883 } else { 1883 };
        let (host, port) =
            host_port(hostport, Some(default_port)).map_err(|e| format!("{}: {e}", q()))?;
        Ok(Self {
            host,
            port,
            tls,
            username,
            password,
        })
    }

    /// The login to use: the address's own, else the config's (none when neither).
    pub fn credentials(&self, cfg: &UplinkConfig) -> Option<(String, String)> {
        match &self.username {
            Some(u) => Some((u.clone(), self.password.clone().unwrap_or_default())),
            None if !cfg.username.is_empty() => Some((cfg.username.clone(), cfg.password.clone())),
            None => None,
        }
    }
}

/// `HOST[:PORT]`: an IPv4 address, an IPv6 address in brackets or a DNS name, and a
/// port (`default` when none is given; required when there is no default). Anything
/// else is refused here, at once, never looked up.
pub(crate) fn host_port(hostport: &str, default: Option<u16>) -> Result<(String, u16), String> {
    let need_port = || "no port: give HOST:PORT".to_string();
    if let Some(v6) = hostport.strip_prefix('[') {
        let (h, after) = v6
            .split_once(']')
            .ok_or("an IPv6 address needs its closing ']'")?;
        if h.parse::<std::net::Ipv6Addr>().is_err() {
            return Err(format!("[{h}] is not an IPv6 address"));
        }
        let port = match after {
            "" => default.ok_or_else(need_port)?,
            p => parse_port(p.strip_prefix(':').ok_or("text after ']'")?)?,
        };
        return Ok((h.to_string(), port));
    }
    let (h, port) = match hostport.split_once(':') {
        Some((h, p)) => (h, parse_port(p)?),
        None => (hostport, default.ok_or_else(need_port)?),
    };
    if h.is_empty() {
        return Err("no host".into());
    }
    let ipv4_like = h.bytes().all(|c| c.is_ascii_digit() || c == b'.');
    if ipv4_like && h.parse::<std::net::Ipv4Addr>().is_err() {
        return Err(format!("{h} is not an IPv4 address"));
    }
    if !ipv4_like && !is_dns_name(h) {
        return Err(format!(
            "{} is not a host name or an IP address",
            crate::files::quote(h)
        ));
    }
    Ok((h.to_string(), port))
}

fn parse_port(p: &str) -> Result<u16, String> {
    p.parse::<u16>()
        .ok()
        .filter(|p| *p > 0)
        .ok_or_else(|| format!("port {} is not 1-65535", crate::files::quote(p)))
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
    /// The walker's distress now (`alarm`, `mayday`), and an alert to send (it rose,
    /// or was cleared).
    alarm: Option<&'static str>,
    alert_due: bool,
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
            alarm: None,
            alert_due: false,
        }
    }

    /// The boot's alarm now: a distress rising (an alarm, a mayday) or ending sends an
    /// alert at once, and every message says the distress while it lasts.
    pub fn set_alarm(&mut self, level: crate::alarm::AlarmLevel) {
        let word = match level {
            crate::alarm::AlarmLevel::Alarm => Some("alarm"),
            crate::alarm::AlarmLevel::Mayday => Some("mayday"),
            _ => None,
        };
        if word != self.alarm {
            self.alert_due = true;
            self.alarm = word;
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
            started_utc: crate::walk::time::iso_ms(self.started_epoch_s),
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
        if self.alert_due {
            self.alert_due = false;
            let sn = p.snapshot();
            let t = p.time_s();
            let mut m = self.message(&sn, "alert", t, sn.steps, sn.distance_m, &sn.position_n);
            m.alarm = Some(self.alarm.unwrap_or("cleared").into());
            send(m);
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
                let m = StateMessage {
                    floor: Some(f.floor),
                    ..m
                };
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
        // A typed origin wins; else the one the walk's GNSS fixes fitted, once they have.
        let origin = self.origin.or(sn.gnss.georef.map(|g| g.origin));
        let geo = origin.map(|o| o.geodetic(&rel));
        StateMessage {
            walker: self.cfg.walker.clone(),
            team: self.cfg.team.clone(),
            session: self.session.clone(),
            seq: self.seq,
            kind: kind.into(),
            t_utc: crate::walk::time::iso_ms(self.started_epoch_s + (t_s - t0).max(0.0)),
            t_s,
            steps,
            distance_m,
            x_m: rel.x,
            y_m: rel.y,
            z_m: rel.z,
            heading_deg: sn.heading_rad.to_degrees(),
            pos_sigma_m: sn.drift.position_sigma_m,
            z_sigma_m: Some(sn.drift.vertical_sigma_m),
            drift: word,
            motion: sn.motion.to_string(),
            link: self.link_label.clone(),
            queued: self.queued,
            lat: geo.map(|g| g.0),
            lon: geo.map(|g| g.1),
            alt_m: geo.map(|g| g.2),
            how: Some(sn.gnss.cot_how(t_s).into()),
            floor: Some(sn.floor),
            alarm: self.alarm.map(String::from),
        }
    }
}

/// A session's name: its start (UTC, to the millisecond) and the process.
pub fn session_id(started_epoch_s: f64) -> String {
    format!(
        "{}-{}",
        crate::walk::time::iso_ms(started_epoch_s).replace([':', '.'], ""),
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
        // User information is a login, not part of the host.
        let u = BrokerUrl::parse("mqtt://user:p%40ss@127.0.0.1:1884").unwrap();
        assert_eq!(u.host, "127.0.0.1");
        assert_eq!(
            u.credentials(&UplinkConfig::default()),
            Some(("user".into(), "p@ss".into()))
        );
        let u = BrokerUrl::parse("mqtt://[::1]:1884").unwrap();
        assert_eq!((u.host.as_str(), u.port), ("::1", 1884));
        // Refused at once, never looked up as host names.
        for bad in [
            "mqtt://127.0.0.1:18840:1",
            "mqtt://127.0.0.1.5:1883",
            "mqtt://host name:1883",
            "mqtt://a_b:1883",
            "mqtt://@host",
            "mqtt://[::1",
            "mqtt://[zz]:1",
            "mqtt://host/path",
            "mqtt://u:%zz@host",
        ] {
            assert!(BrokerUrl::parse(bad).is_err(), "{bad}");
        }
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
