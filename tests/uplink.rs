//! The team uplink with a real broker: each test starts its own Mosquitto on a free
//! localhost port with a generated config, and stops it. Walkers are `pdr replay
//! --publish` of the bundled demo walk; the command post is `pdr team --no-tui
//! --record` (its record is what is checked) or `mosquitto_sub`.

mod common;

use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use common::broker::*;

/// The bar: one state message per footfall to `mosquitto_sub`, with the keys, seq
/// without a gap; and `pdr team` lists the walker with its step count.
#[test]
fn a_replay_publishes_one_state_per_footfall() {
    let Some(bin) = mosquitto("a_replay_publishes_one_state_per_footfall") else {
        return;
    };
    let d = tmp("plain");
    let b = Broker::start(bin, &d, "");
    let sub = Command::new(tool("mosquitto_sub").expect("mosquitto_sub"))
        .args([
            "-h",
            "127.0.0.1",
            "-p",
            &b.port.to_string(),
            "-t",
            "pdr/#",
            "-v",
            "-q",
            "1",
        ])
        .args(["-W", "8"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let p = post(&d, &b.url(false), 6.0, &[]);
    std::thread::sleep(Duration::from_millis(500));
    let o = walker(&d, &b.url(false), "w1", "0", &[]).output().unwrap();
    assert!(o.status.success(), "{}", out(&o));
    assert!(out(&o).contains("0 left queued"), "{}", out(&o));
    let team = wait_out(p);
    let line = team
        .lines()
        .rev()
        .find(|l| l.trim_start().starts_with("w1"))
        .unwrap_or_else(|| panic!("pdr team did not list w1: {team}"));
    assert!(line.contains(&format!("steps {DEMO_STEPS:>5}")), "{line}");
    // mosquitto_sub ends by itself (-W): its output is flushed.
    let got = out(&sub.wait_with_output().unwrap());
    let states: Vec<serde_json::Value> = got
        .lines()
        .filter_map(|l| l.strip_prefix("pdr/v1/t/w1/state "))
        .map(|j| serde_json::from_str(j).unwrap())
        .collect();
    let keys = [
        "walker",
        "team",
        "seq",
        "t_utc",
        "t_s",
        "steps",
        "distance_m",
        "x_m",
        "y_m",
        "z_m",
        "heading_deg",
        "pos_sigma_m",
        "drift",
        "motion",
        "link",
    ];
    for s in &states {
        for k in keys {
            assert!(!s[k].is_null(), "{k} missing in {s}");
        }
    }
    let seqs: Vec<u64> = states.iter().map(|s| s["seq"].as_u64().unwrap()).collect();
    assert_eq!(seqs, (1..=seqs.len() as u64).collect::<Vec<_>>());
    let falls = states.iter().filter(|s| s["kind"] == "footfall").count() as u64;
    assert_eq!(falls, DEMO_STEPS);
    assert!(got.contains("pdr/v1/t/w1/status {") && got.contains("\"online\""));
    assert!(got.contains("\"signed-off\""), "{got}");
    std::fs::remove_dir_all(&d).unwrap();
}

/// Navigation is the same with and without the uplink, and without `--publish` (or
/// `--cot`) pdr opens no network connection at all (strace lists every socket it
/// makes).
#[test]
fn the_uplink_changes_nothing_and_is_off_by_default() {
    let Some(bin) = mosquitto("the_uplink_changes_nothing_and_is_off_by_default") else {
        return;
    };
    let d = tmp("same");
    let b = Broker::start(bin, &d, "");
    let plain = pdr(&d)
        .args(["replay", DEMO, "--no-tui", "--speed", "0"])
        .output()
        .unwrap();
    let with = walker(&d, &b.url(false), "w1", "0", &[]).output().unwrap();
    let nav = |o: &Output| -> Vec<String> {
        String::from_utf8_lossy(&o.stdout)
            .lines()
            .filter(|l| !l.contains("UPLINK"))
            .map(String::from)
            .collect()
    };
    assert_eq!(nav(&plain), nav(&with));
    match tool("strace") {
        Some(strace) => {
            let trace = d.join("trace.txt");
            let o = Command::new(strace)
                .args(["-f", "-e", "trace=socket,connect", "-o"])
                .arg(&trace)
                .arg(PDR)
                .args(["replay", DEMO, "--no-tui", "--speed", "0"])
                .current_dir(repo())
                .env("XDG_CONFIG_HOME", d.join("config"))
                .output()
                .unwrap();
            assert!(o.status.success(), "{}", out(&o));
            let t = std::fs::read_to_string(&trace).unwrap();
            assert!(
                !t.contains("AF_INET"),
                "a network socket without --publish:\n{t}"
            );
            // And with it, there is one (the check sees sockets at all).
            let o = Command::new(tool("strace").unwrap())
                .args(["-f", "-e", "trace=socket,connect", "-o"])
                .arg(&trace)
                .arg(PDR)
                .args(["replay", DEMO, "--no-tui", "--speed", "0", "--publish"])
                .arg(b.url(false))
                .args(["--team", "t", "--walker", "w9"])
                .current_dir(repo())
                .env("XDG_DATA_HOME", d.join("data"))
                .env("XDG_CONFIG_HOME", d.join("config"))
                .output()
                .unwrap();
            assert!(o.status.success(), "{}", out(&o));
            assert!(std::fs::read_to_string(&trace).unwrap().contains("AF_INET"));
            // The TAK map likewise: `--cot` opens its socket, nothing else does.
            let u = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
            let o = Command::new(tool("strace").unwrap())
                .args(["-f", "-e", "trace=socket,connect", "-o"])
                .arg(&trace)
                .arg(PDR)
                .args([
                    "replay", DEMO, "--no-tui", "--speed", "0", "--walker", "w9", "--cot",
                ])
                .arg(format!("udp://{}", u.local_addr().unwrap()))
                .current_dir(repo())
                .env("XDG_CONFIG_HOME", d.join("config"))
                .output()
                .unwrap();
            assert!(o.status.success(), "{}", out(&o));
            assert!(std::fs::read_to_string(&trace).unwrap().contains("AF_INET"));
        }
        None if std::env::var_os("CI").is_some() => {
            panic!("strace is missing: .ci/run installs it")
        }
        None => common::skipped(
            "the_uplink_changes_nothing_and_is_off_by_default",
            "strace not installed: the no-connection check did not run",
        ),
    }
    std::fs::remove_dir_all(&d).unwrap();
}

/// 25 walkers at 20x real time into one broker, the post recording: every footfall of
/// every walker arrives, in order, exactly once after de-duplication by seq.
#[test]
fn twenty_five_walkers_at_twenty_times_real_time() {
    let Some(bin) = mosquitto("twenty_five_walkers_at_twenty_times_real_time") else {
        return;
    };
    let d = tmp("team");
    let b = Broker::start(bin, &d, "");
    let p = post(&d, &b.url(false), 40.0, &[]);
    std::thread::sleep(Duration::from_millis(500));
    let t = Instant::now();
    let walkers: Vec<(String, Child)> = (1..=25)
        .map(|k| {
            let name = format!("w{k:02}");
            let c = walker(&d, &b.url(false), &name, "20", &[])
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap();
            (name, c)
        })
        .collect();
    for (name, c) in walkers {
        let o = c.wait_with_output().unwrap();
        assert!(o.status.success(), "{name}: {}", out(&o));
    }
    let took = t.elapsed().as_secs_f64();
    stop_post_when_complete(&d, p, 25, 1);
    let rec = recorded(&d);
    assert_eq!(rec.len(), 25, "walkers heard: {:?}", rec.keys());
    let mut total = 0;
    for (name, msgs) in &rec {
        let lens = check_complete(name, msgs);
        assert_eq!(lens.len(), 1, "{name}: one session");
        total += lens[0];
    }
    eprintln!("25 walkers, {total} messages, all delivered in {took:.1} s");
    std::fs::remove_dir_all(&d).unwrap();
}

/// The broker stopped for 10 s mid-walk and started again: every message arrives,
/// the queue drains.
#[test]
fn a_broker_outage_loses_nothing() {
    let Some(bin) = mosquitto("a_broker_outage_loses_nothing") else {
        return;
    };
    let d = tmp("outage");
    let mut b = Broker::start(bin, &d, "");
    let url = b.url(false);
    let p = post(&d, &url, 60.0, &[]);
    std::thread::sleep(Duration::from_millis(500));
    // 124 s of walk at 8x: about 15 s; the broker is away from 2 s to 12 s.
    let w = walker(&d, &url, "w1", "8", &[])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_secs(2));
    b.stop();
    std::thread::sleep(Duration::from_secs(10));
    b.run();
    let o = w.wait_with_output().unwrap();
    let text = out(&o);
    assert!(o.status.success(), "{text}");
    assert!(
        text.contains("UPLINK queued"),
        "the outage was not shown: {text}"
    );
    assert!(text.contains("0 left queued"), "{text}");
    stop_post_when_complete(&d, p, 1, 1);
    let rec = recorded(&d);
    let lens = check_complete("w1", &rec["w1"]);
    assert_eq!(lens.len(), 1);
    std::fs::remove_dir_all(&d).unwrap();
}

/// pdr restarted while the broker cannot be reached: the first session's messages
/// wait on disk, and the next session delivers them, in order, before its own.
#[test]
fn a_restart_of_pdr_loses_nothing() {
    let Some(bin) = mosquitto("a_restart_of_pdr_loses_nothing") else {
        return;
    };
    let d = tmp("restart");
    let port = free_port();
    let url = format!("mqtt://127.0.0.1:{port}");
    std::fs::create_dir_all(d.join("config/pdr")).unwrap();
    std::fs::write(d.join("config/pdr/pdr.toml"), "[uplink]\ndrain_s = 1\n").unwrap();
    // No broker yet: the whole walk is queued, and the session ends with it queued.
    let o = walker(&d, &url, "w1", "0", &[]).output().unwrap();
    let text = out(&o);
    assert!(o.status.success(), "{text}");
    assert!(
        text.contains("left queued") && !text.contains(" 0 left queued"),
        "{text}"
    );
    // The broker comes; the walker's next session sends the old one first.
    let _b = Broker::start_on(bin, &d, "", port);
    let p = post(&d, &url, 30.0, &[]);
    std::thread::sleep(Duration::from_millis(500));
    let o = walker(&d, &url, "w1", "0", &[]).output().unwrap();
    assert!(o.status.success(), "{}", out(&o));
    assert!(out(&o).contains("0 left queued"), "{}", out(&o));
    stop_post_when_complete(&d, p, 1, 2);
    let rec = recorded(&d);
    let msgs = &rec["w1"];
    let lens = check_complete("w1", msgs);
    assert_eq!(lens.len(), 2, "two sessions");
    // The first session's messages came before the second's.
    let first = &msgs[0].0;
    let last_of_first = msgs.iter().rposition(|m| &m.0 == first).unwrap();
    let first_of_second = msgs.iter().position(|m| &m.0 != first).unwrap();
    assert!(last_of_first < first_of_second);
    std::fs::remove_dir_all(&d).unwrap();
}

/// TLS with a certificate made here, passwords and an ACL: the right login delivers
/// over TLS; a wrong password and an untrusted certificate are refused with a clear
/// message (no retrying); a walker may not publish under another's topic.
#[test]
fn tls_passwords_and_the_acl() {
    let Some(bin) = mosquitto("tls_passwords_and_the_acl") else {
        return;
    };
    let d = tmp("tls");
    // A CA and the broker's certificate for 127.0.0.1.
    let tls = tls_listener(&d);
    // Logins and the ACL of docs/mosquitto/acl.
    let pw = d.join("passwd");
    let passwd = tool("mosquitto_passwd").expect("mosquitto_passwd");
    for (i, (u, p)) in [("w1", "pw1"), ("w2", "pw2"), ("post", "pwpost")]
        .iter()
        .enumerate()
    {
        let mut c = Command::new(&passwd);
        if i == 0 {
            c.arg("-c");
        }
        let s = c.arg("-b").arg(&pw).args([u, p]).status().unwrap();
        assert!(s.success());
    }
    std::fs::copy(repo().join("docs/mosquitto/acl"), d.join("acl")).unwrap();
    let extra = format!(
        "allow_anonymous false\npassword_file {pw}\nacl_file {acl}\n{tls}",
        pw = pw.display(),
        acl = d.join("acl").display(),
    );
    let b = Broker::start(bin, &d, &extra);
    let url = b.url(true);
    let cfg = |user: &str, pass: &str, ca: bool| {
        let p = d.join(format!("{user}-{pass}-{ca}.toml"));
        let mut t =
            format!("[uplink]\nusername = \"{user}\"\npassword = \"{pass}\"\ndrain_s = 5\n");
        if ca {
            t.push_str(&format!("ca_file = \"{}\"\n", d.join("ca.pem").display()));
        }
        std::fs::write(&p, t).unwrap();
        p.to_string_lossy().into_owned()
    };
    let post_cfg = cfg("post", "pwpost", true);
    let p = post(&d, &url, 40.0, &["--config", &post_cfg]);
    std::thread::sleep(Duration::from_millis(800));
    // The right login, over TLS.
    let c1 = cfg("w1", "pw1", true);
    let o = walker(&d, &url, "w1", "0", &["--config", &c1])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", out(&o));
    assert!(out(&o).contains("0 left queued"), "{}", out(&o));
    // A wrong password: refused, said, no retrying (it returns at once).
    let bad = cfg("w1", "nope", true);
    let t = Instant::now();
    let o = walker(&d, &url, "w1", "0", &["--config", &bad])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(
        out(&o).contains("refused the login: a wrong username or password"),
        "{}",
        out(&o)
    );
    assert!(t.elapsed() < Duration::from_secs(20));
    // The broker's certificate not trusted (the system's roots do not know the CA).
    let untrusted = cfg("w1", "pw1", false);
    let o = walker(&d, &url, "w1", "0", &["--config", &untrusted])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(
        out(&o).contains("not trusted") || out(&o).contains("no system CA certificates"),
        "{}",
        out(&o)
    );
    // w2's login publishing as w1: the ACL keeps it off w1's topic.
    let c2 = cfg("w2", "pw2", true);
    let o = walker(&d, &url, "w1", "0", &["--config", &c2])
        .output()
        .unwrap();
    let _ = o;
    // The foreign walker's messages, had the ACL let them through, would have been
    // forwarded when the broker acknowledged them, before it ended.
    std::thread::sleep(Duration::from_millis(1500));
    stop_post_when_complete(&d, p, 1, 1);
    let rec = recorded(&d);
    let lens = check_complete("w1", &rec["w1"]);
    assert_eq!(
        lens.len(),
        1,
        "only w1's own session reached the post: {lens:?}"
    );
    std::fs::remove_dir_all(&d).unwrap();
}

/// A radio link of 300 ms round trip between the broker and both the walker and the
/// post, over TLS (TCP, TLS and MQTT's CONNECT take a round trip or more each): both
/// connect, and every footfall arrives. Field links are this slow; the walker's
/// 200 ms tick and the post's 200 ms wait must not cut a connection being made.
#[test]
fn a_slow_radio_link_connects_and_delivers_everything() {
    let Some(bin) = mosquitto("a_slow_radio_link_connects_and_delivers_everything") else {
        return;
    };
    let d = tmp("radio");
    let extra = format!("allow_anonymous true\n{}", tls_listener(&d));
    let b = Broker::start(bin, &d, &extra);
    let relay = common::slow_link::start(b.port, Duration::from_millis(150));
    let url = format!("mqtts://127.0.0.1:{relay}");
    let cfg = d.join("radio.toml");
    std::fs::write(
        &cfg,
        format!(
            "[uplink]\nca_file = \"{}\"\ndrain_s = 30\n",
            d.join("ca.pem").display()
        ),
    )
    .unwrap();
    let cfg = cfg.to_string_lossy().into_owned();
    let p = post(&d, &url, 60.0, &["--config", &cfg]);
    // The post subscribed (over the slow link) before the walk starts.
    let t = Instant::now();
    let log = d.join("mosquitto.log");
    while !std::fs::read_to_string(&log)
        .unwrap_or_default()
        .contains("as pdr-post-")
    {
        assert!(
            t.elapsed() < Duration::from_secs(20),
            "the post never connected over the slow link: {}",
            std::fs::read_to_string(&log).unwrap_or_default()
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    std::thread::sleep(Duration::from_millis(1000));
    let o = walker(&d, &url, "w1", "0", &["--config", &cfg])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", out(&o));
    assert!(out(&o).contains("0 left queued"), "{}", out(&o));
    stop_post_when_complete(&d, p, 1, 1);
    let rec = recorded(&d);
    let lens = check_complete("w1", rec.get("w1").map_or(&[][..], |v| v));
    assert_eq!(lens.len(), 1, "one session of w1 reached the post");
    std::fs::remove_dir_all(&d).unwrap();
}

/// A tmux server of the test's own, or None (SKIPPED; CI has tmux).
struct Tmux(String);

impl Tmux {
    fn start(test: &str) -> Option<Tmux> {
        let ok = Command::new("tmux")
            .arg("-V")
            .output()
            .is_ok_and(|o| o.status.success());
        if !ok {
            assert!(std::env::var_os("CI").is_none(), "CI needs tmux");
            common::skipped(test, "tmux not installed");
            return None;
        }
        Some(Tmux(format!("pdr-uplink-{}", std::process::id())))
    }

    fn cmd(&self, args: &[&str]) -> String {
        let o = Command::new("tmux")
            .args(["-L", &self.0])
            .args(args)
            .output()
            .unwrap();
        String::from_utf8_lossy(&o.stdout).into_owned()
    }

    /// Runs `line` in a new 120x36 session `name`.
    fn run(&self, name: &str, line: &str) {
        self.cmd(&[
            "new-session",
            "-d",
            "-s",
            name,
            "-x",
            "120",
            "-y",
            "36",
            "bash",
            "--norc",
            "--noprofile",
        ]);
        self.cmd(&["send-keys", "-t", name, line, "Enter"]);
    }

    fn wait_for(&self, name: &str, what: &[&str], secs: f64) -> String {
        let until = Instant::now() + Duration::from_secs_f64(secs);
        loop {
            let p = self.cmd(&["capture-pane", "-p", "-t", name]);
            if what.iter().all(|w| p.contains(w)) || Instant::now() > until {
                return p;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

impl Drop for Tmux {
    fn drop(&mut self) {
        let _ = Command::new("tmux")
            .args(["-L", &self.0, "kill-server"])
            .output();
    }
}

/// On real terminals: the walker's screen says it transmits, and the command post's
/// screen shows the walker with its steps; q leaves it.
#[test]
fn the_screens_of_a_transmitting_walker_and_of_the_post() {
    let test = "the_screens_of_a_transmitting_walker_and_of_the_post";
    let Some(bin) = mosquitto(test) else {
        return;
    };
    let Some(t) = Tmux::start(test) else {
        return;
    };
    let d = tmp("screens");
    let b = Broker::start(bin, &d, "");
    let env = format!(
        "cd {} && XDG_DATA_HOME={} XDG_CONFIG_HOME={}",
        repo().display(),
        d.join("data").display(),
        d.join("config").display()
    );
    t.run(
        "post",
        &format!(
            "{env} {PDR} team --broker {} --team t; echo POST-EXITED",
            b.url(false)
        ),
    );
    t.run(
        "walk",
        &format!(
            "{env} {PDR} replay {DEMO} --speed 20 --publish {} --team t --walker w1",
            b.url(false)
        ),
    );
    let walk = t.wait_for("walk", &["UPLINK ok"], 15.0);
    assert!(walk.contains("UPLINK ok: transmitting"), "{walk}");
    let post = t.wait_for("post", &["w1", &DEMO_STEPS.to_string()], 20.0);
    assert!(post.contains("pdr team t") && post.contains("w1"), "{post}");
    assert!(post.contains(&format!(" {DEMO_STEPS} ")), "{post}");
    t.cmd(&["send-keys", "-t", "post", "q"]);
    let after = t.wait_for("post", &["POST-EXITED"], 5.0);
    assert!(after.contains("POST-EXITED"), "{after}");
    t.cmd(&["send-keys", "-t", "walk", "q"]);
    std::thread::sleep(Duration::from_millis(500));
    std::fs::remove_dir_all(&d).unwrap();
}
