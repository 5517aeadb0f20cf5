//! KML 2.2 as ATAK imports it (and Google Earth shows it): a `LineString` for the track,
//! `Placemark`s for the start, the end and the marks. No `gx:Track` (ATAK does not read
//! it); coordinates are `lon,lat,height` with the height above the ellipsoid
//! (`altitudeMode` absolute).

use std::fmt::Write as _;

use super::Walk;
use super::geo::Origin;
use super::track::{Ctx, track_points};
use super::xml::xml_escape;

/// The document's head: KML 2.2 with a style for the track and one for points.
pub fn head(name: &str, desc: &str) -> String {
    let mut s = String::new();
    s.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    s.push_str("<kml xmlns=\"http://www.opengis.net/kml/2.2\">\n<Document>\n");
    let _ = writeln!(s, "  <name>{}</name>", xml_escape(name));
    let _ = writeln!(s, "  <description>{}</description>", xml_escape(desc));
    s.push_str("  <Style id=\"track\"><LineStyle><color>ff00a5ff</color><width>3</width></LineStyle></Style>\n");
    s
}

/// The document's tail.
pub const TAIL: &str = "</Document>\n</kml>\n";

/// A point placemark.
pub fn placemark(
    s: &mut String,
    indent: &str,
    name: &str,
    desc: &str,
    (lat, lon, h): (f64, f64, f64),
) {
    let _ = writeln!(
        s,
        "{indent}<Placemark><name>{}</name><description>{}</description><Point><altitudeMode>absolute</altitudeMode><coordinates>{lon:.9},{lat:.9},{h:.3}</coordinates></Point></Placemark>",
        xml_escape(name),
        xml_escape(desc)
    );
}

/// A line placemark through `points` (lat, lon, height).
pub fn line(s: &mut String, indent: &str, name: &str, desc: &str, points: &[(f64, f64, f64)]) {
    let _ = write!(
        s,
        "{indent}<Placemark><name>{}</name><description>{}</description><styleUrl>#track</styleUrl><LineString><tessellate>1</tessellate><altitudeMode>absolute</altitudeMode><coordinates>",
        xml_escape(name),
        xml_escape(desc)
    );
    for (k, (lat, lon, h)) in points.iter().enumerate() {
        if k > 0 {
            s.push(' ');
        }
        let _ = write!(s, "{lon:.9},{lat:.9},{h:.3}");
    }
    s.push_str("</coordinates></LineString></Placemark>\n");
}

/// A walk as KML through its origin: the track (the thinned path with every footfall
/// among its points), the start, the end and the marks.
pub fn write_kml(
    w: &Walk,
    track_rate_hz: f64,
    o: &Origin,
    out: &mut dyn std::io::Write,
) -> std::io::Result<()> {
    let c = Ctx::new(w);
    // Named as a user names the walk: the recording's file name, not its whole path.
    let name = w.recording.file_stem().map_or_else(
        || "pdr walk".to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    let desc = format!(
        "pdr dead reckoning from {}, placed at {:.7},{:.7} facing {:.1} deg; {} steps, {:.1} m{}",
        w.header.sensor,
        o.lat_deg,
        o.lon_deg,
        o.heading_deg,
        w.final_state.steps,
        w.final_state.distance_m,
        w.started_utc()
            .map_or(String::new(), |t| format!("; started {t}"))
    );
    let mut s = head(&name, &desc);
    let pts: Vec<(f64, f64, f64)> = track_points(w, track_rate_hz)
        .iter()
        .map(|tp| o.geodetic(&c.rel(&tp.p)))
        .collect();
    line(&mut s, "  ", "track", &desc, &pts);
    if let (Some(first), Some(last)) = (pts.first(), pts.last()) {
        placemark(&mut s, "  ", "start", "where the walk started", *first);
        placemark(
            &mut s,
            "  ",
            "end",
            &format!(
                "{} steps, {:.1} m, floor {}",
                w.final_state.steps, w.final_state.distance_m, w.final_state.floor
            ),
            *last,
        );
    }
    for (k, m) in w.marks.iter().enumerate() {
        let p = o.geodetic(&c.rel(&w.position_at(m.t_s)));
        let desc = format!(
            "at {:.1} s{}",
            m.t_s,
            if m.label.is_empty() {
                String::new()
            } else {
                format!(": {}", m.label)
            }
        );
        placemark(&mut s, "  ", &format!("M{}", k + 1), &desc, p);
    }
    for (e, name) in w.event_points() {
        let p = o.geodetic(&c.rel(&w.position_at(e.t_s)));
        let when = c.time(e.t_s).unwrap_or_else(|| format!("{:.1} s", e.t_s));
        placemark(&mut s, "  ", &name, &format!("at {when}"), p);
    }
    s.push_str(TAIL);
    out.write_all(s.as_bytes())
}
