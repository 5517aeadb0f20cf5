//! The command post's connection: a thread subscribed to the team's topics (a
//! persistent MQTT session, so the broker keeps what comes while the post is away),
//! feeding the board and the record of every message.

use std::io::Write;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use rumqttc::{AsyncClient, Event, MqttOptions, Packet, QoS};

use super::{TeamBoard, TeamConfig};
use crate::uplink::{BrokerUrl, TOPIC_ROOT, UplinkConfig};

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
            let tls = crate::uplink::client::tls_client_config(cfg)?;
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
                                            "received_utc": crate::walk::export::iso_ms(crate::uplink::now_epoch_s()),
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
                                    let (why, retry) = crate::uplink::client::classify_error(&e);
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
