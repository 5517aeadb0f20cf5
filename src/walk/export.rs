//! Exports: the local-frame GPX-like file (schema `assets/schema/pdr-local-1.xsd`),
//! GPX 1.1 through an origin, CSV (`super::csv`) and GeoJSON. All writes are atomic.

pub use super::csv::export_samples;

use std::fmt::Write as _;
use std::io::Write;
use std::path::Path;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::geo::Origin;
use super::track::{Ctx, track_points};
use super::{Walk, WalkError, write_output};
use crate::nav::validate::{Invalid, check_range};

pub const LOCAL_NS: &str = "urn:pdr:local:1";

/// What an export writes (`pdr export -f`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// The local-frame GPX-like XML (x, y, z in metres from the start).
    Local,
    /// GPX 1.1 (needs an origin).
    Gpx,
    /// A row per footfall (or per sample with --samples).
    Csv,
    /// GeoJSON (needs an origin).
    #[value(name = "geojson")]
    GeoJson,
    /// KML 2.2 for ATAK and Google Earth (needs an origin).
    Kml,
}

/// `[export]` in the config file.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExportConfig {
    /// "LAT,LON,ALT_M,HEADING_DEG" of the walk's start (heading: bearing of the local x
    /// axis, clockwise from north); empty: none (GPX and GeoJSON then need --origin).
    pub origin: String,
    /// Track points per second in the exported track (the footfalls are all kept).
    pub track_rate_hz: f64,
}

impl Default for ExportConfig {
    fn default() -> Self {
        Self {
            origin: String::new(),
            track_rate_hz: 10.0,
        }
    }
}

impl ExportConfig {
    pub fn validate(&self) -> Result<(), Invalid> {
        if !self.origin.is_empty() {
            Origin::parse(&self.origin).map_err(|m| Invalid::new("export.origin", m))?;
        }
        check_range("export.track_rate_hz", self.track_rate_hz, 0.001..=1000.0)
    }

    pub fn origin(&self) -> Option<Origin> {
        Origin::parse(&self.origin).ok()
    }
}

pub use super::options::Options;

pub const NO_ORIGIN: &str = "needs an origin: give --origin LAT,LON,ALT_M,HEADING_DEG (the \
start's latitude and longitude in degrees, its altitude in metres, and the bearing the walker \
faced at the start in degrees clockwise from north), or set export.origin in the config; a walk \
recorded with a GNSS receiver (--gnss) places itself once it has walked far enough under open sky";

use super::xml::esc;
pub use super::xml::xml_escape;

fn write_local(w: &Walk, opt: &Options, out: &mut dyn Write) -> std::io::Result<()> {
    let c = Ctx::new(w);
    let sn = &w.final_state;
    let d = &sn.drift;
    let mut s = String::with_capacity(64 * 1024);
    let _ = writeln!(s, "<?xml version=\"1.0\" encoding=\"UTF-8\"?>");
    let _ = writeln!(
        s,
        "<pdrtrack xmlns=\"{LOCAL_NS}\" version=\"1\" creator=\"pdr {}\">",
        env!("CARGO_PKG_VERSION")
    );
    let _ = writeln!(s, "  <metadata>");
    let _ = writeln!(
        s,
        "    <name>{}</name>",
        esc(&w.recording.display().to_string())
    );
    if let Some(t) = w.started_utc() {
        let _ = writeln!(s, "    <time>{}</time>", esc(t));
    }
    let _ = writeln!(
        s,
        "    <device sensor=\"{}\" source=\"{}\" rate_hz=\"{}\"/>",
        esc(&w.header.sensor),
        esc(&w.header.source),
        w.header.rate_hz
    );
    let _ = writeln!(s, "    <calibration>{}</calibration>", esc(&w.calibration));
    let _ = writeln!(
        s,
        "    <frame>metres from the start: x along the initial heading, y to its left, z up</frame>"
    );
    let _ = writeln!(
        s,
        "    <summary steps=\"{}\" distance_m=\"{:.3}\" distance_3d_m=\"{:.3}\" duration_s=\"{:.3}\" samples=\"{}\"/>",
        sn.steps,
        sn.distance_m,
        sn.distance_3d_m,
        sn.t_s - sn.start_t_s,
        w.samples
    );
    let _ = writeln!(
        s,
        "    <drift t_s=\"{:.3}\" heading_sigma_deg=\"{:.4}\" position_sigma_m=\"{:.4}\" gyro_bias_deg_s=\"{:.5} {:.5} {:.5}\" since_bias_update_s=\"{:.1}\"{}/>",
        sn.t_s,
        d.heading_sigma_rad.to_degrees(),
        d.position_sigma_m,
        d.gyro_bias_rps[0].to_degrees(),
        d.gyro_bias_rps[1].to_degrees(),
        d.gyro_bias_rps[2].to_degrees(),
        d.since_bias_update_s,
        d.unreliable.map_or(String::new(), |u| format!(
            " unreliable=\"{}\"",
            esc(&u.to_string())
        ))
    );
    let _ = writeln!(s, "  </metadata>");
    for (k, m) in w.marks.iter().enumerate() {
        let p = c.rel(&w.position_at(m.t_s));
        let _ = writeln!(
            s,
            "  <wpt x=\"{:.4}\" y=\"{:.4}\" z=\"{:.4}\" t_s=\"{:.3}\">",
            p.x, p.y, p.z, m.t_s
        );
        if let Some(t) = c.time(m.t_s) {
            let _ = writeln!(s, "    <time>{t}</time>");
        }
        let _ = writeln!(s, "    <name>M{}</name>", k + 1);
        if !m.label.is_empty() {
            let _ = writeln!(s, "    <desc>{}</desc>", esc(&m.label));
        }
        let _ = writeln!(s, "  </wpt>");
    }
    // The walker's alarms, the post's orders and the answers, where and when.
    for (e, name) in w.event_points() {
        let p = c.rel(&w.position_at(e.t_s));
        let _ = writeln!(
            s,
            "  <wpt x=\"{:.4}\" y=\"{:.4}\" z=\"{:.4}\" t_s=\"{:.3}\" kind=\"{}\">",
            p.x,
            p.y,
            p.z,
            e.t_s,
            e.kind.name()
        );
        if let Some(t) = c.time(e.t_s) {
            let _ = writeln!(s, "    <time>{t}</time>");
        }
        let _ = writeln!(s, "    <name>{}</name>\n  </wpt>", esc(&name));
    }
    let _ = writeln!(s, "  <trk>\n    <name>track</name>\n    <trkseg>");
    for (t, p) in w.thinned(opt.track_rate_hz) {
        let p = c.rel(&p);
        match c.time(t) {
            Some(ts) => {
                let _ = writeln!(
                    s,
                    "      <trkpt x=\"{:.4}\" y=\"{:.4}\" z=\"{:.4}\" t_s=\"{t:.3}\"><time>{ts}</time></trkpt>",
                    p.x, p.y, p.z
                );
            }
            None => {
                let _ = writeln!(
                    s,
                    "      <trkpt x=\"{:.4}\" y=\"{:.4}\" z=\"{:.4}\" t_s=\"{t:.3}\"/>",
                    p.x, p.y, p.z
                );
            }
        }
        if s.len() > 48 * 1024 {
            out.write_all(s.as_bytes())?;
            s.clear();
        }
    }
    let _ = writeln!(s, "    </trkseg>\n  </trk>\n  <footfalls>");
    for f in &w.footfalls {
        let p = c.rel(&f.position_n);
        let _ = writeln!(
            s,
            "    <fp step=\"{}\" t_s=\"{:.3}\" x=\"{:.4}\" y=\"{:.4}\" z=\"{:.4}\" stride_m=\"{:.4}\" motion=\"{}\" floor=\"{}\" ce95_m=\"{:.3}\" le95_m=\"{:.3}\"/>",
            f.step,
            f.t_s,
            p.x,
            p.y,
            p.z,
            f.stride_length_m,
            f.motion,
            f.floor,
            f.uncertainty.ce95_m(),
            f.uncertainty.le95_m()
        );
    }
    let _ = writeln!(s, "  </footfalls>\n</pdrtrack>");
    out.write_all(s.as_bytes())
}

fn write_gpx(w: &Walk, opt: &Options, o: &Origin, out: &mut dyn Write) -> std::io::Result<()> {
    let c = Ctx::new(w);
    let mut s = String::with_capacity(64 * 1024);
    let _ = writeln!(s, "<?xml version=\"1.0\" encoding=\"UTF-8\"?>");
    let _ = writeln!(
        s,
        "<gpx version=\"1.1\" creator=\"pdr {}\" xmlns=\"http://www.topografix.com/GPX/1/1\" xmlns:pdr=\"{LOCAL_NS}\" xmlns:xsi=\"http://www.w3.org/2001/XMLSchema-instance\" xsi:schemaLocation=\"http://www.topografix.com/GPX/1/1 http://www.topografix.com/GPX/1/1/gpx.xsd\">",
        env!("CARGO_PKG_VERSION")
    );
    let _ = writeln!(s, "  <metadata>");
    let _ = writeln!(
        s,
        "    <name>{}</name>",
        esc(&w.recording.display().to_string())
    );
    let _ = writeln!(
        s,
        "    <desc>pdr dead reckoning from {}, placed at {:.7},{:.7} facing {:.1} deg; {} steps, {:.1} m</desc>",
        esc(&w.header.sensor),
        o.lat_deg,
        o.lon_deg,
        o.heading_deg,
        w.final_state.steps,
        w.final_state.distance_m
    );
    match w.started_utc() {
        Some(t) => {
            let _ = writeln!(s, "    <time>{}</time>", esc(t));
        }
        None => {
            let _ = writeln!(
                s,
                "    <keywords>no start time: the points carry the recording's clock as pdr:local t_s (seconds from its start), not a time</keywords>"
            );
        }
    }
    let _ = writeln!(s, "  </metadata>");
    let point = |s: &mut String,
                 tag: &str,
                 indent: &str,
                 t_s: f64,
                 p: &Vector3<f64>,
                 name: Option<&str>,
                 floor: Option<i32>,
                 u: Option<&crate::nav::Uncertainty>| {
        let (lat, lon, h) = o.geodetic(p);
        let _ = write!(
            s,
            "{indent}<{tag} lat=\"{lat:.9}\" lon=\"{lon:.9}\"><ele>{h:.3}</ele>"
        );
        if let Some(ts) = c.time(t_s) {
            let _ = write!(s, "<time>{ts}</time>");
        }
        // A waypoint's name is its label; a track point's "name" is its step number,
        // kept in the extension (a footfall).
        let step = match name {
            Some(n) if tag == "wpt" => {
                let _ = write!(s, "<name>{}</name>", esc(n));
                String::new()
            }
            Some(n) => format!(" step=\"{}\"", esc(n)),
            None => String::new(),
        };
        // A footfall's extension carries its floor and its honest 95 % radius (on the
        // earth: the origin's error in it) too.
        let floor = floor.map(|f| format!(" floor=\"{f}\"")).unwrap_or_default();
        let ce = u
            .map(|u| {
                let u = opt.uncertainty(u);
                format!(" ce95_m=\"{:.3}\" le95_m=\"{:.3}\"", u.ce95_m(), u.le95_m())
            })
            .unwrap_or_default();
        let _ = writeln!(
            s,
            "<extensions><pdr:local x=\"{:.4}\" y=\"{:.4}\" z=\"{:.4}\" t_s=\"{t_s:.3}\"{step}{floor}{ce}/></extensions></{tag}>",
            p.x, p.y, p.z
        );
    };
    for (k, m) in w.marks.iter().enumerate() {
        let p = c.rel(&w.position_at(m.t_s));
        point(
            &mut s,
            "wpt",
            "  ",
            m.t_s,
            &p,
            Some(&format!("M{}", k + 1)),
            None,
            None,
        );
    }
    for (e, name) in w.event_points() {
        let p = c.rel(&w.position_at(e.t_s));
        point(&mut s, "wpt", "  ", e.t_s, &p, Some(&name), None, None);
    }
    // One track: the thinned path with the footfalls in time order among its points
    // (a footfall point carries its step number), so viewers draw the walk once.
    let _ = writeln!(s, "  <trk>\n    <name>track</name>\n    <trkseg>");
    for tp in track_points(w, opt.track_rate_hz) {
        let step = tp.step.map(|n| n.to_string());
        point(
            &mut s,
            "trkpt",
            "      ",
            tp.t_s,
            &c.rel(&tp.p),
            step.as_deref(),
            tp.floor,
            tp.uncertainty.as_ref(),
        );
        if s.len() > 48 * 1024 {
            out.write_all(s.as_bytes())?;
            s.clear();
        }
    }
    let _ = writeln!(s, "    </trkseg>\n  </trk>\n</gpx>");
    out.write_all(s.as_bytes())
}

fn write_geojson(w: &Walk, opt: &Options, o: &Origin, out: &mut dyn Write) -> std::io::Result<()> {
    use serde_json::json;
    let c = Ctx::new(w);
    let ll = |p: &Vector3<f64>| {
        let (lat, lon, h) = o.geodetic(&c.rel(p));
        json!([
            (lon * 1e9).round() / 1e9,
            (lat * 1e9).round() / 1e9,
            (h * 1e3).round() / 1e3
        ])
    };
    let track: Vec<_> = w
        .thinned(opt.track_rate_hz)
        .iter()
        .map(|(_, p)| ll(p))
        .collect();
    let mut features = vec![json!({
        "type": "Feature",
        "geometry": { "type": "LineString", "coordinates": track },
        "properties": {
            "name": "track",
            "steps": w.final_state.steps,
            "distance_m": w.final_state.distance_m,
            "position_sigma_m": w.final_state.drift.position_sigma_m,
            "heading_sigma_deg": w.final_state.drift.heading_sigma_rad.to_degrees(),
        }
    })];
    for f in &w.footfalls {
        let p = c.rel(&f.position_n);
        let u = opt.uncertainty(&f.uncertainty);
        features.push(json!({
            "type": "Feature",
            "geometry": { "type": "Point", "coordinates": ll(&f.position_n) },
            "properties": { "kind": "footfall", "step": f.step, "t_s": f.t_s,
                            "x_m": p.x, "y_m": p.y, "z_m": p.z, "stride_m": f.stride_length_m,
                            "motion": f.motion.name(), "floor": f.floor,
                            "ce95_m": (u.ce95_m() * 1e3).round() / 1e3,
                            "le95_m": (u.le95_m() * 1e3).round() / 1e3 }
        }));
    }
    for (k, m) in w.marks.iter().enumerate() {
        features.push(json!({
            "type": "Feature",
            "geometry": { "type": "Point", "coordinates": ll(&w.position_at(m.t_s)) },
            "properties": { "kind": "mark", "name": format!("M{}", k + 1), "label": m.label, "t_s": m.t_s }
        }));
    }
    for (e, name) in w.event_points() {
        features.push(json!({
            "type": "Feature",
            "geometry": { "type": "Point", "coordinates": ll(&w.position_at(e.t_s)) },
            "properties": { "kind": e.kind.name(), "name": name, "t_s": e.t_s,
                            "time_utc": c.time(e.t_s) }
        }));
    }
    let doc = json!({ "type": "FeatureCollection", "features": features });
    serde_json::to_writer(&mut *out, &doc).map_err(std::io::Error::other)?;
    out.write_all(b"\n")
}

/// Exports a walk to `path` in `format` (atomically). Without an origin given, the
/// walk's own geo-reference (fitted from its GNSS fixes) places it, when it has one.
pub fn export(w: &Walk, format: Format, opt: &Options, path: &Path) -> Result<(), WalkError> {
    let opt = &match (opt.origin, w.georef()) {
        (None, Some(g)) => Options {
            origin: Some(g.origin),
            origin_error: (g.position_sigma_m, g.heading_sigma_deg.to_radians()),
            ..*opt
        },
        _ => *opt,
    };
    let need_origin = |what: &str| WalkError::File {
        path: path.to_path_buf(),
        message: format!("{what} {NO_ORIGIN}"),
    };
    match format {
        Format::Local => write_output(path, |o| write_local(w, opt, o)),
        Format::Csv => write_output(path, |o| super::csv::write_csv(w, opt, o)),
        Format::Gpx => {
            let org = opt
                .origin
                .ok_or_else(|| need_origin("GPX (WGS84 latitude and longitude)"))?;
            write_output(path, |o| write_gpx(w, opt, &org, o))
        }
        Format::GeoJson => {
            let org = opt
                .origin
                .ok_or_else(|| need_origin("GeoJSON (WGS84 longitude and latitude)"))?;
            write_output(path, |o| write_geojson(w, opt, &org, o))
        }
        Format::Kml => {
            let org = opt
                .origin
                .ok_or_else(|| need_origin("KML (WGS84 longitude and latitude)"))?;
            write_output(path, |o| {
                super::kml::write_kml(w, opt.track_rate_hz, &org, o)
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::walk::time::{iso_ms, parse_iso};

    #[test]
    fn iso_round_trip() {
        let t = parse_iso("2026-12-14T12:00:00Z").unwrap();
        assert_eq!(t, 1_797_249_600.0);
        assert_eq!(iso_ms(t + 1.25), "2026-12-14T12:00:01.250Z");
        assert!(parse_iso("yesterday").is_none());
    }
}
