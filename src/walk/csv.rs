//! The CSV exports: a row per footfall (with the walker's events as rows of their own),
//! or per sample, streamed.

use std::fmt::Write as _;
use std::io::Write;
use std::path::Path;

use nalgebra::Vector3;

use super::options::Options;
use super::time::parse_iso;
use super::track::Ctx;
use super::{Walk, WalkError, write_output};

/// The header of the per-sample CSV.
fn samples_head(opt: &Options) -> String {
    let geo_head = if opt.origin.is_some() {
        ",lat_deg,lon_deg,alt_m"
    } else {
        ""
    };
    format!("t_s,time_utc,x_m,y_m,z_m{geo_head}")
}

/// One row of the per-sample CSV: `p` relative to the start.
fn sample_row(s: &mut String, t: f64, p: &Vector3<f64>, c: &Ctx, opt: &Options) {
    let _ = write!(
        s,
        "{t:.5},{},{:.4},{:.4},{:.4}",
        c.time(t).unwrap_or_default(),
        p.x,
        p.y,
        p.z
    );
    if let Some(o) = opt.origin {
        let (lat, lon, h) = o.geodetic(p);
        let _ = write!(s, ",{lat:.9},{lon:.9},{h:.3}");
    }
    s.push('\n');
}

/// The per-sample CSV (`pdr export -f csv --samples`), streamed: each navigated
/// position is written as it comes, so a walk of any length exports in the same memory.
/// Returns the walk (its track thinned).
pub fn export_samples(
    recording: &Path,
    nav: &crate::nav::NavConfig,
    opt: &Options,
    path: &Path,
) -> Result<Walk, WalkError> {
    let (header, _) = crate::imu::open_any(recording)?;
    let t0 = header
        .extra
        .iter()
        .find(|(k, _)| k == "started")
        .and_then(|(_, v)| parse_iso(v));
    let mut walk = None;
    let mut failed = None;
    let written = write_output(path, |out| {
        let mut s = String::with_capacity(64 * 1024);
        let _ = writeln!(s, "{}", samples_head(opt));
        let mut ctx: Option<Ctx> = None;
        let mut write_err: Option<std::io::Error> = None;
        let loaded = Walk::load_each(recording, nav, Some(opt.track_rate_hz), &mut |t, p| {
            if write_err.is_some() {
                return;
            }
            let c = ctx.get_or_insert(Ctx { t0, origin_xyz: *p });
            sample_row(&mut s, t, &c.rel(p), c, opt);
            if s.len() > 48 * 1024 {
                if let Err(e) = out.write_all(s.as_bytes()) {
                    write_err = Some(e);
                }
                s.clear();
            }
        });
        match loaded {
            Ok(w) => walk = Some(w),
            Err(e) => {
                failed = Some(e);
                return Err(std::io::Error::other("the walk could not be navigated"));
            }
        }
        if let Some(e) = write_err {
            return Err(e);
        }
        out.write_all(s.as_bytes())
    });
    if let Some(e) = failed {
        return Err(e);
    }
    written?;
    walk.ok_or_else(|| WalkError::File {
        path: recording.to_path_buf(),
        message: "not navigated".into(),
    })
}

pub(super) fn write_csv(w: &Walk, opt: &Options, out: &mut dyn Write) -> std::io::Result<()> {
    let c = Ctx::new(w);
    let geo = |p: &Vector3<f64>| {
        opt.origin
            .map(|o| {
                let (lat, lon, h) = o.geodetic(p);
                format!(",{lat:.9},{lon:.9},{h:.3}")
            })
            .unwrap_or_default()
    };
    let geo_head = if opt.origin.is_some() {
        ",lat_deg,lon_deg,alt_m"
    } else {
        ""
    };
    let mut s = String::new();
    if opt.samples {
        let _ = writeln!(s, "{}", samples_head(opt));
        for (t, p) in &w.track {
            sample_row(&mut s, *t, &c.rel(p), &c, opt);
            if s.len() > 48 * 1024 {
                out.write_all(s.as_bytes())?;
                s.clear();
            }
        }
    } else {
        let _ = writeln!(
            s,
            "step,t_s,time_utc,x_m,y_m,z_m,stride_m,stride_time_s,distance_m,motion,floor,ce95_m,le95_m{geo_head},event"
        );
        let mut dist = 0.0;
        // The walker's events are rows of their own among the footfalls, in time
        // order: no step or stride, the distance walked so far, the event named last.
        let mut events = w.event_points().peekable();
        let mut floor = 0;
        for f in w.footfalls.iter().map(Some).chain(std::iter::once(None)) {
            while let Some((e, name)) = events.next_if(|(e, _)| f.is_none_or(|f| e.t_s < f.t_s)) {
                let p = c.rel(&w.position_at(e.t_s));
                let _ = writeln!(
                    s,
                    ",{:.3},{},{:.4},{:.4},{:.4},,,{dist:.3},,{floor},,{},{}",
                    e.t_s,
                    c.time(e.t_s).unwrap_or_default(),
                    p.x,
                    p.y,
                    p.z,
                    geo(&p),
                    name.replace([',', '\n'], " ")
                );
            }
            let Some(f) = f else { break };
            floor = f.floor;
            dist += f.stride_length_m;
            let p = c.rel(&f.position_n);
            let _ = writeln!(
                s,
                "{},{:.3},{},{:.4},{:.4},{:.4},{:.4},{:.3},{:.3},{},{},{:.3},{:.3}{},",
                f.step,
                f.t_s,
                c.time(f.t_s).unwrap_or_default(),
                p.x,
                p.y,
                p.z,
                f.stride_length_m,
                f.stride_time_s,
                dist,
                f.motion,
                f.floor,
                opt.uncertainty(&f.uncertainty).ce95_m(),
                opt.uncertainty(&f.uncertainty).le95_m(),
                geo(&p)
            );
        }
    }
    out.write_all(s.as_bytes())
}
