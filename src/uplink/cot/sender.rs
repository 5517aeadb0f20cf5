//! The connection to a TAK server or the mesh, on a thread of its own. Streams (TCP,
//! TLS) carry TAK protocol version 0: each event its XML header, a newline and the
//! `<event>`, one after another (a reader splits after `</event>`); UDP sends one
//! event a datagram. Events wait in a bounded queue (the oldest dropped first: a
//! position report is superseded by the next); after a reconnection the latest event
//! of every unit goes first, so a server that restarted has everyone again at once.

use std::collections::{BTreeMap, VecDeque};
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream, ToSocketAddrs, UdpSocket};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use serde::Serialize;

use super::{CotConfig, CotEvent};

/// Events waiting for the connection at most (older ones are dropped first).
const PENDING_MAX: usize = 256;
/// Longest wait between attempts to connect, s: a server back from a restart has
/// every unit's latest position within about a second (one report interval while
/// walking).
const MAX_BACKOFF_S: f64 = 1.0;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Transport {
    Tcp,
    Tls,
    Udp,
}

/// `tcp://HOST:PORT`, `tls://HOST:PORT` or `udp://HOST:PORT`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CotUrl {
    pub transport: Transport,
    pub host: String,
    pub port: u16,
    /// To a multicast group: the TTL, and the interface's address (None: the system's).
    pub multicast: (u32, Option<std::net::Ipv4Addr>),
}

impl CotUrl {
    pub fn parse(url: &str) -> Result<Self, String> {
        let q = || crate::files::quote(url);
        let (transport, rest) = [
            ("tcp://", Transport::Tcp),
            ("tls://", Transport::Tls),
            ("udp://", Transport::Udp),
        ]
        .into_iter()
        .find_map(|(p, t)| url.strip_prefix(p).map(|r| (t, r)))
        .ok_or_else(|| {
            format!(
                "{} is not tcp://HOST:PORT, tls://HOST:PORT or udp://HOST:PORT",
                q()
            )
        })?;
        let rest = rest.strip_suffix('/').unwrap_or(rest);
        if rest.contains(['/', '?', '#', '@']) {
            return Err(format!("{}: give only HOST:PORT after the scheme", q()));
        }
        let (host, port) =
            crate::uplink::host_port(rest, None).map_err(|e| format!("{}: {e}", q()))?;
        Ok(Self {
            transport,
            host,
            port,
            multicast: (1, None),
        })
    }
}

impl std::fmt::Display for CotUrl {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let s = match self.transport {
            Transport::Tcp => "tcp",
            Transport::Tls => "tls",
            Transport::Udp => "udp",
        };
        if self.host.contains(':') {
            write!(f, "{s}://[{}]:{}", self.host, self.port)
        } else {
            write!(f, "{s}://{}:{}", self.host, self.port)
        }
    }
}

/// Where the connection stands: the same states as the team uplink's (connecting,
/// connected, down and retrying, refused and not retried, stopped).
pub use crate::uplink::UplinkState as CotState;

/// What the screen shows of the CoT link.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct CotView {
    pub url: String,
    pub state: CotState,
    /// Events written to the connection.
    pub sent: u64,
    /// Events dropped unsent because newer ones had piled up behind them.
    pub superseded: u64,
    /// Events still waiting when the link stopped (never sent).
    pub unsent: u64,
    /// Why nothing is sent although the link is up (no origin), said once.
    pub note: Option<String>,
    /// Why the link last went down (kept once it is back up), and how often it did.
    pub last_down: Option<String>,
    pub downs: u64,
}

impl CotView {
    /// One line: "CoT ok: 42 events to tcp://HOST:PORT", "CoT down: why", ...
    pub fn line(&self) -> String {
        let base = match &self.state {
            CotState::Connected => match &self.last_down {
                Some(w) => format!(
                    "CoT ok: {} events to {} (down {} times, last: {w})",
                    self.sent, self.url, self.downs
                ),
                None => format!("CoT ok: {} events to {}", self.sent, self.url),
            },
            CotState::Connecting => format!("CoT connecting to {}", self.url),
            CotState::Down(w) => format!("CoT down ({} sent): {w}", self.sent),
            CotState::Refused(w) => format!("CoT REFUSED: {w}"),
            CotState::Stopped if self.unsent > 0 => format!(
                "CoT stopped ({} events sent to {}, {} never sent)",
                self.sent, self.url, self.unsent
            ),
            CotState::Stopped => format!("CoT stopped ({} events sent to {})", self.sent, self.url),
        };
        let base = if self.superseded > 0 {
            format!("{base}, {} superseded unsent", self.superseded)
        } else {
            base
        };
        match &self.note {
            Some(n) => format!("{base}; {n}"),
            None => base,
        }
    }

    /// A state the walker must see in red (amber while down).
    pub fn alarming(&self) -> bool {
        matches!(self.state, CotState::Refused(_)) || self.note.is_some()
    }
}

#[derive(Default)]
struct Inner {
    pending: VecDeque<CotEvent>,
    latest: BTreeMap<String, String>,
    stop: bool,
}

/// A running CoT link. [`CotSender::send`] never waits on the network.
pub struct CotSender {
    shared: Arc<(Mutex<Inner>, Condvar)>,
    view: Arc<Mutex<CotView>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    match m.lock() {
        Ok(g) => g,
        Err(p) => p.into_inner(),
    }
}

enum Conn {
    Tcp(TcpStream),
    Tls(Box<rustls::StreamOwned<rustls::ClientConnection, TcpStream>>),
    Udp(UdpSocket, SocketAddr),
}

impl Conn {
    /// Whether what was written so far went into a connection still open (TCP: the
    /// server has not closed or reset it). Other transports cannot tell.
    fn confirms(&self) -> bool {
        matches!(self, Conn::Tcp(_))
    }

    fn check(&mut self) -> std::io::Result<()> {
        match self {
            Conn::Tcp(s) => check_open(s),
            _ => Ok(()),
        }
    }

    fn send(&mut self, xml: &str) -> std::io::Result<()> {
        match self {
            Conn::Tcp(s) => {
                check_open(s)?;
                s.write_all(xml.as_bytes())?;
                s.flush()
            }
            Conn::Tls(s) => {
                s.write_all(xml.as_bytes())?;
                s.flush()
            }
            Conn::Udp(s, to) => s.send_to(xml.as_bytes(), *to).map(|_| ()),
        }
    }
}

/// The longest a TLS handshake may take.
const HANDSHAKE_DEADLINE: Duration = Duration::from_secs(10);

/// A stream whose reads and writes fail as timed out once `until` has passed (each
/// read waits at most until then): a deadline for a whole exchange, not a byte.
struct Deadline<'a> {
    s: &'a mut TcpStream,
    until: Instant,
}

impl Deadline<'_> {
    fn left(&self) -> std::io::Result<Duration> {
        let left = self.until.saturating_duration_since(Instant::now());
        if left.is_zero() {
            Err(std::io::Error::new(
                std::io::ErrorKind::TimedOut,
                "past the deadline",
            ))
        } else {
            Ok(left)
        }
    }
}

impl Read for Deadline<'_> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let left = self.left()?;
        self.s.set_read_timeout(Some(left))?;
        match self.s.read(buf) {
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => Err(std::io::Error::new(
                std::io::ErrorKind::TimedOut,
                "past the deadline",
            )),
            r => r,
        }
    }
}

impl Write for Deadline<'_> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.left()?;
        self.s.write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.s.flush()
    }
}

fn resolve(url: &CotUrl) -> std::io::Result<SocketAddr> {
    (url.host.as_str(), url.port)
        .to_socket_addrs()?
        .next()
        .ok_or_else(|| std::io::Error::other(format!("{} has no address", url.host)))
}

fn connect(url: &CotUrl, tls: Option<&Arc<rustls::ClientConfig>>) -> Result<Conn, (String, bool)> {
    let io = |e: std::io::Error| (e.to_string(), true);
    let addr = resolve(url).map_err(io)?;
    match url.transport {
        Transport::Udp => {
            let bind = if addr.is_ipv4() {
                "0.0.0.0:0"
            } else {
                "[::]:0"
            };
            let s = UdpSocket::bind(bind).map_err(io)?;
            if let std::net::IpAddr::V4(group) = addr.ip()
                && group.is_multicast()
            {
                s.set_multicast_ttl_v4(url.multicast.0).map_err(io)?;
                if let Some(via) = &url.multicast.1 {
                    socket2::SockRef::from(&s)
                        .set_multicast_if_v4(via)
                        .map_err(|e| (format!("cot.multicast_interface {via}: {e}"), false))?;
                }
            }
            Ok(Conn::Udp(s, addr))
        }
        Transport::Tcp | Transport::Tls => {
            let s = TcpStream::connect_timeout(&addr, Duration::from_secs(5)).map_err(io)?;
            s.set_write_timeout(Some(Duration::from_secs(5)))
                .map_err(io)?;
            s.set_read_timeout(Some(Duration::from_secs(5)))
                .map_err(io)?;
            let _ = s.set_nodelay(true);
            if url.transport == Transport::Tcp {
                return Ok(Conn::Tcp(s));
            }
            let Some(cfg) = tls else {
                return Err(("no TLS settings".into(), false));
            };
            let name = rustls_pki_types::ServerName::try_from(url.host.clone())
                .map_err(|e| (format!("{}: {e}", url.host), false))?;
            let mut conn = rustls::ClientConnection::new(Arc::clone(cfg), name)
                .map_err(|e| (e.to_string(), false))?;
            let mut s = s;
            // The handshake now, so a certificate that is not trusted is said as that;
            // within a deadline, so a server that trickles bytes cannot hold it open.
            {
                let mut d = Deadline {
                    s: &mut s,
                    until: Instant::now() + HANDSHAKE_DEADLINE,
                };
                while conn.is_handshaking() {
                    conn.complete_io(&mut d).map_err(|e| {
                        if e.kind() == std::io::ErrorKind::TimedOut {
                            return (
                                format!(
                                    "the TLS handshake did not finish in {} s: reconnecting",
                                    HANDSHAKE_DEADLINE.as_secs()
                                ),
                                true,
                            );
                        }
                        let s = e.to_string();
                        let trust = s.to_lowercase().contains("certificate");
                        (
                            if trust {
                                format!(
                                    "the server's certificate is not trusted ({s}): check cot.ca_file"
                                )
                            } else {
                                format!("TLS failed: {s}")
                            },
                            !trust,
                        )
                    })?;
                }
            }
            s.set_read_timeout(Some(Duration::from_secs(5)))
                .map_err(io)?;
            Ok(Conn::Tls(Box::new(rustls::StreamOwned::new(conn, s))))
        }
    }
}

impl CotSender {
    /// Starts the link of `cfg.url`.
    pub fn start(cfg: &CotConfig) -> Result<Self, String> {
        cfg.validate().map_err(|e| e.to_string())?;
        let mut url = CotUrl::parse(&cfg.url)?;
        url.multicast = (cfg.multicast_ttl, cfg.multicast_interface.parse().ok());
        let tls = if url.transport == Transport::Tls {
            let up = crate::uplink::UplinkConfig {
                ca_file: cfg.ca_file.clone(),
                client_cert: cfg.client_cert.clone(),
                client_key: cfg.client_key.clone(),
                ..Default::default()
            };
            Some(Arc::new(
                crate::uplink::client::tls_client_config(&up)
                    .map_err(|e| e.replace("uplink.", "cot."))?,
            ))
        } else {
            None
        };
        let shared = Arc::new((Mutex::new(Inner::default()), Condvar::new()));
        let view = Arc::new(Mutex::new(CotView {
            url: url.to_string(),
            ..CotView::default()
        }));
        let (sh, v) = (Arc::clone(&shared), Arc::clone(&view));
        let thread = std::thread::Builder::new()
            .name("pdr-cot".into())
            .spawn(move || run(&url, tls.as_ref(), &sh, &v))
            .map_err(|e| format!("cannot start the CoT thread: {e}"))?;
        Ok(Self {
            shared,
            view,
            thread: Some(thread),
        })
    }

    /// Hands an event over (never waits on the network).
    pub fn send(&self, ev: CotEvent) {
        let (m, cv) = &*self.shared;
        let mut g = lock(m);
        g.latest.insert(ev.uid.clone(), ev.xml.clone());
        g.pending.push_back(ev);
        if g.pending.len() > PENDING_MAX {
            g.pending.pop_front();
            lock(&self.view).superseded += 1;
        }
        cv.notify_one();
    }

    /// Says why nothing is sent although the link is up.
    pub fn set_note(&self, note: &str) {
        lock(&self.view).note = Some(note.to_string());
    }

    pub fn view(&self) -> CotView {
        lock(&self.view).clone()
    }

    /// Ends the link: what waits is sent for up to `drain` while the server takes it.
    pub fn stop(mut self, drain: Duration) -> CotView {
        let deadline = Instant::now() + drain;
        {
            let (m, cv) = &*self.shared;
            lock(m).stop = true;
            cv.notify_all();
        }
        if let Some(t) = self.thread.take() {
            while !t.is_finished() && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(20));
            }
            if t.is_finished() {
                let _ = t.join();
            }
        }
        let mut v = self.view();
        v.unsent += lock(&self.shared.0).pending.len() as u64;
        if !matches!(v.state, CotState::Refused(_)) {
            v.state = CotState::Stopped;
        }
        v
    }
}

impl Drop for CotSender {
    fn drop(&mut self) {
        let (m, cv) = &*self.shared;
        lock(m).stop = true;
        cv.notify_all();
    }
}

fn run(
    url: &CotUrl,
    tls: Option<&Arc<rustls::ClientConfig>>,
    shared: &(Mutex<Inner>, Condvar),
    view: &Mutex<CotView>,
) {
    let (m, cv) = shared;
    let set = |s: CotState| {
        let mut v = lock(view);
        if let CotState::Down(w) = &s {
            v.downs += u64::from(matches!(v.state, CotState::Connected));
            v.last_down = Some(w.clone());
        }
        v.state = s;
    };
    let mut backoff = 0.25f64;
    loop {
        if lock(m).stop && lock(m).pending.is_empty() {
            return;
        }
        let mut conn = match connect(url, tls) {
            Ok(c) => c,
            Err((why, retry)) => {
                if !retry {
                    set(CotState::Refused(why));
                    return;
                }
                set(CotState::Down(why));
                // The wait before trying again ends at once when asked to stop.
                let until = Instant::now() + Duration::from_secs_f64(backoff);
                backoff = (backoff * 2.0).min(MAX_BACKOFF_S);
                while Instant::now() < until {
                    if lock(m).stop {
                        return;
                    }
                    std::thread::sleep(Duration::from_millis(50));
                }
                continue;
            }
        };
        backoff = 0.25;
        set(CotState::Connected);
        // Everyone's latest first: a server that restarted has the whole team again.
        let mut resend: Vec<String> = {
            let g = lock(m);
            let latest: Vec<String> = g.latest.values().cloned().collect();
            // What waits and is already someone's latest goes once.
            let waiting: std::collections::BTreeSet<String> =
                g.pending.iter().map(|e| e.xml.clone()).collect();
            latest
                .into_iter()
                .filter(|x| !waiting.contains(x))
                .collect()
        };
        // The last event written into a TCP connection: counted as sent once the
        // connection is seen still open after it (before the next write, or on the
        // next idle tick); if the server closed or reset it, the event goes back to
        // the front of the queue for the next connection.
        let mut in_flight: Option<CotEvent> = None;
        let confirms = conn.confirms();
        // Whether a TLS server still answers (pinged when quiet), under a unit's uid.
        let mut alive = alive::Alive::new(Instant::now());
        let mut pace = pace::Pace::new(!matches!(conn, Conn::Udp(..)));
        let uid = || {
            lock(m)
                .latest
                .keys()
                .next()
                .cloned()
                .unwrap_or("pdr".into())
        };
        let requeue = |e: Option<CotEvent>| {
            if let Some(ev) = e {
                lock(m).pending.push_front(ev);
            }
        };
        'send: loop {
            let next = if let Some(x) = resend.pop() {
                Some(CotEvent {
                    uid: String::new(),
                    xml: x,
                })
            } else {
                let mut g = lock(m);
                while g.pending.is_empty() && !g.stop {
                    let (ng, _) = match cv.wait_timeout(g, Duration::from_millis(500)) {
                        Ok(r) => r,
                        Err(p) => p.into_inner(),
                    };
                    g = ng;
                    if g.pending.is_empty() {
                        drop(g);
                        if let Err(why) = alive::tend(&mut conn, &mut alive, &uid()) {
                            requeue(in_flight.take());
                            set(CotState::Down(format!("{url}: {why}")));
                            break 'send;
                        }
                        g = lock(m);
                    }
                    if in_flight.is_some() && g.pending.is_empty() {
                        drop(g);
                        match conn.check() {
                            Ok(()) => {
                                in_flight = None;
                                lock(view).sent += 1;
                            }
                            Err(e) => {
                                requeue(in_flight.take());
                                set(CotState::Down(format!("{url}: {e}")));
                                break 'send;
                            }
                        }
                        g = lock(m);
                    }
                }
                if g.pending.is_empty() && g.stop {
                    drop(g);
                    if in_flight.is_some() {
                        if conn.check().is_ok() {
                            lock(view).sent += 1;
                        } else {
                            lock(view).unsent += 1;
                        }
                    }
                    set(CotState::Stopped);
                    return;
                }
                g.pending.pop_front()
            };
            let Some(ev) = next else { continue };
            if let Err(why) = alive::tend(&mut conn, &mut alive, &uid()) {
                requeue(Some(ev));
                requeue(in_flight.take());
                set(CotState::Down(format!("{url}: {why}")));
                break 'send;
            }
            pace.wait();
            let sent = conn.send(&ev.xml);
            pace.wrote(Instant::now());
            match sent {
                Ok(()) => {
                    // The write's check found the connection open: what went before
                    // it arrived.
                    if in_flight.take().is_some() || !confirms {
                        lock(view).sent += 1;
                    }
                    if confirms {
                        in_flight = Some(ev);
                    }
                }
                Err(e) => {
                    requeue(Some(ev));
                    requeue(in_flight.take());
                    set(CotState::Down(format!("{url}: {e}")));
                    break 'send;
                }
            }
        }
    }
}

mod alive;
mod pace;
use alive::check_open;
#[cfg(test)]
mod tests;
