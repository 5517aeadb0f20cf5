//! What happened to the team, for a debrief: each walker's distress (its alerts) and
//! answers to the post's orders as points at their time and place, and the post's
//! orders at their time.

use crate::uplink::StateMessage;
use crate::uplink::message::OrderMessage;

/// A walker's message that is an event: its name in an export ("MAYDAY (no motion)",
/// "MAYDAY cleared", "answered roll-call p-3"), or None for an ordinary state.
pub fn event_name(m: &StateMessage, orders: &[OrderMessage]) -> Option<String> {
    match m.kind.as_str() {
        "alert" => Some(match m.alarm.as_deref() {
            Some("mayday") => "MAYDAY (called)".to_string(),
            Some("cleared") => "MAYDAY cleared by the walker".to_string(),
            _ => "MAYDAY (no motion)".to_string(),
        }),
        "answer" => {
            let id = m.answer.as_deref().unwrap_or_default();
            let kind = orders
                .iter()
                .find(|o| o.id == id)
                .map_or("the post's order", |o| o.order.as_str());
            Some(format!("answered {kind} {id}"))
        }
        _ => None,
    }
}

/// An order in words: "EVACUATE p-1 (all) at 2026-...Z".
pub fn order_words(o: &OrderMessage) -> String {
    format!(
        "{} {} ({}) at {}",
        o.order.to_uppercase(),
        o.id,
        if o.to.is_empty() {
            "all".to_string()
        } else {
            o.to.join(", ")
        },
        o.t_utc
    )
}
