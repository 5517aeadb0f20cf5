//! The walker's messages to the team, composed from the navigation loop: one per
//! footfall, a heartbeat while standing, an alert when a distress rises or ends, and an
//! answer to the post's orders.

use super::{StateMessage, StatusMessage, UplinkConfig};
use crate::nav::{NavEvent, NavSnapshot, Pipeline};

/// Turns the navigation loop's events into uplink messages: one per footfall, and a
/// heartbeat each `heartbeat_s` of the walk's clock without one. Pure: it reads the
/// pipeline and hands what it composes to `send`.
pub struct Composer {
    cfg: UplinkConfig,
    drift: crate::nav::drift::DriftThresholds,
    origin: Option<crate::walk::geo::Origin>,
    session: String,
    started_epoch_s: f64,
    /// The walk clock's first time, s (the UTC time of a message is the session's
    /// start plus the walk time since it).
    t0: Option<f64>,
    seq: u64,
    last_sent_t: f64,
    link_label: String,
    heard: crate::nav::drift::SourceHeard,
    queued: u64,
    /// The walker's distress now (`alarm`, `mayday`), and an alert to send (it rose,
    /// or was cleared).
    alarm: Option<&'static str>,
    alert_due: bool,
    /// The post's orders the walker answered, to send.
    answers: Vec<String>,
    /// How well a typed origin is known: its position (m, DRMS) and heading (rad).
    pub typed_origin_error: (f64, f64),
    /// The session is a replay of a recorded walk (every message says so).
    pub replay: bool,
}

impl Composer {
    pub fn new(
        cfg: &UplinkConfig,
        drift: &crate::nav::drift::DriftThresholds,
        origin: Option<crate::walk::geo::Origin>,
        session: &str,
        started_epoch_s: f64,
    ) -> Self {
        Self {
            cfg: cfg.clone(),
            drift: *drift,
            origin,
            session: session.into(),
            started_epoch_s,
            t0: None,
            seq: 0,
            last_sent_t: f64::NEG_INFINITY,
            link_label: "connecting".into(),
            heard: Default::default(),
            queued: 0,
            alarm: None,
            alert_due: false,
            answers: Vec::new(),
            replay: false,
            typed_origin_error: crate::nav::UncertaintyConfig::default().typed_origin_error(),
        }
    }

    /// Where the walk is on the earth now: a typed origin, else the one the walk's GNSS
    /// fixes fitted (as the messages' latitude and longitude are made).
    pub fn origin_now(&self, sn: &crate::nav::NavSnapshot) -> Option<crate::walk::geo::Origin> {
        self.origin.or(sn.gnss.georef.map(|g| g.origin))
    }

    /// The walker answers (or acknowledges) the post's order `id`: sent with the next
    /// sample, with the walker's position.
    pub fn answer(&mut self, id: &str) {
        if self.answers.len() < 16 {
            self.answers.push(id.to_string());
        }
    }

    /// The boot's alarm now: a distress rising (an alarm, a mayday) or ending sends an
    /// alert at once, and every message says the distress while it lasts.
    pub fn set_alarm(&mut self, level: crate::alarm::AlarmLevel) {
        let word = match level {
            crate::alarm::AlarmLevel::Alarm => Some("alarm"),
            crate::alarm::AlarmLevel::Mayday => Some("mayday"),
            _ => None,
        };
        if word != self.alarm {
            self.alert_due = true;
            self.alarm = word;
        }
    }

    /// How the session's link stands: its state's label, and whether the source is
    /// heard (the drift word says so, as on the screen).
    pub fn set_link(&mut self, label: &str, heard: crate::nav::drift::SourceHeard) {
        label.clone_into(&mut self.link_label);
        self.heard = heard;
    }

    /// The queue's length, reported in the messages.
    pub fn set_queued(&mut self, n: u64) {
        self.queued = n;
    }

    pub fn status(&self, state: &str) -> StatusMessage {
        StatusMessage {
            walker: self.cfg.walker.clone(),
            team: self.cfg.team.clone(),
            state: state.into(),
            session: self.session.clone(),
            started_utc: crate::walk::time::iso_ms(self.started_epoch_s),
            origin: self
                .origin
                .map(|o| format!("{},{},{},{}", o.lat_deg, o.lon_deg, o.alt_m, o.heading_deg)),
        }
    }

    /// After each sample: the messages its events (and the walk's clock) call for.
    pub fn on_sample(
        &mut self,
        events: &[NavEvent],
        p: &Pipeline,
        send: &mut dyn FnMut(StateMessage),
    ) {
        if !p.aligned() {
            return;
        }
        if self.alert_due {
            self.alert_due = false;
            let sn = p.snapshot();
            let t = p.time_s();
            let mut m = self.message(&sn, "alert", t, sn.steps, sn.distance_m, &sn.position_n);
            m.alarm = Some(self.alarm.unwrap_or("cleared").into());
            send(m);
        }
        for id in std::mem::take(&mut self.answers) {
            let sn = p.snapshot();
            let mut m = self.message(
                &sn,
                "answer",
                p.time_s(),
                sn.steps,
                sn.distance_m,
                &sn.position_n,
            );
            m.answer = Some(id);
            send(m);
        }
        let mut footfalls = events
            .iter()
            .filter_map(|e| match e {
                NavEvent::Footfall(f) => Some(*f),
                _ => None,
            })
            .peekable();
        if footfalls.peek().is_some() {
            let sn = p.snapshot();
            let mut distance = sn.distance_m;
            let all: Vec<_> = footfalls.collect();
            // The odometer after each footfall of this sample (the last is the
            // snapshot's).
            let mut at = Vec::with_capacity(all.len());
            for f in all.iter().rev() {
                at.push(distance);
                distance -= f.stride_length_m;
            }
            at.reverse();
            for (f, d) in all.iter().zip(at) {
                let m = self.message(&sn, "footfall", f.t_s, f.step, d, &f.position_n);
                let m = StateMessage {
                    floor: Some(f.floor),
                    ..m
                };
                self.last_sent_t = f.t_s;
                send(m);
            }
            return;
        }
        let t = p.time_s();
        if t - self.last_sent_t >= self.cfg.heartbeat_s {
            let sn = p.snapshot();
            let m = self.message(&sn, "heartbeat", t, sn.steps, sn.distance_m, &sn.position_n);
            self.last_sent_t = t;
            send(m);
        }
    }

    fn message(
        &mut self,
        sn: &NavSnapshot,
        kind: &str,
        t_s: f64,
        steps: u64,
        distance_m: f64,
        p: &nalgebra::Vector3<f64>,
    ) -> StateMessage {
        self.seq += 1;
        let t0 = *self.t0.get_or_insert(sn.start_t_s);
        let (word, _) = crate::nav::drift::drift_word(sn, &self.heard, &self.drift);
        // The navigation frame starts at the walk's start: positions are relative to it.
        let rel = *p;
        // A typed origin wins; else the one the walk's GNSS fixes fitted, once they have.
        let origin = self.origin_now(sn);
        let geo = origin.map(|o| o.geodetic(&rel));
        // The honest uncertainty; on the earth, with the origin's own error.
        let u = crate::nav::uncertainty::on_earth(
            &sn.drift.uncertainty,
            self.origin.map(|_| self.typed_origin_error),
            sn.gnss.georef.as_ref(),
        );
        StateMessage {
            walker: self.cfg.walker.clone(),
            team: self.cfg.team.clone(),
            session: self.session.clone(),
            seq: self.seq,
            kind: kind.into(),
            t_utc: crate::walk::time::iso_ms(self.started_epoch_s + (t_s - t0).max(0.0)),
            t_s,
            steps,
            distance_m,
            x_m: rel.x,
            y_m: rel.y,
            z_m: rel.z,
            heading_deg: sn.heading_rad.to_degrees(),
            pos_sigma_m: sn.drift.position_sigma_m,
            z_sigma_m: Some(sn.drift.vertical_sigma_m),
            ce95_m: Some(u.ce95_m()),
            le95_m: Some(u.le95_m()),
            replay: self.replay,
            drift: word,
            motion: sn.motion.to_string(),
            link: self.link_label.clone(),
            queued: self.queued,
            lat: geo.map(|g| g.0),
            lon: geo.map(|g| g.1),
            alt_m: geo.map(|g| g.2),
            how: Some(sn.gnss.cot_how(t_s).into()),
            floor: Some(sn.floor),
            alarm: self.alarm.map(String::from),
            answer: None,
        }
    }
}
