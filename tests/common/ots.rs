//! A second real TAK server on loopback for the tests: OpenTAKServer (PyPI, in a virtual
//! environment of its own, `PDR_OTS_PYTHON`) with the services it stands on, each the
//! test's own: RabbitMQ (`rabbitmq-server`, Debian) and PostgreSQL with PostGIS
//! (Debian). What OpenTAKServer's own start does before its streaming input can relay
//! (the database's tables, RabbitMQ's exchanges) a small script does, from the
//! server's own code; then its TCP streaming input (`eud_handler`) and its CoT router
//! (`cot_parser`) run as OpenTAKServer runs them. Its web application (maps, web UI,
//! video) is not started: the CoT path does not go through it.

use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use super::ProcessGroup;
use super::broker::free_port;

/// The port OpenTAKServer reaches RabbitMQ on: its configuration names the host only.
const AMQP_PORT: u16 = 5672;

/// What it needs: the Python with OpenTAKServer, RabbitMQ's server, PostgreSQL's
/// binaries with PostGIS. None when one is missing (said as SKIPPED; in CI a failure).
pub fn needs(test: &str) -> Option<(PathBuf, PathBuf, PathBuf)> {
    let py = std::env::var_os("PDR_OTS_PYTHON")
        .map(PathBuf::from)
        .filter(|p| p.exists());
    let rabbit = PathBuf::from("/usr/lib/rabbitmq/bin/rabbitmq-server");
    let pg = std::fs::read_dir("/usr/lib/postgresql")
        .ok()
        .and_then(|d| {
            d.flatten()
                .map(|e| e.path().join("bin"))
                .find(|b| b.join("initdb").exists())
        })
        .filter(|_| {
            std::fs::read_dir("/usr/share/postgresql")
                .map(|d| {
                    d.flatten()
                        .any(|e| e.path().join("extension/postgis.control").exists())
                })
                .unwrap_or(false)
        });
    let missing: Vec<&str> = [
        (
            "PDR_OTS_PYTHON (a venv with OpenTAKServer 1.7.14)",
            py.is_some(),
        ),
        ("rabbitmq-server", rabbit.exists()),
        ("PostgreSQL with PostGIS", pg.is_some()),
    ]
    .iter()
    .filter(|(_, ok)| !ok)
    .map(|(what, _)| *what)
    .collect();
    if missing.is_empty() {
        return Some((py?, rabbit, pg?));
    }
    if std::env::var_os("CI").is_some() {
        panic!("{} missing: .ci/run installs them", missing.join(", "));
    }
    super::skipped(test, &format!("{} not found", missing.join(", ")));
    None
}

fn spawn(mut c: Command, dir: &Path, log: &str) -> ProcessGroup {
    use std::os::unix::process::CommandExt;
    let f = std::fs::File::create(dir.join(log)).unwrap();
    c.stdout(Stdio::from(f.try_clone().unwrap()))
        .stderr(Stdio::from(f))
        .process_group(0);
    ProcessGroup(c.spawn().unwrap_or_else(|e| panic!("{log}: {e}")))
}

fn wait_port(port: u16, what: &str, dir: &Path, log: &str) {
    let t = Instant::now();
    while TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(
            t.elapsed() < Duration::from_secs(90),
            "{what} never listened on {port}: {}",
            std::fs::read_to_string(dir.join(log)).unwrap_or_default()
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    eprintln!("{what} listened after {:.1} s", t.elapsed().as_secs_f64());
}

/// The running server: its plain TCP streaming input's port.
pub struct Ots {
    pub cot_port: u16,
    // Dropped in this order: the server's processes, then what they stand on.
    _ots: Vec<ProcessGroup>,
    _pg: ProcessGroup,
    _rabbit: ProcessGroup,
}

/// What OpenTAKServer's start does before its streaming input relays: the database
/// and PostGIS, the tables (its own migrations), RabbitMQ's exchanges (as its app.py
/// declares them).
const SETUP: &str = r#"
import os, sys
sys.argv = sys.argv[:1]
import psycopg
url = os.environ["PDR_OTS_PG"]
with psycopg.connect(url + "/postgres", autocommit=True) as c:
    c.execute("CREATE DATABASE ots")
with psycopg.connect(url + "/ots", autocommit=True) as c:
    c.execute("CREATE EXTENSION postgis")
import opentakserver
from opentakserver.eud_handler.eud_handler import app
from opentakserver.extensions import db
from flask_migrate import Migrate, upgrade
Migrate(app, db)
with app.app_context():
    upgrade(directory=os.path.join(os.path.dirname(os.path.realpath(opentakserver.__file__)), "migrations"))
import pika
conn = pika.BlockingConnection(pika.ConnectionParameters(host="127.0.0.1", credentials=pika.PlainCredentials("guest", "guest")))
ch = conn.channel()
ch.exchange_declare("dms", durable=True, exchange_type="direct")
ch.exchange_declare("cot_parser", durable=True, exchange_type="direct")
ch.exchange_declare("chatrooms", durable=True, exchange_type="direct")
ch.exchange_declare("missions", durable=True, exchange_type="topic")
ch.exchange_declare("groups", durable=True, exchange_type="topic")
ch.exchange_declare("firehose", durable=True, exchange_type="fanout")
ch.exchange_declare("flask-socketio", durable=False, exchange_type="fanout")
conn.close()
print("set up")
"#;

impl Ots {
    /// Starts RabbitMQ, PostgreSQL and OpenTAKServer in `dir`; waits until its TCP
    /// streaming input listens.
    pub fn start((py, rabbit, pg): (PathBuf, PathBuf, PathBuf), dir: &Path) -> Ots {
        assert!(
            TcpStream::connect(("127.0.0.1", AMQP_PORT)).is_err(),
            "something already listens on {AMQP_PORT}, RabbitMQ's port"
        );
        let t0 = Instant::now();
        // RabbitMQ: a node of the test's own, on loopback only.
        let rd = dir.join("rabbitmq");
        std::fs::create_dir_all(rd.join("mnesia")).unwrap();
        std::fs::create_dir_all(rd.join("log")).unwrap();
        let dist = free_port();
        let mut c = Command::new(&rabbit);
        c.current_dir(&rd)
            .env("HOME", &rd)
            .env("RABBITMQ_NODENAME", format!("pdr{dist}@localhost"))
            .env("RABBITMQ_NODE_IP_ADDRESS", "127.0.0.1")
            .env("RABBITMQ_NODE_PORT", AMQP_PORT.to_string())
            .env("RABBITMQ_DIST_PORT", dist.to_string())
            .env(
                "RABBITMQ_SERVER_ADDITIONAL_ERL_ARGS",
                "-kernel inet_dist_use_interface {127,0,0,1}",
            )
            .env("ERL_EPMD_ADDRESS", "127.0.0.1")
            .env("RABBITMQ_MNESIA_BASE", rd.join("mnesia"))
            .env("RABBITMQ_LOG_BASE", rd.join("log"))
            .env("RABBITMQ_ENABLED_PLUGINS_FILE", rd.join("plugins"))
            .env("RABBITMQ_CONFIG_FILE", rd.join("rabbitmq"));
        let rabbit = spawn(c, dir, "rabbitmq.out");
        // PostgreSQL, which will not run as root: as its own user then.
        let pd = dir.join("pg");
        std::fs::create_dir_all(&pd).unwrap();
        let as_root = super::broker::running_as_root();
        let run_pg = |bin: &str| {
            let mut c = if as_root {
                let _ = Command::new("chown").arg("postgres").arg(&pd).status();
                let mut c = Command::new("runuser");
                c.args(["-u", "postgres", "--"]).arg(pg.join(bin));
                c
            } else {
                Command::new(pg.join(bin))
            };
            c.current_dir(&pd);
            c
        };
        let o = run_pg("initdb")
            .arg("-D")
            .arg(pd.join("data"))
            .args(["-A", "trust", "-U", "ots"])
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "initdb: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let pg_port = free_port();
        let mut c = run_pg("postgres");
        c.arg("-D")
            .arg(pd.join("data"))
            .args(["-p", &pg_port.to_string(), "-k"])
            .arg(&pd)
            .args(["-c", "listen_addresses=127.0.0.1"]);
        let pg = spawn(c, dir, "postgres.out");
        wait_port(pg_port, "PostgreSQL", dir, "postgres.out");
        wait_port(AMQP_PORT, "RabbitMQ", dir, "rabbitmq.out");
        // OpenTAKServer's configuration comes from its environment on its first run.
        let data = dir.join("ots");
        std::fs::create_dir_all(&data).unwrap();
        let cot_port = free_port();
        let pg_url = format!("postgresql://ots@127.0.0.1:{pg_port}");
        let env = |c: &mut Command| {
            c.current_dir(&data)
                .env("OTS_DATA_FOLDER", &data)
                .env(
                    "SQLALCHEMY_DATABASE_URI",
                    format!("postgresql+psycopg://ots@127.0.0.1:{pg_port}/ots"),
                )
                .env("OTS_STREAMING_INTERFACE", "127.0.0.1")
                .env("OTS_TCP_STREAMING_PORT", cot_port.to_string())
                .env("OTS_RABBITMQ_SERVER_ADDRESS", "127.0.0.1")
                .env("PDR_OTS_PG", &pg_url);
        };
        std::fs::write(dir.join("setup.py"), SETUP).unwrap();
        let mut c = Command::new(&py);
        c.arg(dir.join("setup.py"));
        env(&mut c);
        let o = c.output().unwrap();
        assert!(
            o.status.success(),
            "OpenTAKServer's set-up: {}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        let bin = py.parent().unwrap().to_path_buf();
        let ots: Vec<ProcessGroup> = ["eud_handler", "cot_parser"]
            .iter()
            .map(|b| {
                let mut c = Command::new(bin.join(b));
                env(&mut c);
                spawn(c, dir, &format!("{b}.out"))
            })
            .collect();
        wait_port(cot_port, "OpenTAKServer", dir, "eud_handler.out");
        eprintln!(
            "OpenTAKServer and what it stands on up after {:.1} s",
            t0.elapsed().as_secs_f64()
        );
        Ots {
            cot_port,
            _ots: ots,
            _pg: pg,
            _rabbit: rabbit,
        }
    }
}
