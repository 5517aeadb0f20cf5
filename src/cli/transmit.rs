//! What a session transmits: the team uplink (`--publish` on replay and live) and
//! the TAK map (`--cot`), started before the session and drained after it.

use std::sync::Arc;

use anyhow::Result;
use pdr::config::AppConfig;
use pdr::uplink::cot::{CotEmitter, CotSender};
use pdr::uplink::{Composer, Uplink, UplinkState, now_epoch_s, session_id};

use super::args::UplinkArgs;

/// A running uplink and CoT link, and what makes a session's feed to them.
pub(crate) struct Transmitter {
    pub uplink: Option<Arc<Uplink>>,
    pub cot: Option<Arc<CotSender>>,
    emitter: Option<CotEmitter>,
    composer: Option<Composer>,
}

impl Transmitter {
    /// The session's feed (once).
    pub fn feed(&mut self) -> Option<pdr::live::UplinkFeed> {
        Some(pdr::live::UplinkFeed {
            composer: self.composer.take()?,
            uplink: self.uplink.clone(),
            cot: match (self.emitter.take(), &self.cot) {
                (Some(emitter), Some(sender)) => Some(pdr::live::CotFeed {
                    emitter,
                    sender: Arc::clone(sender),
                }),
                _ => None,
            },
        })
    }

    /// After the session: what is queued is delivered (up to `uplink.drain_s`; Ctrl-C
    /// leaves it queued on disk for the next session), then the outcome is said.
    pub fn finish(self) -> Result<()> {
        drop(self.composer);
        // CoT first: a position report is worth sending only while fresh.
        if let Some(cot) = self.cot
            && let Some(c) = unwrap_shared(cot)
        {
            let v = c.stop(std::time::Duration::from_secs(3));
            eprintln!("pdr: {}", v.line());
        }
        let Some(uplink) = self.uplink else {
            return Ok(());
        };
        let Some(up) = unwrap_shared(uplink) else {
            return Ok(());
        };
        let v = up.view();
        if v.queued > 0 && !matches!(v.state, UplinkState::Refused(_)) {
            eprintln!(
                "pdr: delivering {} queued messages to {} (Ctrl-C leaves them queued for the next session)",
                v.queued, v.broker
            );
        }
        let v = up.stop(&|| !super::signals::stopping());
        eprintln!("pdr: {}", v.line());
        if let UplinkState::Refused(why) = &v.state {
            anyhow::bail!("the uplink was refused: {why}");
        }
        // Every loss is said, and the exit status says it too.
        if v.lost() > 0 {
            let mut why = Vec::new();
            if v.dropped > 0 {
                why.push(format!("{} dropped from a full queue", v.dropped));
            }
            if v.oversized > 0 {
                why.push(format!("{} too large to send", v.oversized));
            }
            if v.disk_error.is_some() && v.memory_only > 0 {
                why.push(format!(
                    "{} held in memory only (the disk refused them) and never delivered",
                    v.memory_only
                ));
            }
            anyhow::bail!("the uplink lost {} messages: {}", v.lost(), why.join(", "));
        }
        Ok(())
    }
}

/// The one handle left once the session's threads have let go of theirs.
fn unwrap_shared<T>(mut a: Arc<T>) -> Option<T> {
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(2);
    loop {
        match Arc::try_unwrap(a) {
            Ok(u) => return Some(u),
            Err(u) if std::time::Instant::now() < deadline => {
                a = u;
                std::thread::sleep(std::time::Duration::from_millis(20));
            }
            Err(_) => return None,
        }
    }
}

/// The uplink and the CoT link the options, `[uplink]` and `[cot]` ask for, started;
/// None when both are off.
pub(crate) fn transmitter(cfg: &mut AppConfig, a: &UplinkArgs) -> Result<Option<Transmitter>> {
    if let Some(o) = &a.origin {
        cfg.export.origin = o.clone();
        cfg.export
            .validate()
            .map_err(|e| anyhow::anyhow!("--origin: {e}"))?;
    }
    if let Some(c) = &a.cot {
        cfg.cot.url = c.clone();
    }
    let u = &mut cfg.uplink;
    if let Some(b) = &a.publish {
        u.broker = b.clone();
    }
    if let Some(t) = &a.team {
        u.team = t.clone();
    }
    if let Some(w) = &a.walker {
        u.walker = w.clone();
    }
    let cot_on = cfg.cot.enabled();
    if !u.enabled() && !cot_on {
        if a.team.is_some() || a.walker.is_some() {
            anyhow::bail!(
                "--team and --walker name the uplink: give --publish URL (or --cot URL) too"
            );
        }
        return Ok(None);
    }
    if u.enabled() && (u.team.is_empty() || u.walker.is_empty()) {
        anyhow::bail!(
            "the uplink needs a team and a walker: --team NAME --walker NAME (or uplink.team, uplink.walker)"
        );
    }
    if cot_on && u.walker.is_empty() && cfg.cot.callsign.is_empty() {
        anyhow::bail!("the TAK map needs a name for this walker: --walker NAME (or cot.callsign)");
    }
    if cot_on && u.walker.is_empty() {
        u.walker = cfg
            .cot
            .callsign
            .chars()
            .filter(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
            .collect();
    }
    u.validate().map_err(|e| anyhow::anyhow!("{e}"))?;
    cfg.cot.validate().map_err(|e| anyhow::anyhow!("{e}"))?;
    let started = now_epoch_s();
    let origin = cfg.export.origin();
    let mut composer = Composer::new(u, &cfg.tui.drift(), origin, &session_id(started), started);
    composer.replay = cfg.cot.replay_speed.is_some();
    composer.typed_origin_error = cfg.nav.uncertainty.typed_origin_error();
    let uplink = if u.enabled() {
        let status = composer.status("online");
        Some(Arc::new(Uplink::start(u, &status, &cfg.live.data_dir())?))
    } else {
        None
    };
    let (cot, emitter) = if cot_on {
        let s = CotSender::start(&cfg.cot).map_err(anyhow::Error::msg)?;
        if origin.is_none() {
            // No invented coordinates: said once, on the screen and in the log.
            let why = "no origin (--origin LAT,LON,ALT_M,HEADING_DEG or export.origin): nothing is sent to the TAK map";
            tracing::warn!("CoT: {why}");
            eprintln!("pdr: CoT: {why}");
            s.set_note(why);
        }
        (Some(Arc::new(s)), Some(CotEmitter::new(&cfg.cot)))
    } else {
        (None, None)
    };
    Ok(Some(Transmitter {
        uplink,
        cot,
        emitter,
        composer: Some(composer),
    }))
}
