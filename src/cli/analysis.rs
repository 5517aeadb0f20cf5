//! Commands that score, simulate and characterise: eval, simulate, paper, allan,
//! calibrate.

use anyhow::{Context, Result};
use pdr::eval::{evaluate_manifest, format_table};
use pdr::imu::Manifest;

use super::args::*;
use super::*;

/// `pdr eval`.
pub(crate) fn eval(a: EvalArgs) -> Result<()> {
    let EvalArgs {
        manifest,
        json,
        filter,
        allow_outside,
        config,
        building,
        check_ins,
    } = a;
    let cfg = load_config_building(config.as_ref(), building)?;
    let re = filter_regex(filter.as_deref())?;
    let mut m = Manifest::load(&manifest)?;
    m.allow_outside = allow_outside;
    if let Some(r) = &re
        && !m.recordings.iter().any(|s| r.is_match(&s.name))
    {
        anyhow::bail!(
            "--filter {:?} matches no recording of {} (they are: {})",
            r.as_str(),
            manifest.display(),
            m.recordings
                .iter()
                .map(|s| s.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let rep = evaluate_manifest(&m, &cfg.nav, re.as_ref(), check_ins)?;
    for r in &rep.recordings {
        if let Some(e) = &r.error {
            eprintln!("pdr: {}: FAILED: {e}", r.name);
        }
    }
    emit(json, &rep, format_table)
}

/// `pdr simulate`.
pub(crate) fn simulate(a: SimulateArgs) -> Result<()> {
    let SimulateArgs {
        scenario,
        output,
        seed,
    } = a;
    let sc = pdr::sim::Scenario::load(&scenario)?;
    let walk = sc.simulate(seed);
    let out = pdr::sim::output::write_sim_dir(&walk, &output)
        .with_context(|| format!("cannot write the walk to {}", output.display()))?;
    say!(
        "{}: {:.0} s, {} strides, {:.1} m ({}), {} samples at {} Hz, sensor {}{}",
        sc.name,
        walk.motion.duration_s(),
        walk.motion.strides().len(),
        walk.motion.path_length_m(),
        if walk.closed {
            "closed loop"
        } else {
            "open path"
        },
        walk.samples.len(),
        sc.rate_hz,
        sc.sensor.name,
        if walk.saturated_samples > 0 {
            format!(", {} saturated samples", walk.saturated_samples)
        } else {
            String::new()
        }
    );
    say!("wrote {}", out.recording.display());
    if let Some(g) = &out.gnss {
        say!("wrote {} ({} GNSS fixes)", g.display(), walk.fixes.len());
    }
    say!("wrote {}", out.manifest.display());
    Ok(())
}

/// `pdr paper`.
pub(crate) fn paper(a: PaperArgs) -> Result<()> {
    let PaperArgs {
        json,
        config,
        sensor,
        filter,
        building,
        gnss,
    } = a;
    let cfg = load_config_building(config.as_ref(), building)?;
    let profile = sensor
        .as_deref()
        .map(|n| {
            pdr::sim::SensorProfile::by_name(n).with_context(|| {
                format!(
                    "--sensor {n:?} is not one of {}",
                    pdr::sim::sensor::PROFILE_NAMES.join(", ")
                )
            })
        })
        .transpose()?;
    let re = filter_regex(filter.as_deref())?;
    let tables: Vec<_> = pdr::sim::paper::TABLES
        .iter()
        .filter(|t| re.as_ref().is_none_or(|r| r.is_match(t.name)))
        .cloned()
        .collect();
    if tables.is_empty() {
        anyhow::bail!(
            "--filter {:?} matches no table (they are: {})",
            filter.unwrap_or_default(),
            pdr::sim::paper::TABLES
                .iter()
                .map(|t| t.name)
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let rep = pdr::sim::paper::run_paper_with(&tables, &cfg.nav, profile.as_ref(), gnss)?;
    emit(json, &rep, pdr::sim::paper::format_paper)
}

/// `pdr allan`.
pub(crate) fn allan(a: AllanArgs) -> Result<()> {
    let AllanArgs {
        recording,
        json,
        plot,
    } = a;
    let r = pdr::calib::characterise_file(&recording)?;
    if let Some(p) = &plot {
        use pdr::walk::plot::{Series, plot_loglog};
        let mut series = Vec::new();
        for (k, g) in r.gyro.iter().enumerate() {
            series.push(Series {
                label: format!("gyro {} deg/h", g.axis),
                points: g
                    .curve
                    .iter()
                    .map(|c| (c.tau_s, c.adev.to_degrees() * 3600.0))
                    .collect(),
                color: k,
            });
        }
        for (k, a) in r.accel.iter().enumerate() {
            series.push(Series {
                label: format!("accel {} mg", a.axis),
                points: a
                    .curve
                    .iter()
                    .map(|c| (c.tau_s, c.adev / pdr::nav::STANDARD_GRAVITY * 1000.0))
                    .collect(),
                color: 3 + k,
            });
        }
        plot_loglog(
            &series,
            &format!("Allan deviation: {}", recording.display()),
            "cluster time tau [s]",
            "Allan deviation: gyro [deg/h], accel [mg]",
            p,
        )?;
        // Said where it does not mix with the report (which may be JSON on stdout).
        eprintln!("pdr: plotted the Allan curves to {}", p.display());
    }
    emit(json, &r, |r| {
        format!(
            "{}\n{}",
            pdr::calib::format_report(r),
            pdr::calib::report_toml(r)
        )
    })
}

/// `pdr import`.
pub(crate) fn import(a: ImportArgs) -> Result<()> {
    let ImportArgs {
        manifest,
        name,
        output,
        allow_outside,
    } = a;
    let done =
        pdr::imu::convert::import_manifest(&manifest, name.as_deref(), allow_outside, &output)?;
    for c in &done {
        let s = &c.stats;
        let mut notes = Vec::new();
        if s.truncated > 0 {
            notes.push(format!("{} truncated rows skipped", s.truncated));
        }
        if s.backwards > 0 {
            notes.push(format!("{} rows with time going back dropped", s.backwards));
        }
        let notes = if notes.is_empty() {
            String::new()
        } else {
            format!(" ({})", notes.join(", "))
        };
        say!(
            "{}: {} samples -> {}{notes}",
            c.name,
            s.rows,
            c.file.display()
        );
    }
    say!(
        "wrote {} recordings and {}; evaluate with pdr eval {}",
        done.len(),
        output.join("manifest.toml").display(),
        output.join("manifest.toml").display()
    );
    Ok(())
}

/// `pdr calibrate`.
pub(crate) fn calibrate(a: CalibrateArgs) -> Result<()> {
    let CalibrateArgs { what } = a;
    match what {
        CalibrateCmd::Poses { recording, json } => {
            use pdr::calib::fit::{find_poses, fit_poses, pose_toml};
            let (h, rec) = pdr::imu::read_recording(&recording)?;
            let poses = find_poses(&rec.samples, h.rate_hz, 3.0);
            let f = fit_poses(&poses, pdr::nav::STANDARD_GRAVITY)
                .map_err(|m| anyhow::anyhow!("{}: {m}", recording.display()))?;
            emit(json, &f, pose_toml)
        }
        CalibrateCmd::Sweep {
            file,
            temp_ref,
            json,
        } => {
            use pdr::calib::fit::{fit_sweep, parse_sweep, sweep_toml};
            let text = pdr::files::read_settings(&file)
                .with_context(|| format!("cannot read {}", file.display()))?;
            let rows =
                parse_sweep(&text).map_err(|m| anyhow::anyhow!("{}: {m}", file.display()))?;
            let f = fit_sweep(&rows, temp_ref)
                .map_err(|m| anyhow::anyhow!("{}: {m}", file.display()))?;
            emit(json, &f, sweep_toml)
        }
    }
}

/// `--filter`, compiled.
fn filter_regex(filter: Option<&str>) -> Result<Option<regex::Regex>> {
    filter
        .map(regex::Regex::new)
        .transpose()
        .context("--filter is not a valid regular expression")
}
