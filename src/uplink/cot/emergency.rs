//! A walker's distress on the TAK map as ATAK's own emergency tool sends it (ATAK-CIV
//! `EmergencyManager.java`, `EmergencyType.java`): a `b-a-o-tbl` ("911 Alert") event
//! under the unit's uid plus `-9-1-1`, its point the unit's, a `link` back to the unit
//! (`relation="p-p"`), the contact `CALLSIGN-Alert` and `<emergency type="911
//! Alert">CALLSIGN</emergency>`, stale 10 s after it and sent again every 5 s while the
//! distress lasts (ATAK repeats its beacon so); when it ends, `b-a-o-can` with
//! `<emergency cancel="true">CALLSIGN</emergency>` under the same uid. ATAK raises its
//! emergency banner on the first and takes it down on the second. The MITRE schema has
//! no `<emergency>`: it is written as ATAK writes it.

use std::fmt::Write as _;

use super::{CotEmitter, CotEvent, esc};
use crate::uplink::StateMessage;

/// How long an emergency event stands, s (ATAK's own).
const EMERGENCY_STALE_S: f64 = 10.0;
/// While the distress lasts, the event again after this, s.
const EMERGENCY_REPEAT_S: f64 = 5.0;

impl CotEmitter {
    /// The emergency event a message calls for, if any: the first of a distress, its
    /// repeats, and the cancel when it ends (without latitude and longitude, none).
    pub fn on_alarm(&mut self, m: &StateMessage, own: bool) -> Option<CotEvent> {
        let (Some(lat), Some(lon)) = (m.lat, m.lon) else {
            return None;
        };
        let unit = self.uid(m, own);
        let distress = matches!(m.alarm.as_deref(), Some("alarm" | "mayday"));
        let last = self.last.entry(unit.clone()).or_default();
        let cancel = match (distress, last.emergency_t) {
            (true, Some(t)) if m.t_s >= t && m.t_s - t < EMERGENCY_REPEAT_S => return None,
            (true, _) => {
                last.emergency_t = Some(m.t_s);
                false
            }
            (false, Some(_)) => {
                last.emergency_t = None;
                true
            }
            (false, None) => return None,
        };
        let callsign = self.callsign(m, own);
        let uid = format!("{unit}-9-1-1");
        let mut s = self.envelope(
            m,
            &uid,
            if cancel { "b-a-o-can" } else { "b-a-o-tbl" },
            EMERGENCY_STALE_S,
            (lat, lon),
        );
        if cancel {
            let _ = write!(
                s,
                "<detail><emergency cancel=\"true\">{}</emergency></detail></event>",
                esc(&callsign)
            );
        } else {
            let why = if m.alarm.as_deref() == Some("mayday") {
                "a mayday called by the walker"
            } else {
                "no motion: the boot's alarm (not a certified PASS device)"
            };
            let _ = write!(
                s,
                "<detail><link uid=\"{}\" type=\"{}\" relation=\"p-p\"/><contact callsign=\"{}-Alert\"/><emergency type=\"911 Alert\">{}</emergency><remarks>{}pdr: {why}{}</remarks></detail></event>",
                esc(&unit),
                esc(&self.cfg.cot_type),
                esc(&callsign),
                esc(&callsign),
                self.remarks_head(m),
                m.floor.map_or(String::new(), |f| format!(", floor {f}")),
            );
        }
        Some(CotEvent { uid, xml: s })
    }
}

#[cfg(test)]
mod tests {
    use super::super::CotConfig;
    use super::*;

    fn msg(t_s: f64, alarm: Option<&str>) -> StateMessage {
        let j = serde_json::json!({
            "walker": "w1", "team": "t", "session": "s", "seq": 1, "kind": "heartbeat",
            "t_utc": "2026-12-16T12:00:00.000Z", "t_s": t_s, "steps": 3, "distance_m": 4.0,
            "x_m": 1.0, "y_m": 2.0, "z_m": 0.0, "heading_deg": 0.0, "pos_sigma_m": 1.5,
            "drift": "DRIFT OK", "motion": "still", "link": "ok", "queued": 0,
            "lat": 42.29, "lon": -83.71, "alt_m": 250.0, "floor": 2
        });
        let mut m: StateMessage = serde_json::from_value(j).unwrap();
        m.alarm = alarm.map(String::from);
        m
    }

    #[test]
    fn a_distress_is_atak_s_911_alert_repeated_then_cancelled() {
        let mut e = CotEmitter::new(&CotConfig {
            url: "tcp://127.0.0.1:8087".into(),
            ..CotConfig::default()
        });
        assert!(e.on_alarm(&msg(0.0, None), false).is_none());
        let ev = e.on_alarm(&msg(1.0, Some("alarm")), false).unwrap();
        assert_eq!(ev.uid, "pdr-t-w1-9-1-1");
        for part in [
            "type=\"b-a-o-tbl\"",
            "<link uid=\"pdr-t-w1\" type=\"a-f-G-U-C\" relation=\"p-p\"/>",
            "<contact callsign=\"w1-Alert\"/>",
            "<emergency type=\"911 Alert\">w1</emergency>",
            "stale=\"2026-12-16T12:00:10.000Z\"",
        ] {
            assert!(ev.xml.contains(part), "{part} not in {}", ev.xml);
        }
        // Repeated every 5 s while it lasts, not on every message.
        assert!(e.on_alarm(&msg(3.0, Some("alarm")), false).is_none());
        assert!(e.on_alarm(&msg(6.5, Some("mayday")), false).is_some());
        let can = e.on_alarm(&msg(8.0, Some("cleared")), false).unwrap();
        assert!(can.xml.contains("type=\"b-a-o-can\""), "{}", can.xml);
        assert!(
            can.xml
                .contains("<emergency cancel=\"true\">w1</emergency>")
        );
        assert_eq!(can.uid, "pdr-t-w1-9-1-1");
        assert!(e.on_alarm(&msg(9.0, None), false).is_none());
    }

    #[test]
    fn a_live_unit_is_a_contact_and_a_replay_is_never_the_live_unit() {
        let cfg = CotConfig {
            url: "tcp://127.0.0.1:8087".into(),
            ..CotConfig::default()
        };
        let mut live = CotEmitter::new(&cfg);
        let ev = live.on_state(&msg(0.0, None), false).unwrap();
        assert_eq!(ev.uid, "pdr-t-w1");
        assert!(
            ev.xml
                .contains("<contact callsign=\"w1\" endpoint=\"*:-1:stcp\"/>")
        );
        assert!(!ev.xml.contains("REPLAY"));
        assert!(
            ev.xml.contains("<__pdr floor=\"2\"/><remarks>"),
            "{}",
            ev.xml
        );
        // A walker of no team: no empty level in its uid.
        let mut lone = msg(0.0, None);
        lone.team = String::new();
        assert_eq!(live.uid(&lone, true), "pdr-w1");
        // A replay at 10x: its own uid and callsign, it says so, and its times are the
        // wall clock's: the walk's 100 s are 10 s after the first event.
        let mut replay = CotEmitter::new(&CotConfig {
            replay_speed: Some(10.0),
            ..cfg
        });
        let first = replay.on_state(&msg(0.0, None), true).unwrap();
        assert_eq!(first.uid, "pdr-t-w1-replay");
        assert!(
            first.xml.contains("callsign=\"w1 (replay)\""),
            "{}",
            first.xml
        );
        assert!(first.xml.contains("<remarks>REPLAY of a recorded walk"));
        assert!(first.xml.contains("time=\"2026-12-16T12:00:00.000Z\""));
        let mut later = msg(100.0, None);
        later.t_utc = "2026-12-16T12:01:40.000Z".into();
        let ev = replay.on_state(&later, true).unwrap();
        assert!(
            ev.xml.contains("time=\"2026-12-16T12:00:10.000Z\""),
            "{}",
            ev.xml
        );
        // A walker's replay relayed by the post says so too.
        let mut m = msg(0.0, None);
        m.replay = true;
        assert_eq!(live.on_state(&m, false).unwrap().uid, "pdr-t-w1-replay");
    }
}
