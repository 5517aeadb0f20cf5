//! The command line: the clap definitions (`args`), one small function per command,
//! and the headless reports. `main.rs` only parses and dispatches.

/// `println!` that returns the error of a closed stdout (`pdr ... | head -1`) instead
/// of panicking; `main` ends quietly on it.
macro_rules! say {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout(), $($t)*)?
    }};
}

/// `print!`, the same way.
macro_rules! say_raw {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        write!(std::io::stdout(), $($t)*)?
    }};
}

mod analysis;
pub mod args;
pub mod logging;
mod report;
mod rescue;
mod session;
pub mod signals;
mod team;
mod transmit;
mod walks;

use std::path::PathBuf;

use anyhow::Result;
use pdr::config::AppConfig;

pub use args::Cli;
use args::Command;
pub(crate) use report::*;
pub(crate) use session::*;

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    pdr::files::allow_read_only_overwrite(cli.force);
    match cli.command {
        Some(Command::Eval(a)) => analysis::eval(a),
        Some(Command::Simulate(a)) => analysis::simulate(a),
        Some(Command::Import(a)) => analysis::import(a),
        Some(Command::Paper(a)) => analysis::paper(a),
        Some(Command::Demo(a)) => session::demo(a),
        Some(Command::Replay(a)) => session::replay(a),
        Some(Command::Live(a)) => session::live(a),
        Some(Command::Export(a)) => walks::export(a),
        Some(Command::Loops(a)) => walks::loops(a),
        Some(Command::Plot(a)) => walks::plot(a),
        Some(Command::Way(a)) => walks::way(a),
        Some(Command::Allan(a)) => analysis::allan(a),
        Some(Command::Calibrate(a)) => analysis::calibrate(a),
        Some(Command::Feed(a)) => session::feed(a),
        Some(Command::Team(a)) => team::team(a),
        Some(Command::Config(a)) => {
            let origin = pdr::config::locate(a.config.as_deref());
            say_raw!("{}", AppConfig::explain(&origin)?);
            Ok(())
        }
        Some(Command::Completions(a)) => {
            use clap::CommandFactory;
            let mut cmd = Cli::command();
            let mut out = Vec::new();
            clap_complete::generate(a.shell, &mut cmd, "pdr", &mut out);
            std::io::Write::write_all(&mut std::io::stdout(), &out)?;
            Ok(())
        }
        Some(Command::Man) => {
            use clap::CommandFactory;
            let mut out = Vec::new();
            clap_mangen::Man::new(Cli::command()).render(&mut out)?;
            std::io::Write::write_all(&mut std::io::stdout(), &out)?;
            Ok(())
        }
        None => play_demo(None, screen(false)),
    }
}

/// The bundled demo walk (assets/demo), compiled in so `pdr` runs from anywhere.
pub(crate) const DEMO_WALK: &str = include_str!("../../assets/demo/walk.csv");

pub(crate) use signals::STOP;

/// The screen, unless `--no-tui` or stdout is not a terminal.
pub(crate) fn screen(no_tui: bool) -> bool {
    use std::io::IsTerminal;
    !no_tui && std::io::stdout().is_terminal()
}

/// The config file (or the defaults), with `--building` applied.
pub(crate) fn load_config_building(path: Option<&PathBuf>, building: bool) -> Result<AppConfig> {
    let mut cfg = load_config(path)?;
    if building {
        cfg.set_building();
    }
    Ok(cfg)
}

/// The config: `--config`, else `$PDR_CONFIG`, else the user's config file, else the
/// defaults.
pub(crate) fn load_config(path: Option<&PathBuf>) -> Result<AppConfig> {
    let origin = pdr::config::locate(path.map(PathBuf::as_path));
    tracing::info!("config: {}", origin.describe());
    Ok(AppConfig::load_from(&origin)?)
}
