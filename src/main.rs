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
        None => {
            use clap::CommandFactory;
            Cli::command().print_help()?;
            Ok(())
        }
    }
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
