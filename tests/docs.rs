//! The README and docs stay true (issue 46): the README is short and starts with the
//! set-up; its screen is the program's own; every command shown in a `sh` block of the
//! README or docs/ runs; every inline `pdr ...` names real subcommands and options, and a
//! concrete one is also shown in a `sh` block (so it runs); the configuration
//! reference lists every key of `config/pdr.toml` with its default.
//!
//! `PDR_UPDATE_DOCS=1 cargo test --test docs` rewrites the screen capture and the
//! configuration reference from the program instead of checking them.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn updating() -> bool {
    std::env::var_os("PDR_UPDATE_DOCS").is_some()
}

/// README.md and every page of docs/.
fn pages() -> Vec<(PathBuf, String)> {
    let mut v = vec![repo().join("README.md")];
    let mut docs: Vec<PathBuf> = std::fs::read_dir(repo().join("docs"))
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "md"))
        .collect();
    docs.sort();
    v.extend(docs);
    v.into_iter()
        .map(|p| {
            let t = std::fs::read_to_string(&p).unwrap();
            (p, t)
        })
        .collect()
}

#[test]
fn the_readme_is_short_and_starts_with_the_set_up() {
    let t = std::fs::read_to_string(repo().join("README.md")).unwrap();
    let lines: Vec<&str> = t.lines().collect();
    assert!(lines.len() <= 300, "README.md is {} lines", lines.len());
    let head = lines[..40.min(lines.len())].join("\n");
    assert!(
        head.contains("cargo run --release") && head.contains("cargo test"),
        "the set-up is not in the README's first 40 lines"
    );
}

/// Replaces the text between `<!-- NAME` and `<!-- /NAME -->` markers' fenced block.
fn between<'a>(text: &'a str, name: &str) -> (&'a str, &'a str, &'a str) {
    let open = text
        .find(&format!("<!-- {name}"))
        .unwrap_or_else(|| panic!("no <!-- {name} --> marker"));
    let body = open + text[open..].find("```text\n").unwrap() + "```text\n".len();
    let end = body + text[body..].find("```\n").unwrap();
    (&text[..body], &text[body..end], &text[end..])
}

/// The demo walk at `t_s`, on a 100x30 screen without colour: what `pdr` draws.
fn demo_screen(t_s: f64) -> String {
    use pdr::live::LiveState;
    use pdr::nav::{NavConfig, NavEvent, Pipeline};
    use pdr::tui::App;
    let demo = std::fs::read_to_string(repo().join("assets/demo/walk.csv")).unwrap();
    let (h, rec) = pdr::imu::recording::parse_pdr_recording(&demo, Path::new("walk.csv")).unwrap();
    let mut p = Pipeline::new(NavConfig::default(), h.rate_hz);
    let mut footfalls = Vec::new();
    let mut samples = 0;
    for s in rec.samples.iter().filter(|s| s.t_s <= t_s) {
        samples += 1;
        for e in p.push(s) {
            if let NavEvent::Footfall(f) = e {
                footfalls.push(f);
            }
        }
    }
    let st = LiveState {
        snapshot: p.snapshot(),
        link: pdr::live::LinkStatus {
            source: "replay".into(),
            port: "walk.csv".into(),
            state: pdr::live::LinkState::Connected,
            samples,
            rate_hz: h.rate_hz,
            last_sample_age_s: 0.0,
            session_s: t_s,
            ..pdr::live::LinkStatus::default()
        },
        footfalls,
        ..LiveState::default()
    };
    let mut term = ratatui::Terminal::new(ratatui::backend::TestBackend::new(100, 30)).unwrap();
    let app = App::new(pdr::tui::TuiConfig::default(), false);
    term.draw(|f| pdr::tui::render::draw(f, &app, &st)).unwrap();
    let buf = term.backend().buffer().clone();
    let mut out = String::new();
    for y in 0..buf.area.height {
        let mut line = String::new();
        for x in 0..buf.area.width {
            line.push_str(buf[(x, y)].symbol());
        }
        out.push_str(line.trim_end());
        out.push('\n');
    }
    out
}

#[test]
fn the_readme_shows_the_real_screen() {
    let path = repo().join("README.md");
    let t = std::fs::read_to_string(&path).unwrap();
    let (before, shown, after) = between(&t, "screen");
    let drawn = demo_screen(60.0);
    if updating() {
        std::fs::write(&path, format!("{before}{drawn}{after}")).unwrap();
        return;
    }
    assert_eq!(
        shown, drawn,
        "README.md's screen is not what pdr draws (PDR_UPDATE_DOCS=1 cargo test --test docs)"
    );
}

/// Every `pdr ...` line of the `sh` blocks of README.md and docs/*.md.
fn shown_commands() -> Vec<(String, String)> {
    let mut v = Vec::new();
    for (p, t) in pages() {
        let mut in_sh = false;
        for l in t.lines() {
            if let Some(info) = l.strip_prefix("```") {
                in_sh = !in_sh && matches!(info.trim(), "sh" | "bash" | "console" | "shell");
                continue;
            }
            let l = l.trim().trim_start_matches("$ ");
            if in_sh && l.starts_with("pdr ") {
                let page = p.file_name().unwrap().to_string_lossy().to_string();
                v.push((page, l.split(" #").next().unwrap().trim().to_string()));
            }
        }
    }
    v
}

/// A command as shown, made runnable here: every host in a URL is this machine's, at a
/// port where nothing listens (no traffic leaves it); a live session reads the demo
/// walk from a pty for 3 s; screens become status lines.
fn runnable(cmd: &str) -> (Vec<String>, bool) {
    let mut args: Vec<String> = cmd.split_whitespace().skip(1).map(String::from).collect();
    for a in &mut args {
        for scheme in [
            "mqtt://", "mqtts://", "tcp://", "tls://", "udp://", "gpsd://",
        ] {
            if let Some(rest) = a.strip_prefix(scheme) {
                let path = rest.find('/').map_or("", |i| &rest[i..]);
                *a = format!("{scheme}127.0.0.1:9{path}");
            }
        }
    }
    let sub = args.first().cloned().unwrap_or_default();
    let has = |args: &[String], f: &str| args.iter().any(|a| a == f);
    let live = sub == "live";
    if live {
        // The demo walk comes as a CSV board's lines.
        if let Some(i) = args.iter().position(|a| a == "--protocol") {
            args[i + 1] = "csv".into();
        } else {
            args.extend(["--protocol".into(), "csv".into()]);
        }
        args.extend(["--duration".into(), "3".into()]);
        if !has(&args, "--record") {
            args.push("--no-record".into());
        }
    }
    if sub == "team" && !has(&args, "--duration") {
        args.extend(["--duration".into(), "2".into()]);
    }
    if matches!(sub.as_str(), "live" | "replay" | "demo" | "team") && !has(&args, "--no-tui") {
        args.push("--no-tui".into());
    }
    if matches!(sub.as_str(), "replay" | "demo") && !has(&args, "--speed") {
        args.extend(["--speed".into(), "0".into()]);
    }
    (args, live)
}

/// Runs one command as shown (made [`runnable`]) in `dir`; it must succeed.
/// `k`: the chain's number, for a data directory of its own (two sessions of one walker
/// on a machine share its uplink queue, which one of them holds).
fn run_shown(page: &str, cmd: &str, dir: &Path, k: usize) {
    let (mut args, live) = runnable(cmd);
    let mut feeder = None;
    if live {
        let (mut master, slave) = serialport::TTYPort::pair().unwrap();
        let path = serialport::SerialPort::name(&slave).unwrap();
        let i = args.iter().position(|a| a == "--port").unwrap();
        args[i + 1] = path;
        feeder = Some(std::thread::spawn(move || {
            let _keep = slave;
            for l in common::live::demo_lines(2400) {
                if std::io::Write::write_all(&mut master, l.as_bytes()).is_err() {
                    break;
                }
                std::thread::sleep(Duration::from_micros(1000));
            }
            std::thread::sleep(Duration::from_secs(3));
        }));
    }
    let t0 = std::time::Instant::now();
    let out = Command::new(env!("CARGO_BIN_EXE_pdr"))
        .args(&args)
        .current_dir(dir)
        .env("XDG_DATA_HOME", dir.join(format!("data-{k}")))
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{page}: `{cmd}` (run as pdr {}) failed:\n{}\n{}",
        args.join(" "),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    eprintln!("{page}: {cmd}: {:.1} s", t0.elapsed().as_secs_f64());
    if let Some(f) = feeder {
        let _ = f.join();
    }
}

/// The outputs a chain's commands write, and its (page, command)s in order.
type Chain = (Vec<String>, Vec<(String, String)>);

#[test]
fn every_command_in_the_docs_runs() {
    let dir = std::env::temp_dir().join(format!("pdr-docs-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    for d in ["assets", "config"] {
        std::os::unix::fs::symlink(repo().join(d), dir.join(d)).unwrap();
    }
    let cmds = shown_commands();
    assert!(cmds.len() >= 10, "{cmds:?}");
    // Side by side, but a command reading what one before it wrote (`-o OUT`, then
    // `OUT/...`) runs after it, in one chain.
    let mut chains: Vec<Chain> = Vec::new();
    for (page, cmd) in cmds {
        let words: Vec<String> = cmd.split_whitespace().map(String::from).collect();
        let outs: Vec<String> = words
            .windows(2)
            .filter(|w| w[0] == "-o")
            .map(|w| w[1].clone())
            .collect();
        let reads = |c: &Chain| {
            c.0.iter()
                .any(|o| words.iter().any(|w| w.starts_with(&format!("{o}/"))))
        };
        match chains.iter_mut().find(|c| reads(c)) {
            Some(c) => {
                c.0.extend(outs);
                c.1.push((page, cmd));
            }
            None => chains.push((outs, vec![(page, cmd)])),
        }
    }
    std::thread::scope(|sc| {
        for (k, (_, cmds)) in chains.iter().enumerate() {
            let dir = &dir;
            sc.spawn(move || {
                for (page, cmd) in cmds {
                    run_shown(page, cmd, dir, k);
                }
            });
        }
    });
    let _ = std::fs::remove_dir_all(&dir);
}

/// The subcommands a `pdr ... --help` lists.
fn subcommands(help: &str) -> Vec<String> {
    help.lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next())
        .filter(|w| *w != "help")
        .map(String::from)
        .collect()
}

fn help_of(path: &[String]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_pdr"))
        .args(path)
        .arg("--help")
        .output()
        .unwrap();
    assert!(out.status.success(), "pdr {} --help", path.join(" "));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// A word of a synopsis that stands for what the user gives: `RECORDING`, `T_S`,
/// `LAT,LON,ALT_M,HEADING_DEG`, `FILE.csv`, `gpsd://HOST:PORT`, `nmea:DEVICE`, a `[...]`
/// or `a|b` choice.
fn is_placeholder(w: &str) -> bool {
    let caps = |s: &str| {
        s.chars().next().is_some_and(|c| c.is_ascii_uppercase())
            && s.chars()
                .all(|c| c.is_ascii_uppercase() || c.is_ascii_digit() || "_,".contains(c))
    };
    w.contains('[')
        || w.contains('|')
        || w.contains("...")
        || w.split(|c: char| !(c.is_ascii_alphanumeric() || "_,".contains(c)))
            .any(caps)
}

/// The inline code spans of `text` that start with `pdr ` (fenced blocks left out),
/// their whitespace made single spaces.
fn inline_pdr_spans(text: &str) -> Vec<String> {
    let mut prose = String::new();
    let mut fenced = false;
    for l in text.lines() {
        if l.trim_start().starts_with("```") {
            fenced = !fenced;
        } else if !fenced {
            prose.push_str(l);
            prose.push('\n');
        }
    }
    prose
        .split('`')
        .skip(1)
        .step_by(2)
        .map(|c| c.split_whitespace().collect::<Vec<_>>().join(" "))
        .filter(|c| c.starts_with("pdr "))
        .collect()
}

/// Every inline `pdr ...` of README.md and docs/ is one of three: a reference (`pdr
/// SUB`, `pdr team export`, `pdr eval --json`: a subcommand and bare options), a
/// synopsis (with placeholders: `pdr way RECORDING [--at T_S]`), both checked against
/// the subcommand's own `--help` (the subcommand exists, every option is one of its
/// options); or a concrete command, which must be one the page shows in a `sh` block
/// (where [`every_command_in_the_docs_runs`] runs it). A concrete command added to the
/// prose alone fails here.
#[test]
fn every_inline_pdr_command_is_real_and_every_concrete_one_is_run() {
    let top = help_of(&[]);
    let shown = shown_commands();
    let mut helps: std::collections::BTreeMap<Vec<String>, String> = Default::default();
    let mut checked = 0;
    for (p, t) in pages() {
        let page = p.file_name().unwrap().to_string_lossy().to_string();
        for span in inline_pdr_spans(&t) {
            // The command ends where the shell's plumbing starts (`| head -1`).
            let words: Vec<&str> = span
                .split_whitespace()
                .skip(1)
                .take_while(|w| !["|", ">", ">>", "<", "&&", ";"].contains(w))
                .collect();
            // The subcommand path: `team`, `team export`.
            let mut path: Vec<String> = Vec::new();
            let mut subs = subcommands(&top);
            for w in &words {
                if subs.iter().any(|s| s == w) {
                    path.push(w.to_string());
                    let h = helps
                        .entry(path.clone())
                        .or_insert_with(|| help_of(&path))
                        .clone();
                    subs = subcommands(&h);
                } else {
                    break;
                }
            }
            let rest = &words[path.len()..];
            assert!(
                !path.is_empty() || rest.first().is_some_and(|w| w.starts_with('-')),
                "{page}: `{span}`: {:?} is no subcommand of pdr",
                words.first()
            );
            let help = helps
                .entry(path.clone())
                .or_insert_with(|| help_of(&path))
                .clone();
            let synopsis = rest.iter().any(|w| is_placeholder(w));
            let concrete = !synopsis && rest.iter().any(|w| !w.starts_with('-'));
            if concrete {
                assert!(
                    shown.iter().any(|(pg, c)| *pg == page && *c == span),
                    "{page}: `{span}` is a concrete command in the prose: show it in a sh block \
                     of the page (where it is run), or write what the user gives in capitals"
                );
            }
            for w in rest {
                let flag = w
                    .trim_start_matches('[')
                    .split(['=', ']', ',', ')'])
                    .next()
                    .unwrap_or_default();
                if flag.starts_with('-') && flag.len() > 1 {
                    let known = help
                        .split(|c: char| c.is_whitespace() || c == ',')
                        .any(|h| h == flag);
                    assert!(
                        known,
                        "{page}: `{span}`: {flag} is no option of pdr {}",
                        path.join(" ")
                    );
                }
            }
            checked += 1;
        }
    }
    assert!(checked >= 50, "{checked} inline commands");
}

/// `check_range("NAME", x, A..=B)` in the sources: the range each key is held to,
/// where one name has one range.
fn ranges() -> std::collections::BTreeMap<String, String> {
    let mut found: std::collections::BTreeMap<String, Vec<String>> = Default::default();
    let mut stack = vec![repo().join("src")];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().filter_map(Result::ok) {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
                continue;
            }
            let t = std::fs::read_to_string(&p).unwrap_or_default();
            for chunk in t.split("check_range(").skip(1) {
                let Some(name) = chunk
                    .trim_start()
                    .strip_prefix('"')
                    .and_then(|c| c.split('"').next())
                else {
                    continue;
                };
                let Some(r) = chunk.split(')').next().and_then(|c| c.rsplit(',').next()) else {
                    continue;
                };
                let r = r.trim();
                if r.contains("..") {
                    found
                        .entry(name.to_string())
                        .or_default()
                        .push(r.replace("..=", " to "));
                }
            }
        }
    }
    found
        .into_iter()
        .filter_map(|(k, mut v)| {
            v.dedup();
            (v.len() == 1).then(|| (k, v.remove(0)))
        })
        .collect()
}

/// The reference of every key of config/pdr.toml: a table per section.
fn config_reference() -> String {
    let toml = std::fs::read_to_string(repo().join("config/pdr.toml")).unwrap();
    let ranges = ranges();
    let mut out = String::new();
    let mut section = String::new();
    for l in toml.lines() {
        let l = l.trim();
        if let Some(s) = l.strip_prefix('[') {
            let (name, note) = s.split_once(']').unwrap();
            section = name.to_string();
            let note = note.trim().trim_start_matches('#').trim();
            out += &format!("\n### `[{section}]`\n\n");
            if !note.is_empty() {
                out += &format!("{note}.\n\n");
            }
            out += "| key | default | range | meaning |\n|---|---|---|---|\n";
            continue;
        }
        if l.starts_with('#') || l.is_empty() {
            continue;
        }
        let Some((key, rest)) = l.split_once('=') else {
            continue;
        };
        let key = key.trim();
        // The value ends at a `#` outside quotes.
        let mut quoted = false;
        let mut cut = rest.len();
        for (i, c) in rest.char_indices() {
            match c {
                '"' => quoted = !quoted,
                '#' if !quoted => {
                    cut = i;
                    break;
                }
                _ => {}
            }
        }
        let value = rest[..cut].trim();
        let meaning = rest[cut..]
            .trim_start_matches('#')
            .trim()
            .replace('|', "\\|");
        let range = ranges.get(key).cloned().unwrap_or_default();
        out += &format!(
            "| `{section}.{key}` | `{}` | {range} | {meaning} |\n",
            value.replace('|', "\\|")
        );
    }
    out
}

#[test]
fn the_configuration_reference_lists_every_key() {
    let path = repo().join("docs/config.md");
    let t = std::fs::read_to_string(&path).unwrap();
    let marker = "<!-- reference: made from config/pdr.toml by tests/docs.rs -->\n";
    let at = t
        .find(marker)
        .expect("docs/config.md has no reference marker")
        + marker.len();
    let made = config_reference();
    if updating() {
        std::fs::write(&path, format!("{}{made}", &t[..at])).unwrap();
        return;
    }
    assert_eq!(
        &t[at..],
        made,
        "docs/config.md's reference is not config/pdr.toml's (PDR_UPDATE_DOCS=1 cargo test --test docs)"
    );
    // And so every key is in it.
    let keys = made.matches("| `").count();
    assert!(keys >= 150, "{keys} keys");
}

#[test]
fn every_link_between_the_pages_leads_somewhere() {
    for (p, t) in pages() {
        let base = p.parent().unwrap();
        for chunk in t.split("](").skip(1) {
            let target = chunk.split(')').next().unwrap_or_default();
            let file = target.split('#').next().unwrap_or_default();
            if file.is_empty() || file.contains("://") {
                continue;
            }
            assert!(
                base.join(file).exists(),
                "{}: the link to {target} leads nowhere",
                p.display()
            );
        }
    }
}
