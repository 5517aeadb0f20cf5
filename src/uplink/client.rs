//! The uplink's MQTT client (rumqttc on a tokio runtime of its own, on its own
//! thread): the disk queue delivered in order with QoS 1, a window of messages in
//! flight, the retained status and the last will. A refused login or an untrusted
//! certificate stops the retrying and says so; a broker that cannot be reached is
//! retried with a growing wait, the queue kept on disk meanwhile.

use std::collections::{BTreeSet, HashMap, VecDeque};
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use rumqttc::{AsyncClient, Event, MqttOptions, Outgoing, Packet, QoS};
use tokio::sync::mpsc;

use super::connect::{WINDOW, options};
pub use super::connect::{classify_error, queue_dir, tls_client_config};
use super::events::Events;
use super::queue::{DiskQueue, QueueError};
use super::{BrokerUrl, StateMessage, StatusMessage, UplinkConfig};

/// Longest wait between attempts to reach the broker, s.
const MAX_BACKOFF_S: f64 = 5.0;

#[derive(Debug, thiserror::Error)]
pub enum UplinkError {
    #[error("uplink: {0}")]
    Config(String),
    #[error("uplink: {0}")]
    Queue(#[from] QueueError),
    #[error("uplink: cannot start its thread: {0}")]
    Thread(std::io::Error),
}

/// Where the uplink stands.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub enum UplinkState {
    #[default]
    Connecting,
    Connected,
    /// The broker cannot be reached now (retrying): why.
    Down(String),
    /// The broker refused this walker (a wrong password, an untrusted certificate, a
    /// client certificate it does not take): not retried.
    Refused(String),
    Stopped,
}

/// What the screen shows of the uplink.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct UplinkView {
    pub broker: String,
    pub topic: String,
    pub state: UplinkState,
    /// Messages waiting (on disk) for the broker.
    pub queued: u64,
    /// Acknowledged by the broker this session.
    pub delivered: u64,
    /// Dropped: the queue was full (oldest first), or the hand-over to the uplink
    /// thread was.
    pub dropped: u64,
    /// Dropped: larger than any receiver takes.
    pub oversized: u64,
    /// Why the queue is not on disk, when it is not (a full disk): what waits is held
    /// in memory, `memory_only` of it, lost if pdr ends before it is delivered.
    pub disk_error: Option<String>,
    pub memory_only: u64,
    /// The command post's orders for this walker.
    pub orders: super::orders::OrderBook,
}

impl UplinkView {
    /// One line: "UPLINK ok: transmitting to HOST:PORT", "UPLINK queued 42: ...",
    /// with every loss and a queue off the disk said after it.
    pub fn line(&self) -> String {
        let mut losses = String::new();
        if self.dropped > 0 {
            losses.push_str(&format!(", queue full: {} oldest dropped", self.dropped));
        }
        if self.oversized > 0 {
            losses.push_str(&format!(", {} oversized dropped", self.oversized));
        }
        if self.orders.refused > 0 {
            losses.push_str(&format!(
                ", {} messages on the post's order topics refused",
                self.orders.refused
            ));
        }
        if let Some(e) = &self.disk_error {
            losses.push_str(&format!(
                ", QUEUE NOT ON DISK ({e}): {} in memory only",
                self.memory_only
            ));
        }
        match &self.state {
            UplinkState::Connected if self.queued == 0 => {
                format!("UPLINK ok: transmitting to {}{losses}", self.broker)
            }
            UplinkState::Connected => format!(
                "UPLINK sending {} queued to {}{losses}",
                self.queued, self.broker
            ),
            UplinkState::Connecting => format!(
                "UPLINK connecting to {} ({} queued){losses}",
                self.broker, self.queued
            ),
            UplinkState::Down(why) => {
                format!("UPLINK queued {}: {why}{losses}", self.queued)
            }
            UplinkState::Refused(why) => {
                format!("UPLINK REFUSED: {why} ({} queued){losses}", self.queued)
            }
            UplinkState::Stopped => format!(
                "UPLINK stopped ({} delivered, {} left queued){losses}",
                self.delivered, self.queued
            ),
        }
    }

    /// Messages lost for good: dropped, oversized, and (once the uplink has stopped)
    /// those left waiting in memory only.
    pub fn lost(&self) -> u64 {
        let stranded = if self.state == UplinkState::Stopped
            || matches!(self.state, UplinkState::Refused(_))
        {
            self.memory_only
        } else {
            0
        };
        self.dropped + self.oversized + stranded
    }

    /// A state the walker must see in red.
    pub fn alarming(&self) -> bool {
        matches!(self.state, UplinkState::Refused(_))
            || self.dropped > 0
            || self.oversized > 0
            || self.disk_error.is_some()
    }
}

enum Cmd {
    Msg(String),
    Stop,
}

/// A running uplink. Messages handed to [`Uplink::send`] are queued on disk and
/// delivered in order; [`Uplink::stop`] sends what it can within a time and says
/// "offline".
pub struct Uplink {
    tx: mpsc::Sender<Cmd>,
    view: Arc<Mutex<UplinkView>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

fn lock(v: &Mutex<UplinkView>) -> std::sync::MutexGuard<'_, UplinkView> {
    match v.lock() {
        Ok(g) => g,
        Err(p) => p.into_inner(),
    }
}

impl Uplink {
    /// Starts the uplink: its queue under `data_dir`, its thread.
    pub fn start(
        cfg: &UplinkConfig,
        status: &StatusMessage,
        data_dir: &Path,
    ) -> Result<Self, UplinkError> {
        cfg.validate()
            .map_err(|e| UplinkError::Config(e.to_string()))?;
        let url = BrokerUrl::parse(&cfg.broker).map_err(UplinkError::Config)?;
        // The last will: "offline" (the walker vanished); a session that ends says
        // "signed-off" itself.
        let offline = serde_json::to_string(&StatusMessage {
            state: "offline".into(),
            ..status.clone()
        })
        .unwrap_or_default();
        let signed_off = serde_json::to_string(&StatusMessage {
            state: "signed-off".into(),
            ..status.clone()
        })
        .unwrap_or_default();
        let online = serde_json::to_string(status).unwrap_or_default();
        let opts = options(cfg, &url, &offline).map_err(UplinkError::Config)?;
        let mut queue = DiskQueue::open(&queue_dir(data_dir, cfg), cfg.queue_max)?;
        if let Some(w) = queue.take_warning() {
            tracing::warn!("uplink: {w}");
            eprintln!("pdr: uplink: {w}");
        }
        if let Some(e) = queue.disk_error() {
            tracing::warn!("uplink: the queue is not on disk ({e}): it is kept in memory");
        }
        let view = Arc::new(Mutex::new(UplinkView {
            broker: format!("{}:{}", url.host, url.port),
            topic: cfg.state_topic(),
            queued: queue.len() as u64,
            oversized: queue.oversized(),
            disk_error: queue.disk_error().map(str::to_string),
            memory_only: queue.memory_only(),
            ..UplinkView::default()
        }));
        let (tx, rx) = mpsc::channel(65_536);
        let v = Arc::clone(&view);
        let link = Link {
            opts,
            state_topic: cfg.state_topic(),
            status_topic: cfg.status_topic(),
            alert_topic: cfg.alert_topic(),
            team: cfg.team.clone(),
            walker: cfg.walker.clone(),
            order_key: cfg.order_key.clone(),
            online,
            signed_off,
            drain: Duration::from_secs_f64(cfg.drain_s),
        };
        let thread = std::thread::Builder::new()
            .name("pdr-uplink".into())
            .spawn(move || {
                let rt = match tokio::runtime::Builder::new_current_thread()
                    .enable_all()
                    .build()
                {
                    Ok(rt) => rt,
                    Err(e) => {
                        lock(&v).state = UplinkState::Refused(format!("no runtime: {e}"));
                        return;
                    }
                };
                rt.block_on(link.run(queue, rx, &v));
            })
            .map_err(UplinkError::Thread)?;
        Ok(Self {
            tx,
            view,
            thread: Some(thread),
        })
    }

    /// Hands a message over (never waits: a full hand-over drops it and counts it).
    pub fn send(&self, m: &StateMessage) {
        let Ok(json) = serde_json::to_string(m) else {
            return;
        };
        if self.tx.try_send(Cmd::Msg(json)).is_err() {
            lock(&self.view).dropped += 1;
        }
    }

    pub fn view(&self) -> UplinkView {
        lock(&self.view).clone()
    }

    /// Ends the uplink: what is queued is sent for up to `drain_s` (while the broker
    /// takes it), then "offline" is said; what is left stays on disk for the next
    /// session. `keep_going` is asked meanwhile (false: stop waiting).
    pub fn stop(mut self, keep_going: &dyn Fn() -> bool) -> UplinkView {
        let _ = self.tx.try_send(Cmd::Stop);
        if let Some(t) = self.thread.take() {
            while !t.is_finished() {
                if !keep_going() {
                    // Asked to stop now: what is queued stays on disk.
                    lock(&self.view).state = UplinkState::Stopped;
                    return self.view();
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            let _ = t.join();
        }
        self.view()
    }
}

impl Drop for Uplink {
    fn drop(&mut self) {
        let _ = self.tx.try_send(Cmd::Stop);
    }
}

/// What the session handed over: a message onto the queue (which never loses it
/// without counting it), or the end (a closed channel is one too).
fn take(cmd: Option<Cmd>, queue: &mut DiskQueue, stopping: &mut Option<tokio::time::Instant>) {
    match cmd {
        Some(Cmd::Msg(m)) => queue.push(&m),
        Some(Cmd::Stop) | None => *stopping = Some(tokio::time::Instant::now()),
    }
}

/// Whether a queued message is an alert (its `kind`).
fn is_alert(json: &str) -> bool {
    serde_json::from_str::<serde_json::Value>(json)
        .ok()
        .and_then(|v| v.get("kind")?.as_str().map(|k| k == "alert"))
        .unwrap_or(false)
}

struct Link {
    opts: MqttOptions,
    state_topic: String,
    status_topic: String,
    alert_topic: String,
    team: String,
    walker: String,
    order_key: String,
    online: String,
    signed_off: String,
    drain: Duration,
}

#[derive(Debug, Clone, Copy)]
enum Tag {
    Status,
    Msg(u64),
}

impl Link {
    async fn run(
        self,
        mut queue: DiskQueue,
        mut rx: mpsc::Receiver<Cmd>,
        view: &Mutex<UplinkView>,
    ) {
        let mut stopping: Option<tokio::time::Instant> = None;
        let mut backoff = 0.25f64;
        let mut refused = false;
        let mut delivered = 0u64;
        let set = |queue: &DiskQueue, delivered: u64, state: Option<UplinkState>| {
            let mut g = lock(view);
            g.queued = queue.len() as u64;
            g.delivered = delivered;
            g.dropped = g.dropped.max(queue.dropped());
            g.oversized = queue.oversized();
            g.disk_error = queue.disk_error().map(str::to_string);
            g.memory_only = queue.memory_only();
            if let Some(s) = state {
                g.state = s;
            }
        };
        'connect: loop {
            if let Some(since) = stopping
                && (queue.is_empty() || refused || since.elapsed() >= self.drain)
            {
                break;
            }
            if refused {
                // Not retried: keep queueing what comes until asked to stop.
                take(rx.recv().await, &mut queue, &mut stopping);
                queue.save();
                set(&queue, delivered, None);
                continue;
            }
            set(&queue, delivered, Some(UplinkState::Connecting));
            let (client, events) = AsyncClient::new(self.opts.clone(), 2 * WINDOW + 8);
            let _ = client
                .publish(
                    &self.status_topic,
                    QoS::AtLeastOnce,
                    true,
                    self.online.clone(),
                )
                .await;
            // Polled by a task of its own: the select below would otherwise drop a
            // connection still being made at every message and tick.
            let mut events = Events::spawn(events);
            let mut tags: VecDeque<Tag> = VecDeque::from([Tag::Status]);
            let mut by_pkid: HashMap<u16, Tag> = HashMap::new();
            let mut acked: BTreeSet<u64> = BTreeSet::new();
            let mut next = queue.front_index();
            let mut inflight = 0usize;
            let mut connected = false;
            let mut tick = tokio::time::interval(Duration::from_millis(200));
            loop {
                // Keep the window full, in order.
                while connected && inflight < WINDOW {
                    let Some(m) = queue.get(next) else { break };
                    // An alert goes on the retained alert topic (a post started later
                    // sees it whatever states followed); the rest on the state topic.
                    let topic = if is_alert(m) {
                        &self.alert_topic
                    } else {
                        &self.state_topic
                    };
                    if client
                        .try_publish(topic, QoS::AtLeastOnce, true, m.to_string())
                        .is_err()
                    {
                        break;
                    }
                    tags.push_back(Tag::Msg(next));
                    next += 1;
                    inflight += 1;
                }
                tokio::select! {
                    cmd = rx.recv(), if stopping.is_none() => {
                        take(cmd, &mut queue, &mut stopping);
                        // A full queue may have dropped what was next.
                        next = next.max(queue.front_index());
                    }
                    ev = events.next() => match ev {
                        Ok(Event::Incoming(Packet::ConnAck(_))) => {
                            connected = true;
                            backoff = 0.25;
                            set(&queue, delivered, Some(UplinkState::Connected));
                            // The post's orders (retained: the latest of each kind at once).
                            let _ = client.try_subscribe(
                                super::orders::order_filter(&self.team),
                                QoS::AtLeastOnce,
                            );
                        }
                        Ok(Event::Incoming(Packet::Publish(p))) => {
                            let mut g = lock(view);
                            let (team, walker) = (&self.team, &self.walker);
                            g.orders.on_publish(team, walker, &self.order_key, &p.topic, &p.payload);
                        }
                        Ok(Event::Outgoing(Outgoing::Publish(pkid))) => {
                            if let Some(t) = tags.pop_front() {
                                by_pkid.insert(pkid, t);
                            }
                        }
                        Ok(Event::Incoming(Packet::PubAck(a))) => {
                            if let Some(Tag::Msg(i)) = by_pkid.remove(&a.pkid) {
                                inflight = inflight.saturating_sub(1);
                                acked.insert(i);
                                while acked.remove(&queue.front_index()) {
                                    queue.pop_front();
                                    delivered += 1;
                                }
                            }
                        }
                        Ok(_) => {}
                        Err(e) => {
                            let (why, retry) = classify_error(&e);
                            queue.save();
                            if !retry {
                                refused = true;
                                set(&queue, delivered, Some(UplinkState::Refused(why)));
                                continue 'connect;
                            }
                            set(&queue, delivered, Some(UplinkState::Down(why)));
                            break;
                        }
                    },
                    _ = tick.tick() => {
                        queue.save();
                        set(&queue, delivered, None);
                        if let Some(since) = stopping
                            && (queue.is_empty() || since.elapsed() >= self.drain)
                        {
                            // Goodbye: "signed-off" (retained) before the connection ends.
                            if connected {
                                let _ = client
                                    .publish(&self.status_topic, QoS::AtLeastOnce, true, self.signed_off.clone())
                                    .await;
                                let _ = client.disconnect().await;
                                let deadline = tokio::time::Instant::now() + Duration::from_secs(1);
                                while tokio::time::Instant::now() < deadline {
                                    match tokio::time::timeout_at(deadline, events.next()).await {
                                        Ok(Ok(Event::Outgoing(Outgoing::Disconnect))) | Ok(Err(_)) | Err(_) => break,
                                        Ok(Ok(_)) => {}
                                    }
                                }
                            }
                            break 'connect;
                        }
                    }
                }
            }
            // Wait before trying again, still taking messages in.
            let wait = tokio::time::sleep(Duration::from_secs_f64(backoff));
            tokio::pin!(wait);
            backoff = (backoff * 2.0).min(MAX_BACKOFF_S);
            loop {
                tokio::select! {
                    _ = &mut wait => break,
                    cmd = rx.recv(), if stopping.is_none() => {
                        take(cmd, &mut queue, &mut stopping);
                        set(&queue, delivered, None);
                    }
                }
            }
        }
        queue.save();
        // A refusal stays what the walker is told.
        set(
            &queue,
            delivered,
            (!refused).then_some(UplinkState::Stopped),
        );
    }
}
