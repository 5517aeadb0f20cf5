//! A walker's distress at the post: raised by its alert (or a state that says it, if
//! the alert was lost), shown at the top of the screen and the table, in red with the
//! bell, until the post has acknowledged it and the walker has cleared it.

use super::{TeamBoard, WalkerBoard};
use crate::uplink::StateMessage;
use crate::uplink::message::OrderMessage;

/// Orders the board keeps (the newest).
const ORDERS_KEPT: usize = 64;

/// A walker's distress as the post knows it.
#[derive(Debug, Clone, PartialEq)]
pub struct WalkerAlert {
    /// `alarm` (no motion) or `mayday` (called).
    pub kind: String,
    /// The message that raised it, or the latest that said it: position, floor,
    /// uncertainty, time.
    pub message: StateMessage,
    /// When the post first heard it, on the post's clock.
    pub raised_rx_s: f64,
    /// The post acknowledged it (on its screen).
    pub acknowledged: bool,
    /// The walker cleared it (cancelled on the boot), and when (UTC).
    pub cleared: Option<String>,
}

impl WalkerAlert {
    /// Still shown: not both acknowledged and cleared.
    pub fn shown(&self) -> bool {
        !(self.acknowledged && self.cleared.is_some())
    }

    /// "(no motion)", "(called)", with what is still to come.
    pub fn word(&self) -> String {
        let why = if self.kind == "mayday" {
            "called"
        } else {
            "no motion"
        };
        match (self.acknowledged, &self.cleared) {
            (false, None) => format!("({why})"),
            (true, None) => format!("({why}; acknowledged)"),
            (false, Some(_)) => format!("({why}; cleared by the walker, not acknowledged)"),
            (true, Some(_)) => format!("({why}; over)"),
        }
    }
}

impl TeamBoard {
    /// A believed message that says a distress (or its clearing): true when the
    /// walker's alert changed.
    pub(super) fn on_alert(&mut self, walker: &str, m: &StateMessage, now_s: f64) -> bool {
        let Some(w) = self.walkers.get_mut(walker) else {
            return false;
        };
        let Some(word) = m.alarm.as_deref() else {
            return false;
        };
        if word == "cleared" {
            return match w.alert.as_mut() {
                Some(a) if a.cleared.is_none() && a.message.session == m.session => {
                    a.cleared = Some(m.t_utc.clone());
                    true
                }
                _ => false,
            };
        }
        match w.alert.as_mut() {
            // The same distress said again: its latest position.
            Some(a) if a.cleared.is_none() && a.kind == word && a.message.session == m.session => {
                if m.seq > a.message.seq {
                    a.message = m.clone();
                }
                false
            }
            _ => {
                w.alert = Some(WalkerAlert {
                    kind: word.to_string(),
                    message: m.clone(),
                    raised_rx_s: now_s,
                    acknowledged: false,
                    cleared: None,
                });
                true
            }
        }
    }

    /// The post acknowledges a walker's distress: false if it has none shown.
    pub fn acknowledge(&mut self, walker: &str) -> bool {
        match self
            .walkers
            .get_mut(walker)
            .and_then(|w| w.alert.as_mut())
            .filter(|a| !a.acknowledged)
        {
            Some(a) => {
                a.acknowledged = true;
                true
            }
            None => false,
        }
    }

    /// The walkers whose distress is shown, the oldest first.
    pub fn alerts(&self) -> Vec<&WalkerBoard> {
        let mut v: Vec<&WalkerBoard> = self
            .walkers
            .values()
            .filter(|w| w.alert.as_ref().is_some_and(WalkerAlert::shown))
            .collect();
        v.sort_by(|a, b| {
            let t = |w: &WalkerBoard| w.alert.as_ref().map_or(0.0, |a| a.raised_rx_s);
            t(a).total_cmp(&t(b))
        });
        v
    }

    /// One line for a walker's distress: "MAYDAY w1 (no motion) at (12.3, -4.0) m
    /// +-1.2 m, floor 2, since 2026-12-16T12:00:00.000Z".
    pub fn alert_line(w: &WalkerBoard) -> Option<String> {
        let a = w.alert.as_ref().filter(|a| a.shown())?;
        let m = &a.message;
        Some(format!(
            "MAYDAY {} {} at ({:.1}, {:.1}) m +-{:.1} m{}{}, since {}",
            w.name,
            a.word(),
            m.x_m,
            m.y_m,
            m.pos_sigma_m,
            m.floor.map_or(String::new(), |f| format!(", floor {f}")),
            match (m.lat, m.lon) {
                (Some(la), Some(lo)) => format!(" ({la:.6}, {lo:.6})"),
                _ => String::new(),
            },
            m.t_utc
        ))
    }
}

impl TeamBoard {
    /// An order this post gave (kept with the answers that come to it).
    pub fn order_given(&mut self, o: &OrderMessage, now_s: f64) {
        self.orders.push((o.clone(), now_s));
        if self.orders.len() > ORDERS_KEPT {
            let gone = self.orders.remove(0);
            self.answers.remove(&gone.0.id);
        }
    }

    /// A believed answer (or acknowledgement) of a walker to one of this post's orders.
    pub(super) fn on_answer(&mut self, walker: &str, m: &StateMessage) {
        let Some(id) = m.answer.as_deref() else {
            return;
        };
        if self.orders.iter().any(|(o, _)| o.id == id) {
            self.answers
                .entry(id.to_string())
                .or_default()
                .entry(walker.to_string())
                .or_insert_with(|| m.t_utc.clone());
        }
    }

    /// The latest order of each kind, with who answered (and when) and who has not: "ROLL
    /// CALL at 12:00:00.000Z: answered w1 12:00:03.120Z, w2 12:00:04.002Z; not yet w3".
    pub fn order_lines(&self) -> Vec<String> {
        let mut out = Vec::new();
        for kind in ["evacuate", "roll-call"] {
            let Some((o, _)) = self.orders.iter().rev().find(|(o, _)| o.order == kind) else {
                continue;
            };
            let answered = self.answers.get(&o.id);
            let expected: Vec<&str> = self
                .walkers
                .values()
                .filter(|w| !w.signed_off && o.is_for(&w.name))
                .map(|w| w.name.as_str())
                .collect();
            let yes: Vec<String> = answered
                .map(|a| a.iter().map(|(w, t)| format!("{w} {t}")).collect())
                .unwrap_or_default();
            let not: Vec<&str> = expected
                .into_iter()
                .filter(|w| !answered.is_some_and(|a| a.contains_key(*w)))
                .collect();
            out.push(format!(
                "{} {} at {}: answered {}; not yet {}",
                if kind == "roll-call" {
                    "ROLL CALL"
                } else {
                    "EVACUATE"
                },
                o.id,
                o.t_utc,
                if yes.is_empty() {
                    "none".into()
                } else {
                    yes.join(", ")
                },
                if not.is_empty() {
                    "none".into()
                } else {
                    not.join(", ")
                }
            ));
        }
        out
    }
}
