//! Cursor on Target (CoT): each walker as a friendly ground unit on the TAK map (ATAK,
//! WinTAK, iTAK, TAK Server). Position reports are made from the same state messages
//! the team uplink sends ([`StateMessage`]), so a walker sending CoT itself (`pdr live
//! --cot URL`) and a command post sending for the whole team (`pdr team --cot URL`)
//! send the same events under the same uid.
//!
//! - [`CotConfig`]: `[cot]` in the config file.
//! - [`CotEmitter`]: which messages become events (one per footfall, at most one per
//!   `min_interval_s` of the walk's clock; one every third of `stale_s` while the
//!   walker stands), and the event's XML (TAK protocol version 0).
//! - [`sender`]: the connection to a TAK server or the mesh (TCP, TLS, UDP), on its
//!   own thread; the navigation thread never waits on it.

pub mod sender;

use std::collections::BTreeMap;
use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

use super::StateMessage;
use crate::nav::validate::{Invalid, check_range};

mod emergency;

pub use sender::{CotSender, CotState, CotView};

/// `[cot]` in the config file.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct CotConfig {
    /// `tcp://HOST:PORT` (a server's plain streaming input: FreeTAKServer 8087,
    /// OpenTAKServer 8088; a stock TAK Server has none), `tls://HOST:PORT` (8089, a
    /// stock TAK Server's one input: `ca_file`, `client_cert`, `client_key`), or
    /// `udp://HOST:PORT`
    /// (mesh SA, usually the multicast group 239.2.3.1:6969). Empty: nothing is sent.
    pub url: String,
    /// The name on the map; empty: the walker's name.
    pub callsign: String,
    /// The unit's uid, kept across sessions; empty: `pdr-TEAM-WALKER`.
    pub uid: String,
    /// TAK team colour and role (`__group`).
    pub group: String,
    pub role: String,
    /// CoT type: a friendly dismounted ground unit.
    #[serde(rename = "type")]
    pub cot_type: String,
    /// Events at most this often while walking, s of walk time.
    pub min_interval_s: f64,
    /// How long an event stays valid on the map, s (while the walker stands, one is
    /// sent every third of it).
    pub stale_s: f64,
    /// TLS: the CA of the server's certificate (empty: the system's roots), and this
    /// client's certificate and key (PEM).
    pub ca_file: String,
    pub client_cert: String,
    pub client_key: String,
    /// `udp://` to a multicast group: how many routers its datagrams may cross (1: this
    /// network only), and the IPv4 address of the interface they leave by ("": the
    /// system's choice, by its routes).
    pub multicast_ttl: u32,
    pub multicast_interface: String,
    /// Set by `pdr replay` (its speed; 0 as fast as it goes): the events are a
    /// replay's, never a live unit's (a uid and a callsign of their own, the remarks
    /// say so) and carry wall-clock times (the walk's clock over the speed from the
    /// first event, so none lies in the future). Not a config key.
    #[serde(skip)]
    pub replay_speed: Option<f64>,
}

/// The contact endpoint of a unit reached through the TAK server (ATAK lists a unit as
/// a contact only with an endpoint; `*:-1:stcp` is the server-routed one its own
/// clients send through a server).
pub const ENDPOINT: &str = "*:-1:stcp";

impl Default for CotConfig {
    fn default() -> Self {
        Self {
            url: String::new(),
            callsign: String::new(),
            uid: String::new(),
            group: "Cyan".into(),
            role: "Team Member".into(),
            cot_type: "a-f-G-U-C".into(),
            min_interval_s: 1.0,
            stale_s: 30.0,
            ca_file: String::new(),
            client_cert: String::new(),
            client_key: String::new(),
            multicast_ttl: 1,
            multicast_interface: String::new(),
            replay_speed: None,
        }
    }
}

/// Text that is an XML attribute value of ours: printable, bounded.
fn check_text(key: &str, v: &str, max: usize) -> Result<(), Invalid> {
    if v.chars().count() > max || v.chars().any(crate::files::is_unsafe_char) {
        return Err(Invalid::new(
            key,
            format!(
                "must be at most {max} characters, none of them control, bidirectional or non-characters"
            ),
        ));
    }
    Ok(())
}

impl CotConfig {
    pub fn enabled(&self) -> bool {
        !self.url.is_empty()
    }

    pub fn validate(&self) -> Result<(), Invalid> {
        let c = |e: Invalid| e.within("cot");
        check_range("min_interval_s", self.min_interval_s, 0.1..=3600.0).map_err(c)?;
        check_range("stale_s", self.stale_s, 3.0..=86_400.0).map_err(c)?;
        check_range("multicast_ttl", f64::from(self.multicast_ttl), 1.0..=255.0).map_err(c)?;
        if !self.multicast_interface.is_empty()
            && self
                .multicast_interface
                .parse::<std::net::Ipv4Addr>()
                .is_err()
        {
            return Err(Invalid::new(
                "cot.multicast_interface",
                "must be an interface's IPv4 address (\"\": the system's choice)",
            ));
        }
        for (k, v) in [
            ("callsign", &self.callsign),
            ("uid", &self.uid),
            ("group", &self.group),
            ("role", &self.role),
        ] {
            check_text(k, v, 64).map_err(c)?;
        }
        let type_ok = !self.cot_type.is_empty()
            && self
                .cot_type
                .split('-')
                .all(|p| !p.is_empty() && p.chars().all(|ch| ch.is_ascii_alphanumeric()));
        if !type_ok {
            return Err(Invalid::new(
                "cot.type",
                "must be a CoT type such as a-f-G-U-C",
            ));
        }
        if self.enabled() {
            sender::CotUrl::parse(&self.url).map_err(|m| Invalid::new("cot.url", m))?;
            if self.client_cert.is_empty() != self.client_key.is_empty() {
                return Err(Invalid::new(
                    "cot.client_cert",
                    "client_cert and client_key go together",
                ));
            }
        }
        Ok(())
    }
}

/// XML-escaped attribute text (our values are checked free of control characters).
fn esc(s: &str) -> String {
    crate::walk::export::xml_escape(s)
}

/// `9999999`: CoT's "unknown" for `ce`, `le` and `hae`.
pub const UNKNOWN: f64 = 9_999_999.0;
/// A circular Gaussian error's 90 % radius over its 95 % radius.
pub const CE90_PER_CE95: f64 =
    crate::nav::uncertainty::CE90_PER_DRMS / crate::nav::uncertainty::CE95_PER_DRMS;
/// A Gaussian's 90 % half interval over its 95 % one (1.6449 / 1.9600).
pub const LE90_PER_LE95: f64 = 1.644_854 / crate::nav::uncertainty::LE95_PER_SIGMA;

/// What one walker's last event was (for the rate, the course and the speed).
#[derive(Debug, Clone, Default)]
struct Last {
    /// Walk time, latitude and longitude of the last event.
    at: Option<(f64, f64, f64)>,
    course_deg: f64,
    /// While the unit is in distress: the walk time of the last emergency event.
    emergency_t: Option<f64>,
}

/// Turns state messages into CoT events. Pure: messages in, XML out.
#[derive(Debug, Clone)]
pub struct CotEmitter {
    cfg: CotConfig,
    last: BTreeMap<String, Last>,
    /// A replay's first message: its UTC time (s since 1970) and walk time.
    replay_anchor: Option<(f64, f64)>,
}

/// One event, with the uid it is for.
#[derive(Debug, Clone, PartialEq)]
pub struct CotEvent {
    pub uid: String,
    pub xml: String,
}

impl CotEmitter {
    pub fn new(cfg: &CotConfig) -> Self {
        Self {
            cfg: cfg.clone(),
            last: BTreeMap::new(),
            replay_anchor: None,
        }
    }

    /// The uid of a walker: the configured one for the walker that sends itself, else
    /// `pdr-TEAM-WALKER` (the same whoever sends it: walker or command post), and
    /// `pdr-WALKER` for a walker of no team (no gateway relays it).
    pub fn uid(&self, m: &StateMessage, own: bool) -> String {
        let base = if own && !self.cfg.uid.is_empty() {
            self.cfg.uid.clone()
        } else if m.team.is_empty() {
            format!("pdr-{}", m.walker)
        } else {
            format!("pdr-{}-{}", m.team, m.walker)
        };
        if self.is_replay(m) {
            format!("{base}-replay")
        } else {
            base
        }
    }

    /// An event's time: the message's own; a replay's, the wall clock's (the first
    /// message's time, then the walk's clock over the replay's speed).
    fn event_time(&mut self, m: &StateMessage) -> String {
        let Some(speed) = self.cfg.replay_speed else {
            return m.t_utc.clone();
        };
        let Some(utc) = crate::walk::time::parse_iso(&m.t_utc) else {
            return m.t_utc.clone();
        };
        let (u0, t0) = *self.replay_anchor.get_or_insert((utc, m.t_s));
        let since = if speed > 0.0 {
            ((m.t_s - t0) / speed).max(0.0)
        } else {
            0.0
        };
        crate::walk::time::iso_ms(u0 + since)
    }

    /// The event a state message calls for, if any. `own`: the walker sending its own
    /// (the configured callsign and uid apply); else a command post relaying it.
    pub fn on_state(&mut self, m: &StateMessage, own: bool) -> Option<CotEvent> {
        // Without latitude and longitude (no origin) nothing is invented.
        let (Some(lat), Some(lon)) = (m.lat, m.lon) else {
            return None;
        };
        let uid = self.uid(m, own);
        let last = self.last.entry(uid.clone()).or_default();
        let due = match last.at {
            None => true,
            Some((t, _, _)) => {
                let since = m.t_s - t;
                since < 0.0
                    || (m.kind == "footfall" && since >= self.cfg.min_interval_s)
                    || since >= self.cfg.stale_s / 3.0
            }
        };
        if !due {
            return None;
        }
        // Course and speed over the ground since the last event: the walked
        // direction (standing, the last course stands).
        let mut speed = 0.0;
        if let Some((t, plat, plon)) = last.at
            && m.t_s > t
        {
            let (e, n) = crate::walk::geo::east_north_m((plat, plon), (lat, lon));
            let d = e.hypot(n);
            speed = d / (m.t_s - t);
            if d > 0.2 {
                last.course_deg = e.atan2(n).to_degrees().rem_euclid(360.0);
            }
        }
        let course = last.course_deg;
        last.at = Some((m.t_s, lat, lon));
        let stale_s = self.cfg.stale_s;
        Some(CotEvent {
            xml: self.xml(m, &uid, own, (lat, lon), (course, speed), stale_s),
            uid,
        })
    }

    /// The walker signed off: its last position, stale at once (`stale` = `time`), so
    /// the map shows it as old, not live (ATAK times a marker from its arrival); the
    /// remarks say so. None without latitude and longitude.
    pub fn signed_off(&mut self, m: &StateMessage, own: bool) -> Option<CotEvent> {
        self.stale_now(m, own, "SIGNED OFF")
    }

    /// The walker went silent (nothing heard for `for_s`, or its link dropped: the
    /// broker's last will): its last position stale at once, the remarks saying so,
    /// until it is heard again.
    pub fn went_silent(&mut self, m: &StateMessage, for_s: f64, own: bool) -> Option<CotEvent> {
        self.stale_now(m, own, &format!("SILENT for {for_s:.0} s"))
    }

    /// The last position, stale at once, its remarks led by `why`.
    fn stale_now(&mut self, m: &StateMessage, own: bool, why: &str) -> Option<CotEvent> {
        let (Some(lat), Some(lon)) = (m.lat, m.lon) else {
            return None;
        };
        let uid = self.uid(m, own);
        let course = self.last.get(&uid).map_or(0.0, |l| l.course_deg);
        let mut ended = m.clone();
        ended.drift = format!("{why} (last known position) {}", m.drift);
        Some(CotEvent {
            xml: self.xml(&ended, &uid, own, (lat, lon), (course, 0.0), 0.0),
            uid,
        })
    }

    /// The walker's name on the map: the configured callsign for the walker that sends
    /// itself, else its walker name.
    fn callsign(&self, m: &StateMessage, own: bool) -> String {
        let name = if own && !self.cfg.callsign.is_empty() {
            self.cfg.callsign.clone()
        } else {
            m.walker.clone()
        };
        if self.is_replay(m) {
            format!("{name} (replay)")
        } else {
            name
        }
    }

    /// This session is a replay, or `m` is a replayed walker's (the post relays it).
    fn is_replay(&self, m: &StateMessage) -> bool {
        self.cfg.replay_speed.is_some() || m.replay
    }

    /// What the remarks say first: a replay (this one, or a walker's the post relays)
    /// says it is one.
    fn remarks_head(&self, m: &StateMessage) -> &'static str {
        if self.is_replay(m) {
            "REPLAY of a recorded walk, not a live position: "
        } else {
            ""
        }
    }

    /// An event's start, through its point: the XML header, `<event>` (its time the
    /// message's, stale `stale_s` after it) and `<point>`. The caller adds the detail.
    fn envelope(
        &mut self,
        m: &StateMessage,
        uid: &str,
        cot_type: &str,
        stale_s: f64,
        (lat, lon): (f64, f64),
    ) -> String {
        let time = self.event_time(m);
        let t = time.as_str();
        let stale = crate::walk::time::parse_iso(t)
            .map(|e| crate::walk::time::iso_ms(e + stale_s))
            .unwrap_or_else(|| t.to_string());
        let hae = m.alt_m.unwrap_or(UNKNOWN);
        // ce/le as ATAK reads them: the 90 % circle and the 90 % vertical interval
        // (ATAK shows `ce` as its CE90 and draws the circle so; MITRE's schema says
        // 1-sigma, but the screen responders look at is ATAK's). From the honest
        // uncertainty (ce95), converted for a circular Gaussian error; a message
        // without one (older pdr) gives the filter's 1-sigma as it always did.
        let ce = m
            .ce95_m
            .map_or(m.pos_sigma_m, |c| c * CE90_PER_CE95)
            .clamp(0.1, UNKNOWN);
        let le = m
            .le95_m
            .map(|l| l * LE90_PER_LE95)
            .or(m.z_sigma_m)
            .map_or(UNKNOWN, |z| z.clamp(0.1, UNKNOWN));
        let mut s = String::with_capacity(900);
        s.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\" standalone=\"yes\"?>\n");
        let _ = write!(
            s,
            "<event version=\"2.0\" uid=\"{}\" type=\"{}\" how=\"{}\" time=\"{t}\" start=\"{t}\" stale=\"{stale}\">",
            esc(uid),
            esc(cot_type),
            esc(m.how.as_deref().unwrap_or("m-n")),
        );
        let _ = write!(
            s,
            "<point lat=\"{lat:.8}\" lon=\"{lon:.8}\" hae=\"{hae:.2}\" ce=\"{ce:.2}\" le=\"{le:.2}\"/>"
        );
        s
    }

    fn xml(
        &mut self,
        m: &StateMessage,
        uid: &str,
        own: bool,
        (lat, lon): (f64, f64),
        (course, speed): (f64, f64),
        stale_s: f64,
    ) -> String {
        let callsign = self.callsign(m, own);
        let cot_type = self.cfg.cot_type.clone();
        let mut s = self.envelope(m, uid, &cot_type, stale_s, (lat, lon));
        let _ = write!(
            s,
            "<detail><contact callsign=\"{}\" endpoint=\"{ENDPOINT}\"/><__group name=\"{}\" role=\"{}\"/><track course=\"{course:.1}\" speed=\"{speed:.2}\"/><precisionlocation geopointsrc=\"DR\" altsrc=\"DR\"/>{}<remarks>{}pdr dead reckoning: steps {}, {:.1} m walked, {}, {}{}</remarks></detail></event>",
            esc(&callsign),
            esc(&self.cfg.group),
            esc(&self.cfg.role),
            // ATAK has no floor detail: pdr's own, beside the remarks, for a reader
            // that wants the number (ATAK shows the remarks, which say it in words).
            m.floor
                .map_or(String::new(), |f| format!("<__pdr floor=\"{f}\"/>")),
            self.remarks_head(m),
            m.steps,
            m.distance_m,
            esc(&m.drift),
            esc(&m.motion),
            m.floor.map_or(String::new(), |f| format!(", floor {f}")),
        );
        s
    }
}
