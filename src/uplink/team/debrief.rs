//! The debrief: a command post's records read back, one walk per walker (its
//! sessions in order, each de-duplicated by seq), and the team's walks exported as
//! GPX or GeoJSON.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::uplink::{StateMessage, StatusMessage};
use crate::walk::geo::Origin;

/// One walker's recorded walk: its messages, de-duplicated, in order.
#[derive(Debug, Clone)]
pub struct RecordedWalk {
    pub walker: String,
    /// Sessions in the order they began, each its messages by seq.
    pub sessions: Vec<(String, Vec<StateMessage>)>,
    pub origin: Option<Origin>,
}

/// Reads a command post's records (`team-*.jsonl` in `dir`).
pub fn read_records(dir: &Path) -> Result<Vec<RecordedWalk>, String> {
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
    let mut by: BTreeMap<String, BTreeMap<String, BTreeMap<u64, StateMessage>>> = BTreeMap::new();
    let mut origins: BTreeMap<String, Origin> = BTreeMap::new();
    for f in files {
        // Streamed a line at a time: a long team session's record may be large.
        let file = crate::files::open_regular(&f).map_err(|e| format!("{}: {e}", f.display()))?;
        let mut lines = crate::imu::lines::LineReader::new(std::io::BufReader::new(file), &f);
        while lines.next_line().map_err(|e| e.to_string())?.is_some() {
            let line = lines.current();
            if line.iter().all(u8::is_ascii_whitespace) {
                continue;
            }
            let v: serde_json::Value = serde_json::from_slice(line)
                .map_err(|e| format!("{}:{}: {e}", f.display(), lines.line_number()))?;
            let topic = v["topic"].as_str().unwrap_or_default();
            if topic.ends_with("/status") {
                if let Ok(s) = serde_json::from_value::<StatusMessage>(v["message"].clone())
                    && let Some(o) = s.origin.as_deref().and_then(|o| Origin::parse(o).ok())
                {
                    origins.insert(s.walker, o);
                }
                continue;
            }
            let Ok(m) = serde_json::from_value::<StateMessage>(v["message"].clone()) else {
                continue;
            };
            by.entry(m.walker.clone())
                .or_default()
                .entry(m.session.clone())
                .or_default()
                .insert(m.seq, m);
        }
    }
    Ok(by
        .into_iter()
        .map(|(walker, sessions)| {
            let mut s: Vec<(String, Vec<StateMessage>)> = sessions
                .into_iter()
                .map(|(k, m)| (k, m.into_values().collect()))
                .collect();
            s.sort_by(|a, b| {
                let t = |x: &(String, Vec<StateMessage>)| {
                    x.1.first().map(|m| m.t_utc.clone()).unwrap_or_default()
                };
                t(a).cmp(&t(b))
            });
            RecordedWalk {
                origin: origins.get(&walker).copied(),
                walker,
                sessions: s,
            }
        })
        .collect())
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
    geojson: bool,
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
            missing.push(w.walker.clone());
        }
    }
    if !missing.is_empty() {
        return Err(format!(
            "walker {} sent local positions only: give --origin LAT,LON,ALT_M,HEADING_DEG (the shared start)",
            missing.join(", ")
        ));
    }
    let io = |e: std::io::Error| e.to_string();
    if geojson {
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
    for w in walks {
        let o = origin.or(w.origin);
        s.push_str(&format!(
            "  <trk>\n    <name>{}</name>\n",
            crate::walk::export::xml_escape(&w.walker)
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
