//! The debrief: a command post's records read back, one walk per walker (its
//! sessions in order, each de-duplicated by seq), and the team's walks exported as
//! GPX or GeoJSON.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::imu::lines::Line;
use crate::uplink::message::{TopicKind, parse_topic};
use crate::uplink::{StateMessage, StatusMessage};
use crate::walk::geo::Origin;

/// One walker's recorded walk: its messages, de-duplicated, in order.
#[derive(Debug, Clone)]
pub struct RecordedWalk {
    pub team: String,
    pub walker: String,
    /// Sessions in the order they began, each its messages by seq.
    pub sessions: Vec<(String, Vec<StateMessage>)>,
    pub origin: Option<Origin>,
}

impl RecordedWalk {
    /// The walk's name in an export: the walker's, with the team when the records
    /// hold more than one team.
    pub fn label(&self, teams: usize) -> String {
        if teams > 1 {
            format!("{}/{}", self.team, self.walker)
        } else {
            self.walker.clone()
        }
    }
}

/// What the records held, and what of them was passed over (and why).
#[derive(Debug, Clone, Default)]
pub struct Debrief {
    pub walks: Vec<RecordedWalk>,
    /// Teams among the walks.
    pub teams: usize,
    /// Lines read, and the lines passed over by reason (broken: not JSON or cut by a
    /// full disk; too long; refused: a message not believed, see
    /// [`crate::uplink::message`]).
    pub lines: u64,
    pub skipped: BTreeMap<&'static str, u64>,
    /// The first few passed-over lines, `file:line: why`.
    pub examples: Vec<String>,
    /// The orders the post gave, in the order given.
    pub orders: Vec<crate::uplink::message::OrderMessage>,
}

impl Debrief {
    fn skip(&mut self, reason: &'static str, at: String) {
        *self.skipped.entry(reason).or_insert(0) += 1;
        if self.examples.len() < 5 {
            self.examples.push(at);
        }
    }

    /// One line for the user: what was passed over, if anything.
    pub fn summary(&self) -> Option<String> {
        if self.skipped.is_empty() {
            return None;
        }
        let by: Vec<String> = self
            .skipped
            .iter()
            .map(|(k, n)| format!("{n} {k}"))
            .collect();
        Some(format!(
            "passed over {} of {} record lines ({}): {}",
            self.skipped.values().sum::<u64>(),
            self.lines,
            by.join(", "),
            self.examples.join("; ")
        ))
    }
}

/// Reads a command post's records (`team-*.jsonl` in `dir`). A message counts for the
/// walker and team of the topic it came on, and only if it says so itself and is
/// within range (as the live board checks it); a line that is broken, too long or
/// refused is passed over and counted, never the end of the read.
pub fn read_records(dir: &Path) -> Result<Debrief, String> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| format!("{}: {e}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("team-") && n.ends_with(".jsonl"))
        })
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(format!(
            "{}: no team-*.jsonl (written by pdr team --record)",
            dir.display()
        ));
    }
    type Key = (String, String);
    let mut by: BTreeMap<Key, BTreeMap<String, BTreeMap<u64, StateMessage>>> = BTreeMap::new();
    let mut origins: BTreeMap<Key, Origin> = BTreeMap::new();
    let mut d = Debrief::default();
    for f in files {
        // Streamed a line at a time: a long team session's record may be large.
        let file = crate::files::open_regular(&f).map_err(|e| format!("{}: {e}", f.display()))?;
        let mut lines = crate::imu::lines::LineReader::new(std::io::BufReader::new(file), &f);
        while let Some(l) = lines.next_record().map_err(|e| e.to_string())? {
            let at = |why: &str| format!("{}:{}: {why}", f.display(), lines.line_number());
            d.lines += 1;
            if l == Line::TooLong {
                d.skip("too long", at("longer than 64 KiB"));
                continue;
            }
            let line = lines.current();
            if line.iter().all(u8::is_ascii_whitespace) {
                d.lines -= 1;
                continue;
            }
            let Ok(v) = serde_json::from_slice::<serde_json::Value>(line) else {
                d.skip(
                    "broken",
                    at("not a JSON line (cut by a full disk or a crash?)"),
                );
                continue;
            };
            if v.get("refused").is_some() {
                d.skip("refused", at("refused by the post when it came"));
                continue;
            }
            let topic = v["topic"].as_str().unwrap_or_default();
            // The post's own orders (their topic names no walker).
            let order_team = topic
                .strip_prefix(crate::uplink::TOPIC_ROOT)
                .and_then(|r| r.strip_prefix('/'))
                .and_then(|r| r.split_once('/'))
                .filter(|(_, rest)| rest.starts_with(crate::uplink::message::POST_LEVEL))
                .map(|(t, _)| t.to_string());
            if let Some(team) = order_team {
                let payload = v["message"].to_string();
                match crate::uplink::message::OrderMessage::receive(
                    &team,
                    topic,
                    payload.as_bytes(),
                ) {
                    Ok(o) => d.orders.push(o),
                    Err(r) => d.skip("refused", at(&r.to_string())),
                }
                continue;
            }
            let (team, walker, kind) = match parse_topic(topic) {
                Ok(t) => t,
                Err(r) => {
                    d.skip("refused", at(&r.to_string()));
                    continue;
                }
            };
            let key = (team.to_string(), walker.to_string());
            // The message as it came: re-read from its JSON, checked as the board does.
            let payload = v["message"].to_string();
            match kind {
                TopicKind::Status => match StatusMessage::receive(team, walker, payload.as_bytes())
                {
                    Ok(s) => {
                        if let Some(o) = s.origin() {
                            origins.insert(key, o);
                        }
                    }
                    Err(r) => d.skip("refused", at(&r.to_string())),
                },
                TopicKind::State | TopicKind::Alert => {
                    match StateMessage::receive_on(kind, team, walker, payload.as_bytes()) {
                        Ok(m) => {
                            by.entry(key)
                                .or_default()
                                .entry(m.session.clone())
                                .or_default()
                                .insert(m.seq, m);
                        }
                        Err(r) => d.skip("refused", at(&r.to_string())),
                    }
                }
            }
        }
    }
    d.teams = by
        .keys()
        .map(|(t, _)| t.as_str())
        .collect::<std::collections::BTreeSet<_>>()
        .len();
    d.walks = by
        .into_iter()
        .map(|(key, sessions)| {
            let mut s: Vec<(String, Vec<StateMessage>)> = sessions
                .into_iter()
                .map(|(k, m)| (k, m.into_values().collect()))
                .collect();
            s.sort_by(|a, b| {
                let t = |x: &(String, Vec<StateMessage>)| {
                    x.1.first().map_or(0.0, StateMessage::epoch_s)
                };
                t(a).total_cmp(&t(b))
            });
            RecordedWalk {
                origin: origins.get(&key).copied(),
                team: key.0,
                walker: key.1,
                sessions: s,
            }
        })
        .collect();
    Ok(d)
}

/// What `pdr team export` writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TeamExport {
    /// GPX 1.1: a track per walker, a segment per session.
    Gpx,
    /// GeoJSON: a LineString per walker and session.
    GeoJson,
    /// KML 2.2 (ATAK, Google Earth): a folder per walker, a line per session and the
    /// last known position.
    Kml,
}

/// The team as KML: a `Folder` per walker, with a `LineString` per session and a
/// `Placemark` at each session's last position.
fn write_team_kml(
    walks: &[RecordedWalk],
    teams: usize,
    orders: &[crate::uplink::message::OrderMessage],
    origin: Option<Origin>,
    out: &mut dyn Write,
) -> std::io::Result<()> {
    use crate::walk::kml;
    let mut s = kml::head(
        "pdr team",
        &format!("{} walkers, from pdr team --record", walks.len()),
    );
    for w in walks {
        let o = origin.or(w.origin);
        let label = w.label(teams);
        s.push_str(&format!(
            "  <Folder><name>{}</name>\n",
            crate::walk::export::xml_escape(&label)
        ));
        for (session, msgs) in &w.sessions {
            let pts: Vec<(f64, f64, f64)> =
                msgs.iter().filter_map(|m| lat_lon(m, o.as_ref())).collect();
            let last = msgs.last();
            let desc = last.map_or(String::new(), |m| {
                format!(
                    "{} steps, {:.1} m, {} ({})",
                    m.steps, m.distance_m, m.drift, m.t_utc
                )
            });
            kml::line(&mut s, "    ", &format!("{label} {session}"), &desc, &pts);
            if let Some(p) = pts.last() {
                kml::placemark(&mut s, "    ", &label, &format!("last known: {desc}"), *p);
            }
            // The walker's distress and answers, where and when they happened.
            for m in msgs {
                if let (Some(name), Some(p)) =
                    (super::events::event_name(m, orders), lat_lon(m, o.as_ref()))
                {
                    kml::placemark(&mut s, "    ", &format!("{label} {name}"), &m.t_utc, p);
                }
            }
        }
        s.push_str("  </Folder>\n");
    }
    for w in super::way::ways_for_export(orders, origin.as_ref()) {
        kml::line(&mut s, "  ", &w.name, &w.description, &w.points);
    }
    s.push_str(kml::TAIL);
    out.write_all(s.as_bytes())
}

/// A message's latitude and longitude: its own, else through `origin`.
fn lat_lon(m: &StateMessage, origin: Option<&Origin>) -> Option<(f64, f64, f64)> {
    match (m.lat, m.lon) {
        (Some(a), Some(o)) => Some((a, o, m.alt_m.unwrap_or(0.0))),
        _ => origin.map(|o| o.geodetic(&nalgebra::Vector3::new(m.x_m, m.y_m, m.z_m))),
    }
}

/// The team's walks as one GPX 1.1 file (a track per walker, a segment per session)
/// or GeoJSON (a LineString per walker and session). Positions are the messages'
/// own latitude and longitude, else their local x/y through `origin` (or the origin
/// the walker's status gave).
pub fn export_team(
    walks: &[RecordedWalk],
    teams: usize,
    orders: &[crate::uplink::message::OrderMessage],
    format: TeamExport,
    origin: Option<Origin>,
    out: &mut dyn Write,
) -> Result<(), String> {
    let mut missing = Vec::new();
    for w in walks {
        let o = origin.or(w.origin);
        let any = w
            .sessions
            .iter()
            .flat_map(|(_, m)| m)
            .any(|m| lat_lon(m, o.as_ref()).is_none());
        if any {
            missing.push(w.label(teams));
        }
    }
    if !missing.is_empty() {
        return Err(format!(
            "walker {} sent local positions only: give --origin LAT,LON,ALT_M,HEADING_DEG (the shared start)",
            missing.join(", ")
        ));
    }
    let io = |e: std::io::Error| e.to_string();
    if format == TeamExport::Kml {
        return write_team_kml(walks, teams, orders, origin, out).map_err(io);
    }
    if format == TeamExport::GeoJson {
        let mut features = Vec::new();
        for w in walks {
            let o = origin.or(w.origin);
            for (session, msgs) in &w.sessions {
                let coords: Vec<_> = msgs
                    .iter()
                    .filter_map(|m| lat_lon(m, o.as_ref()))
                    .map(|(a, b, h)| serde_json::json!([b, a, h]))
                    .collect();
                let last = msgs.last();
                features.push(serde_json::json!({
                    "type": "Feature",
                    "properties": {
                        "walker": w.walker,
                        "team": w.team,
                        "session": session,
                        "messages": msgs.len(),
                        "steps": last.map(|m| m.steps),
                        "distance_m": last.map(|m| m.distance_m),
                        "drift": last.map(|m| m.drift.clone()),
                    },
                    "geometry": { "type": "LineString", "coordinates": coords },
                }));
            }
        }
        for w in walks {
            let o = origin.or(w.origin);
            for m in w.sessions.iter().flat_map(|(_, m)| m) {
                if let (Some(name), Some((a, b, h))) =
                    (super::events::event_name(m, orders), lat_lon(m, o.as_ref()))
                {
                    features.push(serde_json::json!({
                        "type": "Feature",
                        "properties": {
                            "walker": w.walker, "team": w.team, "event": m.kind, "name": name,
                            "time": m.t_utc, "alarm": m.alarm, "answer": m.answer,
                        },
                        "geometry": { "type": "Point", "coordinates": [b, a, h] },
                    }));
                }
            }
        }
        for w in super::way::ways_for_export(orders, origin.as_ref()) {
            let coords: Vec<_> = w.points.iter().map(|(a, b, h)| [*b, *a, *h]).collect();
            features.push(serde_json::json!({
                "type": "Feature",
                "properties": { "event": "way", "name": w.name, "description": w.description },
                "geometry": { "type": "LineString", "coordinates": coords },
            }));
        }
        for ord in orders {
            features.push(serde_json::json!({
                "type": "Feature",
                "properties": {
                    "event": "order", "order": ord.order, "id": ord.id, "to": ord.to,
                    "time": ord.t_utc, "name": super::events::order_words(ord),
                },
                "geometry": null,
            }));
        }
        let doc = serde_json::json!({ "type": "FeatureCollection", "features": features });
        writeln!(out, "{doc}").map_err(io)?;
        return Ok(());
    }
    let mut s = String::new();
    s.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    s.push_str(&format!(
        "<gpx version=\"1.1\" creator=\"pdr {}\" xmlns=\"http://www.topografix.com/GPX/1/1\">\n",
        env!("CARGO_PKG_VERSION")
    ));
    if !orders.is_empty() {
        let said: Vec<String> = orders.iter().map(super::events::order_words).collect();
        s.push_str(&format!(
            "  <metadata><desc>{}</desc></metadata>\n",
            crate::walk::export::xml_escape(&format!("the post's orders: {}", said.join("; ")))
        ));
    }
    // The walkers' distress and answers, at their time and place.
    for w in walks {
        let o = origin.or(w.origin);
        for m in w.sessions.iter().flat_map(|(_, m)| m) {
            if let (Some(name), Some((lat, lon, h))) =
                (super::events::event_name(m, orders), lat_lon(m, o.as_ref()))
            {
                s.push_str(&format!(
                    "  <wpt lat=\"{lat:.9}\" lon=\"{lon:.9}\"><ele>{h:.3}</ele><time>{}</time><name>{}</name><type>{}</type></wpt>\n",
                    crate::walk::export::xml_escape(&m.t_utc),
                    crate::walk::export::xml_escape(&format!("{} {name}", w.label(teams))),
                    crate::walk::export::xml_escape(&m.kind),
                ));
            }
        }
    }
    // The ways the post sent to rescuers, as routes.
    s.push_str(&super::way::gpx_routes(orders, origin.as_ref()));
    for w in walks {
        let o = origin.or(w.origin);
        s.push_str(&format!(
            "  <trk>\n    <name>{}</name>\n",
            crate::walk::export::xml_escape(&w.label(teams))
        ));
        for (_, msgs) in &w.sessions {
            s.push_str("    <trkseg>\n");
            for m in msgs {
                if let Some((lat, lon, h)) = lat_lon(m, o.as_ref()) {
                    s.push_str(&format!(
                        "      <trkpt lat=\"{lat:.9}\" lon=\"{lon:.9}\"><ele>{h:.3}</ele><time>{}</time></trkpt>\n",
                        crate::walk::export::xml_escape(&m.t_utc)
                    ));
                }
            }
            s.push_str("    </trkseg>\n");
        }
        s.push_str("  </trk>\n");
    }
    s.push_str("</gpx>\n");
    out.write_all(s.as_bytes()).map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::uplink::team::post::RecordFile;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("pdr-debrief-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn state(walker: &str, team: &str, seq: u64, x: f64) -> Vec<u8> {
        serde_json::json!({
            "walker": walker, "team": team, "session": "s", "seq": seq, "kind": "footfall",
            "t_utc": "2026-12-17T12:00:00.000Z", "t_s": seq as f64, "steps": seq,
            "distance_m": seq as f64, "x_m": x, "y_m": 0.0, "z_m": 0.0,
            "heading_deg": 0.0, "pos_sigma_m": 0.1, "drift": "DRIFT OK", "motion": "walk",
            "link": "ok", "queued": 0
        })
        .to_string()
        .into_bytes()
    }

    #[test]
    fn what_the_post_refused_is_recorded_as_refused_and_small() {
        let d = dir("verdict");
        let mut r = RecordFile::open(&d, "t").unwrap();
        // Two walker keys: the post refused it; the record says so, and the debrief
        // decides as the post did (serde would keep the last key).
        let two = br#"{"walker":"w1","walker":"w2","team":"t"}"#;
        r.append(
            "pdr/v1/t/w2/state",
            two,
            0.0,
            Some("invalid: duplicate field"),
        )
        .unwrap();
        // 16 KB of control bytes: kept as a size, not as 96 KB of escapes.
        let ctl: Vec<u8> = (0..16_384).map(|k| (k % 31) as u8 + 1).collect();
        r.append("pdr/v1/t/w1/state", &ctl, 0.0, Some("invalid: not JSON"))
            .unwrap();
        r.append("pdr/v1/t/w1/state", &state("w1", "t", 1, 1.0), 0.0, None)
            .unwrap();
        let path = r.path().to_path_buf();
        drop(r);
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.len() < 2000, "{} bytes", text.len());
        let db = read_records(&d).unwrap();
        assert_eq!(db.walks.len(), 1);
        assert_eq!(db.walks[0].walker, "w1");
        assert_eq!(db.skipped.get("refused"), Some(&2));
    }

    #[test]
    fn broken_long_and_forged_lines_are_passed_over_and_said() {
        let d = dir("skip");
        let mut r = RecordFile::open(&d, "t").unwrap();
        r.append("pdr/v1/t/w1/state", &state("w1", "t", 1, 1.0), 0.0, None)
            .unwrap();
        // A full disk cut the next line.
        let path = r.path().to_path_buf();
        drop(r);
        let mut f = std::fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .unwrap();
        f.write_all(b"{\"received_utc\":\"2026-12-").unwrap();
        drop(f);
        // Reopened, the record closes the cut line first; the next lines read.
        let mut r = RecordFile::open(&d, "t").unwrap();
        r.append("pdr/v1/t/w1/state", &state("w1", "t", 2, 2.0), 0.0, None)
            .unwrap();
        r.append(
            "pdr/v1/t/evil/state",
            &state("w1", "t", 3, 5000.0),
            0.0,
            None,
        )
        .unwrap();
        r.append("pdr/v1/t/w1/state", &state("w1", "t", 4, 1e308), 0.0, None)
            .unwrap();
        r.append("pdr/v1/u/w1/state", &state("w1", "u", 1, 9.0), 0.0, None)
            .unwrap();
        r.append("pdr/v1/t/w1/state", &vec![b' '; 3 << 20], 0.0, None)
            .unwrap();
        drop(r);
        let mut f = std::fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .unwrap();
        f.write_all(&vec![b'x'; 100_000]).unwrap();
        f.write_all(b"\n").unwrap();
        drop(f);
        let db = read_records(&d).unwrap();
        assert_eq!(db.teams, 2);
        let w1t = db.walks.iter().find(|w| w.team == "t").unwrap();
        let seqs: Vec<u64> = w1t.sessions[0].1.iter().map(|m| m.seq).collect();
        assert_eq!(seqs, [1, 2]);
        let w1u = db.walks.iter().find(|w| w.team == "u").unwrap();
        assert_eq!(w1u.label(db.teams), "u/w1");
        assert_eq!(db.skipped.get("broken"), Some(&1));
        assert_eq!(db.skipped.get("too long"), Some(&1));
        // evil claiming w1, an impossible position, the oversized one (kept as a size).
        assert_eq!(db.skipped.get("refused"), Some(&3));
        let s = db.summary().unwrap();
        assert!(s.contains("passed over 5 of 8 record lines"), "{s}");
        // The export is of what was believed; names and times escape cleanly.
        let mut out = Vec::new();
        export_team(
            &db.walks,
            db.teams,
            &[],
            TeamExport::Gpx,
            Some(Origin::parse("52,13,0,0").unwrap()),
            &mut out,
        )
        .unwrap();
        let g = String::from_utf8(out).unwrap();
        assert!(
            g.contains("<name>t/w1</name>") && g.contains("<name>u/w1</name>"),
            "{g}"
        );
        // KML: a folder per walker, its line and its last known position.
        let mut out = Vec::new();
        let o = Some(Origin::parse("52,13,0,0").unwrap());
        export_team(&db.walks, db.teams, &[], TeamExport::Kml, o, &mut out).unwrap();
        let k = String::from_utf8(out).unwrap();
        assert_eq!(k.matches("<Folder>").count(), 2, "{k}");
        assert!(
            k.contains("<name>t/w1</name>") && k.contains("<LineString>"),
            "{k}"
        );
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_failed_write_leaves_the_next_line_whole() {
        let d = dir("full");
        let mut r = RecordFile::open(&d, "t").unwrap();
        r.swap_file_for_test(
            std::fs::OpenOptions::new()
                .append(true)
                .open("/dev/full")
                .unwrap(),
        );
        assert!(
            r.append("pdr/v1/t/w1/state", &state("w1", "t", 1, 1.0), 0.0, None)
                .is_err()
        );
        assert!(r.is_cut());
        std::fs::remove_dir_all(&d).unwrap();
    }
}
