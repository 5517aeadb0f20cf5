//! The `pdr` binary: command line, config loading and mode dispatch.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};

use pdr::config::AppConfig;
use pdr::eval::{evaluate_manifest, format_table};
use pdr::imu::Manifest;

#[derive(Parser)]
#[command(
    name = "pdr",
    version,
    about = "Personal dead reckoning from a boot-mounted IMU"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Play a simulated walk through the navigation pipeline and print its status
    /// (what `pdr` with no arguments does).
    Demo {
        /// Playback speed relative to real time (0 = as fast as possible).
        #[arg(long, default_value_t = 0.0)]
        speed: f64,
    },
    /// Score recordings with ground truth (the accuracy yardstick).
    Eval {
        /// Manifest TOML describing the recordings (see shared/datasets/README.md).
        manifest: PathBuf,
        /// Print exactly one JSON object on stdout.
        #[arg(long)]
        json: bool,
        /// Only recordings whose name matches this regular expression.
        #[arg(long)]
        filter: Option<String>,
        /// Config file (TOML) with the navigation settings.
        #[arg(long)]
        config: Option<PathBuf>,
    },
}

fn load_config(path: Option<&PathBuf>) -> Result<AppConfig> {
    match path {
        Some(p) => Ok(AppConfig::load(p)?),
        None => Ok(AppConfig::default()),
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Some(Command::Eval {
            manifest,
            json,
            filter,
            config,
        }) => {
            let cfg = load_config(config.as_ref())?;
            let re = filter
                .as_deref()
                .map(regex::Regex::new)
                .transpose()
                .context("--filter is not a valid regular expression")?;
            let m = Manifest::load(&manifest)?;
            let rep = evaluate_manifest(&m, &cfg.nav, re.as_ref())?;
            if json {
                println!("{}", serde_json::to_string(&rep)?);
            } else {
                print!("{}", format_table(&rep));
            }
            Ok(())
        }
        Some(Command::Demo { speed }) => demo(speed),
        None => demo(0.0),
    }
}

/// A simulated walk (no hardware needed): stand, walk 25 strides, stand.
fn demo(speed: f64) -> Result<()> {
    use pdr::nav::{NavConfig, NavEvent, Pipeline};
    use pdr::sim::PlanarGait;
    let gait = PlanarGait {
        strides: 25,
        heading_rad: 0.5,
        end_still_s: 4.0,
        ..PlanarGait::default()
    };
    let samples = gait.imu_samples();
    println!(
        "pdr demo: a simulated {:.0} s walk of {} strides at {:.0} Hz, through the live pipeline",
        gait.duration_s(),
        gait.strides,
        gait.rate_hz
    );
    let mut p = Pipeline::new(NavConfig::default(), gait.rate_hz);
    let mut next_status = 0.0;
    let start = std::time::Instant::now();
    let t0 = samples.first().map_or(0.0, |s| s.t_s);
    for s in &samples {
        for e in p.push(s) {
            match e {
                NavEvent::Aligned { t_s, .. } => println!("{t_s:6.1} s  aligned, navigating"),
                NavEvent::StandstillStart { t_s } => {
                    println!("{t_s:6.1} s  standing still: re-estimating the gyro bias")
                }
                _ => {}
            }
        }
        if speed > 0.0 {
            let due = std::time::Duration::from_secs_f64(((s.t_s - t0) / speed).max(0.0));
            if let Some(wait) = due.checked_sub(start.elapsed()) {
                std::thread::sleep(wait);
            }
        }
        if p.time_s() >= next_status {
            next_status += 1.0;
            let sn = p.snapshot();
            println!(
                "{:6.1} s  steps {:3}  distance {:6.2} m  position ({:6.2}, {:6.2}) m  heading {:6.1} deg  +-{:.2} m{}",
                sn.t_s,
                sn.steps,
                sn.distance_m,
                sn.position_n.x,
                sn.position_n.y,
                sn.heading_rad.to_degrees(),
                sn.drift.position_sigma_m,
                if sn.standstill { "  [still]" } else { "" }
            );
        }
    }
    p.finish();
    let sn = p.snapshot();
    let truth = gait.strides as f64 * gait.stride_m;
    println!(
        "done: {} steps, {:.2} m walked (simulated truth {:.2} m), ended {:.2} m from the start",
        sn.steps,
        sn.distance_m,
        truth,
        sn.position_n.xy().norm()
    );
    Ok(())
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("pdr: {e:#}");
            ExitCode::FAILURE
        }
    }
}
