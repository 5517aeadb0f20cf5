//! A slow radio link on loopback: a TCP relay that hands every byte on after a fixed
//! delay in each direction (a round trip of twice that), in order, at full rate.

use std::io::{Read, Write};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// Relays connections to 127.0.0.1:`upstream`, `one_way` late each way. Returns the
/// relay's port; it runs until the test process ends.
pub fn start(upstream: u16, one_way: Duration) -> u16 {
    let l = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = l.local_addr().unwrap().port();
    std::thread::spawn(move || {
        for c in l.incoming() {
            let Ok(down) = c else { continue };
            let Ok(up) = TcpStream::connect(("127.0.0.1", upstream)) else {
                continue;
            };
            for (from, to) in [(&down, &up), (&up, &down)] {
                if let (Ok(from), Ok(to)) = (from.try_clone(), to.try_clone()) {
                    pipe(from, to, one_way);
                }
            }
        }
    });
    port
}

/// One direction: a reader that stamps each chunk with when it is due, and a writer
/// that holds it until then. The end of the stream is handed on as late.
fn pipe(mut from: TcpStream, mut to: TcpStream, delay: Duration) {
    let (tx, rx) = mpsc::channel::<(Instant, Vec<u8>)>();
    std::thread::spawn(move || {
        let mut buf = vec![0u8; 16 * 1024];
        loop {
            let n = from.read(&mut buf).unwrap_or(0);
            if tx
                .send((Instant::now() + delay, buf[..n].to_vec()))
                .is_err()
                || n == 0
            {
                break;
            }
        }
    });
    std::thread::spawn(move || {
        for (due, bytes) in rx {
            let now = Instant::now();
            if due > now {
                std::thread::sleep(due - now);
            }
            if bytes.is_empty() || to.write_all(&bytes).is_err() {
                break;
            }
        }
        let _ = to.shutdown(Shutdown::Write);
    });
}
