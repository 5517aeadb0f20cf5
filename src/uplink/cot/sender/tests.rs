use super::*;
use std::net::TcpListener;

fn event(k: usize) -> CotEvent {
    CotEvent {
        uid: format!("u{}", k % 3),
        xml: format!("<?xml version=\"1.0\"?>\n<event uid=\"u{k}\"></event>"),
    }
}

#[test]
fn a_server_that_talks_back_without_end_does_not_starve_the_sender() {
    let l = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = l.local_addr().unwrap().port();
    let server = std::thread::spawn(move || {
        let (s, _) = l.accept().unwrap();
        let mut w = s.try_clone().unwrap();
        // 1 MB chunks, as fast as the connection takes them, for 4 s.
        std::thread::spawn(move || {
            let chunk = vec![b'x'; 1 << 20];
            let until = Instant::now() + Duration::from_secs(4);
            while Instant::now() < until && w.write_all(&chunk).is_ok() {}
        });
        let mut got = Vec::new();
        let mut r = s;
        r.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        let mut buf = [0u8; 4096];
        while let Ok(n) = r.read(&mut buf) {
            if n == 0 {
                break;
            }
            got.extend_from_slice(&buf[..n]);
            if String::from_utf8_lossy(&got).matches("</event>").count() >= 60 {
                break;
            }
        }
        String::from_utf8_lossy(&got).matches("</event>").count()
    });
    let cfg = CotConfig {
        url: format!("tcp://127.0.0.1:{port}"),
        ..CotConfig::default()
    };
    let snd = CotSender::start(&cfg).unwrap();
    for k in 0..60 {
        snd.send(event(k));
        std::thread::sleep(Duration::from_millis(20));
    }
    let got = server.join().unwrap();
    let v = snd.stop(Duration::from_secs(2));
    assert_eq!(got, 60, "{v:?}");
    assert_eq!(v.sent + v.unsent, 60, "{v:?}");
}

#[test]
fn an_event_into_a_connection_the_server_reset_is_not_counted_sent() {
    let l = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = l.local_addr().unwrap().port();
    let cfg = CotConfig {
        url: format!("tcp://127.0.0.1:{port}"),
        ..CotConfig::default()
    };
    let snd = CotSender::start(&cfg).unwrap();
    let (s, _) = l.accept().unwrap();
    drop(l);
    // The event goes into the connection; the server closes it unread (a reset),
    // and takes no new one.
    snd.send(event(1));
    std::thread::sleep(Duration::from_millis(200));
    drop(s);
    std::thread::sleep(Duration::from_millis(1200));
    let v = snd.view();
    assert_eq!(v.sent, 0, "{v:?}");
    assert!(matches!(v.state, CotState::Down(_)), "{v:?}");
    // A server back on the port: the event is sent there, and counted once.
    let l = TcpListener::bind(("127.0.0.1", port)).unwrap();
    let (mut s, _) = l.accept().unwrap();
    s.set_read_timeout(Some(Duration::from_secs(3))).unwrap();
    let mut buf = [0u8; 4096];
    let n = s.read(&mut buf).unwrap();
    assert!(String::from_utf8_lossy(&buf[..n]).contains("u1"));
    std::thread::sleep(Duration::from_millis(700));
    assert_eq!(snd.view().sent, 1, "{:?}", snd.view());
}

#[test]
fn a_stalled_tls_handshake_is_given_up_within_its_deadline() {
    let l = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = l.local_addr().unwrap().port();
    std::thread::spawn(move || {
        let (mut s, _) = l.accept().unwrap();
        // A record header, then a byte every 4 s: each read gets something.
        let _ = s.write_all(&[0x16, 0x03, 0x03, 0x40, 0x00]);
        for _ in 0..5 {
            std::thread::sleep(Duration::from_secs(4));
            if s.write_all(&[0x02]).is_err() {
                break;
            }
        }
    });
    #[allow(deprecated)]
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    let tls = Arc::new(
        rustls::ClientConfig::builder_with_provider(provider)
            .with_safe_default_protocol_versions()
            .unwrap()
            .with_root_certificates(rustls::RootCertStore::empty())
            .with_no_client_auth(),
    );
    let url = CotUrl::parse(&format!("tls://127.0.0.1:{port}")).unwrap();
    let t0 = Instant::now();
    let r = connect(&url, Some(&tls));
    let took = t0.elapsed().as_secs_f64();
    let Err((why, retry)) = r else {
        panic!("the handshake finished")
    };
    assert!(why.contains("did not finish") && retry, "{why}");
    assert!((9.5..13.0).contains(&took), "{took} s");
}

#[test]
fn multicast_leaves_by_the_chosen_interface_and_bad_settings_are_named() {
    use std::net::{Ipv4Addr, UdpSocket};
    let group = Ipv4Addr::new(239, 2, 3, 1);
    // A receiver in the group on the loopback interface only (no traffic leaves it).
    let r = UdpSocket::bind("0.0.0.0:0").unwrap();
    let port = r.local_addr().unwrap().port();
    r.join_multicast_v4(&group, &Ipv4Addr::LOCALHOST).unwrap();
    r.set_read_timeout(Some(Duration::from_secs(3))).unwrap();
    let cfg = CotConfig {
        url: format!("udp://{group}:{port}"),
        multicast_ttl: 3,
        multicast_interface: "127.0.0.1".into(),
        ..CotConfig::default()
    };
    let snd = CotSender::start(&cfg).unwrap();
    snd.send(event(7));
    let mut buf = [0u8; 512];
    let (n, from) = r.recv_from(&mut buf).expect("the event, by loopback");
    assert!(String::from_utf8_lossy(&buf[..n]).contains("uid=\"u7\""));
    assert_eq!(from.ip(), std::net::IpAddr::V4(Ipv4Addr::LOCALHOST));
    snd.stop(Duration::from_millis(200));
    // Out of range or not an address: refused by name.
    for bad in [
        CotConfig {
            multicast_ttl: 0,
            ..cfg.clone()
        },
        CotConfig {
            multicast_interface: "eth0".into(),
            ..cfg.clone()
        },
    ] {
        let e = bad.validate().unwrap_err().to_string();
        assert!(e.contains("cot.multicast"), "{e}");
    }
}
