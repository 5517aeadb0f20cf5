//! What a session transmits: the team uplink (`--publish` on replay and live),
//! started before the session and drained after it.

use std::sync::Arc;

use anyhow::Result;
use pdr::config::AppConfig;
use pdr::uplink::{Composer, Uplink, UplinkState, now_epoch_s, session_id};

use super::args::UplinkArgs;

/// A running uplink and what makes a session's feed to it.
pub(crate) struct Transmitter {
    pub uplink: Arc<Uplink>,
    composer: Option<Composer>,
}

impl Transmitter {
    /// The session's feed (once).
    pub fn feed(&mut self) -> Option<pdr::live::UplinkFeed> {
        Some(pdr::live::UplinkFeed {
            composer: self.composer.take()?,
            uplink: Arc::clone(&self.uplink),
        })
    }

    /// After the session: what is queued is delivered (up to `uplink.drain_s`; Ctrl-C
    /// leaves it queued on disk for the next session), then the outcome is said.
    pub fn finish(self) -> Result<()> {
        drop(self.composer);
        let mut uplink = self.uplink;
        // The session's threads have let go of their handles by now.
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(2);
        let up = loop {
            match Arc::try_unwrap(uplink) {
                Ok(u) => break Some(u),
                Err(u) if std::time::Instant::now() < deadline => {
                    uplink = u;
                    std::thread::sleep(std::time::Duration::from_millis(20));
                }
                Err(_) => break None,
            }
        };
        let Some(up) = up else { return Ok(()) };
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

/// The uplink the options and `[uplink]` ask for, started; None when off.
pub(crate) fn transmitter(cfg: &mut AppConfig, a: &UplinkArgs) -> Result<Option<Transmitter>> {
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
    if !u.enabled() {
        if a.team.is_some() || a.walker.is_some() {
            anyhow::bail!("--team and --walker name the uplink: give --publish URL too");
        }
        return Ok(None);
    }
    if u.team.is_empty() || u.walker.is_empty() {
        anyhow::bail!(
            "the uplink needs a team and a walker: --team NAME --walker NAME (or uplink.team, uplink.walker)"
        );
    }
    u.validate().map_err(|e| anyhow::anyhow!("{e}"))?;
    let started = now_epoch_s();
    let composer = Composer::new(
        u,
        &cfg.tui.drift(),
        cfg.export.origin(),
        &session_id(started),
        started,
    );
    let status = composer.status("online");
    let uplink = Uplink::start(u, &status, &cfg.live.data_dir())?;
    Ok(Some(Transmitter {
        uplink: Arc::new(uplink),
        composer: Some(composer),
    }))
}
