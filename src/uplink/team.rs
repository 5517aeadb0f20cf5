//! The command post: a team's messages from the broker, every walker's track and
//! state, de-duplicated by `(session, seq)`; alarms for a walker gone silent or whose
//! track is unreliable; the record of every message for the debrief, and the team's
//! walks exported into one file.

use std::collections::{BTreeMap, HashSet};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use rumqttc::{AsyncClient, Event, MqttOptions, Packet, QoS};
use serde::{Deserialize, Serialize};

use super::{BrokerUrl, StateMessage, StatusMessage, TOPIC_ROOT, UplinkConfig};
use crate::walk::geo::Origin;

/// `[team]` in the config file: the command post.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct TeamConfig {
    /// A walker with no message for this long is silent (an alarm), s.
    pub silent_after_s: f64,
    /// The post's MQTT client id; empty: `pdr-post-TEAM-HOST`. The broker keeps the
    /// post's subscription under it while the post is away (a persistent session), so
    /// nothing published meanwhile is lost; two posts of one team need two ids.
    pub client_id: String,
}

impl Default for TeamConfig {
    fn default() -> Self {
        Self {
            silent_after_s: 5.0,
            client_id: String::new(),
        }
    }
}

impl TeamConfig {
    pub fn validate(&self) -> Result<(), crate::nav::validate::Invalid> {
        crate::nav::validate::check_range(
            "team.silent_after_s",
            self.silent_after_s,
            0.5..=3600.0,
        )?;
        if self.client_id.len() > 128 {
            return Err(crate::nav::validate::Invalid::new(
                "team.client_id",
                "must be at most 128 characters",
            ));
        }
        Ok(())
    }
}

/// One walker as the command post sees it.
#[derive(Debug, Clone)]
pub struct WalkerBoard {
    pub name: String,
    /// The latest message (by arrival, duplicates left out).
    pub last: StateMessage,
    /// Positions (east/x, north/y in the shared frame, m), one per message.
    pub track: Vec<(f64, f64)>,
    /// When the last message came (seconds on the post's clock).
    pub last_rx_s: f64,
    /// The retained status: online (true), offline (false: the last will), signed
    /// off (None again, with `signed_off`).
    pub online: Option<bool>,
    pub signed_off: bool,
    pub origin: Option<String>,
    /// Unique messages.
    pub messages: u64,
    /// Messages of the current session skipped in `seq` (lost on the way, or still
    /// to come out of order).
    pub missing: u64,
    seen: HashSet<(String, u64)>,
    last_seq: std::collections::HashMap<String, u64>,
}

/// Why a walker needs attention.
#[derive(Debug, Clone, PartialEq)]
pub enum Alarm {
    Silent(f64),
    Offline,
    Unreliable(String),
}

impl std::fmt::Display for Alarm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Alarm::Silent(s) => write!(f, "SILENT {s:.0} s"),
            Alarm::Offline => f.write_str("OFFLINE"),
            Alarm::Unreliable(w) => f.write_str(w),
        }
    }
}

/// The team, as the messages say.
#[derive(Debug, Clone, Default)]
pub struct TeamBoard {
    pub team: String,
    pub walkers: BTreeMap<String, WalkerBoard>,
    /// Messages that repeated one already seen (a resend after a lost ack).
    pub duplicates: u64,
    pub received: u64,
    /// The geodetic reference of the shared frame: the first origin seen.
    pub reference: Option<Origin>,
}

/// What a message on the team's topics was.
#[derive(Debug, Clone, PartialEq)]
pub enum Received {
    /// A new state message.
    State(String),
    Duplicate,
    Status(String),
    /// Not ours or not readable.
    Ignored(String),
}

impl TeamBoard {
    pub fn new(team: &str) -> Self {
        Self {
            team: team.into(),
            ..Self::default()
        }
    }

    /// Where a message puts its walker in the shared frame: through the reference
    /// origin when the message is geodetic, else its own local x/y (walkers that start
    /// from the same marked point, facing the same way, share that frame).
    fn position(&mut self, m: &StateMessage) -> (f64, f64) {
        if let (Some(lat), Some(lon)) = (m.lat, m.lon) {
            let r = *self.reference.get_or_insert(Origin {
                lat_deg: lat,
                lon_deg: lon,
                alt_m: m.alt_m.unwrap_or(0.0),
                heading_deg: 90.0,
            });
            // East and north of the reference (flat earth: a building, a block).
            let k = std::f64::consts::PI / 180.0 * 6_371_000.0;
            let e = (lon - r.lon_deg) * k * r.lat_deg.to_radians().cos();
            let n = (lat - r.lat_deg) * k;
            return (e, n);
        }
        (m.x_m, m.y_m)
    }

    pub fn on_message(&mut self, topic: &str, payload: &[u8], now_s: f64) -> Received {
        self.received += 1;
        let parts: Vec<&str> = topic.split('/').collect();
        let [root1, root2, team, walker, kind] = parts[..] else {
            return Received::Ignored(format!("topic {topic}"));
        };
        if format!("{root1}/{root2}") != TOPIC_ROOT || team != self.team {
            return Received::Ignored(format!("topic {topic}"));
        }
        match kind {
            "state" => {
                let m: StateMessage = match serde_json::from_slice(payload) {
                    Ok(m) => m,
                    Err(e) => return Received::Ignored(format!("{topic}: {e}")),
                };
                if m.walker != walker {
                    return Received::Ignored(format!(
                        "{topic}: a message of walker {} under {walker}'s topic",
                        m.walker
                    ));
                }
                let key = (m.session.clone(), m.seq);
                if self
                    .walkers
                    .get(walker)
                    .is_some_and(|w| w.seen.contains(&key))
                {
                    self.duplicates += 1;
                    return Received::Duplicate;
                }
                let pos = self.position(&m);
                let w = self
                    .walkers
                    .entry(walker.to_string())
                    .or_insert_with(|| WalkerBoard {
                        name: walker.into(),
                        last: m.clone(),
                        track: Vec::new(),
                        last_rx_s: now_s,
                        online: None,
                        signed_off: false,
                        origin: None,
                        messages: 0,
                        missing: 0,
                        seen: HashSet::new(),
                        last_seq: std::collections::HashMap::new(),
                    });
                let last = w.last_seq.entry(m.session.clone()).or_insert(0);
                if m.seq > *last + 1 {
                    w.missing += m.seq - *last - 1;
                } else if m.seq < *last {
                    w.missing = w.missing.saturating_sub(1);
                }
                *last = (*last).max(m.seq);
                w.seen.insert(key);
                w.track.push(pos);
                w.last = m;
                w.last_rx_s = now_s;
                w.messages += 1;
                w.online = Some(true);
                w.signed_off = false;
                Received::State(walker.into())
            }
            "status" => {
                let Ok(s) = serde_json::from_slice::<StatusMessage>(payload) else {
                    return Received::Ignored(format!("{topic}: not a status"));
                };
                if let Some(o) = s.origin.as_deref().and_then(|o| Origin::parse(o).ok()) {
                    self.reference.get_or_insert(o);
                }
                if let Some(w) = self.walkers.get_mut(walker) {
                    w.signed_off = s.state == "signed-off";
                    w.online = match s.state.as_str() {
                        "online" => Some(true),
                        "offline" => Some(false),
                        _ => None,
                    };
                    w.origin = s.origin.clone();
                }
                Received::Status(walker.into())
            }
            _ => Received::Ignored(format!("topic {topic}")),
        }
    }

    /// A walker's alarm now, if any.
    pub fn alarm(&self, w: &WalkerBoard, now_s: f64, cfg: &TeamConfig) -> Option<Alarm> {
        let age = now_s - w.last_rx_s;
        if w.signed_off {
            None
        } else if w.online == Some(false) {
            Some(Alarm::Offline)
        } else if age > cfg.silent_after_s {
            Some(Alarm::Silent(age))
        } else if w.last.drift.contains("UNRELIABLE") {
            Some(Alarm::Unreliable(w.last.drift.clone()))
        } else {
            None
        }
    }

    /// The table: walker, steps, distance, drift word, motion, age, queued.
    pub fn table(&self, now_s: f64, cfg: &TeamConfig) -> Vec<[String; 8]> {
        self.walkers
            .values()
            .map(|w| {
                let m = &w.last;
                [
                    w.name.clone(),
                    m.steps.to_string(),
                    format!("{:.1}", m.distance_m),
                    if w.signed_off {
                        format!("signed off: {}", m.drift)
                    } else {
                        m.drift.clone()
                    },
                    m.motion.clone(),
                    format!("{:.1}", (now_s - w.last_rx_s).max(0.0)),
                    if w.missing > 0 {
                        format!("{} ({} missing)", m.queued, w.missing)
                    } else {
                        m.queued.to_string()
                    },
                    self.alarm(w, now_s, cfg)
                        .map_or(String::new(), |a| format!("ALARM {a}")),
                ]
            })
            .collect()
    }
}

/// Where the post listens.
#[derive(Debug, Clone)]
pub struct PostSetup {
    pub uplink: UplinkConfig,
    pub team: TeamConfig,
    /// Where every message is stored (`team-TEAM.jsonl`), if anywhere.
    pub record_dir: Option<PathBuf>,
}

/// Where the command post stands with its broker.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum PostLink {
    #[default]
    Connecting,
    Subscribed,
    Down(String),
    Refused(String),
}

/// The command post's shared state.
#[derive(Debug, Default)]
pub struct PostState {
    pub board: TeamBoard,
    pub link: PostLink,
    pub record_error: Option<String>,
}

/// A running command post: a thread subscribed to the team's topics.
pub struct CommandPost {
    pub state: Arc<Mutex<PostState>>,
    stop: Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
    started: std::time::Instant,
}

fn lock(s: &Mutex<PostState>) -> std::sync::MutexGuard<'_, PostState> {
    match s.lock() {
        Ok(g) => g,
        Err(p) => p.into_inner(),
    }
}

impl CommandPost {
    pub fn start(setup: PostSetup) -> Result<Self, String> {
        let cfg = &setup.uplink;
        let url = BrokerUrl::parse(&cfg.broker)?;
        let id = if setup.team.client_id.is_empty() {
            let host = std::fs::read_to_string("/etc/hostname")
                .ok()
                .map(|h| h.trim().to_string())
                .filter(|h| !h.is_empty())
                .unwrap_or_else(|| "post".into());
            format!("pdr-post-{}-{host}", cfg.team)
        } else {
            setup.team.client_id.clone()
        };
        let mut o = MqttOptions::new(id, url.host.clone(), url.port);
        o.set_keep_alive(Duration::from_secs_f64(cfg.keepalive_s.max(1.0)));
        // A persistent session: the broker queues what comes while the post is away.
        o.set_clean_session(false);
        o.set_max_packet_size(1 << 20, 1 << 20);
        if !cfg.username.is_empty() {
            o.set_credentials(cfg.username.clone(), cfg.password.clone());
        }
        if url.tls {
            let tls = super::client::tls_client_config(cfg)?;
            o.set_transport(rumqttc::Transport::tls_with_config(
                rumqttc::TlsConfiguration::Rustls(Arc::new(tls)),
            ));
        }
        let mut record = match &setup.record_dir {
            Some(d) => {
                std::fs::create_dir_all(d)
                    .map_err(|e| format!("cannot create {}: {e}", d.display()))?;
                let p = d.join(format!("team-{}.jsonl", cfg.team));
                let f = std::fs::OpenOptions::new()
                    .create(true)
                    .append(true)
                    .open(&p)
                    .map_err(|e| format!("cannot open {}: {e}", p.display()))?;
                Some((p, f))
            }
            None => None,
        };
        let state = Arc::new(Mutex::new(PostState {
            board: TeamBoard::new(&cfg.team),
            ..PostState::default()
        }));
        let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let (st, sp) = (Arc::clone(&state), Arc::clone(&stop));
        let started = std::time::Instant::now();
        let team = cfg.team.clone();
        let thread = std::thread::Builder::new()
            .name("pdr-post".into())
            .spawn(move || {
                let Ok(rt) = tokio::runtime::Builder::new_current_thread()
                    .enable_all()
                    .build()
                else {
                    lock(&st).link = PostLink::Refused("no runtime".into());
                    return;
                };
                rt.block_on(async move {
                    let mut backoff = 0.25f64;
                    while !sp.load(std::sync::atomic::Ordering::Relaxed) {
                        let (client, mut events) = AsyncClient::new(o.clone(), 16);
                        let topics = [
                            format!("{TOPIC_ROOT}/{team}/+/state"),
                            format!("{TOPIC_ROOT}/{team}/+/status"),
                        ];
                        for t in &topics {
                            let _ = client.subscribe(t.clone(), QoS::AtLeastOnce).await;
                        }
                        loop {
                            if sp.load(std::sync::atomic::Ordering::Relaxed) {
                                let _ = client.disconnect().await;
                                return;
                            }
                            let ev = tokio::time::timeout(Duration::from_millis(200), events.poll()).await;
                            let Ok(ev) = ev else { continue };
                            match ev {
                                Ok(Event::Incoming(Packet::SubAck(_))) => {
                                    backoff = 0.25;
                                    lock(&st).link = PostLink::Subscribed;
                                }
                                Ok(Event::Incoming(Packet::Publish(p))) => {
                                    let now = started.elapsed().as_secs_f64();
                                    let mut g = lock(&st);
                                    g.board.on_message(&p.topic, &p.payload, now);
                                    if let Some((path, f)) = record.as_mut() {
                                        let line = serde_json::json!({
                                            "received_utc": crate::walk::export::iso_ms(super::now_epoch_s()),
                                            "topic": p.topic,
                                            "message": serde_json::from_slice::<serde_json::Value>(&p.payload)
                                                .unwrap_or_else(|_| serde_json::Value::String(String::from_utf8_lossy(&p.payload).into_owned())),
                                        });
                                        if let Err(e) = writeln!(f, "{line}") {
                                            g.record_error = Some(format!("{}: {e}", path.display()));
                                        }
                                    }
                                }
                                Ok(_) => {}
                                Err(e) => {
                                    let (why, retry) = super::client::classify_error(&e);
                                    if !retry {
                                        lock(&st).link = PostLink::Refused(why);
                                        return;
                                    }
                                    lock(&st).link = PostLink::Down(why);
                                    break;
                                }
                            }
                        }
                        // The wait before trying again ends at once when asked to stop.
                        let until = tokio::time::Instant::now() + Duration::from_secs_f64(backoff);
                        while tokio::time::Instant::now() < until
                            && !sp.load(std::sync::atomic::Ordering::Relaxed)
                        {
                            tokio::time::sleep(Duration::from_millis(50)).await;
                        }
                        backoff = (backoff * 2.0).min(5.0);
                    }
                });
            })
            .map_err(|e| format!("cannot start the post's thread: {e}"))?;
        Ok(Self {
            state,
            stop,
            thread: Some(thread),
            started,
        })
    }

    /// Seconds on the post's clock (what `last_rx_s` is measured on).
    pub fn now_s(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    pub fn lock(&self) -> std::sync::MutexGuard<'_, PostState> {
        lock(&self.state)
    }
}

impl Drop for CommandPost {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// One walker's recorded walk: its messages, de-duplicated, in order.
#[derive(Debug, Clone)]
pub struct RecordedWalk {
    pub walker: String,
    /// Sessions in the order they began, each its messages by seq.
    pub sessions: Vec<(String, Vec<StateMessage>)>,
    pub origin: Option<Origin>,
}

/// Reads a command post's records (`team-*.jsonl` in `dir`).
pub fn read_records(dir: &Path) -> Result<Vec<RecordedWalk>, String> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| format!("{}: {e}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("team-") && n.ends_with(".jsonl"))
        })
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(format!(
            "{}: no team-*.jsonl (written by pdr team --record)",
            dir.display()
        ));
    }
    let mut by: BTreeMap<String, BTreeMap<String, BTreeMap<u64, StateMessage>>> = BTreeMap::new();
    let mut origins: BTreeMap<String, Origin> = BTreeMap::new();
    for f in files {
        // Streamed a line at a time: a long team session's record may be large.
        let file = crate::files::open_regular(&f).map_err(|e| format!("{}: {e}", f.display()))?;
        let mut lines = crate::imu::stream::LineReader::new(std::io::BufReader::new(file), &f);
        while lines.next_line().map_err(|e| e.to_string())?.is_some() {
            let line = lines.current();
            if line.iter().all(u8::is_ascii_whitespace) {
                continue;
            }
            let v: serde_json::Value = serde_json::from_slice(line)
                .map_err(|e| format!("{}:{}: {e}", f.display(), lines.line_number()))?;
            let topic = v["topic"].as_str().unwrap_or_default();
            if topic.ends_with("/status") {
                if let Ok(s) = serde_json::from_value::<StatusMessage>(v["message"].clone())
                    && let Some(o) = s.origin.as_deref().and_then(|o| Origin::parse(o).ok())
                {
                    origins.insert(s.walker, o);
                }
                continue;
            }
            let Ok(m) = serde_json::from_value::<StateMessage>(v["message"].clone()) else {
                continue;
            };
            by.entry(m.walker.clone())
                .or_default()
                .entry(m.session.clone())
                .or_default()
                .insert(m.seq, m);
        }
    }
    Ok(by
        .into_iter()
        .map(|(walker, sessions)| {
            let mut s: Vec<(String, Vec<StateMessage>)> = sessions
                .into_iter()
                .map(|(k, m)| (k, m.into_values().collect()))
                .collect();
            s.sort_by(|a, b| {
                let t = |x: &(String, Vec<StateMessage>)| {
                    x.1.first().map(|m| m.t_utc.clone()).unwrap_or_default()
                };
                t(a).cmp(&t(b))
            });
            RecordedWalk {
                origin: origins.get(&walker).copied(),
                walker,
                sessions: s,
            }
        })
        .collect())
}

/// A message's latitude and longitude: its own, else through `origin`.
fn lat_lon(m: &StateMessage, origin: Option<&Origin>) -> Option<(f64, f64, f64)> {
    match (m.lat, m.lon) {
        (Some(a), Some(o)) => Some((a, o, m.alt_m.unwrap_or(0.0))),
        _ => origin.map(|o| o.geodetic(&nalgebra::Vector3::new(m.x_m, m.y_m, m.z_m))),
    }
}

/// The team's walks as one GPX 1.1 file (a track per walker, a segment per session)
/// or GeoJSON (a LineString per walker and session). Positions are the messages'
/// own latitude and longitude, else their local x/y through `origin` (or the origin
/// the walker's status gave).
pub fn export_team(
    walks: &[RecordedWalk],
    geojson: bool,
    origin: Option<Origin>,
    out: &mut dyn Write,
) -> Result<(), String> {
    let mut missing = Vec::new();
    for w in walks {
        let o = origin.or(w.origin);
        let any = w
            .sessions
            .iter()
            .flat_map(|(_, m)| m)
            .any(|m| lat_lon(m, o.as_ref()).is_none());
        if any {
            missing.push(w.walker.clone());
        }
    }
    if !missing.is_empty() {
        return Err(format!(
            "walker {} sent local positions only: give --origin LAT,LON,ALT_M,HEADING_DEG (the shared start)",
            missing.join(", ")
        ));
    }
    let io = |e: std::io::Error| e.to_string();
    if geojson {
        let mut features = Vec::new();
        for w in walks {
            let o = origin.or(w.origin);
            for (session, msgs) in &w.sessions {
                let coords: Vec<_> = msgs
                    .iter()
                    .filter_map(|m| lat_lon(m, o.as_ref()))
                    .map(|(a, b, h)| serde_json::json!([b, a, h]))
                    .collect();
                let last = msgs.last();
                features.push(serde_json::json!({
                    "type": "Feature",
                    "properties": {
                        "walker": w.walker,
                        "session": session,
                        "messages": msgs.len(),
                        "steps": last.map(|m| m.steps),
                        "distance_m": last.map(|m| m.distance_m),
                        "drift": last.map(|m| m.drift.clone()),
                    },
                    "geometry": { "type": "LineString", "coordinates": coords },
                }));
            }
        }
        let doc = serde_json::json!({ "type": "FeatureCollection", "features": features });
        writeln!(out, "{doc}").map_err(io)?;
        return Ok(());
    }
    let mut s = String::new();
    s.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    s.push_str(&format!(
        "<gpx version=\"1.1\" creator=\"pdr {}\" xmlns=\"http://www.topografix.com/GPX/1/1\">\n",
        env!("CARGO_PKG_VERSION")
    ));
    for w in walks {
        let o = origin.or(w.origin);
        s.push_str(&format!(
            "  <trk>\n    <name>{}</name>\n",
            crate::walk::export::xml_escape(&w.walker)
        ));
        for (_, msgs) in &w.sessions {
            s.push_str("    <trkseg>\n");
            for m in msgs {
                if let Some((lat, lon, h)) = lat_lon(m, o.as_ref()) {
                    s.push_str(&format!(
                        "      <trkpt lat=\"{lat:.9}\" lon=\"{lon:.9}\"><ele>{h:.3}</ele><time>{}</time></trkpt>\n",
                        crate::walk::export::xml_escape(&m.t_utc)
                    ));
                }
            }
            s.push_str("    </trkseg>\n");
        }
        s.push_str("  </trk>\n");
    }
    s.push_str("</gpx>\n");
    out.write_all(s.as_bytes()).map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg(walker: &str, seq: u64, steps: u64) -> StateMessage {
        StateMessage {
            walker: walker.into(),
            team: "t".into(),
            session: "s1".into(),
            seq,
            kind: "footfall".into(),
            t_utc: "2026-12-16T12:00:00.000Z".into(),
            t_s: seq as f64,
            steps,
            distance_m: steps as f64 * 1.4,
            x_m: seq as f64,
            y_m: 0.0,
            z_m: 0.0,
            heading_deg: 0.0,
            pos_sigma_m: 0.1,
            drift: "DRIFT OK".into(),
            motion: "walk".into(),
            link: "ok".into(),
            queued: 0,
            lat: None,
            lon: None,
            alt_m: None,
        }
    }

    #[test]
    fn duplicates_and_foreign_messages_are_left_out() {
        let mut b = TeamBoard::new("t");
        let j = |m: &StateMessage| serde_json::to_vec(m).unwrap();
        let topic = "pdr/v1/t/w1/state";
        assert_eq!(
            b.on_message(topic, &j(&msg("w1", 1, 1)), 0.0),
            Received::State("w1".into())
        );
        assert_eq!(
            b.on_message(topic, &j(&msg("w1", 1, 1)), 0.1),
            Received::Duplicate
        );
        assert_eq!(
            b.on_message(topic, &j(&msg("w1", 2, 2)), 0.2),
            Received::State("w1".into())
        );
        // Another walker's message under w1's topic, another team, garbage.
        assert!(matches!(
            b.on_message(topic, &j(&msg("w2", 3, 3)), 0.3),
            Received::Ignored(_)
        ));
        assert!(matches!(
            b.on_message("pdr/v1/u/w1/state", &j(&msg("w1", 3, 3)), 0.3),
            Received::Ignored(_)
        ));
        assert!(matches!(
            b.on_message(topic, b"{", 0.3),
            Received::Ignored(_)
        ));
        let w = &b.walkers["w1"];
        assert_eq!((w.messages, w.last.steps, w.track.len()), (2, 2, 2));
        assert_eq!(w.missing, 0);
        // A gap is counted, and filled when the message comes late.
        b.on_message(topic, &j(&msg("w1", 5, 5)), 0.4);
        assert_eq!(b.walkers["w1"].missing, 2);
        b.on_message(topic, &j(&msg("w1", 4, 4)), 0.5);
        assert_eq!(b.walkers["w1"].missing, 1);
        let w = &b.walkers["w1"];
        assert_eq!(b.duplicates, 1);
        let cfg = TeamConfig::default();
        assert_eq!(b.alarm(w, 1.0, &cfg), None);
        assert_eq!(b.alarm(w, 10.0, &cfg), Some(Alarm::Silent(9.5)));
    }
}
