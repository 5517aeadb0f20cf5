//! A Mosquitto of a test's own on a free loopback port, and pdr walkers and posts
//! around it (the uplink's tests).

use std::collections::{BTreeMap, BTreeSet};
use std::io::Read;
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

pub const PDR: &str = env!("CARGO_BIN_EXE_pdr");
pub const DEMO: &str = "assets/demo/walk.csv";
/// The demo walk's footfalls.
pub const DEMO_STEPS: u64 = 88;

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pdr-uplink-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

pub fn tool(name: &str) -> Option<PathBuf> {
    for dir in ["/usr/sbin", "/usr/bin", "/usr/local/sbin", "/usr/local/bin"] {
        let p = Path::new(dir).join(name);
        if p.exists() {
            return Some(p);
        }
    }
    None
}

/// Mosquitto, or None (said as SKIPPED; in CI it must be there).
pub fn mosquitto(test: &str) -> Option<PathBuf> {
    match tool("mosquitto") {
        Some(p) => Some(p),
        None if std::env::var_os("CI").is_some() => {
            panic!("mosquitto is missing: .ci/run installs it (Debian's mosquitto)")
        }
        None => {
            super::skipped(
                test,
                "mosquitto not installed (apt-get install mosquitto mosquitto-clients)",
            );
            None
        }
    }
}

pub fn running_as_root() -> bool {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("Uid:"))
                .map(|v| v.split_whitespace().next() == Some("0"))
        })
        .unwrap_or(false)
}

pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A Mosquitto of the test's own.
pub struct Broker {
    pub bin: PathBuf,
    pub conf: PathBuf,
    pub port: u16,
    pub child: Option<Child>,
}

impl Broker {
    /// `extra`: more config lines (TLS, passwords, ACL); `listener` is written here.
    pub fn start(bin: PathBuf, dir: &Path, extra: &str) -> Broker {
        Self::start_on(bin, dir, extra, free_port())
    }

    pub fn start_on(bin: PathBuf, dir: &Path, extra: &str, port: u16) -> Broker {
        let conf = dir.join("mosquitto.conf");
        // As docs/mosquitto/mosquitto.conf: the post's backlog may be long (the
        // default of 1000 queued messages per client drops the rest).
        let mut text = format!(
            "listener {port} 127.0.0.1\npersistence true\npersistence_location {d}/\nautosave_interval 1\nmax_queued_messages 100000\nlog_dest file {d}/mosquitto.log\n",
            d = dir.display()
        );
        if running_as_root() {
            // Mosquitto started as root drops to user "mosquitto", who cannot read
            // the test's files.
            text.push_str("user root\n");
        }
        if extra.is_empty() {
            text.push_str("allow_anonymous true\n");
        } else {
            text.push_str(extra);
        }
        std::fs::write(&conf, text).unwrap();
        let mut b = Broker {
            bin,
            conf,
            port,
            child: None,
        };
        b.run();
        b
    }

    pub fn run(&mut self) {
        let child = Command::new(&self.bin)
            .arg("-c")
            .arg(&self.conf)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start mosquitto");
        self.child = Some(child);
        let t = Instant::now();
        while TcpStream::connect(("127.0.0.1", self.port)).is_err() {
            if t.elapsed() > Duration::from_secs(10) {
                let mut err = String::new();
                if let Some(c) = self.child.as_mut() {
                    let _ = c.kill();
                    if let Some(mut e) = c.stderr.take() {
                        let _ = e.read_to_string(&mut err);
                    }
                }
                panic!("mosquitto did not listen on {}: {err}", self.port);
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// Stops it (SIGTERM: it saves its sessions).
    pub fn stop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = Command::new("kill")
                .arg("-TERM")
                .arg(c.id().to_string())
                .status();
            let _ = c.wait();
        }
    }

    pub fn url(&self, tls: bool) -> String {
        format!(
            "{}://127.0.0.1:{}",
            if tls { "mqtts" } else { "mqtt" },
            self.port
        )
    }
}

impl Drop for Broker {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// pdr, in `dir` (its queues under dir/data, no user config).
pub fn pdr(dir: &Path) -> Command {
    let mut c = Command::new(PDR);
    c.current_dir(repo())
        .env("XDG_DATA_HOME", dir.join("data"))
        .env("XDG_CONFIG_HOME", dir.join("config"))
        .env_remove("PDR_CONFIG");
    c
}

pub fn walker(dir: &Path, url: &str, name: &str, speed: &str, extra: &[&str]) -> Command {
    let mut c = pdr(dir);
    c.args([
        "replay",
        DEMO,
        "--no-tui",
        "--speed",
        speed,
        "--publish",
        url,
        "--team",
        "t",
        "--walker",
        name,
    ])
    .args(extra);
    c
}

pub fn post(dir: &Path, url: &str, seconds: f64, extra: &[&str]) -> Child {
    pdr(dir)
        .args([
            "team", "--broker", url, "--team", "t", "--no-tui", "--record",
        ])
        .arg(dir.join("rec"))
        .args(["--duration", &seconds.to_string()])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("pdr team")
}

/// A command post the test speaks to: `pdr team --no-tui` of team `t` for `seconds`,
/// with `extra`; its standard input, and its output's lines as they come, once it has
/// had 0.8 s to subscribe.
pub fn talking_post(
    dir: &Path,
    url: &str,
    seconds: f64,
    extra: &[&str],
) -> (
    Child,
    std::process::ChildStdin,
    std::sync::mpsc::Receiver<String>,
) {
    let mut post = pdr(dir)
        .args(["team", "--broker", url, "--team", "t", "--no-tui"])
        .args(["--duration", &seconds.to_string()])
        .args(extra)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("pdr team");
    let stdin = post.stdin.take().expect("the post's standard input");
    let lines = super::live::lines_of(post.stdout.take().expect("the post's output"));
    std::thread::sleep(Duration::from_millis(800));
    (post, stdin, lines)
}

/// A second command post under its own MQTT client id (a session of its own at the
/// broker), not recording.
pub fn other_post(dir: &Path, url: &str, seconds: f64, client_id: &str) -> Child {
    let cfg = dir.join(format!("{client_id}.toml"));
    std::fs::write(&cfg, format!("[team]\nclient_id = \"{client_id}\"\n")).unwrap();
    pdr(dir)
        .args(["team", "--broker", url, "--team", "t", "--no-tui"])
        .args(["--duration", &seconds.to_string()])
        .env("PDR_CONFIG", cfg)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("pdr team")
}

pub fn out(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

pub fn wait_out(c: Child) -> String {
    out(&c.wait_with_output().unwrap())
}

/// A broker's TLS listener: the certificates made in `dir` (as
/// [`test_certificates`]) and Mosquitto's lines for them.
pub fn tls_listener(dir: &Path) -> String {
    test_certificates(dir);
    format!(
        "cafile {ca}\ncertfile {cert}\nkeyfile {key}\n",
        ca = dir.join("ca.pem").display(),
        cert = dir.join("server.pem").display(),
        key = dir.join("server.key").display()
    )
}

/// A test CA and a server certificate for 127.0.0.1 signed by it, written to
/// `dir/ca.pem`, `dir/server.pem` and `dir/server.key`.
pub fn test_certificates(dir: &Path) {
    let mut ca_params = rcgen::CertificateParams::new(Vec::<String>::new()).unwrap();
    ca_params.is_ca = rcgen::IsCa::Ca(rcgen::BasicConstraints::Unconstrained);
    ca_params
        .distinguished_name
        .push(rcgen::DnType::CommonName, "pdr test CA");
    ca_params.key_usages = vec![
        rcgen::KeyUsagePurpose::KeyCertSign,
        rcgen::KeyUsagePurpose::DigitalSignature,
    ];
    let ca_key = rcgen::KeyPair::generate().unwrap();
    let ca = ca_params.self_signed(&ca_key).unwrap();
    let issuer = rcgen::Issuer::new(ca_params, ca_key);
    let mut srv = rcgen::CertificateParams::new(vec!["127.0.0.1".to_string()]).unwrap();
    srv.distinguished_name
        .push(rcgen::DnType::CommonName, "127.0.0.1");
    let srv_key = rcgen::KeyPair::generate().unwrap();
    let srv_cert = srv.signed_by(&srv_key, &issuer).unwrap();
    std::fs::write(dir.join("ca.pem"), ca.pem()).unwrap();
    std::fs::write(dir.join("server.pem"), srv_cert.pem()).unwrap();
    std::fs::write(dir.join("server.key"), srv_key.serialize_pem()).unwrap();
}

/// The recorded state messages per walker, in arrival order: (session, seq, kind,
/// steps).
pub fn recorded(dir: &Path) -> BTreeMap<String, Vec<(String, u64, String, u64)>> {
    let text = std::fs::read_to_string(dir.join("rec/team-t.jsonl")).unwrap_or_default();
    let mut m: BTreeMap<String, Vec<_>> = BTreeMap::new();
    for line in text.lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        if !v["topic"].as_str().unwrap().ends_with("/state") {
            continue;
        }
        let s = &v["message"];
        m.entry(s["walker"].as_str().unwrap().to_string())
            .or_default()
            .push((
                s["session"].as_str().unwrap().to_string(),
                s["seq"].as_u64().unwrap(),
                s["kind"].as_str().unwrap().to_string(),
                s["steps"].as_u64().unwrap(),
            ));
    }
    m
}

/// After de-duplication by (session, seq): every seq from 1 to the last, in order,
/// exactly once, and one footfall message per step. Returns the sessions' lengths.
pub fn check_complete(name: &str, msgs: &[(String, u64, String, u64)]) -> Vec<u64> {
    let mut seen = BTreeSet::new();
    let mut by_session: BTreeMap<&str, Vec<&(String, u64, String, u64)>> = BTreeMap::new();
    for m in msgs {
        if seen.insert((m.0.clone(), m.1)) {
            by_session.entry(&m.0).or_default().push(m);
        }
    }
    let mut lens = Vec::new();
    for (s, ms) in by_session {
        let seqs: Vec<u64> = ms.iter().map(|m| m.1).collect();
        let want: Vec<u64> = (1..=seqs.len() as u64).collect();
        assert_eq!(
            seqs, want,
            "{name} session {s}: seq out of order or with a gap"
        );
        let steps: Vec<u64> = ms
            .iter()
            .filter(|m| m.2 == "footfall")
            .map(|m| m.3)
            .collect();
        let want: Vec<u64> = (1..=DEMO_STEPS).collect();
        assert_eq!(
            steps, want,
            "{name} session {s}: a footfall missing or repeated"
        );
        lens.push(seqs.len() as u64);
    }
    lens
}

/// Waits (up to 20 s) until the post's record holds every footfall of `sessions`
/// sessions of each of `walkers` walkers, then stops the post.
pub fn stop_post_when_complete(dir: &Path, post: Child, walkers: usize, sessions: usize) {
    let t = Instant::now();
    while t.elapsed() < Duration::from_secs(20) {
        let rec = recorded(dir);
        let complete = rec.len() >= walkers
            && rec.values().all(|msgs| {
                let falls: BTreeSet<(&str, u64)> = msgs
                    .iter()
                    .filter(|m| m.2 == "footfall")
                    .map(|m| (m.0.as_str(), m.3))
                    .collect();
                falls.len() as u64 >= sessions as u64 * DEMO_STEPS
            });
        if complete {
            break;
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    // A little longer for the heartbeats that follow the last footfall.
    std::thread::sleep(Duration::from_millis(500));
    let _ = Command::new("kill").arg(post.id().to_string()).status();
    let _ = wait_out(post);
}

/// The team's order key in the config of every pdr run in `dir` (the post signs its
/// orders with it, the walkers believe only signed ones).
pub fn share_order_key(dir: &Path) {
    std::fs::create_dir_all(dir.join("config/pdr")).unwrap();
    std::fs::write(
        dir.join("config/pdr/pdr.toml"),
        "[uplink]\norder_key = \"a team key of twenty-four\"\n[team]\norder_key = \"a team key of twenty-four\"\n",
    )
    .unwrap();
}
