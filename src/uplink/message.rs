//! The messages on the team's topics, and what a receiver checks before it stores,
//! shows or exports one. Anyone who can publish to the broker can send anything; a
//! message is believed only when it is well formed, its numbers and strings are
//! within what pdr ever sends, and it says it is from the walker (and team) whose
//! topic it came on. The command post and the debrief apply the same checks.

use serde::{Deserialize, Serialize};

use super::TOPIC_ROOT;
use crate::nav::validate::Invalid;
use crate::walk::geo::Origin;

/// The largest message a receiver takes, bytes (pdr's own are under 1 KiB).
pub const MAX_MESSAGE_BYTES: usize = 16 * 1024;

/// The longest free-text field (the drift word with its reason), characters.
const MAX_TEXT: usize = 160;
/// The longest session id, characters.
const MAX_SESSION: usize = 64;
/// The largest seq believed: JSON numbers are exact below 2^53.
pub const MAX_SEQ: u64 = 1 << 53;
/// Local positions and distances within this of the start, m (two days at a run).
const MAX_LOCAL_M: f64 = 1e6;

/// Why a message was not believed (counted by the receiver under [`Refusal::reason`]).
#[derive(Debug, Clone, PartialEq)]
pub enum Refusal {
    /// Larger than [`MAX_MESSAGE_BYTES`].
    Oversized(usize),
    /// Not on `pdr/v1/TEAM/WALKER/state|status`, or another team's.
    Topic(String),
    /// Not JSON of the message's shape.
    Unreadable(String),
    /// Its `walker` or `team` is not its topic's.
    Forged(String),
    /// A field out of range, or a string with control characters.
    Invalid(String),
}

impl Refusal {
    /// The counter it goes under.
    pub fn reason(&self) -> &'static str {
        match self {
            Refusal::Oversized(_) => "oversized",
            Refusal::Topic(_) => "topic",
            Refusal::Unreadable(_) => "unreadable",
            Refusal::Forged(_) => "forged",
            Refusal::Invalid(_) => "invalid",
        }
    }
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Refusal::Oversized(n) => write!(f, "{n} bytes, over the {MAX_MESSAGE_BYTES} taken"),
            Refusal::Topic(t)
            | Refusal::Unreadable(t)
            | Refusal::Forged(t)
            | Refusal::Invalid(t) => f.write_str(t),
        }
    }
}

/// A topic level: what MQTT and a file name both take.
pub fn check_name(key: &str, v: &str) -> Result<(), Invalid> {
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

/// What a topic says: its team, its walker, and whether it carries state, status or
/// alerts (the retained `alert`: a walker's last distress, or its clearing).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TopicKind {
    State,
    Status,
    Alert,
}

/// Splits `pdr/v1/TEAM/WALKER/state|status|alert`; the names must be what a walker's config
/// may hold.
pub fn parse_topic(topic: &str) -> Result<(&str, &str, TopicKind), Refusal> {
    let bad = || Refusal::Topic(format!("topic {}", crate::files::quote(topic)));
    let rest = topic
        .strip_prefix(TOPIC_ROOT)
        .and_then(|r| r.strip_prefix('/'))
        .ok_or_else(bad)?;
    let mut it = rest.split('/');
    let (Some(team), Some(walker), Some(kind), None) = (it.next(), it.next(), it.next(), it.next())
    else {
        return Err(bad());
    };
    let kind = match kind {
        "state" => TopicKind::State,
        "status" => TopicKind::Status,
        "alert" => TopicKind::Alert,
        _ => return Err(bad()),
    };
    if check_name("team", team).is_err() || check_name("walker", walker).is_err() {
        return Err(bad());
    }
    Ok((team, walker, kind))
}

/// A string a receiver may store and show: at most `max` characters, none of them
/// unsafe ([`crate::files::is_unsafe_char`]: no escape sequence reaches a terminal, no
/// row is reordered, no XML is broken).
fn check_text(what: &str, v: &str, max: usize) -> Result<(), Refusal> {
    if v.chars().count() > max {
        return Err(Refusal::Invalid(format!(
            "{what} is longer than {max} characters"
        )));
    }
    if v.chars().any(crate::files::is_unsafe_char) {
        return Err(Refusal::Invalid(format!(
            "{what} holds control, bidirectional or non-characters"
        )));
    }
    Ok(())
}

fn check_num(what: &str, v: f64, lo: f64, hi: f64) -> Result<(), Refusal> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(())
    } else {
        // 1e308 as 1e308, not its 309 digits.
        let v = if v.is_finite() && v.abs() < 1e9 {
            format!("{v}")
        } else {
            format!("{v:e}")
        };
        Err(Refusal::Invalid(format!(
            "{what} {v} is not within {lo}..{hi}"
        )))
    }
}

fn check_source(team: &str, walker: &str, m_team: &str, m_walker: &str) -> Result<(), Refusal> {
    if m_walker != walker || m_team != team {
        return Err(Refusal::Forged(format!(
            "a message of {}/{} on {team}/{walker}'s topic",
            crate::files::quote(m_team),
            crate::files::quote(m_walker)
        )));
    }
    Ok(())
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
    /// The filter's vertical 1-sigma, m (from pdr 0.1 on; absent in older messages).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub z_sigma_m: Option<f64>,
    /// The honest horizontal 95 % radius, m: the filter's figure plus what it does not
    /// model, and the origin's own error with latitude and longitude (absent in older
    /// messages).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub ce95_m: Option<f64>,
    /// The honest vertical 95 % half interval, m.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub le95_m: Option<f64>,
    /// A replay of a recorded walk, not a live position (absent: live).
    #[serde(skip_serializing_if = "std::ops::Not::not", default)]
    pub replay: bool,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub lat: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub lon: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub alt_m: Option<f64>,
    /// How the position was made, as CoT says it: `m-n` navigation alone, `m-g-n`
    /// navigation with GNSS (absent in older messages: `m-n`).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub how: Option<String>,
    /// The storey the walker is on (0 the start's, or counted from the configured
    /// start floor; absent in older messages).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub floor: Option<i32>,
    /// The walker's distress, while there is one: `alarm` (no motion, the boot's
    /// alarm) or `mayday` (called); on an `alert` message also `cleared` (the walker
    /// cancelled it). Absent otherwise.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub alarm: Option<String>,
    /// On an `answer` message: the id of the post's order the walker answers (a roll
    /// call) or acknowledges (an evacuation).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub answer: Option<String>,
}

/// The distress words a message may carry (`cleared` only on an alert).
pub const ALARM_WORDS: [&str; 3] = ["alarm", "mayday", "cleared"];

/// The floors a state message may carry.
pub use crate::nav::floors::FLOOR_RANGE;

/// The `how` codes a state message may carry.
pub const HOW_CODES: [&str; 3] = ["m-n", "m-g-n", "m-g"];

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

impl StateMessage {
    /// A state message from `payload`, believed only if it is from `team`/`walker` (its
    /// topic's) and within range (see the module docs).
    pub fn receive(team: &str, walker: &str, payload: &[u8]) -> Result<Self, Refusal> {
        if payload.len() > MAX_MESSAGE_BYTES {
            return Err(Refusal::Oversized(payload.len()));
        }
        let m: StateMessage =
            serde_json::from_slice(payload).map_err(|e| Refusal::Unreadable(e.to_string()))?;
        check_source(team, walker, &m.team, &m.walker)?;
        m.check()?;
        Ok(m)
    }

    /// [`StateMessage::receive`] for a message on a topic of `kind`: an alert topic
    /// carries alerts, a state topic everything else.
    pub fn receive_on(
        kind: TopicKind,
        team: &str,
        walker: &str,
        payload: &[u8],
    ) -> Result<Self, Refusal> {
        let m = Self::receive(team, walker, payload)?;
        if (kind == TopicKind::Alert) != (m.kind == "alert") {
            return Err(Refusal::Invalid(format!(
                "a {} message on the {} topic",
                crate::files::quote(&m.kind),
                if kind == TopicKind::Alert {
                    "alert"
                } else {
                    "state"
                }
            )));
        }
        Ok(m)
    }

    /// Every field within what pdr sends.
    pub fn check(&self) -> Result<(), Refusal> {
        check_text("session", &self.session, MAX_SESSION)?;
        if self.session.is_empty() {
            return Err(Refusal::Invalid("session is empty".into()));
        }
        if self.seq == 0 || self.seq > MAX_SEQ {
            return Err(Refusal::Invalid(format!(
                "seq {} is not within 1..2^53",
                self.seq
            )));
        }
        check_text("kind", &self.kind, 16)?;
        if crate::walk::time::parse_iso(&self.t_utc).is_none() {
            return Err(Refusal::Invalid(format!(
                "t_utc {} is not a UTC time",
                crate::files::quote(&self.t_utc)
            )));
        }
        check_num("t_s", self.t_s, -1e7, 1e7)?;
        if self.steps > 1_000_000_000 || self.queued > 1_000_000_000 {
            return Err(Refusal::Invalid("steps or queued over 1e9".into()));
        }
        check_num("distance_m", self.distance_m, 0.0, 1e7)?;
        for (k, v) in [("x_m", self.x_m), ("y_m", self.y_m), ("z_m", self.z_m)] {
            check_num(k, v, -MAX_LOCAL_M, MAX_LOCAL_M)?;
        }
        check_num("heading_deg", self.heading_deg, -720.0, 720.0)?;
        check_num("pos_sigma_m", self.pos_sigma_m, 0.0, 1e7)?;
        for (k, v) in [("ce95_m", self.ce95_m), ("le95_m", self.le95_m)] {
            if let Some(v) = v {
                check_num(k, v, 0.0, 1e7)?;
            }
        }
        if let Some(z) = self.z_sigma_m {
            check_num("z_sigma_m", z, 0.0, 1e7)?;
        }
        check_text("drift", &self.drift, MAX_TEXT)?;
        check_text("motion", &self.motion, 32)?;
        check_text("link", &self.link, 32)?;
        if let Some(v) = self.lat {
            check_num("lat", v, -90.0, 90.0)?;
        }
        if let Some(v) = self.lon {
            check_num("lon", v, -180.0, 180.0)?;
        }
        if let Some(v) = self.alt_m {
            check_num("alt_m", v, -12_000.0, 100_000.0)?;
        }
        if self.lat.is_some() != self.lon.is_some() {
            return Err(Refusal::Invalid(
                "lat without lon, or lon without lat".into(),
            ));
        }
        if let Some(f) = self.floor
            && !FLOOR_RANGE.contains(&f)
        {
            return Err(Refusal::Invalid(format!(
                "floor {f} is not within {}..{}",
                FLOOR_RANGE.start(),
                FLOOR_RANGE.end()
            )));
        }
        if let Some(a) = &self.alarm
            && (!ALARM_WORDS.contains(&a.as_str()) || (a == "cleared" && self.kind != "alert"))
        {
            return Err(Refusal::Invalid(format!(
                "alarm {} is not alarm or mayday (or cleared, on an alert)",
                crate::files::quote(a)
            )));
        }
        if let Some(a) = &self.answer {
            check_text("answer", a, MAX_SESSION + 16)?;
        }
        if (self.kind == "answer") != self.answer.is_some() {
            return Err(Refusal::Invalid("an answer is a message of its own".into()));
        }
        if self.kind == "alert" && self.alarm.is_none() {
            return Err(Refusal::Invalid("an alert without its alarm".into()));
        }
        if let Some(h) = &self.how
            && !HOW_CODES.contains(&h.as_str())
        {
            return Err(Refusal::Invalid(format!(
                "how {:?} is not one of {}",
                crate::files::quote(h),
                HOW_CODES.join(", ")
            )));
        }
        Ok(())
    }

    /// The message's time, s since 1970 (checked when received).
    pub fn epoch_s(&self) -> f64 {
        crate::walk::time::parse_iso(&self.t_utc).unwrap_or(0.0)
    }
}

impl StatusMessage {
    /// A status from `payload`, believed as [`StateMessage::receive`] believes a state.
    pub fn receive(team: &str, walker: &str, payload: &[u8]) -> Result<Self, Refusal> {
        if payload.len() > MAX_MESSAGE_BYTES {
            return Err(Refusal::Oversized(payload.len()));
        }
        let s: StatusMessage =
            serde_json::from_slice(payload).map_err(|e| Refusal::Unreadable(e.to_string()))?;
        check_source(team, walker, &s.team, &s.walker)?;
        if !matches!(s.state.as_str(), "online" | "signed-off" | "offline") {
            return Err(Refusal::Invalid(format!(
                "state {} is not online, signed-off or offline",
                crate::files::quote(&s.state)
            )));
        }
        check_text("session", &s.session, MAX_SESSION)?;
        if crate::walk::time::parse_iso(&s.started_utc).is_none() {
            return Err(Refusal::Invalid("started_utc is not a UTC time".into()));
        }
        if let Some(o) = &s.origin {
            check_text("origin", o, 96)?;
            Origin::parse(o).map_err(|e| Refusal::Invalid(format!("origin: {e}")))?;
        }
        Ok(s)
    }

    /// The origin it names, if any.
    pub fn origin(&self) -> Option<Origin> {
        self.origin.as_deref().and_then(|o| Origin::parse(o).ok())
    }
}

/// The level of the command post's own topics under a team: no walker can be named so
/// (a walker's name cannot start with '.').
pub const POST_LEVEL: &str = ".post";

/// The orders a post gives.
pub const ORDERS: [&str; 5] = ["evacuate", "roll-call", "ack-mayday", "check-in", "way"];

/// An order from the command post, retained on `pdr/v1/TEAM/.post/order/ORDER`: the
/// latest of each kind stays for a walker who joins later.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OrderMessage {
    pub team: String,
    /// Unique among the post's orders (its session and a count).
    pub id: String,
    /// `evacuate`, `roll-call`, `ack-mayday` (the post has the walker's distress) or
    /// `check-in` (the post says where one walker is: the known point named in `note`,
    /// from the walker's own points file) or `way` (the way to a walker who is down,
    /// for one rescuer: [`crate::uplink::rescue::WayPlan`]).
    pub order: String,
    /// The walkers it is for; empty: all of the team.
    #[serde(default)]
    pub to: Vec<String>,
    pub t_utc: String,
    /// Free text the post adds ("by the east stairs").
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub note: String,
    /// A `way` order's way.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub way: Option<crate::uplink::rescue::WayPlan>,
    /// HMAC-SHA256 (hex) of the order without it, under the team's order key, when
    /// the post has one (`team.order_key`; walkers with `uplink.order_key` believe
    /// only orders it signed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mac: Option<String>,
}

/// The shortest order key taken, bytes.
pub const MIN_ORDER_KEY: usize = 16;

/// The topic of an order of this kind.
pub fn order_topic(team: &str, order: &str) -> String {
    format!("{TOPIC_ROOT}/{team}/{POST_LEVEL}/order/{order}")
}

impl OrderMessage {
    /// The bytes a MAC covers: the order as JSON, without its MAC.
    fn signed_bytes(&self) -> Vec<u8> {
        let bare = OrderMessage {
            mac: None,
            ..self.clone()
        };
        serde_json::to_vec(&bare).unwrap_or_default()
    }

    /// Signs the order with the team's order key.
    pub fn sign(&mut self, key: &str) {
        let k = ring::hmac::Key::new(ring::hmac::HMAC_SHA256, key.as_bytes());
        let tag = ring::hmac::sign(&k, &self.signed_bytes());
        self.mac = Some(tag.as_ref().iter().map(|b| format!("{b:02x}")).collect());
    }

    /// Whether the order is signed with `key` (compared in constant time).
    pub fn signed_with(&self, key: &str) -> bool {
        let Some(mac) = &self.mac else { return false };
        let bytes: Option<Vec<u8>> = (0..mac.len())
            .step_by(2)
            .map(|i| {
                mac.get(i..i + 2)
                    .and_then(|h| u8::from_str_radix(h, 16).ok())
            })
            .collect();
        let Some(bytes) = bytes.filter(|b| b.len() == 32) else {
            return false;
        };
        let k = ring::hmac::Key::new(ring::hmac::HMAC_SHA256, key.as_bytes());
        ring::hmac::verify(&k, &self.signed_bytes(), &bytes).is_ok()
    }

    /// [`OrderMessage::receive`], and with a team order key, only what it signed.
    pub fn receive_signed(
        team: &str,
        topic: &str,
        payload: &[u8],
        key: &str,
    ) -> Result<Self, Refusal> {
        let o = Self::receive(team, topic, payload)?;
        if !key.is_empty() && !o.signed_with(key) {
            return Err(Refusal::Forged(format!(
                "a {} order not signed with the team's order key",
                crate::files::quote(&o.order)
            )));
        }
        Ok(o)
    }

    /// An order from `payload` on `topic`, believed only on the post's order topic of
    /// its own kind and team, with every field within what a post sends.
    pub fn receive(team: &str, topic: &str, payload: &[u8]) -> Result<Self, Refusal> {
        if payload.len() > MAX_MESSAGE_BYTES {
            return Err(Refusal::Oversized(payload.len()));
        }
        let o: OrderMessage =
            serde_json::from_slice(payload).map_err(|e| Refusal::Unreadable(e.to_string()))?;
        if !ORDERS.contains(&o.order.as_str()) {
            return Err(Refusal::Invalid(format!(
                "order {} is not one of {}",
                crate::files::quote(&o.order),
                ORDERS.join(", ")
            )));
        }
        if topic != order_topic(team, &o.order) || o.team != team {
            return Err(Refusal::Forged(format!(
                "a {} order of team {} on {}",
                crate::files::quote(&o.order),
                crate::files::quote(&o.team),
                crate::files::quote(topic)
            )));
        }
        check_text("id", &o.id, MAX_SESSION + 16)?;
        check_text("note", &o.note, MAX_TEXT)?;
        if let Some(m) = &o.mac {
            check_text("mac", m, 64)?;
        }
        if o.to.len() > 1000 {
            return Err(Refusal::Invalid("an order for over 1000 walkers".into()));
        }
        for w in &o.to {
            check_name("to", w).map_err(|e| Refusal::Invalid(e.to_string()))?;
        }
        if crate::walk::time::parse_iso(&o.t_utc).is_none() {
            return Err(Refusal::Invalid("t_utc is not a UTC time".into()));
        }
        // A way order is for one rescuer (not the walker it leads to), with its way.
        match (&o.way, o.order == "way") {
            (Some(w), true) if o.to.len() == 1 && o.to[0] != w.walker => {
                w.check().map_err(Refusal::Invalid)?
            }
            (None, false) => {}
            _ => return Err(Refusal::Invalid("a way order is for one walker, not the one it leads to, and carries a way; no other order does".into())),
        }
        if o.order == "check-in" && (o.to.len() != 1 || o.note.trim().is_empty()) {
            return Err(Refusal::Invalid(
                "a check-in order is for one walker and names the point".into(),
            ));
        }
        Ok(o)
    }

    /// Whether it is for `walker`.
    pub fn is_for(&self, walker: &str) -> bool {
        self.to.is_empty() || self.to.iter().any(|w| w == walker)
    }

    /// In words for a walker's screen: "EVACUATE (by the east stairs)".
    pub fn words(&self) -> String {
        let to = self.way.as_ref().map_or("", |w| w.walker.as_str());
        let way = format!("WAY TO {to}: the post sends you the way to them");
        let what = match self.order.as_str() {
            "way" => way.as_str(),
            "evacuate" => "EVACUATE",
            "roll-call" => "ROLL CALL (PAR): answer",
            "check-in" => "CHECK-IN: the post says you are at",
            _ => "the post has your MAYDAY",
        };
        if self.note.is_empty() {
            what.to_string()
        } else {
            format!("{what} ({})", self.note)
        }
    }
}
