//! Whether a TLS server still answers, judged as ATAK judges its own streaming link: a
//! ping (`t-x-c-t`, which TAK Server and FreeTAKServer answer with `t-x-c-t-r`) after
//! 15 s without a byte from the server, and the link given up once a server that has
//! answered on this connection has been silent for 25 s (packets dropped, the socket
//! left open: writes still go into the kernel's buffer and nothing else would notice).
//! What the server sends is read and dropped. A server that never answers a ping is
//! not judged (a plain listener); a write blocked for 5 s fails by its own timeout.

use std::io::Read;
use std::time::{Duration, Instant};

use super::Conn;

/// Quiet this long from the server: a ping.
pub(super) const PING_AFTER: Duration = Duration::from_secs(15);
/// Quiet this long from a server that has answered: the link is dead.
pub(super) const DEAD_AFTER: Duration = Duration::from_secs(25);

/// What the link has heard from the server.
#[derive(Debug, Clone, Copy)]
pub(super) struct Alive {
    last_heard: Instant,
    last_ping: Option<Instant>,
    answered: bool,
}

/// What is due now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Due {
    Nothing,
    Ping,
    Dead(Duration),
}

impl Alive {
    pub(super) fn new(now: Instant) -> Self {
        Self {
            last_heard: now,
            last_ping: None,
            answered: false,
        }
    }

    pub(super) fn heard(&mut self, now: Instant) {
        self.last_heard = now;
        self.answered = true;
    }

    pub(super) fn due(&mut self, now: Instant) -> Due {
        let quiet = now.saturating_duration_since(self.last_heard);
        if self.answered && quiet >= DEAD_AFTER {
            return Due::Dead(quiet);
        }
        let pinged_lately = self
            .last_ping
            .is_some_and(|p| now.saturating_duration_since(p) < PING_AFTER);
        if quiet >= PING_AFTER && !pinged_lately {
            self.last_ping = Some(now);
            return Due::Ping;
        }
        Due::Nothing
    }
}

/// What a server sends is read (and dropped) at most this much before each event:
/// a server that talks back without end cannot starve the sender.
pub(super) const READ_BUDGET_BYTES: usize = 64 * 1024;

/// A stream whose peer has closed it reads 0 at once: found before the write that
/// would vanish into it (a server that restarted took none of it).
pub(super) fn check_open(s: &std::net::TcpStream) -> std::io::Result<()> {
    s.set_nonblocking(true)?;
    let mut buf = [0u8; 8192];
    let mut read = 0;
    let r = loop {
        if read >= READ_BUDGET_BYTES {
            // More is coming: the connection is open, and sending goes first.
            break Ok(());
        }
        match (&*s).read(&mut buf) {
            Ok(0) => {
                break Err(std::io::Error::new(
                    std::io::ErrorKind::ConnectionReset,
                    "the server closed the connection",
                ));
            }
            // A server may send (pings, other units): not ours to read here.
            Ok(n) => read += n,
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => break Err(e),
        }
    };
    s.set_nonblocking(false)?;
    r
}

/// ATAK's ping: `uid-ping`, `t-x-c-t`, at no place, stale in 10 s.
pub(super) fn ping_xml(uid: &str, now_epoch_s: f64) -> String {
    let t = crate::walk::time::iso_ms(now_epoch_s);
    let stale = crate::walk::time::iso_ms(now_epoch_s + 10.0);
    format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\" standalone=\"yes\"?><event version=\"2.0\" uid=\"{}-ping\" type=\"t-x-c-t\" how=\"h-g-i-g-o\" time=\"{t}\" start=\"{t}\" stale=\"{stale}\"><point lat=\"0.0\" lon=\"0.0\" hae=\"0.0\" ce=\"9999999.0\" le=\"9999999.0\"/><detail/></event>",
        crate::walk::export::xml_escape(uid)
    )
}

/// Reads (and drops) what a TLS server has sent, without waiting: the bytes read; an
/// error when the server closed the connection.
fn drain(
    s: &mut rustls::StreamOwned<rustls::ClientConnection, std::net::TcpStream>,
) -> std::io::Result<usize> {
    s.sock.set_nonblocking(true)?;
    let mut buf = [0u8; 8192];
    let mut read = 0;
    let r = loop {
        if read >= READ_BUDGET_BYTES {
            break Ok(read);
        }
        match s.read(&mut buf) {
            Ok(0) => {
                break Err(std::io::Error::new(
                    std::io::ErrorKind::ConnectionReset,
                    "the server closed the connection",
                ));
            }
            Ok(n) => read += n,
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break Ok(read),
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => break Err(e),
        }
    };
    s.sock.set_nonblocking(false)?;
    r
}

/// Tends a TLS link: what the server sent read, a ping when due (under `uid`); an
/// error (the link is to be given up) when the server closed it or stopped answering.
pub(super) fn tend(conn: &mut Conn, alive: &mut Alive, uid: &str) -> Result<(), String> {
    let Conn::Tls(s) = conn else {
        return Ok(());
    };
    let now = Instant::now();
    if drain(s).map_err(|e| e.to_string())? > 0 {
        alive.heard(now);
    }
    match alive.due(now) {
        Due::Nothing => Ok(()),
        Due::Ping => conn
            .send(&ping_xml(uid, crate::uplink::now_epoch_s()))
            .map_err(|e| e.to_string()),
        Due::Dead(q) => Err(format!(
            "the server has not answered for {} s: reconnecting",
            q.as_secs()
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_quiet_server_is_pinged_and_one_that_answered_then_fell_silent_is_given_up() {
        let t0 = Instant::now();
        let at = |s: u64| t0 + Duration::from_secs(s);
        let mut a = Alive::new(t0);
        assert_eq!(a.due(at(10)), Due::Nothing);
        assert_eq!(a.due(at(15)), Due::Ping);
        assert_eq!(a.due(at(20)), Due::Nothing);
        // Never answered: pinged again, never given up.
        assert_eq!(a.due(at(30)), Due::Ping);
        assert_eq!(a.due(at(100)), Due::Ping);
        // It answers; then falls silent: a ping at 15 s, given up at 25 s.
        a.heard(at(101));
        assert_eq!(a.due(at(116)), Due::Ping);
        assert_eq!(a.due(at(125)), Due::Nothing);
        assert_eq!(a.due(at(126)), Due::Dead(Duration::from_secs(25)));
        assert!(ping_xml("pdr-t-w1", 0.0).contains("uid=\"pdr-t-w1-ping\" type=\"t-x-c-t\""));
    }
}
