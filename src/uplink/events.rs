//! rumqttc's event loop, polled by a task of its own.
//!
//! `EventLoop::poll` makes the connection itself (TCP, TLS, CONNECT and its CONNACK)
//! inside the future it returns, so a `poll` dropped before it is done (the losing
//! branch of a `select!`, a `timeout`) drops the half-made connection with it. A link
//! whose handshake takes longer than the caller's other wake-ups (a 200 ms tick, the
//! next message handed over) would then never connect: a radio link of 300 ms round
//! trip, a loaded tablet. Here the loop is polled by a task that is never cancelled
//! and hands every event over a channel, whose `recv` may be cancelled freely.

use rumqttc::{ConnectionError, Event, EventLoop};
use tokio::sync::mpsc;
use tokio::task::JoinHandle;

/// Events handed over, waiting for the link, at most (the task waits meanwhile).
const BACKLOG: usize = 64;

/// One connection's events. The first error ends it (the loop's own reconnection is
/// not used: the caller waits and builds a new client). Dropping it drops the
/// connection.
pub struct Events {
    rx: mpsc::Receiver<Result<Event, ConnectionError>>,
    task: JoinHandle<()>,
}

impl Events {
    /// Starts polling `events` on the current tokio runtime.
    pub fn spawn(mut events: EventLoop) -> Self {
        let (tx, rx) = mpsc::channel(BACKLOG);
        let task = tokio::spawn(async move {
            loop {
                let ev = events.poll().await;
                let end = ev.is_err();
                if tx.send(ev).await.is_err() || end {
                    break;
                }
            }
        });
        Self { rx, task }
    }

    /// The next event; cancel safe. After the connection's error, the task has ended,
    /// and every further call says so as an error too.
    pub async fn next(&mut self) -> Result<Event, ConnectionError> {
        match self.rx.recv().await {
            Some(ev) => ev,
            None => Err(ConnectionError::Io(std::io::Error::new(
                std::io::ErrorKind::ConnectionAborted,
                "the connection has ended",
            ))),
        }
    }
}

impl Drop for Events {
    fn drop(&mut self) {
        self.task.abort();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rumqttc::{AsyncClient, MqttOptions};
    use std::time::Duration;

    /// As the uplink's thread runs it: one thread, timers and sockets.
    fn runtime() -> tokio::runtime::Runtime {
        tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap()
    }

    /// A broker that accepts the connection and answers CONNECT only after `delay`.
    async fn slow_broker(delay: Duration) -> u16 {
        use tokio::io::{AsyncReadExt, AsyncWriteExt};
        let l = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let port = l.local_addr().unwrap().port();
        tokio::spawn(async move {
            while let Ok((mut s, _)) = l.accept().await {
                tokio::spawn(async move {
                    let mut buf = [0u8; 256];
                    if s.read(&mut buf).await.unwrap_or(0) == 0 {
                        return;
                    }
                    tokio::time::sleep(delay).await;
                    // CONNACK, session not present, accepted.
                    let _ = s.write_all(&[0x20, 0x02, 0x00, 0x00]).await;
                    let _ = s.read(&mut buf).await;
                });
            }
        });
        port
    }

    /// The bar: a CONNACK that takes longer than the waits the caller selects against
    /// (600 ms against 100 ms) still connects.
    #[test]
    fn a_connection_slower_than_the_callers_wakeups_is_made() {
        runtime().block_on(async {
            let port = slow_broker(Duration::from_millis(600)).await;
            let (_client, ev) = AsyncClient::new(MqttOptions::new("t", "127.0.0.1", port), 8);
            let mut ev = Events::spawn(ev);
            let t = tokio::time::Instant::now();
            let mut wakeups = 0;
            loop {
                match tokio::time::timeout(Duration::from_millis(100), ev.next()).await {
                    Err(_) => wakeups += 1,
                    Ok(Ok(Event::Incoming(rumqttc::Packet::ConnAck(_)))) => break,
                    Ok(other) => panic!("not a CONNACK: {other:?}"),
                }
                assert!(t.elapsed() < Duration::from_secs(5), "never connected");
            }
            // At least one wait ended while the connection was being made.
            assert!(wakeups >= 1, "the CONNACK came before any wake-up");
        });
    }

    /// Why: polling `EventLoop::poll` itself under the same timeout never connects
    /// (each timeout drops the connection being made; the CONNACK takes 2 s here, so
    /// no wait of the second the test runs can see one).
    #[test]
    fn polling_the_loop_under_a_timeout_never_connects() {
        runtime().block_on(async {
            let port = slow_broker(Duration::from_millis(2000)).await;
            let (_client, mut ev) = AsyncClient::new(MqttOptions::new("t", "127.0.0.1", port), 8);
            for _ in 0..10 {
                if let Ok(e) = tokio::time::timeout(Duration::from_millis(100), ev.poll()).await {
                    panic!("connected or failed: {e:?}");
                }
            }
        });
    }
}
