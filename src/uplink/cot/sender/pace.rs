//! The pace of a stream's writes, as a TAK client sends: its own event first and alone,
//! then one event at a time. FreeTAKServer reads a new connection's first read as the
//! client's own event (a read holding more than one, the last cut off, fails it and the
//! connection is closed), and any later read that ends inside an event as a broken
//! client: a backlog written at once after a restart (every unit's latest and what
//! waited) lost all of it there, reconnect after reconnect. So after a connect the first
//! event goes alone and the next waits [`HELLO_PAUSE`]; after that, writes are at least
//! [`GAP`] apart (200 events a second: a 256-event backlog in about 1.3 s), each event
//! whole in one write, so that a server reading until its socket is quiet for a moment
//! (FreeTAKServer: 1 ms) reads whole events. Datagrams are paced alike (no burst for a
//! receiver's socket buffer to drop), without the pause.

use std::time::{Duration, Instant};

/// After a stream's first event, the wait before its second: the server's handshake
/// read of a new client (FreeTAKServer's takes the connection's first read).
pub(super) const HELLO_PAUSE: Duration = Duration::from_millis(1500);
/// Between two writes at least.
pub(super) const GAP: Duration = Duration::from_millis(5);

/// The writes on one connection so far.
#[derive(Debug, Clone, Copy)]
pub(super) struct Pace {
    stream: bool,
    writes: u64,
    last: Option<Instant>,
}

impl Pace {
    pub(super) fn new(stream: bool) -> Self {
        Self {
            stream,
            writes: 0,
            last: None,
        }
    }

    /// When the next write may go.
    pub(super) fn next_at(&self) -> Option<Instant> {
        let last = self.last?;
        Some(if self.stream && self.writes == 1 {
            last + HELLO_PAUSE
        } else {
            last + GAP
        })
    }

    /// Waits until the next write may go.
    pub(super) fn wait(&self) {
        if let Some(at) = self.next_at() {
            let now = Instant::now();
            if at > now {
                std::thread::sleep(at - now);
            }
        }
    }

    /// A write went at `now`.
    pub(super) fn wrote(&mut self, now: Instant) {
        self.writes += 1;
        self.last = Some(now);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stream_s_first_event_goes_alone_then_one_at_a_time() {
        let t = Instant::now();
        let mut p = Pace::new(true);
        assert_eq!(p.next_at(), None);
        p.wrote(t);
        assert_eq!(p.next_at(), Some(t + HELLO_PAUSE));
        p.wrote(t + HELLO_PAUSE);
        assert_eq!(p.next_at(), Some(t + HELLO_PAUSE + GAP));
        let mut u = Pace::new(false);
        u.wrote(t);
        assert_eq!(u.next_at(), Some(t + GAP));
    }
}
