//! The command post: a team's messages from the broker, every walker's track and
//! state, de-duplicated by `(session, seq)`; alarms for a walker gone silent or whose
//! track is unreliable; the record of every message for the debrief, and the team's
//! walks exported into one file.
//!
//! - [`board`]: the team as the messages say (pure: messages in, the table out);
//! - [`post`]: the post's connection to the broker, on a thread of its own, and its
//!   record of every message;
//! - [`debrief`]: the records read back, and the team's walks exported.
//! - [`way`]: the way to a walker who is down, sent to a rescuer.

pub mod board;
pub mod debrief;
pub mod events;
pub mod post;
pub mod way;

use serde::{Deserialize, Serialize};

pub use board::{Alarm, Received, TeamBoard, WalkerBoard};
pub use debrief::{Debrief, RecordedWalk, TeamExport, export_team, read_records};
pub use post::{CommandPost, PostLink, PostSetup, PostState};

/// `[team]` in the config file: the command post.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct TeamConfig {
    /// A walker with no message for this long is silent (an alarm), s.
    pub silent_after_s: f64,
    /// The post's MQTT client id; empty: `pdr-post-TEAM-HOST`. The broker keeps the
    /// post's subscription under it while the post is away (a persistent session), so
    /// nothing published meanwhile is lost; two posts of one team need two ids.
    pub client_id: String,
    /// The team's order key (at least 16 characters): set, every order is signed with
    /// it (HMAC-SHA256), and walkers with the same `uplink.order_key` believe only
    /// those.
    pub order_key: String,
}

impl Default for TeamConfig {
    fn default() -> Self {
        Self {
            silent_after_s: 5.0,
            client_id: String::new(),
            order_key: String::new(),
        }
    }
}

impl TeamConfig {
    pub fn validate(&self) -> Result<(), crate::nav::validate::Invalid> {
        crate::nav::validate::check_range(
            "team.silent_after_s",
            self.silent_after_s,
            0.5..=3600.0,
        )?;
        crate::uplink::check_order_key("team.order_key", &self.order_key)?;
        if self.client_id.len() > 128 {
            return Err(crate::nav::validate::Invalid::new(
                "team.client_id",
                "must be at most 128 characters",
            ));
        }
        Ok(())
    }
}
