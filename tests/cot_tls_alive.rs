//! A TLS link whose server stops answering (issue 44's bar): a TAK-like server on
//! loopback (rustls) answers the walker's first ping with a pong, as TAK Server and
//! FreeTAKServer do, then stops reading and writing with the socket left open (what a
//! dropped path looks like to the client: its writes still go into the kernel's buffer).
//! The walker notices within 30 s, says so in its status lines, and reconnects.

mod common;

use std::io::{Read, Write};
use std::net::TcpListener;
use std::process::Stdio;
use std::sync::Arc;
use std::sync::mpsc::{Receiver, channel};
use std::time::{Duration, Instant};

use common::broker::{DEMO, pdr, test_certificates, tmp};
use common::live::{lines_of, wait_for};
use rustls_pki_types::pem::PemObject;
use rustls_pki_types::{CertificateDer, PrivateKeyDer};

/// What the server saw: a connection accepted (its number), the ping answered.
#[derive(Debug, PartialEq)]
enum Seen {
    Accepted(usize),
    Pinged,
}

/// The server: every connection through TLS; the first answers one ping, then goes
/// silent with its socket open; later ones read what comes. (ring's provider, as pdr's
/// own client uses.)
#[allow(deprecated)]
fn tak_like_server(dir: &std::path::Path) -> (u16, Receiver<(Seen, Instant)>) {
    let certs: Vec<CertificateDer<'static>> = CertificateDer::pem_file_iter(dir.join("server.pem"))
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    let key = PrivateKeyDer::from_pem_file(dir.join("server.key")).unwrap();
    let cfg = Arc::new(
        rustls::ServerConfig::builder_with_provider(Arc::new(
            rustls::crypto::ring::default_provider(),
        ))
        .with_safe_default_protocol_versions()
        .unwrap()
        .with_no_client_auth()
        .with_single_cert(certs, key)
        .unwrap(),
    );
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let (tx, rx) = channel();
    std::thread::spawn(move || {
        for (k, stream) in listener.incoming().enumerate() {
            let Ok(stream) = stream else { return };
            let _ = tx.send((Seen::Accepted(k), Instant::now()));
            let (cfg, tx) = (Arc::clone(&cfg), tx.clone());
            std::thread::spawn(move || {
                let conn = rustls::ServerConnection::new(cfg).unwrap();
                let mut tls = rustls::StreamOwned::new(conn, stream);
                let mut seen = String::new();
                let mut buf = [0u8; 4096];
                while let Ok(n) = tls.read(&mut buf) {
                    if n == 0 {
                        return;
                    }
                    seen.push_str(&String::from_utf8_lossy(&buf[..n]));
                    if k == 0 && seen.contains("type=\"t-x-c-t\"") {
                        let pong = "<event version=\"2.0\" uid=\"takPong\" type=\"t-x-c-t-r\" how=\"h-g-i-g-o\" time=\"2026-12-25T12:00:00.000Z\" start=\"2026-12-25T12:00:00.000Z\" stale=\"2026-12-25T12:00:10.000Z\"><point lat=\"0\" lon=\"0\" hae=\"0\" ce=\"9999999\" le=\"9999999\"/><detail/></event>";
                        let _ = tls.write_all(pong.as_bytes());
                        let _ = tls.flush();
                        let _ = tx.send((Seen::Pinged, Instant::now()));
                        // Silent from now on, the socket held open.
                        std::thread::sleep(Duration::from_secs(300));
                        return;
                    }
                }
            });
        }
    });
    (port, rx)
}

#[test]
fn a_tls_server_that_stops_answering_is_noticed_and_reconnected_within_30_s() {
    let d = tmp("cot-tls-alive");
    test_certificates(&d);
    let (port, seen) = tak_like_server(&d);
    let cfg = d.join("tls.toml");
    std::fs::write(
        &cfg,
        format!(
            "[export]\norigin = \"52.0,13.0,40.0,30.0\"\n[cot]\nca_file = \"{}\"\n",
            d.join("ca.pem").display()
        ),
    )
    .unwrap();
    let mut walker = pdr(&d)
        .args(["replay", DEMO, "--no-tui", "--speed", "1", "--config"])
        .arg(&cfg)
        .args([
            "--cot",
            &format!("tls://127.0.0.1:{port}"),
            "--walker",
            "w1",
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let out = lines_of(walker.stdout.take().unwrap());
    let err = lines_of(walker.stderr.take().unwrap());
    let next = |what: Seen, secs: u64| {
        let until = Instant::now() + Duration::from_secs(secs);
        while Instant::now() < until {
            if let Ok((s, t)) = seen.recv_timeout(Duration::from_millis(100))
                && s == what
            {
                return t;
            }
        }
        panic!("the server never saw {what:?} in {secs} s");
    };
    next(Seen::Accepted(0), 10);
    // The walker pings after 15 s without a byte from the server; it is answered once.
    let silent_from = next(Seen::Pinged, 25);
    let back = next(Seen::Accepted(1), 40);
    let took = back.duration_since(silent_from).as_secs_f64();
    eprintln!("reconnected {took:.1} s after the server fell silent");
    assert!(
        took <= 30.0,
        "reconnected {took:.1} s after the server fell silent"
    );
    // Said where the walker looks: the status lines (stderr carries the log).
    let mut text = String::new();
    let said = wait_for(&out, "has not answered", 3.0, &mut text)
        .or_else(|| wait_for(&err, "has not answered", 1.0, &mut text));
    let _ = walker.kill();
    let _ = walker.wait();
    assert!(said.is_some(), "{text}");
    let _ = std::fs::remove_dir_all(&d);
}
