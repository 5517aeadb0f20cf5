//! The `pdr` binary: command line, config loading and mode dispatch.

use std::io::Write;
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
    /// Play the bundled demo walk through the navigation pipeline and print its status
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
    /// Replay a recording in the project's format (headless: status lines and a summary).
    Replay {
        file: PathBuf,
        /// Playback speed relative to real time (0 = as fast as possible).
        #[arg(long, default_value_t = 0.0)]
        speed: f64,
    },
    /// Simulate a walk from a scenario file: writes DIR/walk.csv (a pdr recording),
    /// DIR/manifest.toml with its truth, DIR/footprints.csv and DIR/truth.csv.
    Simulate {
        /// Scenario TOML (see config/scenarios/).
        scenario: PathBuf,
        /// Output folder (created if needed).
        #[arg(short, long)]
        output: PathBuf,
        /// Seed (overrides the scenario's): the same seed gives the same walk, bit for bit.
        #[arg(long)]
        seed: Option<u64>,
    },
    /// Regenerate the seed paper's closed-loop experiments (Tables 2-6) on simulated walks.
    Paper {
        /// Print exactly one JSON object on stdout.
        #[arg(long)]
        json: bool,
        /// Config file (TOML) with the navigation settings.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Run every walk with this sensor profile instead (ideal, nimu, siimu01).
        #[arg(long)]
        sensor: Option<String>,
        /// Only the tables whose name matches (e.g. "table-[23]").
        #[arg(long)]
        filter: Option<String>,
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
        Some(Command::Simulate {
            scenario,
            output,
            seed,
        }) => {
            let sc = pdr::sim::Scenario::load(&scenario)?;
            let walk = sc.simulate(seed);
            let out = pdr::sim::output::write_sim_dir(&walk, &output)
                .with_context(|| format!("cannot write the walk to {}", output.display()))?;
            println!(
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
            println!("wrote {}", out.recording.display());
            println!("wrote {}", out.manifest.display());
            Ok(())
        }
        Some(Command::Paper {
            json,
            config,
            sensor,
            filter,
        }) => {
            let cfg = load_config(config.as_ref())?;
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
            let re = filter
                .as_deref()
                .map(regex::Regex::new)
                .transpose()
                .context("--filter is not a valid regular expression")?;
            let tables: Vec<_> = pdr::sim::paper::TABLES
                .iter()
                .filter(|t| re.as_ref().is_none_or(|r| r.is_match(t.name)))
                .cloned()
                .collect();
            let rep = pdr::sim::paper::run_paper(&tables, &cfg.nav, profile.as_ref())?;
            if json {
                println!("{}", serde_json::to_string(&rep)?);
            } else {
                print!("{}", pdr::sim::paper::format_paper(&rep));
            }
            Ok(())
        }
        Some(Command::Demo { speed }) => demo(speed),
        Some(Command::Replay { file, speed }) => replay(&file, speed),
        None => demo(0.0),
    }
}

/// The bundled demo walk (assets/demo), compiled in so `pdr` runs from anywhere.
const DEMO_WALK: &str = include_str!("../assets/demo/walk.csv");

/// Plays the bundled demo walk through the live pipeline.
fn demo(speed: f64) -> Result<()> {
    let mut out = std::io::stdout().lock();
    let path = std::path::Path::new("assets/demo/walk.csv");
    let (header, rec) = pdr::imu::recording::parse_pdr_recording(DEMO_WALK, path)?;
    writeln!(
        out,
        "pdr demo: the bundled walk ({}, {:.0} s at {} Hz, {}), no hardware needed",
        header
            .extra
            .iter()
            .find(|(k, _)| k == "description")
            .map_or("a simulated walk", |(_, v)| v.as_str()),
        rec.duration_s(),
        header.rate_hz,
        header.sensor
    )?;
    play(&mut out, &rec.samples, header.rate_hz, speed, 5.0)
}

/// `pdr replay`: a recording in the project's format, headless.
fn replay(file: &std::path::Path, speed: f64) -> Result<()> {
    let mut out = std::io::stdout().lock();
    let (header, rec) = pdr::imu::read_recording(file)?;
    writeln!(
        out,
        "{}: {} samples, {:.1} s at {} Hz, sensor {}{}",
        file.display(),
        rec.samples.len(),
        rec.duration_s(),
        header.rate_hz,
        header.sensor,
        if rec.stats.truncated > 0 {
            format!(", {} cut rows skipped", rec.stats.truncated)
        } else {
            String::new()
        }
    )?;
    play(&mut out, &rec.samples, header.rate_hz, speed, 10.0)
}

/// Runs samples through the pipeline (in real time x `speed`, or as fast as possible
/// for 0), printing events, a status line every `every_s` seconds, and a summary.
fn play(
    out: &mut impl std::io::Write,
    samples: &[pdr::nav::ImuSample],
    rate_hz: f64,
    speed: f64,
    every_s: f64,
) -> Result<()> {
    use pdr::nav::{NavConfig, NavEvent, Pipeline};
    let mut p = Pipeline::new(NavConfig::default(), rate_hz);
    let mut next_status = 0.0;
    let start = std::time::Instant::now();
    let t0 = samples.first().map_or(0.0, |s| s.t_s);
    let mut start_p = None;
    for s in samples {
        for e in p.push(s) {
            match e {
                NavEvent::Aligned { t_s, .. } => writeln!(out, "{t_s:6.1} s  aligned, navigating")?,
                NavEvent::StandstillStart { t_s } => writeln!(
                    out,
                    "{t_s:6.1} s  standing still: re-estimating the gyro bias"
                )?,
                NavEvent::Gap { t_s, dt_s } => {
                    writeln!(out, "{t_s:6.1} s  gap of {dt_s:.2} s in the data")?
                }
                _ => {}
            }
        }
        if p.aligned() && start_p.is_none() {
            start_p = Some(p.position_n());
        }
        if speed > 0.0 {
            let due = std::time::Duration::from_secs_f64(((s.t_s - t0) / speed).max(0.0));
            if let Some(wait) = due.checked_sub(start.elapsed()) {
                std::thread::sleep(wait);
            }
        }
        if p.aligned() && p.time_s() >= next_status {
            next_status = p.time_s() + every_s;
            let sn = p.snapshot();
            writeln!(
                out,
                "{:6.1} s  steps {:3}  distance {:6.1} m  position ({:6.1}, {:6.1}) m  heading {:6.1} deg  +-{:.1} m{}",
                sn.t_s,
                sn.steps,
                sn.distance_m,
                sn.position_n.x,
                sn.position_n.y,
                sn.heading_rad.to_degrees(),
                sn.drift.position_sigma_m,
                if sn.standstill { "  [still]" } else { "" }
            )?;
        }
    }
    p.finish();
    let sn = p.snapshot();
    let back = start_p.map_or(f64::NAN, |p0| (sn.position_n - p0).xy().norm());
    writeln!(
        out,
        "done: {} steps, {:.1} m walked, ended at ({:.2}, {:.2}, {:.2}) m, {:.2} m from the start ({:.2} % of the distance)",
        sn.steps,
        sn.distance_m,
        sn.position_n.x,
        sn.position_n.y,
        sn.position_n.z,
        back,
        if sn.distance_m > 0.0 {
            100.0 * back / sn.distance_m
        } else {
            f64::NAN
        }
    )?;
    Ok(())
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        // A closed pipe (`pdr | head`) is the reader's choice, not a failure.
        Err(e)
            if e.downcast_ref::<std::io::Error>()
                .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe) =>
        {
            ExitCode::SUCCESS
        }
        Err(e) => {
            // The context chain, without repeating a cause the message already quotes.
            let mut msg = e.to_string();
            for cause in e.chain().skip(1) {
                let c = cause.to_string();
                if !msg.contains(&c) {
                    msg.push_str(": ");
                    msg.push_str(&c);
                }
            }
            eprintln!("pdr: {msg}");
            ExitCode::FAILURE
        }
    }
}
