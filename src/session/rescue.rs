//! The post's `way` order at a rescuer's session: the way to a walker who is down, put
//! in this walker's frame and kept for the screen, answered to the post at once (the
//! post sees the rescuer has it).

use super::{LiveState, Outbox};
use crate::uplink::message::OrderMessage;

/// A way the post sent more than this before the session started is an old one the
/// broker kept (orders are retained): not shown, s.
const STALE_WAY_S: f64 = 600.0;

/// A way order in this walker's frame (`own`: where the walk is on the earth, if it
/// is), or why it is not taken.
pub fn way_to_of(
    o: &OrderMessage,
    own: Option<&crate::walk::geo::Origin>,
    started_epoch_s: f64,
) -> Result<crate::way::WayTo, String> {
    let plan = o.way.as_ref().ok_or("the order carries no way")?;
    let sent = crate::walk::time::parse_iso(&o.t_utc).unwrap_or(f64::NEG_INFINITY);
    if sent < started_epoch_s - STALE_WAY_S {
        return Err(format!("sent {} before this session began", o.t_utc));
    }
    Ok(plan.way_to(&o.id, own))
}

impl Outbox {
    /// The post's way order, new and for this walker: kept for the screen (replacing
    /// an earlier one) and answered.
    pub(super) fn way_order(&mut self, g: &mut LiveState, o: &OrderMessage) {
        g.orders_done.push(o.id.clone());
        let own = self
            .uplink
            .as_ref()
            .and_then(|u| u.composer.origin_now(&g.snapshot));
        match way_to_of(o, own.as_ref(), self.started_epoch_s) {
            Ok(w) => {
                tracing::info!(
                    "the post sends the way to {} ({} points{}; {})",
                    w.walker,
                    w.trail.len(),
                    if w.shared_start {
                        ", from the shared start"
                    } else {
                        ", joined on the earth"
                    },
                    o.id
                );
                g.way_to = Some(w);
                if let Some(u) = self.uplink.as_mut() {
                    u.composer.answer(&o.id);
                }
            }
            Err(m) => tracing::warn!("the post's way ({}) is not taken: {m}", o.id),
        }
    }
}
