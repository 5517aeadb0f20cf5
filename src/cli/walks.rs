//! Commands on a recorded walk: export, loops, plot, way.

use anyhow::Result;

use super::args::*;
use super::*;

/// `pdr export`.
pub(crate) fn export(a: ExportArgs) -> Result<()> {
    let ExportArgs {
        recording,
        format,
        output,
        origin,
        samples,
        config,
    } = a;
    use pdr::walk::export::{Options, export};
    let cfg = load_config(config.as_ref())?;
    let origin = origin_or_config(origin.as_deref(), &cfg)?;
    refuse_overwriting_inputs(&output, &recording)?;
    let opt = Options {
        origin,
        track_rate_hz: cfg.export.track_rate_hz,
        samples,
        origin_error: cfg.nav.uncertainty.typed_origin_error(),
    };
    // The walk is streamed: the track kept at the export's rate (the per-sample CSV is
    // written as the walk is navigated).
    let walk = if samples && format == pdr::walk::export::Format::Csv {
        pdr::walk::export::export_samples(&recording, &cfg.nav, &opt, &output)?
    } else {
        let walk = pdr::walk::Walk::load(&recording, &cfg.nav, Some(opt.track_rate_hz))?;
        export(&walk, format, &opt, &output)?;
        walk
    };
    let what = format!(
        "exported {} ({}, {}) to {}",
        recording.display(),
        count(walk.footfalls.len(), "footfall"),
        count(walk.marks.len(), "mark"),
        output.display()
    );
    // With `-o -` the export is the standard output: the note goes to standard error.
    if pdr::files::is_stdout(&output) {
        eprintln!("pdr: {what}");
    } else {
        say!("{what}");
    }
    Ok(())
}

/// `pdr loops`.
pub(crate) fn loops(a: LoopsArgs) -> Result<()> {
    let LoopsArgs {
        recordings,
        json,
        config,
    } = a;
    use pdr::walk::loops::{averages, format_loops, walk_loops};
    let cfg = load_config(config.as_ref())?;
    let mut rows = Vec::new();
    for r in &recordings {
        let walk = pdr::walk::Walk::load(r, &cfg.nav, Some(1.0))?;
        let found = walk_loops(&walk, 1.0);
        if let Some(t) = found.unpaired_mark_s {
            eprintln!(
                "note: {}: the mark at {t:.1} s has no partner: ignored",
                r.display()
            );
        }
        if found.loops.is_empty() {
            eprintln!(
                "note: {}: no loop: {}",
                r.display(),
                found.why_none(walk.marks.len())
            );
        }
        let loops = found.loops;
        let name = r.file_name().map_or_else(
            || r.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        for (k, l) in loops.into_iter().enumerate() {
            rows.push((format!("{name} #{}", k + 1), l));
        }
    }
    if rows.is_empty() {
        anyhow::bail!("no closed loop in the recordings given");
    }
    if json {
        let loops: Vec<_> = rows.iter().map(|(_, l)| l.clone()).collect();
        let (ea, er) = averages(&loops);
        let walks: Vec<_> = rows
            .iter()
            .map(|(n, l)| {
                let mut v = serde_json::to_value(l).unwrap_or_default();
                v["name"] = serde_json::Value::String(n.clone());
                v
            })
            .collect();
        say!(
            "{}",
            serde_json::json!({"loops": walks, "average_e_a_m": ea, "average_e_r_pct": er})
        );
    } else {
        say_raw!("{}", format_loops(&rows));
    }
    Ok(())
}

/// `pdr plot`.
pub(crate) fn plot(a: PlotArgs) -> Result<()> {
    let PlotArgs {
        recording,
        output,
        origin,
        config,
    } = a;
    let cfg = load_config(config.as_ref())?;
    refuse_overwriting_inputs(&output, &recording)?;
    let walk = pdr::walk::Walk::load(&recording, &cfg.nav, Some(pdr::walk::plot::TRACK_RATE_HZ))?;
    let origin = origin_or_config(origin.as_deref(), &cfg)?;
    pdr::walk::plot::plot(&walk, origin.as_ref(), &output)?;
    if pdr::files::is_stdout(&output) {
        eprintln!("pdr: plotted {} to standard output", recording.display());
    } else {
        say!("plotted {} to {}", recording.display(), output.display());
    }
    Ok(())
}

/// An output may not be the recording it is made from, nor the marks, loop table,
/// fixes or events beside it (by device and inode: another spelling or a hard link is
/// caught too).
fn refuse_overwriting_inputs(output: &std::path::Path, recording: &std::path::Path) -> Result<()> {
    let marks = pdr::walk::marks_path(recording);
    let loops = pdr::walk::loops_path(recording);
    let fixes = pdr::imu::gnss_log::gnss_path_for(recording);
    let events = pdr::imu::events_log::events_path_for(recording);
    pdr::files::refuse_input_as_output(output, &[recording, &marks, &loops, &fixes, &events])?;
    Ok(())
}

/// "1 loop", "2 loops".
pub(crate) fn count(n: usize, what: &str) -> String {
    if n == 1 {
        format!("1 {what}")
    } else {
        format!("{n} {what}s")
    }
}

/// `--origin` when given, else `export.origin` of the config.
fn origin_or_config(
    origin: Option<&str>,
    cfg: &AppConfig,
) -> Result<Option<pdr::walk::geo::Origin>> {
    match origin {
        Some(o) => Ok(Some(
            pdr::walk::geo::Origin::parse(o).map_err(|m| anyhow::anyhow!("--origin {m}"))?,
        )),
        None => Ok(cfg.export.origin()),
    }
}

/// `pdr way`.
pub(crate) fn way(a: WayArgs) -> Result<()> {
    let WayArgs {
        recording,
        at,
        from,
        legs,
        config,
        building,
    } = a;
    let cfg = load_config_building(config.as_ref(), building)?;
    let walk = pdr::walk::Walk::load(&recording, &cfg.nav, Some(1.0))?;
    if walk.footfalls.is_empty() {
        anyhow::bail!(
            "{}: no footfall: the walker never walked, there is no way back",
            recording.display()
        );
    }
    let start = pdr::way::start_of(&walk).t_s;
    let end = walk.track.last().map_or(start, |(t, _)| *t);
    let at_t = match at {
        Some(t) if t.is_finite() && (start..=end).contains(&t) => t,
        Some(t) => anyhow::bail!(
            "--at {t}: the walk runs from {start:.1} s to {end:.1} s of {}",
            recording.display()
        ),
        None => end,
    };
    let Some(entry) = pdr::way::entry_named(&walk, from.as_deref(), at_t) else {
        anyhow::bail!(
            "--from {}: no mark or check-in of that name before {at_t:.1} s in {}",
            pdr::files::printable(from.as_deref().unwrap_or_default()),
            recording.display()
        );
    };
    let way = pdr::way::way_back(&walk, entry, at_t);
    let what = from.as_deref().map_or("the start".to_string(), |n| {
        pdr::files::printable(n).into_owned()
    });
    let head = format!(
        "the way back from {at_t:.1} s (floor {}, known to +-{:.1} m, 95 %) to the entry \
         ({what}, floor {}): {:.0} m",
        way.here.floor, way.here.ce95_m, way.entry.floor, way.length_m
    );
    if legs {
        say!(
            "# pdr way {}: {head}; from the walker's heading then, turns to the left positive\nlegs = [",
            recording.display()
        );
        for l in &way.legs {
            say!("  {},", l.scenario());
        }
        say!("]");
    } else {
        say!("pdr way: {head}");
        for (k, line) in way.directions().iter().enumerate() {
            say!("  {:2}. {line}", k + 1);
        }
    }
    Ok(())
}
