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

/// Sessions a walker's board remembers (a restarted pdr is a new session).
const SESSIONS_KEPT: usize = 8;
/// Seqs remembered per session for de-duplication above its low-water mark.
const SEQ_WINDOW: usize = 4096;
/// A seq further than this past the session's highest is not believed.
const MAX_SEQ_JUMP: u64 = 1_000_000;
/// Track points kept per walker on the post's map (thinned by half beyond it).
const TRACK_KEPT: usize = 20_000;
/// Walkers a board takes (past it, the stalest walker makes room for a fresh one).
pub const MAX_WALKERS: usize = 1000;
/// A seq further than this past the walker's newest (or another session) is a jump:
/// shown only once a second message goes on from it.
const SEQ_JUMP: u64 = 1000;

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
    /// Positions in the order sent, m: east/north of the walker's own `anchor` for
    /// geodetic messages (so no other walker's latitude bends this one's shape), else
    /// the message's local x/y. [`TeamBoard::shared_track`] puts them on the map.
    pub track: Vec<(f64, f64)>,
    /// Its footfalls in its own frame with floors, for the way to it.
    pub trail: super::way::WalkerTrail,
    /// The walker's first geodetic position (lat, lon), when its messages have one.
    pub anchor: Option<(f64, f64)>,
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
    /// The session a final status (signed off, offline) ended: its retained states
    /// arriving after it do not make the walker online again (live ones do, flagged).
    ended_session: Option<String>,
    /// A message that jumped (another session, or a seq far past the newest), waiting
    /// for a second one to go on from it; with the post's time it came.
    pending: Option<(StateMessage, f64)>,
    /// Jumps seen: taken once confirmed, or left out when the walker's messages went
    /// on where they were.
    pub jumps: u64,
    /// What the post must be told about this walker's messages (a jump, taken or left
    /// out; states after a sign-off): the latest, flagged on its row of the table.
    pub flag: Option<String>,
    /// The walker's distress, shown until the post acknowledged it and the walker
    /// cleared it.
    pub alert: Option<alerts::WalkerAlert>,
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
    /// The walker's distress (`MAYDAY (no motion)`, `MAYDAY (called)`, ...).
    Mayday(String),
    Silent(f64),
    Offline,
    Unreliable(String),
}

impl std::fmt::Display for Alarm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Alarm::Mayday(w) => write!(f, "MAYDAY {w}"),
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
    /// Walkers taken off the board to make room for fresher ones.
    pub evicted: u64,
    /// The orders this post gave (the newest), with when, on the post's clock.
    pub orders: Vec<(crate::uplink::message::OrderMessage, f64)>,
    /// The walkers' answers to them: order id, walker, the answer's UTC time.
    pub answers: BTreeMap<String, BTreeMap<String, String>>,
    /// Statuses of walkers not on the board yet (a retained status may come before
    /// the retained state), applied when their first state comes; with the order they
    /// came in (the oldest goes first when it is full).
    unseen_status: BTreeMap<String, (u64, StatusMessage)>,
    status_order: u64,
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
    /// A walker's distress rose, changed or was cleared (see [`WalkerBoard::alert`]).
    Alert(String),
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
            TopicKind::State | TopicKind::Alert => {
                match StateMessage::receive_on(kind, team, walker, payload) {
                    Ok(m) => {
                        let rx = match retained_now_epoch_s {
                            Some(now_epoch) => now_s - (now_epoch - m.epoch_s()).max(0.0),
                            None => now_s,
                        };
                        // The distress a message says (an alert, or a state while it
                        // lasts), once the message is believed.
                        let distress = m.alarm.is_some().then(|| m.clone());
                        let answer = m.answer.is_some().then(|| m.clone());
                        let got = self.on_state(walker, m, rx, retained_now_epoch_s.is_some());
                        if let (Some(m), Received::State(_) | Received::Late(_)) = (answer, &got) {
                            self.on_answer(walker, &m);
                        }
                        if let (Some(m), Received::State(_) | Received::Late(_)) = (distress, &got)
                            && self.on_alert(walker, &m, rx)
                        {
                            return Received::Alert(walker.into());
                        }
                        got
                    }
                    Err(r) => self.refuse(r),
                }
            }
            TopicKind::Status => match StatusMessage::receive(team, walker, payload) {
                Ok(s) => self.on_status(walker, s),
                Err(r) => self.refuse(r),
            },
        }
    }

    /// Room for a walker not on the board: when it is full, the walker heard from
    /// longest ago goes, if it is staler than this message (ghosts never crowd out a
    /// walker whose messages are fresh).
    fn make_room(&mut self, now_s: f64) -> Result<(), Refusal> {
        if self.walkers.len() < MAX_WALKERS {
            return Ok(());
        }
        let stalest = self
            .walkers
            .values()
            .min_by(|a, b| a.last_rx_s.total_cmp(&b.last_rx_s))
            .filter(|w| w.last_rx_s < now_s)
            .map(|w| w.name.clone());
        match stalest {
            Some(k) => {
                self.walkers.remove(&k);
                self.evicted += 1;
                Ok(())
            }
            None => Err(Refusal::Invalid(format!(
                "the board holds {MAX_WALKERS} walkers, all heard more recently"
            ))),
        }
    }

    fn on_state(&mut self, walker: &str, m: StateMessage, now_s: f64, retained: bool) -> Received {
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
        } else if let Err(r) = self.make_room(now_s) {
            return self.refuse(r);
        }
        let Some(w) = self.walkers.get_mut(walker) else {
            // The first message of a walker: its state.
            let mut w = WalkerBoard {
                name: walker.into(),
                last: m.clone(),
                track: Vec::new(),
                trail: Default::default(),
                anchor: None,
                last_rx_s: now_s,
                online: Some(true),
                signed_off: false,
                origin: None,
                messages: 0,
                late: 0,
                sessions: BTreeMap::new(),
                ended_session: None,
                pending: None,
                jumps: 0,
                flag: None,
                alert: None,
            };
            Self::take(&mut w, m, now_s, false);
            // A status that came before the walker's first state (only a walker not on
            // the board has one waiting).
            if let Some((_, st)) = self.unseen_status.remove(walker) {
                Self::apply_status(&mut w, &st);
            }
            self.walkers.insert(walker.into(), w);
            return Received::State(walker.into());
        };
        w.last_rx_s = w.last_rx_s.max(now_s);
        let continues = |a: &StateMessage, b: &StateMessage| {
            a.session == b.session && b.seq <= a.seq.saturating_add(SEQ_JUMP)
        };
        if !continues(&w.last, &m) {
            // A jump: believed once a second message goes on from it.
            match w.pending.take() {
                Some((p, p_rx)) if continues(&p, &m) && m.seq > p.seq => {
                    w.jumps += 1;
                    w.flag = Some(format!(
                        "jumped to session {} seq {} (from {} seq {})",
                        crate::files::printable(&p.session),
                        p.seq,
                        crate::files::printable(&w.last.session),
                        w.last.seq
                    ));
                    if p.session == w.last.session {
                        // The same session, far on: its seqs count from the jump.
                        w.sessions.remove(&p.session);
                    }
                    Self::status_after(w, &p, retained);
                    Self::take(w, p, p_rx, false);
                    Self::take(w, m, now_s, false);
                    return Received::State(walker.into());
                }
                _ => {
                    w.pending = Some((m, now_s));
                    return Received::Late(walker.into());
                }
            }
        }
        if let Some((p, _)) = w.pending.as_ref()
            && m.seq > w.last.seq
        {
            // The walker's messages went on where they were: the jump is left out.
            w.jumps += 1;
            w.flag = Some(format!(
                "left out a jump to session {} seq {}",
                crate::files::printable(&p.session),
                p.seq
            ));
            w.pending = None;
        }
        let newer = m.seq > w.last.seq;
        if newer {
            Self::status_after(w, &m, retained);
        }
        Self::take(w, m, now_s, !newer);
        if newer {
            Received::State(walker.into())
        } else {
            w.late += 1;
            Received::Late(walker.into())
        }
    }

    /// A message the walker's board takes: its seq counted in its session, and, unless
    /// it came `late` (after a newer one), its state shown and its position on the
    /// track.
    fn take(w: &mut WalkerBoard, m: StateMessage, now_s: f64, late: bool) {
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
        if late {
            return;
        }
        let pos = Self::position(&mut w.anchor, &m);
        w.track.push(pos);
        w.trail.take(&m);
        if w.track.len() > TRACK_KEPT {
            let mut k = 0;
            w.track.retain(|_| {
                k += 1;
                k % 2 == 1
            });
        }
        w.last = m;
    }

    /// A state newer than the walker's last, against the status that ended a session:
    /// a state of another session (a new one) makes the walker online; a live state of
    /// the ended session does too, flagged (a retained one, older than the status, does
    /// not).
    fn status_after(w: &mut WalkerBoard, m: &StateMessage, retained: bool) {
        let Some(ended) = w.ended_session.as_deref() else {
            return;
        };
        if ended == m.session {
            if retained {
                return;
            }
            let was = if w.signed_off {
                "signed-off"
            } else {
                "offline"
            };
            w.flag = Some(format!("states after its {was}: shown live"));
        }
        w.ended_session = None;
        w.signed_off = false;
        w.online = Some(true);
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
        match self.walkers.get_mut(walker) {
            Some(w) => Self::apply_status(w, &s),
            None => {
                if self.unseen_status.len() >= MAX_WALKERS
                    && !self.unseen_status.contains_key(walker)
                {
                    // The status waiting longest goes.
                    let oldest = self
                        .unseen_status
                        .iter()
                        .min_by_key(|(_, (k, _))| *k)
                        .map(|(n, _)| n.clone());
                    if let Some(n) = oldest {
                        self.unseen_status.remove(&n);
                    }
                }
                self.status_order += 1;
                self.unseen_status
                    .insert(walker.to_string(), (self.status_order, s));
            }
        }
        Received::Status(walker.into())
    }

    /// A walker's alarm now, if any.
    pub fn alarm(&self, w: &WalkerBoard, now_s: f64, cfg: &TeamConfig) -> Option<Alarm> {
        let age = now_s - w.last_rx_s;
        if let Some(a) = w.alert.as_ref().filter(|a| a.shown()) {
            Some(Alarm::Mayday(a.word()))
        } else if w.signed_off {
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
                    match (self.alarm(w, now_s, cfg), &w.flag) {
                        (Some(a), Some(f)) => format!("ALARM {a}; FLAG {f}"),
                        (Some(a), None) => format!("ALARM {a}"),
                        (None, Some(f)) => format!("FLAG {f}"),
                        (None, None) => String::new(),
                    },
                ]
            })
            .collect()
    }
}

mod alerts;
mod map;
pub use alerts::WalkerAlert;
#[cfg(test)]
mod tests;
