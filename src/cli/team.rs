//! `pdr team` (the command post) and `pdr team export`.

use anyhow::{Context, Result};
use pdr::uplink::team::{CommandPost, PostLink, PostSetup};

use super::args::{TeamArgs, TeamCmd, TeamFormat};
use super::*;

/// `pdr team`.
pub(crate) fn team(a: TeamArgs) -> Result<()> {
    if let Some(TeamCmd::Export {
        dir,
        format,
        output,
        origin,
    }) = a.command
    {
        return team_export(&dir, format, &output, origin.as_deref());
    }
    super::signals::stops_by_itself();
    let mut cfg = load_config(a.config.as_ref())?;
    if let Some(b) = a.broker {
        cfg.uplink.broker = b;
    }
    if let Some(t) = a.team {
        cfg.uplink.team = t;
    }
    if let Some(c) = a.cot {
        cfg.cot.url = c;
        cfg.cot.validate().map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    if cfg.uplink.broker.is_empty() || cfg.uplink.team.is_empty() {
        anyhow::bail!(
            "pdr team needs the broker and the team: --broker URL --team NAME (or uplink.broker, uplink.team)"
        );
    }
    // The post is no walker: only the broker, the team and the login are checked.
    let mut check = cfg.uplink.clone();
    check.walker = "post".into();
    check.validate().map_err(|e| anyhow::anyhow!("{e}"))?;
    let post = CommandPost::start(PostSetup {
        uplink: cfg.uplink.clone(),
        team: cfg.team.clone(),
        record_dir: a.record.clone(),
        cot: cfg.cot.enabled().then(|| cfg.cot.clone()),
    })
    .map_err(anyhow::Error::msg)?;
    let start = std::time::Instant::now();
    let done = |start: std::time::Instant| {
        super::signals::stopping()
            || a.duration
                .is_some_and(|d| start.elapsed().as_secs_f64() >= d)
    };
    if !a.no_tui && super::screen(false) {
        let r = pdr::tui::team::run_terminal(&post, &cfg.team, &STOP, a.duration);
        r.context("the screen failed")?;
        return finish_post(&post);
    }
    let mut out = std::io::stdout().lock();
    let mut next = 0.0;
    let commands = post_commands_from_stdin();
    // The distresses already said (walker, its alert as last said).
    let mut said: std::collections::BTreeMap<String, String> = Default::default();
    loop {
        let t = start.elapsed().as_secs_f64();
        while let Ok(line) = commands.try_recv() {
            let said = match post_command(&post, &line) {
                Ok(m) => m,
                Err(e) => format!("not done: {e}"),
            };
            std::io::Write::write_all(
                &mut out,
                format!("{t:6.1} s  {}\n", pdr::files::printable(&said)).as_bytes(),
            )?;
        }
        {
            // A distress that rose or changed is said at once, first, with the bell.
            let g = post.lock();
            let mut s = String::new();
            for w in g.board.walkers.values() {
                let line = pdr::uplink::team::TeamBoard::alert_line(w);
                let key = line.clone().unwrap_or_default();
                if said.get(&w.name).map_or(!key.is_empty(), |k| *k != key) {
                    if let Some(l) = line {
                        s.push_str(&format!("{t:6.1} s  {}\u{7}\n", pdr::files::printable(&l)));
                    }
                    said.insert(w.name.clone(), key);
                }
            }
            if !s.is_empty() {
                std::io::Write::write_all(&mut out, s.as_bytes())?;
                std::io::Write::flush(&mut out)?;
            }
        }
        if t >= next {
            next = t + 1.0;
            let g = post.lock();
            match &g.link {
                PostLink::Refused(why) => anyhow::bail!("the broker refused the post: {why}"),
                PostLink::Down(why) => {
                    std::io::Write::write_all(&mut out, format!("{t:6.1} s  {why}\n").as_bytes())?
                }
                _ => {}
            }
            let now = post.now_s();
            let rows = g.board.table(now, &cfg.team);
            let mut s = format!("{t:6.1} s  {}\n", headline(&g.board));
            for w in g.board.alerts() {
                if let Some(l) = pdr::uplink::team::TeamBoard::alert_line(w) {
                    s.push_str(&format!("  {}\n", pdr::files::printable(&l)));
                }
            }
            for l in g.board.order_lines() {
                s.push_str(&format!("  {}\n", pdr::files::printable(&l)));
            }
            for r in rows {
                let r = r.map(|c| pdr::files::printable(&c).into_owned());
                s.push_str(&format!(
                    "  {:<12} steps {:>5}  {:>8} m  floor {:>3}  {:<24} {:<8} age {:>5} s  queued {}  {}\n",
                    r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8]
                ));
            }
            if let Some(c) = &g.cot {
                s.push_str(&format!("  {}\n", pdr::files::printable(&c.line())));
            }
            if let Some(why) = &g.board.last_refusal {
                s.push_str(&format!("  last refused: {}\n", pdr::files::printable(why)));
            }
            if let Some(e) = &g.record_error {
                s.push_str(&format!(
                    "  RECORDING FAILED: {} ({} messages not recorded)\n",
                    pdr::files::printable(e),
                    g.record_failed
                ));
            }
            std::io::Write::write_all(&mut out, s.as_bytes())?;
            std::io::Write::flush(&mut out)?;
        }
        if done(start) {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    finish_post(&post)
}

/// The board in one line: walkers, messages, repeats and refusals by reason.
fn headline(b: &pdr::uplink::team::TeamBoard) -> String {
    let mut s = format!(
        "team {}: {} walkers, {} messages ({} repeated",
        b.team,
        b.walkers.len(),
        b.received,
        b.duplicates
    );
    if b.refused_total() > 0 {
        let by: Vec<String> = b.refused.iter().map(|(k, n)| format!("{n} {k}")).collect();
        s.push_str(&format!(
            ", {} refused: {}",
            b.refused_total(),
            by.join(", ")
        ));
    }
    s.push(')');
    s
}

/// After the post: what it heard, and a record that lost messages is an error.
pub(crate) fn finish_post(post: &CommandPost) -> Result<()> {
    let g = post.lock();
    eprintln!("pdr: {}", pdr::files::printable(&headline(&g.board)));
    if g.record_failed > 0 {
        anyhow::bail!(
            "the record lost {} messages: {}",
            g.record_failed,
            g.record_error.as_deref().unwrap_or("write failed")
        );
    }
    Ok(())
}

fn team_export(
    dir: &std::path::Path,
    format: TeamFormat,
    output: &std::path::Path,
    origin: Option<&str>,
) -> Result<()> {
    let origin = match origin {
        Some(o) => {
            Some(pdr::walk::geo::Origin::parse(o).map_err(|m| anyhow::anyhow!("--origin {m}"))?)
        }
        None => None,
    };
    let debrief = pdr::uplink::team::read_records(dir).map_err(anyhow::Error::msg)?;
    if let Some(s) = debrief.summary() {
        eprintln!("pdr: {s}");
    }
    let walks = &debrief.walks;
    let mut failed = None;
    let r = pdr::files::write_output(output, |w| {
        pdr::uplink::team::export_team(
            walks,
            debrief.teams,
            &debrief.orders,
            match format {
                TeamFormat::Gpx => pdr::uplink::team::TeamExport::Gpx,
                TeamFormat::GeoJson => pdr::uplink::team::TeamExport::GeoJson,
                TeamFormat::Kml => pdr::uplink::team::TeamExport::Kml,
            },
            origin,
            w,
        )
        .map_err(|m| {
            failed = Some(m);
            std::io::Error::other("export failed")
        })
    });
    if let Some(m) = failed {
        anyhow::bail!("{m}");
    }
    r.with_context(|| format!("cannot write {}", output.display()))?;
    let n: usize = walks.iter().map(|w| w.sessions.len()).sum();
    let what = format!(
        "exported {} walkers ({} sessions) from {} to {}",
        walks.len(),
        n,
        dir.display(),
        output.display()
    );
    if pdr::files::is_stdout(output) {
        eprintln!("pdr: {what}");
    } else {
        say!("{what}");
    }
    Ok(())
}

/// The post's commands without a screen: lines on standard input, handed to the loop.
fn post_commands_from_stdin() -> std::sync::mpsc::Receiver<String> {
    let (tx, rx) = std::sync::mpsc::channel();
    let _ = std::thread::Builder::new()
        .name("pdr-stdin".into())
        .spawn(move || {
            use std::io::BufRead;
            for line in std::io::stdin().lock().lines() {
                let Ok(line) = line else { return };
                if tx.send(line).is_err() {
                    return;
                }
            }
        });
    rx
}

/// What the post says of a way it sent: to whom, to where, how well that is known.
fn way_sent(o: &pdr::uplink::message::OrderMessage) -> String {
    let Some(w) = &o.way else {
        return format!("sent the way ({})", o.id);
    };
    let end = match (w.geo.last(), w.points.last()) {
        (Some(g), _) => format!("{:.7},{:.7}", g[0], g[1]),
        (None, Some(p)) => format!("local ({:.1}, {:.1}, {:.1}) m", p[0], p[1], p[2]),
        (None, None) => "nowhere".into(),
    };
    format!(
        "sent {} the way to {} ({} points, to {end} +-{:.1} m (95 %); {})",
        o.to.join(", "),
        w.walker,
        w.points.len(),
        w.ce95_m,
        o.id
    )
}

/// One command of the post: `evacuate [WALKER...]`, `roll-call` (or `par`), `ack
/// WALKER` (the post has that walker's distress), `checkin WALKER POINT` (the walker
/// is at that known point of their points file) and `way RESCUER [WALKER]` (the
/// rescuer is sent the way to the walker, default the one in distress). What it did,
/// in words.
pub(crate) fn post_command(post: &CommandPost, line: &str) -> Result<String, String> {
    let mut words = line.split_whitespace();
    let Some(cmd) = words.next() else {
        return Ok(String::new());
    };
    let to: Vec<String> = words.map(String::from).collect();
    match cmd {
        "evacuate" => {
            let o = post.order("evacuate", to, "")?;
            Ok(format!("ordered EVACUATE ({})", o.id))
        }
        "roll-call" | "par" => {
            let o = post.order("roll-call", to, "")?;
            Ok(format!("called the roll (PAR, {})", o.id))
        }
        "ack" => {
            let [w] = &to[..] else {
                return Err("ack takes the walker whose distress the post has".into());
            };
            post.acknowledge(Some(w))?;
            Ok(format!("acknowledged {w}'s MAYDAY (the walker is told)"))
        }
        "checkin" | "check-in" => {
            let Some((w, point)) = to.split_first().filter(|(_, p)| !p.is_empty()) else {
                return Err("checkin takes the walker and the known point's name".into());
            };
            let point = point.join(" ");
            let o = post.order("check-in", vec![w.clone()], &point)?;
            Ok(format!("told {w} they are at {point} ({})", o.id))
        }
        "way" => {
            let (Some(rescuer), None) = (to.first(), to.get(2)) else {
                return Err(
                    "way takes the rescuer, then the walker the way leads to (default: the one in distress)"
                        .into(),
                );
            };
            let o = post.send_way(rescuer, to.get(1).map(String::as_str))?;
            Ok(way_sent(&o))
        }
        other => Err(format!(
            "{:?} is not evacuate [WALKER...], roll-call, ack WALKER, checkin WALKER POINT or way RESCUER [WALKER]",
            pdr::files::printable(other)
        )),
    }
}
