//! The command post's connection: a thread subscribed to the team's topics (a
//! persistent MQTT session, so the broker keeps what comes while the post is away),
//! feeding the board and the record of every message.

use std::io::Write;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use rumqttc::{AsyncClient, Event, MqttOptions, Packet, QoS};

use super::{TeamBoard, TeamConfig};
use crate::uplink::{BrokerUrl, MAX_MESSAGE_BYTES, TOPIC_ROOT, UplinkConfig};

/// Where the post listens.
#[derive(Debug, Clone)]
pub struct PostSetup {
    pub uplink: UplinkConfig,
    pub team: TeamConfig,
    /// Where every message is stored (`team-TEAM.jsonl`), if anywhere.
    pub record_dir: Option<PathBuf>,
    /// A TAK gateway: every walker heard goes on the TAK map, if set.
    pub cot: Option<crate::uplink::cot::CotConfig>,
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
    /// Records written, and those the disk refused (each said in `record_error`).
    pub recorded: u64,
    pub record_failed: u64,
    /// The TAK gateway's link, when the post is one.
    pub cot: Option<crate::uplink::cot::CotView>,
    /// The MQTT client id the post uses, and why, when it is not its own (another post
    /// of the team holds that id on this host).
    pub client_id: String,
    pub id_note: Option<String>,
}

/// The lock that says a post on this host holds a client id at a broker:
/// `pdr-post-ID@HOST-PORT.lock` in the temporary folder, held with `flock` for the post's life. A second post of the team
/// on the host (a status check beside the main post) then joins under an id of its own,
/// so the broker never hands it the first one's session, which would disconnect that.
fn take_client_id(
    id: &str,
    broker: (&str, u16),
) -> (String, bool, Option<std::fs::File>, Option<String>) {
    // One id per broker: posts of the team at two brokers do not meet.
    let safe: String = format!("{id}@{}-{}", broker.0, broker.1)
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    let path = std::env::temp_dir().join(format!("pdr-post-{safe}.lock"));
    match crate::files::try_lock_file(&path) {
        Ok(Some(f)) => (id.to_string(), true, Some(f), None),
        Ok(None) => {
            let own = format!("{id}-{}", std::process::id());
            let note = format!(
                "another post holds the client id {id} on this host: this one is {own}, with a session of its own (the broker queues nothing for it while it is away)"
            );
            (own, false, None, Some(note))
        }
        // No lock to be had (a read-only temporary folder): the id as it is.
        Err(_) => (id.to_string(), true, None, None),
    }
}

/// A connection the broker closed soon after it was made, this many times in a row, is
/// a session taken over (MQTT 3.1.1 says no more): another client uses the same id.
const TAKEN_OVER_DROPS: u32 = 2;
const TAKEN_OVER_WITHIN_S: f64 = 10.0;

/// The largest packet MQTT can carry: the post takes any message the broker sends
/// (so no message can wedge its persistent session by being re-sent for ever), and
/// believes and records only those under [`MAX_MESSAGE_BYTES`].
const MQTT_MAX_PACKET: usize = 268_435_455;

/// The record of every message, `team-TEAM.jsonl`: one JSON line each. A line cut by
/// a full disk is closed by the next write's leading newline, so the record stays
/// readable line by line (the reader skips and reports the cut one).
pub struct RecordFile {
    path: PathBuf,
    file: std::fs::File,
    /// The last write may have left a partial line.
    cut: bool,
}

impl RecordFile {
    pub fn open(dir: &std::path::Path, team: &str) -> Result<Self, String> {
        std::fs::create_dir_all(dir)
            .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        let path = dir.join(format!("team-{team}.jsonl"));
        let mut file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .read(true)
            .open(&path)
            .map_err(|e| format!("cannot open {}: {e}", path.display()))?;
        // A record a crash or a full disk left mid-line is closed first.
        let cut = {
            use std::io::{Read, Seek, SeekFrom};
            let len = file.metadata().map(|m| m.len()).unwrap_or(0);
            let mut last = [b'\n'];
            len > 0
                && file.seek(SeekFrom::Start(len - 1)).is_ok()
                && file.read_exact(&mut last).is_ok()
                && last[0] != b'\n'
        };
        Ok(Self { path, file, cut })
    }

    pub fn path(&self) -> &std::path::Path {
        &self.path
    }

    /// Whether the next write starts with a newline (the last one may have been cut).
    pub fn is_cut(&self) -> bool {
        self.cut
    }

    #[cfg(test)]
    pub(crate) fn swap_file_for_test(&mut self, f: std::fs::File) {
        self.file = f;
    }

    /// Appends one message: as it came when the post believed it, else only why it
    /// was refused and its size (a 2 MB message, or 16 KB of control bytes, is not
    /// kept; a debrief decides as the post did).
    pub fn append(
        &mut self,
        topic: &str,
        payload: &[u8],
        received_epoch_s: f64,
        refused: Option<&str>,
    ) -> Result<(), String> {
        let received = crate::walk::time::iso_ms(received_epoch_s);
        let v = if let Some(why) = refused {
            serde_json::json!({
                "received_utc": received,
                "topic": crate::files::printable(topic),
                "refused": why,
                "bytes": payload.len(),
            })
        } else if payload.len() > MAX_MESSAGE_BYTES {
            serde_json::json!({
                "received_utc": received,
                "topic": topic,
                "refused": format!("oversized: {} bytes", payload.len()),
            })
        } else {
            serde_json::json!({
                "received_utc": received,
                "topic": topic,
                "message": serde_json::from_slice::<serde_json::Value>(payload)
                    .unwrap_or_else(|_| serde_json::Value::String(String::from_utf8_lossy(payload).into_owned())),
            })
        };
        let mut line = Vec::with_capacity(512);
        if self.cut {
            line.push(b'\n');
        }
        line.extend_from_slice(v.to_string().as_bytes());
        line.push(b'\n');
        match self.file.write_all(&line) {
            Ok(()) => {
                self.cut = false;
                Ok(())
            }
            Err(e) => {
                self.cut = true;
                Err(format!("{}: {e}", self.path.display()))
            }
        }
    }
}

/// A running command post: a thread subscribed to the team's topics.
pub struct CommandPost {
    pub state: Arc<Mutex<PostState>>,
    stop: Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
    started: std::time::Instant,
    /// Orders to publish, for the post's thread.
    orders: std::sync::mpsc::Sender<crate::uplink::message::OrderMessage>,
    team: String,
    /// This post's orders are `POST-N`.
    order_prefix: String,
    order_count: std::sync::atomic::AtomicU64,
    order_key: String,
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
        let (id, persistent, id_lock, id_note) = take_client_id(&id, (&url.host, url.port));
        if let Some(n) = &id_note {
            tracing::warn!("{n}");
        }
        let mut o = MqttOptions::new(id.clone(), url.host.clone(), url.port);
        o.set_keep_alive(Duration::from_secs_f64(cfg.keepalive_s.max(1.0)));
        // A persistent session: the broker queues what comes while the post is away
        // (not for a second post beside the one that holds the id).
        o.set_clean_session(!persistent);
        o.set_max_packet_size(MQTT_MAX_PACKET, 1 << 16);
        if let Some((u, p)) = url.credentials(cfg) {
            o.set_credentials(u, p);
        }
        if url.tls {
            let tls = crate::uplink::client::tls_client_config(cfg)?;
            o.set_transport(rumqttc::Transport::tls_with_config(
                rumqttc::TlsConfiguration::Rustls(Arc::new(tls)),
            ));
        }
        let mut record = match &setup.record_dir {
            Some(d) => Some(RecordFile::open(d, &cfg.team)?),
            None => None,
        };
        let mut gateway = match &setup.cot {
            Some(c) if c.enabled() => {
                let snd = crate::uplink::cot::CotSender::start(c)?;
                Some((crate::uplink::cot::CotEmitter::new(c), snd))
            }
            _ => None,
        };
        let state = Arc::new(Mutex::new(PostState {
            board: TeamBoard::new(&cfg.team),
            cot: gateway.as_ref().map(|(_, s)| s.view()),
            client_id: id.clone(),
            id_note,
            ..PostState::default()
        }));
        let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let (st, sp) = (Arc::clone(&state), Arc::clone(&stop));
        let started = std::time::Instant::now();
        let team = cfg.team.clone();
        let silent_after_s = setup.team.silent_after_s;
        let client_id = id;
        let (orders_tx, orders_rx) =
            std::sync::mpsc::channel::<crate::uplink::message::OrderMessage>();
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
                    let _id_lock = id_lock;
                    let mut last_orders: std::collections::BTreeMap<String, crate::uplink::message::OrderMessage> = Default::default();
                    let mut resend_orders = false;
                    // The walkers the TAK map has been told are silent (until heard).
                    let mut told_silent: std::collections::BTreeSet<String> = Default::default();
                    let mut backoff = 0.25f64;
                    // Connections the broker closed soon after they were made.
                    let mut quick_drops = 0u32;
                    while !sp.load(std::sync::atomic::Ordering::Relaxed) {
                        let mut connected_at: Option<std::time::Instant> = None;
                        let (client, events) = AsyncClient::new(o.clone(), 16);
                        let topics = [
                            format!("{TOPIC_ROOT}/{team}/+/state"),
                            format!("{TOPIC_ROOT}/{team}/+/status"),
                            format!("{TOPIC_ROOT}/{team}/+/alert"),
                        ];
                        for t in &topics {
                            let _ = client.subscribe(t.clone(), QoS::AtLeastOnce).await;
                        }
                        // Polled by a task of its own: the timeout below would otherwise
                        // drop a connection that takes longer than it to make.
                        let mut events = crate::uplink::events::Events::spawn(events);
                        loop {
                            if sp.load(std::sync::atomic::Ordering::Relaxed) {
                                let _ = client.disconnect().await;
                                return;
                            }
                            // The post's orders, retained on their kind's topic (the
                            // latest of each again after a reconnection).
                            while let Ok(o) = orders_rx.try_recv() {
                                // In the record too, for the debrief.
                                if let (Some(r), Ok(json)) = (record.as_mut(), serde_json::to_vec(&o)) {
                                    let topic = crate::uplink::message::order_topic(&o.team, &o.order);
                                    let _ = r.append(&topic, &json, crate::uplink::now_epoch_s(), None);
                                }
                                last_orders.insert(o.order.clone(), o);
                                resend_orders = true;
                            }
                            if resend_orders && matches!(lock(&st).link, PostLink::Subscribed) {
                                resend_orders = false;
                                for o in last_orders.values() {
                                    let topic = crate::uplink::message::order_topic(&o.team, &o.order);
                                    if let Ok(json) = serde_json::to_string(o) {
                                        let _ = client.try_publish(topic, QoS::AtLeastOnce, true, json);
                                    }
                                }
                            }
                            // A walker gone silent (or whose link dropped) is old on
                            // the TAK map: its last position stale at once, said.
                            if let Some((em, snd)) = gateway.as_mut() {
                                let now = started.elapsed().as_secs_f64();
                                let g = lock(&st);
                                for (name, w) in &g.board.walkers {
                                    let quiet = now - w.last_rx_s;
                                    let silent = !w.signed_off
                                        && (quiet > silent_after_s || w.online == Some(false));
                                    if silent
                                        && !told_silent.contains(name)
                                        && let Some(ev) = em.went_silent(&w.last, quiet, false)
                                    {
                                        snd.send(ev);
                                        told_silent.insert(name.clone());
                                    }
                                }
                            }
                            let ev =
                                tokio::time::timeout(Duration::from_millis(200), events.next())
                                    .await;
                            let Ok(ev) = ev else { continue };
                            match ev {
                                Ok(Event::Incoming(Packet::ConnAck(_))) => {
                                    connected_at = Some(std::time::Instant::now());
                                }
                                Ok(Event::Incoming(Packet::SubAck(_))) => {
                                    backoff = 0.25;
                                    lock(&st).link = PostLink::Subscribed;
                                    resend_orders = !last_orders.is_empty();
                                }
                                Ok(Event::Incoming(Packet::Publish(p))) => {
                                    let now = started.elapsed().as_secs_f64();
                                    let mut g = lock(&st);
                                    // A retained message (the broker's last of a walker, handed
                                    // over on subscribing) was sent at its own time.
                                    let retained = p.retain.then(crate::uplink::now_epoch_s);
                                    let got =
                                        g.board.on_message_at(&p.topic, &p.payload, now, retained);
                                    if let (
                                        Some((em, snd)),
                                        super::Received::State(w)
                                        | super::Received::Alert(w)
                                        | super::Received::Status(w),
                                    ) = (gateway.as_mut(), &got)
                                        && let Some(b) = g.board.walkers.get(w)
                                    {
                                        if matches!(got, super::Received::State(_)) {
                                            told_silent.remove(w);
                                        }
                                        let m = b.last.clone();
                                        let status = matches!(got, super::Received::Status(_));
                                        // A walker who signed off is on the map as old: its
                                        // last position stale at once (and so in any resend).
                                        let ev = match (b.signed_off, status) {
                                            (true, _) => em.signed_off(&m, false),
                                            (false, false) => em.on_state(&m, false),
                                            (false, true) => None,
                                        };
                                        if let Some(ev) = ev {
                                            snd.send(ev);
                                        }
                                        // The distress on the TAK map: while a state says it,
                                        // and its cancel when the alert clears it.
                                        let said = b.alert.as_ref().filter(|a| a.message.seq >= m.seq).map_or(m, |a| a.message.clone());
                                        if let Some(ev) = em.on_alarm(&said, false) {
                                            snd.send(ev);
                                        }
                                        g.cot = Some(snd.view());
                                    }
                                    if let Some(r) = record.as_mut() {
                                        let refused = match &got {
                                            super::Received::Refused(why) => Some(why.to_string()),
                                            _ => None,
                                        };
                                        match r.append(
                                            &p.topic,
                                            &p.payload,
                                            crate::uplink::now_epoch_s(),
                                            refused.as_deref(),
                                        ) {
                                            Ok(()) => g.recorded += 1,
                                            Err(e) => {
                                                g.record_failed += 1;
                                                g.record_error = Some(e);
                                            }
                                        }
                                    }
                                }
                                Ok(_) => {}
                                Err(e) => {
                                    let (why, retry) = crate::uplink::client::classify_error(&e);
                                    if !retry {
                                        lock(&st).link = PostLink::Refused(why);
                                        return;
                                    }
                                    let quick = connected_at.is_some_and(|t| {
                                        t.elapsed().as_secs_f64() < TAKEN_OVER_WITHIN_S
                                    });
                                    quick_drops = if quick { quick_drops + 1 } else { 0 };
                                    let why = if quick_drops >= TAKEN_OVER_DROPS {
                                        format!(
                                            "{why}: the broker keeps closing the connection just after it is made; another client is using the id {client_id} (the session is taken over: give each post its own team.client_id)"
                                        )
                                    } else {
                                        why
                                    };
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
            orders: orders_tx,
            team: cfg.team.clone(),
            order_prefix: crate::uplink::session_id(crate::uplink::now_epoch_s()),
            order_count: std::sync::atomic::AtomicU64::new(0),
            order_key: setup.team.order_key.clone(),
        })
    }

    /// Seconds on the post's clock (what `last_rx_s` is measured on).
    pub fn now_s(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    /// The post acknowledges a walker's distress (the oldest not yet acknowledged, for
    /// `None`), and the walker is told: an `ack-mayday` order to it. The walker's name.
    pub fn acknowledge(&self, walker: Option<&str>) -> Result<String, String> {
        let name = {
            let mut g = self.lock();
            let name = match walker {
                Some(w) => w.to_string(),
                None => g
                    .board
                    .alerts()
                    .iter()
                    .find(|w| w.alert.as_ref().is_some_and(|a| !a.acknowledged))
                    .map(|w| w.name.clone())
                    .ok_or("no MAYDAY waits to be acknowledged")?,
            };
            if !g.board.acknowledge(&name) {
                return Err(format!("{name} has no distress to acknowledge"));
            }
            name
        };
        self.order("ack-mayday", vec![name.clone()], "")?;
        Ok(name)
    }

    /// Gives an order (`evacuate`, `roll-call`, `ack-mayday`) to `to` (empty: every
    /// walker of the team): published retained on the post's order topic of its kind,
    /// and kept on the board, where the walkers' answers come in.
    pub fn order(
        &self,
        order: &str,
        to: Vec<String>,
        note: &str,
    ) -> Result<crate::uplink::message::OrderMessage, String> {
        self.order_with(order, to, note, None)
    }

    /// [`CommandPost::order`], with a way (a `way` order's).
    pub fn order_with(
        &self,
        order: &str,
        to: Vec<String>,
        note: &str,
        way: Option<crate::uplink::rescue::WayPlan>,
    ) -> Result<crate::uplink::message::OrderMessage, String> {
        let n = self
            .order_count
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed)
            + 1;
        let mut o = crate::uplink::message::OrderMessage {
            team: self.team.clone(),
            id: format!("{}-{n}", self.order_prefix),
            order: order.into(),
            to,
            t_utc: crate::walk::time::iso_ms(crate::uplink::now_epoch_s()),
            note: note.into(),
            way,
            mac: None,
        };
        if !self.order_key.is_empty() {
            o.sign(&self.order_key);
        }
        // What a walker would refuse is not sent.
        let json = serde_json::to_vec(&o).map_err(|e| e.to_string())?;
        let topic = crate::uplink::message::order_topic(&o.team, &o.order);
        crate::uplink::message::OrderMessage::receive(&o.team, &topic, &json)
            .map_err(|e| e.to_string())?;
        self.orders
            .send(o.clone())
            .map_err(|_| "the post's link has ended".to_string())?;
        let now = self.now_s();
        self.lock().board.order_given(&o, now);
        Ok(o)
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
