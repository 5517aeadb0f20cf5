//! The team as the messages say: one board per walker, de-duplicated by
//! `(session, seq)`, and the alarms and table the post shows. Pure: messages in (with
//! the post's clock), state out.

use std::collections::{BTreeMap, HashSet};

use super::TeamConfig;
use crate::uplink::{StateMessage, StatusMessage, TOPIC_ROOT};
use crate::walk::geo::Origin;

/// One walker as the command post sees it.
#[derive(Debug, Clone)]
pub struct WalkerBoard {
    pub name: String,
    /// The latest message (by arrival, duplicates left out).
    pub last: StateMessage,
    /// Positions (east/x, north/y in the shared frame, m), one per message.
    pub track: Vec<(f64, f64)>,
    /// When the last message came (seconds on the post's clock).
    pub last_rx_s: f64,
    /// The retained status: online (true), offline (false: the last will), signed
    /// off (None again, with `signed_off`).
    pub online: Option<bool>,
    pub signed_off: bool,
    pub origin: Option<String>,
    /// Unique messages.
    pub messages: u64,
    /// Messages of the current session skipped in `seq` (lost on the way, or still
    /// to come out of order).
    pub missing: u64,
    seen: HashSet<(String, u64)>,
    last_seq: std::collections::HashMap<String, u64>,
}

/// Why a walker needs attention.
#[derive(Debug, Clone, PartialEq)]
pub enum Alarm {
    Silent(f64),
    Offline,
    Unreliable(String),
}

impl std::fmt::Display for Alarm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Alarm::Silent(s) => write!(f, "SILENT {s:.0} s"),
            Alarm::Offline => f.write_str("OFFLINE"),
            Alarm::Unreliable(w) => f.write_str(w),
        }
    }
}

/// The team, as the messages say.
#[derive(Debug, Clone, Default)]
pub struct TeamBoard {
    pub team: String,
    pub walkers: BTreeMap<String, WalkerBoard>,
    /// Messages that repeated one already seen (a resend after a lost ack).
    pub duplicates: u64,
    pub received: u64,
    /// The geodetic reference of the shared frame: the first origin seen.
    pub reference: Option<Origin>,
}

/// What a message on the team's topics was.
#[derive(Debug, Clone, PartialEq)]
pub enum Received {
    /// A new state message.
    State(String),
    Duplicate,
    Status(String),
    /// Not ours or not readable.
    Ignored(String),
}

impl TeamBoard {
    pub fn new(team: &str) -> Self {
        Self {
            team: team.into(),
            ..Self::default()
        }
    }

    /// Where a message puts its walker in the shared frame: through the reference
    /// origin when the message is geodetic, else its own local x/y (walkers that start
    /// from the same marked point, facing the same way, share that frame).
    fn position(&mut self, m: &StateMessage) -> (f64, f64) {
        if let (Some(lat), Some(lon)) = (m.lat, m.lon) {
            let r = *self.reference.get_or_insert(Origin {
                lat_deg: lat,
                lon_deg: lon,
                alt_m: m.alt_m.unwrap_or(0.0),
                heading_deg: 90.0,
            });
            // East and north of the reference (flat earth: a building, a block).
            let k = std::f64::consts::PI / 180.0 * 6_371_000.0;
            let e = (lon - r.lon_deg) * k * r.lat_deg.to_radians().cos();
            let n = (lat - r.lat_deg) * k;
            return (e, n);
        }
        (m.x_m, m.y_m)
    }

    pub fn on_message(&mut self, topic: &str, payload: &[u8], now_s: f64) -> Received {
        self.received += 1;
        let parts: Vec<&str> = topic.split('/').collect();
        let [root1, root2, team, walker, kind] = parts[..] else {
            return Received::Ignored(format!("topic {topic}"));
        };
        if format!("{root1}/{root2}") != TOPIC_ROOT || team != self.team {
            return Received::Ignored(format!("topic {topic}"));
        }
        match kind {
            "state" => {
                let m: StateMessage = match serde_json::from_slice(payload) {
                    Ok(m) => m,
                    Err(e) => return Received::Ignored(format!("{topic}: {e}")),
                };
                if m.walker != walker {
                    return Received::Ignored(format!(
                        "{topic}: a message of walker {} under {walker}'s topic",
                        m.walker
                    ));
                }
                let key = (m.session.clone(), m.seq);
                if self
                    .walkers
                    .get(walker)
                    .is_some_and(|w| w.seen.contains(&key))
                {
                    self.duplicates += 1;
                    return Received::Duplicate;
                }
                let pos = self.position(&m);
                let w = self
                    .walkers
                    .entry(walker.to_string())
                    .or_insert_with(|| WalkerBoard {
                        name: walker.into(),
                        last: m.clone(),
                        track: Vec::new(),
                        last_rx_s: now_s,
                        online: None,
                        signed_off: false,
                        origin: None,
                        messages: 0,
                        missing: 0,
                        seen: HashSet::new(),
                        last_seq: std::collections::HashMap::new(),
                    });
                let last = w.last_seq.entry(m.session.clone()).or_insert(0);
                if m.seq > *last + 1 {
                    w.missing += m.seq - *last - 1;
                } else if m.seq < *last {
                    w.missing = w.missing.saturating_sub(1);
                }
                *last = (*last).max(m.seq);
                w.seen.insert(key);
                w.track.push(pos);
                w.last = m;
                w.last_rx_s = now_s;
                w.messages += 1;
                w.online = Some(true);
                w.signed_off = false;
                Received::State(walker.into())
            }
            "status" => {
                let Ok(s) = serde_json::from_slice::<StatusMessage>(payload) else {
                    return Received::Ignored(format!("{topic}: not a status"));
                };
                if let Some(o) = s.origin.as_deref().and_then(|o| Origin::parse(o).ok()) {
                    self.reference.get_or_insert(o);
                }
                if let Some(w) = self.walkers.get_mut(walker) {
                    w.signed_off = s.state == "signed-off";
                    w.online = match s.state.as_str() {
                        "online" => Some(true),
                        "offline" => Some(false),
                        _ => None,
                    };
                    w.origin = s.origin.clone();
                }
                Received::Status(walker.into())
            }
            _ => Received::Ignored(format!("topic {topic}")),
        }
    }

    /// A walker's alarm now, if any.
    pub fn alarm(&self, w: &WalkerBoard, now_s: f64, cfg: &TeamConfig) -> Option<Alarm> {
        let age = now_s - w.last_rx_s;
        if w.signed_off {
            None
        } else if w.online == Some(false) {
            Some(Alarm::Offline)
        } else if age > cfg.silent_after_s {
            Some(Alarm::Silent(age))
        } else if w.last.drift.contains("UNRELIABLE") {
            Some(Alarm::Unreliable(w.last.drift.clone()))
        } else {
            None
        }
    }

    /// The table: walker, steps, distance, drift word, motion, age, queued.
    pub fn table(&self, now_s: f64, cfg: &TeamConfig) -> Vec<[String; 8]> {
        self.walkers
            .values()
            .map(|w| {
                let m = &w.last;
                [
                    w.name.clone(),
                    m.steps.to_string(),
                    format!("{:.1}", m.distance_m),
                    if w.signed_off {
                        format!("signed off: {}", m.drift)
                    } else {
                        m.drift.clone()
                    },
                    m.motion.clone(),
                    format!("{:.1}", (now_s - w.last_rx_s).max(0.0)),
                    if w.missing > 0 {
                        format!("{} ({} missing)", m.queued, w.missing)
                    } else {
                        m.queued.to_string()
                    },
                    self.alarm(w, now_s, cfg)
                        .map_or(String::new(), |a| format!("ALARM {a}")),
                ]
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg(walker: &str, seq: u64, steps: u64) -> StateMessage {
        StateMessage {
            walker: walker.into(),
            team: "t".into(),
            session: "s1".into(),
            seq,
            kind: "footfall".into(),
            t_utc: "2026-12-16T12:00:00.000Z".into(),
            t_s: seq as f64,
            steps,
            distance_m: steps as f64 * 1.4,
            x_m: seq as f64,
            y_m: 0.0,
            z_m: 0.0,
            heading_deg: 0.0,
            pos_sigma_m: 0.1,
            drift: "DRIFT OK".into(),
            motion: "walk".into(),
            link: "ok".into(),
            queued: 0,
            lat: None,
            lon: None,
            alt_m: None,
        }
    }

    #[test]
    fn duplicates_and_foreign_messages_are_left_out() {
        let mut b = TeamBoard::new("t");
        let j = |m: &StateMessage| serde_json::to_vec(m).unwrap();
        let topic = "pdr/v1/t/w1/state";
        assert_eq!(
            b.on_message(topic, &j(&msg("w1", 1, 1)), 0.0),
            Received::State("w1".into())
        );
        assert_eq!(
            b.on_message(topic, &j(&msg("w1", 1, 1)), 0.1),
            Received::Duplicate
        );
        assert_eq!(
            b.on_message(topic, &j(&msg("w1", 2, 2)), 0.2),
            Received::State("w1".into())
        );
        // Another walker's message under w1's topic, another team, garbage.
        assert!(matches!(
            b.on_message(topic, &j(&msg("w2", 3, 3)), 0.3),
            Received::Ignored(_)
        ));
        assert!(matches!(
            b.on_message("pdr/v1/u/w1/state", &j(&msg("w1", 3, 3)), 0.3),
            Received::Ignored(_)
        ));
        assert!(matches!(
            b.on_message(topic, b"{", 0.3),
            Received::Ignored(_)
        ));
        let w = &b.walkers["w1"];
        assert_eq!((w.messages, w.last.steps, w.track.len()), (2, 2, 2));
        assert_eq!(w.missing, 0);
        // A gap is counted, and filled when the message comes late.
        b.on_message(topic, &j(&msg("w1", 5, 5)), 0.4);
        assert_eq!(b.walkers["w1"].missing, 2);
        b.on_message(topic, &j(&msg("w1", 4, 4)), 0.5);
        assert_eq!(b.walkers["w1"].missing, 1);
        let w = &b.walkers["w1"];
        assert_eq!(b.duplicates, 1);
        let cfg = TeamConfig::default();
        assert_eq!(b.alarm(w, 1.0, &cfg), None);
        assert_eq!(b.alarm(w, 10.0, &cfg), Some(Alarm::Silent(9.5)));
    }
}
