//! Check-ins in a session: the walker (a key on the screen, a line on standard input)
//! says they are at a known point; the session's thread checks the navigation in there
//! at the next publication, writes it to the events file beside the recording, and a
//! replay checks in again at the same moment of the walk.

use super::{LiveState, Outbox, lock};
use crate::imu::events_log::WalkerEvent;

/// A check-in asked for: the point's name and where it is (local frame), m.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckInAsk {
    pub name: String,
    pub x_m: f64,
    pub y_m: f64,
    /// How well the point is known, m.
    pub sigma_m: f64,
    /// The point's floor, when it has one.
    pub floor: Option<i32>,
}

/// A check-in made: when (the samples' clock), where, and how far it moved the walk.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckedInAt {
    pub t_s: f64,
    pub name: String,
    pub shift_m: f64,
    pub heading_deg: Option<f64>,
}

/// The check-ins a recording's events file holds, at their times.
pub fn recorded_check_ins(events: &[WalkerEvent]) -> Vec<(f64, CheckInAsk)> {
    events
        .iter()
        .filter_map(|e| {
            let c = e.check_in_at()?;
            Some((
                e.t_s,
                CheckInAsk {
                    name: e.what.clone(),
                    x_m: c.x_m,
                    y_m: c.y_m,
                    sigma_m: c.sigma_m,
                    floor: c.floor,
                },
            ))
        })
        .collect()
}

/// Where a known point is, by its name, as a check-in (the walker's points file, read
/// by whoever starts the session), or why not.
pub type PointResolver = Box<dyn Fn(&str) -> Result<CheckInAsk, String> + Send>;

/// A check-in order the post sent more than this before the session started is an old
/// one the broker kept (orders are retained): not applied, s.
const STALE_ORDER_S: f64 = 60.0;

/// Hands a check-in to a session's thread (taken within 50 ms).
pub(crate) fn push_check_in(shared: &std::sync::Mutex<LiveState>, a: CheckInAsk) {
    lock(shared).check_ins.push(a);
}

impl Outbox {
    /// The walker's known points, for the post's check-in orders.
    pub(crate) fn set_points(&mut self, points: Option<PointResolver>) {
        self.points = points;
    }

    /// The post's check-in order, new and for this walker: a check-in at the point it
    /// names, at the next publication (written to the events file then, so a replay
    /// checks in at the same moment), answered to the post. An order sent before the
    /// session, or naming a point the walker does not know, is not applied (said).
    pub(super) fn check_in_order(
        &mut self,
        g: &mut LiveState,
        o: &crate::uplink::message::OrderMessage,
    ) {
        g.orders_done.push(o.id.clone());
        let sent = crate::walk::time::parse_iso(&o.t_utc).unwrap_or(f64::NEG_INFINITY);
        let taken = if sent < self.started_epoch_s - STALE_ORDER_S {
            Err(format!("sent {} before this session began", o.t_utc))
        } else {
            match &self.points {
                Some(resolve) => resolve(&o.note),
                None => Err("this session has no known points".into()),
            }
        };
        match taken {
            Ok(a) => {
                tracing::info!("the post checks the walker in at {} ({})", a.name, o.id);
                g.check_ins.push(a);
                if let Some(u) = self.uplink.as_mut() {
                    u.composer.answer(&o.id);
                }
            }
            Err(m) => tracing::warn!(
                "the post's check-in at {} ({}) is not applied: {m}",
                crate::files::printable(&o.note),
                o.id
            ),
        }
    }

    /// A check-in now (a replay's recorded one, due).
    pub(crate) fn check_in(&mut self, a: CheckInAsk) {
        push_check_in(&self.shared, a);
    }

    /// The check-ins asked for, into the navigation (at the last sample's time), the
    /// events file and the state.
    pub(super) fn take_check_ins(&mut self, g: &mut LiveState) {
        for a in std::mem::take(&mut g.check_ins) {
            let t_s = self.alarm.state().t_s;
            let c = crate::nav::CheckIn {
                t_s,
                x_m: a.x_m,
                y_m: a.y_m,
                sigma_m: a.sigma_m,
                floor: a.floor,
            };
            let done = self.nav.as_mut().and_then(|n| n.check_in(&c));
            let Some(done) = done else {
                tracing::warn!("check-in at {}: navigation has not started", a.name);
                continue;
            };
            tracing::info!(
                "{t_s:.1} s: checked in at {} ({:.1}, {:.1}): moved {:.2} m",
                a.name,
                a.x_m,
                a.y_m,
                done.shift_m
            );
            if let Some(w) = self.events.as_mut() {
                w.write(&crate::imu::events_log::check_in_event(&a.name, &c));
            }
            g.checked_in.push(CheckedInAt {
                t_s,
                name: a.name,
                shift_m: done.shift_m,
                heading_deg: done.heading_rad.map(f64::to_degrees),
            });
        }
    }
}
