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
/// Walkers a board takes (past it, the stalest walker makes room for a fresh one).
pub const MAX_WALKERS: usize = 1000;
/// The least radius around the team a fitted map shows whole, m.
const FIT_MIN_RADIUS_M: f64 = 100.0;
/// Walkers heard within this of the latest set the fitted map's centre, s.
const FIT_FRESH_S: f64 = 30.0;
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
    /// Walkers taken off the board to make room for fresher ones.
    pub evicted: u64,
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

    /// The geodetic reference of the shared map: the median of the walkers' anchors,
    /// latitude and longitude apart, so no single walker (a ghost at the pole) sets it.
    pub fn reference(&self) -> Option<Origin> {
        let mut lats: Vec<f64> = Vec::new();
        let mut lons: Vec<f64> = Vec::new();
        for (la, lo) in self.walkers.values().filter_map(|w| w.anchor) {
            lats.push(la);
            lons.push(lo);
        }
        let median = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v.get((v.len().max(1) - 1) / 2).copied()
        };
        Some(Origin {
            lat_deg: median(&mut lats)?,
            lon_deg: median(&mut lons)?,
            alt_m: 0.0,
            heading_deg: 90.0,
        })
    }

    /// Where a walker's track point lies on the shared map (m east/north of
    /// [`TeamBoard::reference`]; local tracks as they are: walkers that start from the
    /// same marked point, facing the same way, share that frame).
    fn shared_offset(w: &WalkerBoard, reference: Option<&Origin>) -> (f64, f64) {
        match (w.anchor, reference) {
            (Some(a), Some(r)) => crate::walk::geo::east_north_m((r.lat_deg, r.lon_deg), a),
            _ => (0.0, 0.0),
        }
    }

    /// A walker's track on the shared map.
    pub fn shared_track(&self, w: &WalkerBoard) -> Vec<(f64, f64)> {
        let r = self.reference();
        let (dx, dy) = Self::shared_offset(w, r.as_ref());
        w.track.iter().map(|(x, y)| (x + dx, y + dy)).collect()
    }

    /// A walker's last position on the shared map.
    pub fn shared_position(
        &self,
        w: &WalkerBoard,
        reference: Option<&Origin>,
    ) -> Option<(f64, f64)> {
        let (dx, dy) = Self::shared_offset(w, reference);
        w.track.last().map(|(x, y)| (x + dx, y + dy))
    }

    /// The walkers a fitted map shows whole: those near the team, within ten times the
    /// median distance of the walkers from their median position (and at least
    /// [`FIT_MIN_RADIUS_M`]). One far outlier (a ghost at the pole, an origin typed
    /// wrong) does not shrink everyone else to a dot; it is drawn at the map's edge.
    /// The centre is set by the walkers heard from lately (within
    /// [`FIT_FRESH_S`] of the latest), when there are any.
    pub fn fit_walkers(&self) -> BTreeSet<String> {
        let r = self.reference();
        let at: Vec<(&str, f64, (f64, f64))> = self
            .walkers
            .values()
            .filter_map(|w| {
                Some((
                    w.name.as_str(),
                    w.last_rx_s,
                    self.shared_position(w, r.as_ref())?,
                ))
            })
            .collect();
        let latest = at.iter().map(|a| a.1).fold(f64::NEG_INFINITY, f64::max);
        let fresh: Vec<(f64, f64)> = at
            .iter()
            .filter(|a| a.1 >= latest - FIT_FRESH_S)
            .map(|a| a.2)
            .collect();
        let median = |mut v: Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v.get((v.len().max(1) - 1) / 2).copied().unwrap_or(0.0)
        };
        let c = (
            median(fresh.iter().map(|p| p.0).collect()),
            median(fresh.iter().map(|p| p.1).collect()),
        );
        let d = |p: (f64, f64)| (p.0 - c.0).hypot(p.1 - c.1);
        let scale = median(fresh.iter().map(|p| d(*p)).collect());
        let radius = (10.0 * scale).max(FIT_MIN_RADIUS_M);
        at.iter()
            .filter(|a| d(a.2) <= radius)
            .map(|a| a.0.to_string())
            .collect()
    }

    /// Where a message puts its walker in its own track's frame (see
    /// [`WalkerBoard::track`]).
    fn position(anchor: &mut Option<(f64, f64)>, m: &StateMessage) -> (f64, f64) {
        if let (Some(lat), Some(lon)) = (m.lat, m.lon) {
            let a = *anchor.get_or_insert((lat, lon));
            // East and north of the anchor (flat earth: a building, a block).
            return crate::walk::geo::east_north_m(a, (lat, lon));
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
                    self.on_state(walker, m, rx, retained_now_epoch_s.is_some())
                }
                Err(r) => self.refuse(r),
            },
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
        let early_status = self.unseen_status.remove(walker).map(|(_, s)| s);
        let Some(w) = self.walkers.get_mut(walker) else {
            // The first message of a walker: its state.
            let mut w = WalkerBoard {
                name: walker.into(),
                last: m.clone(),
                track: Vec::new(),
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
            };
            Self::take(&mut w, m, now_s, true);
            if let Some(st) = early_status {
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
                    if let Some(st) = early_status {
                        Self::apply_status(w, &st);
                    }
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
        if let Some(st) = early_status {
            Self::apply_status(w, &st);
        }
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
        if late && w.messages > 1 {
            return;
        }
        let pos = Self::position(&mut w.anchor, &m);
        w.track.push(pos);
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
    fn state_of(b: &TeamBoard) -> (String, u64) {
        let w = &b.walkers["w1"];
        (w.last.session.clone(), w.last.seq)
    }

    #[test]
    fn a_forged_seq_jump_never_pins_the_walker() {
        let mut b = TeamBoard::new("t");
        let topic = "pdr/v1/t/w1/state";
        for seq in 1..=10 {
            b.on_message(topic, &j(&msg("w1", seq, seq)), seq as f64);
        }
        let mut forged = msg("w1", 1_000_009, 999_999);
        forged.x_m = 5000.0;
        assert!(matches!(
            b.on_message(topic, &j(&forged), 10.5),
            Received::Late(_)
        ));
        assert_eq!(state_of(&b), ("s1".into(), 10));
        for seq in 11..=13 {
            assert_eq!(
                b.on_message(topic, &j(&msg("w1", seq, seq)), seq as f64),
                Received::State("w1".into())
            );
        }
        let w = &b.walkers["w1"];
        assert_eq!((w.last.seq, w.last.steps, w.missing()), (13, 13, 0));
        assert_eq!(w.jumps, 1);
        assert!(
            w.flag.as_ref().unwrap().contains("left out"),
            "{:?}",
            w.flag
        );
        assert!(w.track.iter().all(|p| p.0 < 100.0));
        let row = &b.table(13.0, &TeamConfig::default())[0];
        assert!(row[8].contains("FLAG"), "{row:?}");
        // A real jump (messages lost on the way) is taken at its second message.
        b.on_message(topic, &j(&msg("w1", 5013, 20)), 14.0);
        assert_eq!(state_of(&b).1, 13);
        b.on_message(topic, &j(&msg("w1", 5014, 21)), 15.0);
        assert_eq!(state_of(&b).1, 5014);
        assert_eq!(b.walkers["w1"].missing(), 0);
    }

    #[test]
    fn a_forged_session_dated_9999_never_replaces_the_walk_nor_hides_later_ones() {
        let mut b = TeamBoard::new("t");
        let topic = "pdr/v1/t/w1/state";
        for seq in 1..=5 {
            b.on_message(topic, &j(&msg("w1", seq, seq)), seq as f64);
        }
        let mut evil = msg("w1", 1, 77);
        evil.session = "evil".into();
        evil.t_utc = "9999-12-31T23:59:59.000Z".into();
        b.on_message(topic, &j(&evil), 5.5);
        for seq in 6..=8 {
            b.on_message(topic, &j(&msg("w1", seq, seq)), seq as f64);
        }
        assert_eq!(state_of(&b), ("s1".into(), 8));
        // A tablet whose clock was once ahead: its old session is dated 2030, the new
        // one today. The new one shows from its second message.
        let mut b = TeamBoard::new("t");
        let mut ahead = msg("w1", 1, 1);
        ahead.t_utc = "2030-01-01T00:00:00.000Z".into();
        b.on_message(topic, &j(&ahead), 0.0);
        for seq in 1..=2 {
            let mut m = msg("w1", seq, seq);
            m.session = "s2".into();
            b.on_message(topic, &j(&m), seq as f64);
        }
        assert_eq!(state_of(&b), ("s2".into(), 2));
        assert_eq!(b.walkers["w1"].jumps, 1);
    }

    fn status(state: &str) -> Vec<u8> {
        serde_json::to_vec(&serde_json::json!({
            "walker": "w1", "team": "t", "session": "s1", "state": state,
            "started_utc": "2026-12-16T12:00:00.000Z"
        }))
        .unwrap()
    }

    #[test]
    fn a_forged_sign_off_does_not_hide_a_walker_whose_states_keep_coming() {
        let cfg = TeamConfig::default();
        for state in ["signed-off", "offline"] {
            let mut b = TeamBoard::new("t");
            let topic = "pdr/v1/t/w1/state";
            b.on_message(topic, &j(&msg("w1", 1, 1)), 0.0);
            let r = b.on_message("pdr/v1/t/w1/status", &status(state), 0.5);
            assert!(matches!(r, Received::Status(_)), "{r:?}");
            assert!(b.alarm(&b.walkers["w1"], 100.0, &cfg) != Some(Alarm::Silent(100.0)));
            // A retained state of the session (older than the status) does not revive.
            b.on_message_at(topic, &j(&msg("w1", 2, 2)), 1.0, Some(1.7e9));
            assert!(b.walkers["w1"].online != Some(true), "{state}");
            // Live states keep coming: the walker is live, its alarms shown, flagged.
            let mut m = msg("w1", 3, 3);
            m.drift = "DRIFT UNRELIABLE".into();
            b.on_message(topic, &j(&m), 2.0);
            let w = &b.walkers["w1"];
            assert_eq!((w.online, w.signed_off), (Some(true), false));
            assert!(w.flag.as_ref().unwrap().contains(state), "{:?}", w.flag);
            assert!(matches!(b.alarm(w, 2.5, &cfg), Some(Alarm::Unreliable(_))));
            assert_eq!(b.alarm(w, 20.0, &cfg), Some(Alarm::Silent(18.0)));
        }
    }

    #[test]
    fn retained_ghosts_never_crowd_out_a_walker_whose_messages_are_fresh() {
        let mut b = TeamBoard::new("t");
        // 3000 retained ghosts, an hour old.
        for k in 0..3000 {
            let name = format!("ghost{k:04}");
            let topic = format!("pdr/v1/t/{name}/state");
            let m = msg(&name, 1, 1);
            b.on_message_at(&topic, &j(&m), 0.0, Some(m.epoch_s() + 3600.0));
        }
        assert_eq!(b.walkers.len(), MAX_WALKERS);
        // A real walker starts later: it has a place, and keeps it.
        for seq in 1..=3 {
            let r = b.on_message("pdr/v1/t/w1/state", &j(&msg("w1", seq, seq)), 1.0);
            assert!(matches!(r, Received::State(_)), "{r:?}");
        }
        assert!(b.walkers.contains_key("w1"));
        assert_eq!(b.walkers.len(), MAX_WALKERS);
        // Ghosts as stale as those on the board take no one's place; the walker took
        // the stalest one's.
        assert_eq!(b.evicted, 1);
        assert_eq!(b.refused["invalid"], 2000);
    }

    #[test]
    fn one_ghost_at_the_pole_sets_neither_the_shape_nor_the_fit_of_the_map() {
        let mut b = TeamBoard::new("t");
        // A retained ghost at lat 89.999, stale.
        let mut g = msg("ghost", 1, 1);
        g.lat = Some(89.999);
        g.lon = Some(0.0);
        b.on_message_at(
            "pdr/v1/t/ghost/state",
            &j(&g),
            0.0,
            Some(g.epoch_s() + 600.0),
        );
        // A 21 m figure-eight at Ann Arbor.
        let (lat0, lon0) = (42.29f64, -83.71f64);
        let m_per_deg_lat = 111_132.0;
        let m_per_deg_lon = 111_320.0 * lat0.to_radians().cos();
        for k in 0..=100u64 {
            let a = k as f64 / 100.0 * std::f64::consts::TAU;
            let (x, y) = (10.5 * a.sin(), 5.0 * (2.0 * a).sin());
            let mut m = msg("w1", k + 1, k + 1);
            m.lat = Some(lat0 + y / m_per_deg_lat);
            m.lon = Some(lon0 + x / m_per_deg_lon);
            b.on_message("pdr/v1/t/w1/state", &j(&m), 1.0 + k as f64 * 0.1);
        }
        let t = b.shared_track(&b.walkers["w1"]);
        let span = |f: fn(&(f64, f64)) -> f64| {
            let v: Vec<f64> = t.iter().map(f).collect();
            v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min)
        };
        assert!((span(|p| p.0) - 21.0).abs() < 0.2, "{}", span(|p| p.0));
        assert!((span(|p| p.1) - 10.0).abs() < 0.2, "{}", span(|p| p.1));
        let fit = b.fit_walkers();
        assert!(fit.contains("w1") && !fit.contains("ghost"), "{fit:?}");
    }
}
