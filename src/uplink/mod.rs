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
mod composer;
mod connect;
pub mod cot;
mod events;
pub mod message;
pub mod orders;
pub mod queue;
pub mod rescue;
pub mod team;

use serde::{Deserialize, Serialize};

use crate::nav::validate::{Invalid, check_range};

pub use client::{Uplink, UplinkState, UplinkView};
pub use composer::Composer;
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
    /// The team's order key (at least 16 characters): set, the walker believes only the
    /// post's orders signed with it; empty, it believes any order on the post's topics
    /// (the broker's ACL then decides who may publish there).
    pub order_key: String,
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
            order_key: String::new(),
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
        check_order_key("uplink.order_key", &self.order_key)?;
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

/// An order key: empty, or at least [`message::MIN_ORDER_KEY`] characters.
pub(crate) fn check_order_key(key: &str, v: &str) -> Result<(), Invalid> {
    if v.is_empty() || v.len() >= message::MIN_ORDER_KEY {
        Ok(())
    } else {
        Err(Invalid::new(
            key,
            format!(
                "must be at least {} characters (or empty)",
                message::MIN_ORDER_KEY
            ),
        ))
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
