//! The team as the messages say: one board per walker, de-duplicated by
//! `(session, seq)`, and the alarms and table the post shows. Pure: messages in (with
//! the post's clock), state out. What a message says is believed only after
//! [`StateMessage::receive`] has checked it against its topic; every refusal is
//! counted by reason. Memory is bounded whatever is sent: a walker keeps a few
//! sessions, each a bounded window of seqs, and a thinned track.

use std::collections::{BTreeMap, BTreeSet};

use super::TeamConfig;
use crate::uplink::message::{Refusal, TopicKind, parse_topic};
use crate::uplink::{StateMessage, StatusMessage};
use crate::walk::geo::Origin;

/// Sessions a walker's board remembers (a restarted pdr is a new session).
const SESSIONS_KEPT: usize = 8;
/// Seqs remembered per session for de-duplication above its low-water mark.
const SEQ_WINDOW: usize = 4096;
/// A seq further than this past the session's highest is not believed.
const MAX_SEQ_JUMP: u64 = 1_000_000;
/// Track points kept per walker on the post's map (thinned by half beyond it).
const TRACK_KEPT: usize = 20_000;
/// Walkers a board takes.
pub const MAX_WALKERS: usize = 1000;

/// The seqs of one session a post has seen.
#[derive(Debug, Clone, Default)]
struct SessionSeqs {
    /// The first seq the post received: what came before it is not missing.
    base: u64,
    high: u64,
    /// Unique seqs received within `base..=high`.
    in_range: u64,
    /// Seqs received above `low_water` (at most [`SEQ_WINDOW`]); at or below it,
    /// everything counts as seen.
    seen: BTreeSet<u64>,
    low_water: u64,
    /// When the session was first heard (for eviction), on the post's clock.
    first_rx_s: f64,
}

impl SessionSeqs {
    fn new(seq: u64, now_s: f64) -> Self {
        Self {
            base: seq,
            high: seq,
            first_rx_s: now_s,
            ..Self::default()
        }
    }

    fn is_seen(&self, seq: u64) -> bool {
        seq <= self.low_water || self.seen.contains(&seq)
    }

    fn insert(&mut self, seq: u64) {
        self.seen.insert(seq);
        if seq >= self.base {
            self.in_range += 1;
        }
        self.high = self.high.max(seq);
        while self.seen.len() > SEQ_WINDOW {
            if let Some(lo) = self.seen.pop_first() {
                self.low_water = lo;
            }
        }
    }

    /// Seqs after the first one received that have not come.
    fn missing(&self) -> u64 {
        (self.high - self.base + 1).saturating_sub(self.in_range)
    }
}

/// One walker as the command post sees it.
#[derive(Debug, Clone)]
pub struct WalkerBoard {
    pub name: String,
    /// The newest message (by its session and seq, not by arrival).
    pub last: StateMessage,
    /// Positions (east/x, north/y in the shared frame, m), in the order sent.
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
    /// Messages that came after a newer one (kept out of the state and the map).
    pub late: u64,
    sessions: BTreeMap<String, SessionSeqs>,
    /// The session a final status (signed off, offline) ended: its states, even
    /// retained ones arriving after it, do not make the walker online again.
    ended_session: Option<String>,
}

impl WalkerBoard {
    /// Messages of the newest session skipped in `seq` since the post first heard it
    /// (lost on the way, or still to come out of order).
    pub fn missing(&self) -> u64 {
        self.sessions
            .get(&self.last.session)
            .map_or(0, SessionSeqs::missing)
    }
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
    /// Messages not believed, by [`Refusal::reason`].
    pub refused: BTreeMap<&'static str, u64>,
    /// The last refusal, for the screen and the log.
    pub last_refusal: Option<String>,
    /// The geodetic reference of the shared frame: the first origin seen.
    pub reference: Option<Origin>,
    /// Statuses of walkers not on the board yet (a retained status may come before
    /// the retained state), applied when their first state comes.
    unseen_status: BTreeMap<String, StatusMessage>,
}

/// What a message on the team's topics was.
#[derive(Debug, Clone, PartialEq)]
pub enum Received {
    /// A new state message, now the walker's newest.
    State(String),
    /// A new state message older than the walker's newest (kept out of the state).
    Late(String),
    Duplicate,
    Status(String),
    /// Not believed (counted in [`TeamBoard::refused`]).
    Refused(Refusal),
}

impl TeamBoard {
    pub fn new(team: &str) -> Self {
        Self {
            team: team.into(),
            ..Self::default()
        }
    }

    /// Messages refused, all reasons.
    pub fn refused_total(&self) -> u64 {
        self.refused.values().sum()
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
            return crate::walk::geo::east_north_m((r.lat_deg, r.lon_deg), (lat, lon));
        }
        (m.x_m, m.y_m)
    }

    fn refuse(&mut self, r: Refusal) -> Received {
        *self.refused.entry(r.reason()).or_insert(0) += 1;
        self.last_refusal = Some(r.to_string());
        Received::Refused(r)
    }

    pub fn on_message(&mut self, topic: &str, payload: &[u8], now_s: f64) -> Received {
        self.on_message_at(topic, payload, now_s, None)
    }

    /// [`TeamBoard::on_message`] for a message the broker kept (retained) and handed
    /// over on subscribing: it was sent at its own time, not now (`now_epoch_s`), so a
    /// walker gone quiet before the post started shows its real age.
    pub fn on_message_at(
        &mut self,
        topic: &str,
        payload: &[u8],
        now_s: f64,
        retained_now_epoch_s: Option<f64>,
    ) -> Received {
        self.received += 1;
        let (team, walker, kind) = match parse_topic(topic) {
            Ok(t) => t,
            Err(r) => return self.refuse(r),
        };
        if team != self.team {
            return self.refuse(Refusal::Topic(format!("topic of team {team}")));
        }
        match kind {
            TopicKind::State => match StateMessage::receive(team, walker, payload) {
                Ok(m) => {
                    let rx = match retained_now_epoch_s {
                        Some(now_epoch) => now_s - (now_epoch - m.epoch_s()).max(0.0),
                        None => now_s,
                    };
                    self.on_state(walker, m, rx)
                }
                Err(r) => self.refuse(r),
            },
            TopicKind::Status => match StatusMessage::receive(team, walker, payload) {
                Ok(s) => self.on_status(walker, s),
                Err(r) => self.refuse(r),
            },
        }
    }

    fn on_state(&mut self, walker: &str, m: StateMessage, now_s: f64) -> Received {
        if let Some(w) = self.walkers.get(walker) {
            if let Some(s) = w.sessions.get(&m.session) {
                if s.is_seen(m.seq) {
                    self.duplicates += 1;
                    return Received::Duplicate;
                }
                if m.seq > s.high.saturating_add(MAX_SEQ_JUMP) {
                    return self.refuse(Refusal::Invalid(format!(
                        "seq {} jumps more than {MAX_SEQ_JUMP} past {}",
                        m.seq, s.high
                    )));
                }
            }
        } else if self.walkers.len() >= MAX_WALKERS {
            return self.refuse(Refusal::Invalid(format!(
                "walker {walker}: the board holds {MAX_WALKERS} walkers already"
            )));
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
                late: 0,
                sessions: BTreeMap::new(),
                ended_session: None,
            });
        let early_status = self.unseen_status.remove(walker);
        if !w.sessions.contains_key(&m.session) && w.sessions.len() >= SESSIONS_KEPT {
            // The session heard of longest ago goes (its late resends would count again).
            let oldest = w
                .sessions
                .iter()
                .filter(|(k, _)| **k != w.last.session)
                .min_by(|a, b| a.1.first_rx_s.total_cmp(&b.1.first_rx_s))
                .map(|(k, _)| k.clone());
            if let Some(k) = oldest {
                w.sessions.remove(&k);
            }
        }
        w.sessions
            .entry(m.session.clone())
            .or_insert_with(|| SessionSeqs::new(m.seq, now_s))
            .insert(m.seq);
        w.messages += 1;
        w.last_rx_s = w.last_rx_s.max(now_s);
        // The newest wins: a later seq of the session, or a session that began later.
        let newer = w.messages == 1
            || if m.session == w.last.session {
                m.seq > w.last.seq
            } else {
                m.epoch_s() >= w.last.epoch_s()
            };
        if newer {
            w.track.push(pos);
            if w.track.len() > TRACK_KEPT {
                let mut k = 0;
                w.track.retain(|_| {
                    k += 1;
                    k % 2 == 1
                });
            }
            if w.ended_session.as_deref() != Some(m.session.as_str()) {
                w.online = Some(true);
                w.signed_off = false;
                w.ended_session = None;
            }
            w.last = m;
            if let Some(st) = early_status {
                Self::apply_status(w, &st);
            }
            Received::State(walker.into())
        } else {
            w.late += 1;
            Received::Late(walker.into())
        }
    }

    fn apply_status(w: &mut WalkerBoard, s: &StatusMessage) {
        w.signed_off = s.state == "signed-off";
        w.online = match s.state.as_str() {
            "online" => Some(true),
            "offline" => Some(false),
            _ => None,
        };
        w.ended_session = (s.state != "online").then(|| s.session.clone());
        w.origin = s.origin.clone();
    }

    fn on_status(&mut self, walker: &str, s: StatusMessage) -> Received {
        if let Some(o) = s.origin() {
            self.reference.get_or_insert(o);
        }
        match self.walkers.get_mut(walker) {
            Some(w) => Self::apply_status(w, &s),
            None if self.unseen_status.len() < MAX_WALKERS => {
                self.unseen_status.insert(walker.to_string(), s);
            }
            None => {}
        }
        Received::Status(walker.into())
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

    /// The table: walker, steps, distance, drift word, motion, age, queued, alarm.
    pub fn table(&self, now_s: f64, cfg: &TeamConfig) -> Vec<[String; 9]> {
        self.walkers
            .values()
            .map(|w| {
                let m = &w.last;
                let missing = w.missing();
                [
                    w.name.clone(),
                    m.steps.to_string(),
                    format!("{:.1}", m.distance_m),
                    m.floor.map_or("-".into(), |f| f.to_string()),
                    if w.signed_off {
                        format!("signed off: {}", m.drift)
                    } else {
                        m.drift.clone()
                    },
                    m.motion.clone(),
                    format!("{:.1}", (now_s - w.last_rx_s).max(0.0)),
                    if missing > 0 {
                        format!("{} ({missing} missing)", m.queued)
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
            z_sigma_m: None,
            drift: "DRIFT OK".into(),
            motion: "walk".into(),
            link: "ok".into(),
            queued: 0,
            lat: None,
            lon: None,
            alt_m: None,
            how: None,
            floor: None,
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
            Received::Refused(_)
        ));
        assert!(matches!(
            b.on_message("pdr/v1/u/w1/state", &j(&msg("w1", 3, 3)), 0.3),
            Received::Refused(_)
        ));
        assert!(matches!(
            b.on_message(topic, b"{", 0.3),
            Received::Refused(_)
        ));
        let w = &b.walkers["w1"];
        assert_eq!((w.messages, w.last.steps, w.track.len()), (2, 2, 2));
        assert_eq!(w.missing(), 0);
        // A gap is counted, and filled when the message comes late.
        b.on_message(topic, &j(&msg("w1", 5, 5)), 0.4);
        assert_eq!(b.walkers["w1"].missing(), 2);
        b.on_message(topic, &j(&msg("w1", 4, 4)), 0.5);
        assert_eq!(b.walkers["w1"].missing(), 1);
        let w = &b.walkers["w1"];
        assert_eq!(b.duplicates, 1);
        let cfg = TeamConfig::default();
        assert_eq!(b.alarm(w, 1.0, &cfg), None);
        assert_eq!(b.alarm(w, 10.0, &cfg), Some(Alarm::Silent(9.5)));
    }

    fn j(m: &StateMessage) -> Vec<u8> {
        serde_json::to_vec(m).unwrap()
    }

    #[test]
    fn the_newest_state_wins_and_late_ones_stay_off_the_map() {
        let mut b = TeamBoard::new("t");
        let topic = "pdr/v1/t/w1/state";
        b.on_message(topic, &j(&msg("w1", 10, 10)), 0.0);
        b.on_message(topic, &j(&msg("w1", 5, 5)), 0.1);
        let w = &b.walkers["w1"];
        assert_eq!(
            (w.last.seq, w.last.steps, w.late, w.track.len()),
            (10, 10, 1, 1)
        );
        // Joined at seq 10: 1-9 were before the post, 5 came late; 6-9 are not missing.
        assert_eq!(w.missing(), 0);
        b.on_message(topic, &j(&msg("w1", 13, 13)), 0.2);
        assert_eq!(b.walkers["w1"].missing(), 2);
    }

    #[test]
    fn seqs_at_the_end_of_the_range_and_beyond_belief_are_refused() {
        let mut b = TeamBoard::new("t");
        let topic = "pdr/v1/t/w1/state";
        for seq in [u64::MAX, u64::MAX - 1, 0] {
            assert!(matches!(
                b.on_message(topic, &j(&msg("w1", seq, 1)), 0.0),
                Received::Refused(Refusal::Invalid(_))
            ));
        }
        b.on_message(topic, &j(&msg("w1", 1, 1)), 0.0);
        assert!(matches!(
            b.on_message(topic, &j(&msg("w1", 1 << 40, 1)), 0.0),
            Received::Refused(_)
        ));
        assert_eq!(b.walkers["w1"].missing(), 0);
        assert_eq!(b.refused["invalid"], 4);
    }

    #[test]
    fn what_a_message_says_is_checked_before_it_is_stored() {
        let mut b = TeamBoard::new("t");
        let topic = "pdr/v1/t/w1/state";
        let mut bad = Vec::new();
        let mut m = msg("w1", 1, 1);
        m.drift = "\u{1b}[2J\u{7}".into();
        bad.push(m);
        let mut m = msg("w1", 1, 1);
        m.x_m = 1e308;
        bad.push(m);
        let mut m = msg("w1", 1, 1);
        m.lat = Some(1000.0);
        m.lon = Some(0.0);
        bad.push(m);
        let mut m = msg("w1", 1, 1);
        m.t_utc = "yesterday <b>".into();
        bad.push(m);
        let mut m = msg("w1", 1, 1);
        m.session = "s".repeat(500_000);
        bad.push(m);
        for m in &bad {
            assert!(
                matches!(b.on_message(topic, &j(m), 0.0), Received::Refused(_)),
                "{m:?}"
            );
        }
        // Claims to be w1 on evil's topic; w1 on another team's.
        let r = b.on_message("pdr/v1/t/evil/state", &j(&msg("w1", 1, 1)), 0.0);
        assert!(matches!(r, Received::Refused(Refusal::Forged(_))), "{r:?}");
        let mut m = msg("w1", 1, 1);
        m.team = "u".into();
        assert!(matches!(
            b.on_message(topic, &j(&m), 0.0),
            Received::Refused(Refusal::Forged(_))
        ));
        // A control character in the topic's walker name.
        assert!(matches!(
            b.on_message("pdr/v1/t/w\u{1b}1/state", &j(&msg("w\u{1b}1", 1, 1)), 0.0),
            Received::Refused(Refusal::Topic(_))
        ));
        assert!(matches!(
            b.on_message(topic, &vec![b' '; 2 << 20], 0.0),
            Received::Refused(Refusal::Oversized(_))
        ));
        assert!(b.walkers.is_empty());
        assert_eq!(b.refused_total(), 9);
    }

    #[test]
    fn memory_stays_bounded_whatever_is_sent() {
        let mut b = TeamBoard::new("t");
        let topic = "pdr/v1/t/w1/state";
        // Many sessions: only the last few are kept.
        for k in 0..200 {
            let mut m = msg("w1", 1, 1);
            m.session = format!("s{k:062}");
            b.on_message(topic, &j(&m), k as f64);
        }
        assert!(b.walkers["w1"].sessions.len() <= SESSIONS_KEPT);
        // A long session: the seq window and the track stay bounded, duplicates still
        // caught within the window.
        let mut b = TeamBoard::new("t");
        for seq in 1..=50_000 {
            b.on_message(topic, &j(&msg("w1", seq, seq)), 0.0);
        }
        b.on_message(topic, &j(&msg("w1", 49_000, 1)), 0.0);
        let w = &b.walkers["w1"];
        assert_eq!(b.duplicates, 1);
        assert!(w.sessions["s1"].seen.len() <= SEQ_WINDOW);
        assert!(w.track.len() <= TRACK_KEPT);
        assert_eq!((w.missing(), w.last.seq), (0, 50_000));
    }
}
