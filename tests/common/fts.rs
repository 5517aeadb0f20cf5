//! A real TAK server on loopback for the tests: FreeTAKServer (PyPI, in a virtual
//! environment of its own, `PDR_FTS_PYTHON`), configured through its environment instead
//! of its first-start questions, and stopped with its processes however the test ends;
//! and a second TAK client that reads what a server relays (this one or OpenTAKServer,
//! `ots.rs`), reconnecting (and saying who it is again) when the server goes away.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use super::broker::free_port;

/// The Python with FreeTAKServer, or None (said as SKIPPED; in CI a failure).
pub fn python(test: &str) -> Option<PathBuf> {
    let py = std::env::var_os("PDR_FTS_PYTHON")
        .map(PathBuf::from)
        .filter(|p| p.exists());
    if py.is_none() {
        if std::env::var_os("CI").is_some() {
            panic!("PDR_FTS_PYTHON (a Python with FreeTAKServer) is missing: .ci/run installs it");
        }
        super::skipped(
            test,
            "PDR_FTS_PYTHON not set (a venv with FreeTAKServer 2.2.1)",
        );
    }
    py
}

/// A running FreeTAKServer: its CoT port (plain TCP) and its folder.
pub struct Fts {
    py: PathBuf,
    dir: PathBuf,
    pub cot_port: u16,
    /// SSL CoT, data packages (plain and SSL), REST API; then its own services' ports
    /// (routing proxy, integration manager, federation), which default to fixed ones:
    /// two servers on those would talk to each other's clients.
    ports: Vec<String>,
    child: Option<super::ProcessGroup>,
}

impl Fts {
    /// Starts it in `dir` and waits until it listens (at most 120 s).
    pub fn start(py: PathBuf, dir: &Path) -> Fts {
        for sub in [
            "certs",
            "logs",
            "dp",
            "excheck/checklist",
            "excheck/template",
            "clientpackages",
        ] {
            std::fs::create_dir_all(dir.join(sub)).unwrap();
        }
        let mut f = Fts {
            py,
            dir: dir.to_path_buf(),
            cot_port: free_port(),
            ports: (0..10).map(|_| free_port().to_string()).collect(),
            child: None,
        };
        f.run();
        f
    }

    /// Starts it again on the same ports and folder (its database kept), as an operator
    /// restarting it would; waits until it listens.
    pub fn restart(&mut self) {
        self.stop();
        self.run();
    }

    /// Stops it and its processes.
    pub fn stop(&mut self) {
        self.child = None;
    }

    fn run(&mut self) {
        use std::os::unix::process::CommandExt;
        let d = &self.dir;
        let p = |s: &str| d.join(s).display().to_string();
        let log = |s: &str| {
            Stdio::from(
                std::fs::OpenOptions::new()
                    .create(true)
                    .append(true)
                    .open(d.join(s))
                    .unwrap(),
            )
        };
        let ports = &self.ports;
        let mut fts = Command::new(&self.py);
        fts.args([
            "-m",
            "FreeTAKServer.controllers.services.FTS",
            "-CoTIP",
            "127.0.0.1",
            "-CoTPort",
        ])
        .arg(self.cot_port.to_string())
        .args(["-SSLCoTIP", "127.0.0.1", "-SSLCoTPort", &ports[0]])
        .args(["-DataPackageIP", "127.0.0.1", "-DataPackagePort", &ports[1]])
        .args([
            "-SSLDataPackageIP",
            "127.0.0.1",
            "-SSLDataPackagePort",
            &ports[2],
        ])
        .args(["-RestAPIIP", "127.0.0.1", "-RestAPIPort", &ports[3]])
        .current_dir(d)
        .env("FTS_FIRST_START", "false")
        .env("FTS_ROUTING_PROXY_SUBSCRIBE_PORT", &ports[4])
        .env("FTS_ROUTING_PROXY_PUBLISHER_PORT", &ports[5])
        .env("FTS_ROUTING_PROXY_SERVER_PORT", &ports[6])
        .env("FTS_INTEGRATION_MANAGER_PULLER_PORT", &ports[7])
        .env("FTS_INTEGRATION_MANAGER_PUBLISHER_PORT", &ports[8])
        .env("FTS_FED_PORT", &ports[9])
        .env("FTS_PERSISTENCE_PATH", p(""))
        .env("FTS_DB_PATH", p("fts.db"))
        .env("FTS_CERTS_PATH", p("certs"))
        // Every certificate and key in the test's folder too: their defaults are under
        // /opt/fts whatever FTS_CERTS_PATH says (the CA among them: without these, a
        // machine with no /opt/fts/certs gets a server that exits at once).
        .envs(
            [
                ("FTS_SERVER_KEYDIR", "server.key"),
                ("FTS_SERVER_PEMDIR", "server.pem"),
                ("FTS_TESTCLIENT_PEMDIR", "server.pem"),
                ("FTS_TESTCLIENT_KEYDIR", "server.key"),
                ("FTS_UNENCRYPTED_KEYDIR", "server.key.unencrypted"),
                ("FTS_SERVER_P12DIR", "server.p12"),
                ("FTS_CADIR", "ca.pem"),
                ("FTS_CAKEYDIR", "ca.key"),
                ("FTS_FEDERATION_CERTDIR", "server.pem"),
                ("FTS_FEDERATION_KEYDIR", "server.key"),
                ("FTS_CRLDIR", "FTS_CRL.json"),
            ]
            .map(|(k, f)| (k, p(&format!("certs/{f}")))),
        )
        .env("FTS_LOGFILE_PATH", p("logs"))
        .env("FTS_DATAPACKAGE_PATH", p("dp"))
        .env("FTS_EXCHECK_PATH", p("excheck"))
        .env("FTS_EXCHECK_CHECKLIST_PATH", p("excheck/checklist"))
        .env("FTS_EXCHECK_TEMPLATE_PATH", p("excheck/template"))
        .env("FTS_CLIENT_PACKAGES_PATH", p("clientpackages"))
        .env("FTS_DP_ADDRESS", "127.0.0.1")
        .env("FTS_USER_ADDRESS", "127.0.0.1")
        .env("FTS_API_ADDRESS", "127.0.0.1")
        .stdout(log("fts.log"))
        .stderr(log("fts.err"))
        .process_group(0);
        let mut child = fts.spawn().unwrap();
        let t = Instant::now();
        loop {
            if TcpStream::connect(("127.0.0.1", self.cot_port)).is_ok() {
                break;
            }
            if let Ok(Some(st)) = child.try_wait() {
                panic!(
                    "FreeTAKServer ended ({st}): {}",
                    std::fs::read_to_string(d.join("fts.err")).unwrap_or_default()
                );
            }
            assert!(
                t.elapsed() < Duration::from_secs(120),
                "FreeTAKServer never listened on {}",
                self.cot_port
            );
            std::thread::sleep(Duration::from_millis(100));
        }
        eprintln!(
            "FreeTAKServer listened after {:.1} s",
            t.elapsed().as_secs_f64()
        );
        self.child = Some(super::ProcessGroup(child));
    }
}

/// A second TAK client: says who it is (a TAK server relays to known clients), then
/// keeps what it gets, each read with its time; when the server closes the connection
/// it connects again and says who it is again.
pub struct TakReader {
    got: Arc<Mutex<Vec<(Instant, String)>>>,
    connects: Arc<Mutex<Vec<Instant>>>,
    stop: Arc<Mutex<bool>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl TakReader {
    /// Says who it is as soon as it is connected.
    pub fn start(port: u16) -> TakReader {
        Self::start_with(port, Duration::ZERO)
    }

    /// Says who it is `hello_after` after connecting (OpenTAKServer gives a client its
    /// queue only if its first event comes once the server's RabbitMQ channel for it
    /// is open).
    pub fn start_with(port: u16, hello_after: Duration) -> TakReader {
        let got = Arc::new(Mutex::new(Vec::new()));
        let connects = Arc::new(Mutex::new(Vec::new()));
        let stop = Arc::new(Mutex::new(false));
        let thread = {
            let (got, connects, stop) = (got.clone(), connects.clone(), stop.clone());
            std::thread::spawn(move || {
                let mut buf = vec![0u8; 65536];
                while !*stop.lock().unwrap() {
                    let Ok(mut s) = TcpStream::connect(("127.0.0.1", port)) else {
                        std::thread::sleep(Duration::from_millis(100));
                        continue;
                    };
                    std::thread::sleep(hello_after);
                    let now = "2026-12-17T12:00:00.000Z";
                    let me = format!(
                        "<?xml version=\"1.0\" encoding=\"UTF-8\" standalone=\"yes\"?>\n<event version=\"2.0\" uid=\"reader-1\" type=\"a-f-G-U-C\" how=\"h-e\" time=\"{now}\" start=\"{now}\" stale=\"2099-01-01T00:00:00.000Z\"><point lat=\"0\" lon=\"0\" hae=\"0\" ce=\"9999999\" le=\"9999999\"/><detail><contact callsign=\"reader\"/><__group name=\"Cyan\" role=\"Team Member\"/></detail></event>"
                    );
                    if s.write_all(me.as_bytes()).is_err() {
                        continue;
                    }
                    connects.lock().unwrap().push(Instant::now());
                    let _ = s.set_read_timeout(Some(Duration::from_millis(200)));
                    while !*stop.lock().unwrap() {
                        match s.read(&mut buf) {
                            Ok(0) => break,
                            Ok(n) => got.lock().unwrap().push((
                                Instant::now(),
                                String::from_utf8_lossy(&buf[..n]).into_owned(),
                            )),
                            Err(e)
                                if matches!(
                                    e.kind(),
                                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                                ) => {}
                            Err(_) => break,
                        }
                    }
                }
            })
        };
        TakReader {
            got,
            connects,
            stop,
            thread: Some(thread),
        }
    }

    /// All it got so far.
    pub fn text(&self) -> String {
        self.got
            .lock()
            .unwrap()
            .iter()
            .map(|(_, s)| s.as_str())
            .collect()
    }

    /// What it got since `t`.
    pub fn text_since(&self, t: Instant) -> String {
        self.got
            .lock()
            .unwrap()
            .iter()
            .filter(|(at, _)| *at >= t)
            .map(|(_, s)| s.as_str())
            .collect()
    }

    /// What it got before `t`.
    pub fn text_until(&self, t: Instant) -> String {
        self.got
            .lock()
            .unwrap()
            .iter()
            .filter(|(at, _)| *at < t)
            .map(|(_, s)| s.as_str())
            .collect()
    }

    /// When it first got a read holding `what`.
    pub fn first_at(&self, what: &str) -> Option<Instant> {
        let got = self.got.lock().unwrap();
        got.iter()
            .find(|(_, s)| s.contains(what))
            .map(|(at, _)| *at)
    }

    /// When it (re)connected and said who it is.
    pub fn connects(&self) -> Vec<Instant> {
        self.connects.lock().unwrap().clone()
    }

    /// Stops reading; returns all it got.
    pub fn stop(mut self) -> String {
        *self.stop.lock().unwrap() = true;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        self.text()
    }
}

impl Drop for TakReader {
    fn drop(&mut self) {
        *self.stop.lock().unwrap() = true;
    }
}
