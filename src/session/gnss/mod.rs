//! The GNSS receiver beside the IMU: gpsd (`gpsd://HOST:PORT`, its JSON watch stream)
//! or a raw NMEA serial port (`nmea:PATH`), read on a thread of its own that
//! reconnects when the receiver vanishes. Fixes come out with no time on the IMU's
//! clock; the session stamps them as they arrive.

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream, ToSocketAddrs};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use crate::nav::GnssFix;

pub mod epoch;
pub mod parse;
pub mod sentence;
pub use epoch::NmeaParser;
pub use parse::{GpsdParser, LineCounters};

/// gpsd's own port.
pub const GPSD_PORT: u16 = 2947;
/// A line longer than this is garbage (an NMEA sentence is at most 82 characters, a
/// gpsd report a few kilobytes).
const MAX_LINE: usize = 16 * 1024;
const READ_TIMEOUT: Duration = Duration::from_millis(200);

/// `[gnss]`: the receiver to read in live sessions (off by default). How fixes are
/// judged and used is `[nav.gnss]`.
#[derive(Debug, Clone, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct GnssSourceConfig {
    /// `gpsd://HOST:PORT`, `nmea:PATH`, or empty: no receiver.
    pub source: String,
    /// The NMEA serial port's baud rate.
    pub baud: u32,
    /// gpsd with several receivers: the one to read (its `device`, the path gpsd
    /// names it by). Empty: the first that gives a fix; the others are counted.
    pub device: String,
}

impl Default for GnssSourceConfig {
    fn default() -> Self {
        Self {
            source: String::new(),
            baud: 9600,
            device: String::new(),
        }
    }
}

impl GnssSourceConfig {
    pub fn validate(&self) -> Result<(), crate::nav::validate::Invalid> {
        use crate::nav::validate::Invalid;
        if !(50..=4_000_000).contains(&self.baud) {
            return Err(Invalid::new(
                "gnss.baud",
                format!("{} is not a baud rate (50..4000000)", self.baud),
            ));
        }
        if !self.source.is_empty() {
            GnssUrl::parse(&self.source, self.baud)
                .and_then(|u| u.check())
                .map_err(|m| Invalid::new("gnss.source", m))?;
        }
        Ok(())
    }

    /// The receiver, when one is set.
    pub fn url(&self) -> Option<GnssUrl> {
        match GnssUrl::parse(&self.source, self.baud).ok()? {
            GnssUrl::Gpsd { addr, .. } if !self.device.is_empty() => Some(GnssUrl::Gpsd {
                addr,
                device: Some(self.device.clone()),
            }),
            u => Some(u),
        }
    }
}

/// Where fixes come from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum GnssUrl {
    /// gpsd, and the one receiver of its to read (`None`: the first with a fix).
    Gpsd {
        addr: String,
        device: Option<String>,
    },
    Nmea {
        path: String,
        baud: u32,
    },
}

impl GnssUrl {
    /// `gpsd://HOST:PORT` (`gpsd://` alone: 127.0.0.1:2947) or `nmea:PATH` at `baud`.
    pub fn parse(s: &str, baud: u32) -> Result<Self, String> {
        if let Some(rest) = s.strip_prefix("gpsd://") {
            let rest = rest.trim_end_matches('/');
            let addr = match rest {
                "" => format!("127.0.0.1:{GPSD_PORT}"),
                r if r.contains(':') => r.to_string(),
                r => format!("{r}:{GPSD_PORT}"),
            };
            Ok(Self::Gpsd { addr, device: None })
        } else if let Some(path) = s.strip_prefix("nmea:") {
            if path.is_empty() {
                return Err(format!(
                    "{s:?}: nmea: needs the serial port's path (nmea:/dev/ttyUSB1)"
                ));
            }
            Ok(Self::Nmea {
                path: path.to_string(),
                baud,
            })
        } else {
            Err(format!(
                "{s:?} is not a GNSS source: give gpsd://HOST:PORT (gpsd, default 127.0.0.1:{GPSD_PORT}) or nmea:PATH (a receiver's serial port)"
            ))
        }
    }

    /// What is wrong with the receiver named, that no retry mends: an `nmea:` path that
    /// is a file (a receiver's log), not a serial port.
    pub fn check(self) -> Result<Self, String> {
        if let Self::Nmea { path, .. } = &self
            && std::path::Path::new(path).is_file()
        {
            return Err(format!(
                "nmea:{path} is a file, not a serial port: replay a receiver's log through gpsd (gpsfake -P 2947 {path}, then --gnss gpsd://127.0.0.1:2947)"
            ));
        }
        Ok(self)
    }

    pub fn describe(&self) -> String {
        match self {
            Self::Gpsd { addr, device } => match device {
                Some(d) => format!("gpsd {addr} ({d})"),
                None => format!("gpsd {addr}"),
            },
            Self::Nmea { path, baud } => format!("NMEA {path} at {baud} baud"),
        }
    }
}

/// What the receiver link is doing, for the screen.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct GnssView {
    pub source: String,
    pub connected: bool,
    pub counters: LineCounters,
    pub reconnects: u64,
    pub last_error: Option<String>,
    /// Fixes written beside the recording.
    pub recorded: u64,
    /// Fixes past [`MAX_FIXES_PER_S`] a second: neither used nor recorded.
    pub burst_dropped: u64,
}

/// The most fixes a second a receiver can mean (20 Hz receivers exist; none faster).
pub const MAX_FIXES_PER_S: f64 = 20.0;

/// Lets through at most [`MAX_FIXES_PER_S`] fixes a second of the samples' clock, with
/// a burst of as many (a token bucket): a receiver writing 100 000 reports a second
/// fills neither the recording nor the navigation.
#[derive(Debug, Clone, Default)]
pub struct FixLimiter {
    tokens: f64,
    last_t: Option<f64>,
    /// Fixes not taken.
    pub dropped: u64,
}

impl FixLimiter {
    /// Whether a fix stamped `t_s` is taken.
    pub fn take(&mut self, t_s: f64) -> bool {
        let dt = self.last_t.map_or(1.0, |t0| (t_s - t0).clamp(0.0, 1.0));
        self.last_t = Some(self.last_t.map_or(t_s, |t0| t0.max(t_s)));
        self.tokens = (self.tokens + dt * MAX_FIXES_PER_S).min(MAX_FIXES_PER_S);
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            self.dropped += 1;
            false
        }
    }
}

impl GnssView {
    /// The GNSS status line: the receiver, its last fix, what navigation did with the
    /// fixes, and where the walk is on the earth.
    pub fn line(&self, g: &crate::nav::GnssStatus) -> String {
        let link = if self.connected {
            "connected".to_string()
        } else {
            format!(
                "not connected{}",
                self.last_error
                    .as_ref()
                    .map_or(String::new(), |e| format!(" ({e})"))
            )
        };
        let burst = if self.burst_dropped > 0 {
            format!(
                ", {} over {MAX_FIXES_PER_S:.0}/s dropped",
                self.burst_dropped
            )
        } else {
            String::new()
        };
        let c = &self.counters;
        let epochs = if c.epochs > 0 {
            format!("; epochs {} (no fix {})", c.epochs, c.no_fix)
        } else {
            String::new()
        };
        format!(
            "GNSS {}: {link}; {}; lines {} ({}{burst}){epochs}; GEO {}",
            self.source,
            fixes_word(g),
            c.lines,
            c.describe_bad(),
            g.geo_word()
        )
    }
}

/// "fix 3D 9 sats +-1.8 m; used 120, refused 14 (inaccurate 14)".
pub fn fixes_word(g: &crate::nav::GnssStatus) -> String {
    let last = g.last.map_or("no fix yet".to_string(), |f| {
        format!(
            "fix {}{}{}",
            f.mode.name(),
            f.sats.map_or(String::new(), |n| format!(" {n} sats")),
            f.eph_m.map_or(String::new(), |s| format!(" +-{s:.1} m"))
        )
    });
    format!(
        "{last}; used {}, refused {} ({}){}",
        g.used,
        g.refused.total(),
        g.refused.describe(),
        g.last_correction_m
            .map_or(String::new(), |m| format!("; corrected by {m:.1} m"))
    )
}

/// The receiver thread; dropping it stops the thread.
pub struct GnssReceiver {
    rx: mpsc::Receiver<GnssFix>,
    view: Arc<Mutex<GnssView>>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

enum Parser {
    Gpsd(GpsdParser),
    Nmea(NmeaParser),
}

impl Parser {
    fn line(&mut self, l: &str) -> Vec<GnssFix> {
        match self {
            Self::Gpsd(p) => p.line(l).into_iter().collect(),
            Self::Nmea(p) => p.line(l),
        }
    }
    /// The receiver went quiet: an epoch it was sending is complete.
    fn flush(&mut self) -> Option<GnssFix> {
        match self {
            Self::Gpsd(p) => p.flush(),
            Self::Nmea(p) => p.flush(),
        }
    }
    fn counters(&self) -> LineCounters {
        match self {
            Self::Gpsd(p) => p.counters,
            Self::Nmea(p) => p.counters,
        }
    }
}

fn open(url: &GnssUrl) -> std::io::Result<Box<dyn Read + Send>> {
    match url {
        GnssUrl::Gpsd { addr, .. } => {
            let sa: SocketAddr = addr.to_socket_addrs()?.next().ok_or_else(|| {
                std::io::Error::new(std::io::ErrorKind::NotFound, format!("{addr}: no address"))
            })?;
            let mut s = TcpStream::connect_timeout(&sa, Duration::from_secs(2))?;
            s.set_read_timeout(Some(READ_TIMEOUT))?;
            s.write_all(b"?WATCH={\"enable\":true,\"json\":true};\n")?;
            Ok(Box::new(s))
        }
        GnssUrl::Nmea { path, baud } => {
            let p = serialport::new(path, *baud).timeout(READ_TIMEOUT).open()?;
            Ok(Box::new(p))
        }
    }
}

fn lock(v: &Mutex<GnssView>) -> std::sync::MutexGuard<'_, GnssView> {
    match v.lock() {
        Ok(g) => g,
        Err(p) => p.into_inner(),
    }
}

impl GnssReceiver {
    pub fn start(url: GnssUrl) -> std::io::Result<Self> {
        let (tx, rx) = mpsc::channel();
        let view = Arc::new(Mutex::new(GnssView {
            source: url.describe(),
            ..GnssView::default()
        }));
        let stop = Arc::new(AtomicBool::new(false));
        let (v, st) = (Arc::clone(&view), Arc::clone(&stop));
        let thread = std::thread::Builder::new()
            .name("pdr-gnss".into())
            .spawn(move || run(&url, &tx, &v, &st))?;
        Ok(Self {
            rx,
            view,
            stop,
            thread: Some(thread),
        })
    }

    /// The fixes that came since the last call.
    pub fn fixes(&self) -> Vec<GnssFix> {
        self.rx.try_iter().collect()
    }

    pub fn view(&self) -> GnssView {
        lock(&self.view).clone()
    }
}

impl Drop for GnssReceiver {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn run(url: &GnssUrl, tx: &mpsc::Sender<GnssFix>, view: &Mutex<GnssView>, stop: &AtomicBool) {
    let mut parser = match url {
        GnssUrl::Gpsd { device, .. } => Parser::Gpsd(GpsdParser::reading(device.clone())),
        GnssUrl::Nmea { .. } => Parser::Nmea(NmeaParser::default()),
    };
    let mut backoff = 0.25f64;
    let mut connected_before = false;
    let mut buf = vec![0u8; 4096];
    let mut line: Vec<u8> = Vec::with_capacity(256);
    while !stop.load(Ordering::Relaxed) {
        let mut src = match open(url) {
            Ok(s) => s,
            Err(e) => {
                {
                    let mut g = lock(view);
                    g.connected = false;
                    g.last_error = Some(format!("{}: {e}", url.describe()));
                }
                let until = std::time::Instant::now() + Duration::from_secs_f64(backoff);
                while std::time::Instant::now() < until && !stop.load(Ordering::Relaxed) {
                    std::thread::sleep(Duration::from_millis(20));
                }
                backoff = (backoff * 2.0).min(5.0);
                continue;
            }
        };
        backoff = 0.25;
        {
            let mut g = lock(view);
            if connected_before {
                g.reconnects += 1;
            }
            g.connected = true;
            g.last_error = None;
        }
        connected_before = true;
        line.clear();
        while !stop.load(Ordering::Relaxed) {
            match src.read(&mut buf) {
                Ok(0) => {
                    if let Some(f) = parser.flush() {
                        let _ = tx.send(f);
                    }
                    lock(view).last_error = Some(format!("{}: end of stream", url.describe()));
                    break;
                }
                Ok(n) => {
                    for &b in &buf[..n] {
                        // A line ends at LF or CR (receivers end with CR LF, a few
                        // with CR alone).
                        if b == b'\n' || b == b'\r' {
                            if !line.is_empty() {
                                let text = String::from_utf8_lossy(&line);
                                for f in parser.line(&text) {
                                    // The session is gone: nothing to hand fixes to.
                                    if tx.send(f).is_err() {
                                        return;
                                    }
                                }
                            }
                            line.clear();
                        } else if line.len() < MAX_LINE {
                            line.push(b);
                        }
                    }
                    lock(view).counters = parser.counters();
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::TimedOut
                            | std::io::ErrorKind::WouldBlock
                            | std::io::ErrorKind::Interrupted
                    ) =>
                {
                    // Quiet for a read timeout: the burst of the epoch is over.
                    if let Some(f) = parser.flush()
                        && tx.send(f).is_err()
                    {
                        return;
                    }
                    lock(view).counters = parser.counters();
                }
                Err(e) => {
                    lock(view).last_error = Some(format!("{}: {e}", url.describe()));
                    break;
                }
            }
        }
        lock(view).connected = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls() {
        assert_eq!(
            GnssUrl::parse("gpsd://", 9600).unwrap(),
            GnssUrl::Gpsd {
                addr: "127.0.0.1:2947".into(),
                device: None
            }
        );
        assert_eq!(
            GnssUrl::parse("gpsd://127.0.0.1:3000", 9600).unwrap(),
            GnssUrl::Gpsd {
                addr: "127.0.0.1:3000".into(),
                device: None
            }
        );
        assert_eq!(
            GnssUrl::parse("nmea:/dev/ttyUSB1", 4800).unwrap(),
            GnssUrl::Nmea {
                path: "/dev/ttyUSB1".into(),
                baud: 4800
            }
        );
        assert!(GnssUrl::parse("http://x", 9600).is_err() && GnssUrl::parse("nmea:", 1).is_err());
        // A receiver's log is no serial port: said once, at the start.
        let log = std::env::temp_dir().join(format!("pdr-gnss-url-{}.log", std::process::id()));
        std::fs::write(&log, "$GPGGA\n").unwrap();
        let e = GnssUrl::parse(&format!("nmea:{}", log.display()), 9600)
            .unwrap()
            .check()
            .unwrap_err();
        assert!(
            e.contains("is a file, not a serial port") && e.contains("gpsfake"),
            "{e}"
        );
        let _ = std::fs::remove_file(&log);
    }

    #[test]
    fn a_burst_of_fixes_is_cut_to_what_a_receiver_can_mean() {
        let mut l = FixLimiter::default();
        // 100 000 fixes in one second: 20 (and the burst's 20) are taken.
        let taken = (0..100_000)
            .filter(|k| l.take(10.0 + f64::from(*k) * 1e-5))
            .count();
        assert!((20..=41).contains(&taken), "{taken}");
        assert_eq!(l.dropped, 100_000 - taken as u64);
        // A 10 Hz receiver afterwards loses nothing.
        let taken = (0..100)
            .filter(|k| l.take(12.0 + f64::from(*k) * 0.1))
            .count();
        assert_eq!(taken, 100);
        // Two fixes handed over in one poll (same stamp) both count.
        assert!(l.take(30.0) && l.take(30.0));
    }
}
