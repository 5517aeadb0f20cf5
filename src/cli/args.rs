//! The command line's definitions (clap).

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "pdr",
    version,
    about = "Personal dead reckoning from a boot-mounted IMU"
)]
pub struct Cli {
    /// More log detail (-v info, -vv debug, -vvv trace; RUST_LOG overrides). Logs go
    /// to standard error, or to the log file while the screen is open.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    pub verbose: u8,
    /// Let an output replace a read-only file (an output that is an input, a directory
    /// or a device is refused all the same).
    #[arg(long, global = true)]
    pub force: bool,
    #[command(subcommand)]
    pub command: Option<Command>,
}

#[derive(Subcommand)]
pub enum Command {
    /// Play the bundled demo walk through the navigation pipeline and print its status
    /// (what `pdr` with no arguments does).
    Demo(DemoArgs),
    /// Score recordings with ground truth (the accuracy yardstick).
    Eval(EvalArgs),
    /// Replay a recording in the project's format (headless: status lines and a summary).
    Replay(ReplayArgs),
    /// Navigate live from the IMU on a serial port, recording the session.
    Live(LiveArgs),
    /// Export a recording's walk: local-frame GPX-like XML, GPX 1.1, CSV or GeoJSON.
    Export(ExportArgs),
    /// The closed-loop calibration table of recordings (marked loops, or walks that end
    /// where they started), in the seed paper's layout.
    Loops(LoopsArgs),
    /// Plot a recording's walk for a debrief report (.svg or .png).
    Plot(PlotArgs),
    /// Characterise an IMU from a static recording: Allan deviation per axis, angle and
    /// velocity random walk, bias instability, and a config snippet.
    Allan(AllanArgs),
    /// Calibration fits, written as config snippets.
    Calibrate(CalibrateArgs),
    /// Stream a recording out of a serial port at its real rate (demos and training
    /// without hardware).
    Feed(FeedArgs),
    /// Simulate a walk from a scenario file: writes DIR/walk.csv (a pdr recording),
    /// DIR/manifest.toml with its truth, DIR/footprints.csv and DIR/truth.csv.
    Simulate(SimulateArgs),
    /// Regenerate the seed paper's closed-loop experiments (Tables 2-6) on simulated walks.
    Paper(PaperArgs),
}

#[derive(Subcommand)]
pub enum CalibrateCmd {
    /// A static multi-pose recording (each face up and down, 5 s each): accelerometer
    /// bias and scale, gyro g-sensitivity.
    Poses {
        recording: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// A rate-table or temperature-sweep CSV (axis,reference_dps,measured_dps,temp_c):
    /// per-axis cubic scale factor in temperature.
    Sweep {
        file: PathBuf,
        /// Temperature the polynomials are about, degC.
        #[arg(long, default_value_t = 25.0, value_parser = temperature)]
        temp_ref: f64,
        #[arg(long)]
        json: bool,
    },
}

/// Prints one JSON object, or the text form.

#[derive(Args)]
pub struct DemoArgs {
    /// Playback speed relative to real time, 0.001-100000 (0 = as fast as possible;
    /// default 1 on the screen, 0 with status lines).
    #[arg(long, value_parser = replay_speed)]
    pub speed: Option<f64>,
    /// Status lines instead of the screen.
    #[arg(long)]
    pub no_tui: bool,
}

#[derive(Args)]
pub struct EvalArgs {
    /// Manifest TOML describing the recordings (see shared/datasets/README.md).
    pub manifest: PathBuf,
    /// Print exactly one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// Only recordings whose name matches this regular expression.
    #[arg(long)]
    pub filter: Option<String>,
    /// Let the manifest name files outside its own folder.
    #[arg(long)]
    pub allow_outside: bool,
    /// Config file (TOML) with the navigation settings.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Heading aid for buildings (HDE): `[nav.heading] mode = "building"`.
    #[arg(long)]
    pub building: bool,
}

#[derive(Args)]
pub struct ReplayArgs {
    pub file: PathBuf,
    /// Playback speed relative to real time, 0.001-100000 (0 = as fast as possible;
    /// default 1 on the screen, 0 with status lines).
    #[arg(long, value_parser = replay_speed)]
    pub speed: Option<f64>,
    /// Status lines instead of the screen.
    #[arg(long)]
    pub no_tui: bool,
    /// Config file (TOML) with the navigation settings.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Heading aid for buildings (HDE): `[nav.heading] mode = "building"`.
    #[arg(long)]
    pub building: bool,
}

#[derive(Args)]
pub struct LiveArgs {
    /// Serial port (overrides `live.port`).
    #[arg(long)]
    pub port: Option<String>,
    #[arg(long)]
    pub baud: Option<u32>,
    /// The IMU's protocol (overrides `live.protocol`).
    #[arg(long, value_enum)]
    pub protocol: Option<pdr::imu::Protocol>,
    /// Record into this folder (overrides `live.data_dir`).
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// Do not record this session.
    #[arg(long)]
    pub no_record: bool,
    /// Status lines (one per second) instead of the screen.
    #[arg(long)]
    pub no_tui: bool,
    /// Stop after this many seconds (default: until Ctrl-C).
    #[arg(long, value_parser = duration_s)]
    pub duration: Option<f64>,
    /// Config file (TOML).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Heading aid for buildings (HDE): `[nav.heading] mode = "building"`.
    #[arg(long)]
    pub building: bool,
}

#[derive(Args)]
pub struct ExportArgs {
    pub recording: PathBuf,
    /// local, gpx, csv or geojson.
    #[arg(short, long)]
    pub format: String,
    #[arg(short, long)]
    pub output: PathBuf,
    /// LAT,LON,ALT_M,HEADING_DEG of the start (GPX and GeoJSON need one).
    #[arg(long, allow_hyphen_values = true)]
    pub origin: Option<String>,
    /// CSV: a row per sample instead of per footfall.
    #[arg(long)]
    pub samples: bool,
    #[arg(long)]
    pub config: Option<PathBuf>,
}

#[derive(Args)]
pub struct LoopsArgs {
    #[arg(required = true)]
    pub recordings: Vec<PathBuf>,
    #[arg(long)]
    pub json: bool,
    #[arg(long)]
    pub config: Option<PathBuf>,
}

#[derive(Args)]
pub struct PlotArgs {
    pub recording: PathBuf,
    #[arg(short, long)]
    pub output: PathBuf,
    #[arg(long)]
    pub config: Option<PathBuf>,
}

#[derive(Args)]
pub struct AllanArgs {
    pub recording: PathBuf,
    #[arg(long)]
    pub json: bool,
    /// Log-log plot of the curves (.svg or .png).
    #[arg(long)]
    pub plot: Option<PathBuf>,
}

#[derive(Args)]
pub struct CalibrateArgs {
    #[command(subcommand)]
    pub what: CalibrateCmd,
}

#[derive(Args)]
pub struct FeedArgs {
    #[arg(long)]
    pub port: String,
    /// The protocol to send in.
    #[arg(long, value_enum)]
    pub protocol: pdr::imu::Protocol,
    #[arg(long, default_value_t = 115_200)]
    pub baud: u32,
    /// Playback speed relative to real time, 0.001-100000.
    #[arg(long, default_value_t = 1.0, value_parser = feed_speed)]
    pub speed: f64,
    pub file: PathBuf,
    /// Config file (TOML): the memsense scale factors and the csv format.
    #[arg(long)]
    pub config: Option<PathBuf>,
}

#[derive(Args)]
pub struct SimulateArgs {
    /// Scenario TOML (see config/scenarios/).
    pub scenario: PathBuf,
    /// Output folder (created if needed).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Seed (overrides the scenario's): the same seed gives the same walk, bit for bit.
    #[arg(long)]
    pub seed: Option<u64>,
}

#[derive(Args)]
pub struct PaperArgs {
    /// Print exactly one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// Config file (TOML) with the navigation settings.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Run every walk with this sensor profile instead (ideal, nimu, siimu01).
    #[arg(long)]
    pub sensor: Option<String>,
    /// Only the tables whose name matches (e.g. "table-[23]").
    #[arg(long)]
    pub filter: Option<String>,
    /// Heading aid for buildings (HDE): `[nav.heading] mode = "building"`.
    #[arg(long)]
    pub building: bool,
}

/// A number within a range, for clap (a NaN, an infinity or a huge value is an error
/// naming the range, not a panic later).
fn number_in(s: &str, lo: f64, hi: f64) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("{s:?} is not a number"))?;
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(v)
    } else {
        Err(format!("must be within {lo}..{hi}, got {s}"))
    }
}

/// `--speed` of a replay: 0 (as fast as possible), or 0.001-100000.
fn replay_speed(s: &str) -> Result<f64, String> {
    let v = number_in(s, 0.0, 1e5)?;
    if v > 0.0 && v < 1e-3 {
        return Err(format!("must be 0 or within 0.001..100000, got {s}"));
    }
    Ok(v)
}

/// `--speed` of the feeder: 0.001-100000.
fn feed_speed(s: &str) -> Result<f64, String> {
    number_in(s, 1e-3, 1e5)
}

/// `--duration`: 0.001 s to a year.
fn duration_s(s: &str) -> Result<f64, String> {
    number_in(s, 1e-3, 3.2e7)
}

/// A temperature, degC.
fn temperature(s: &str) -> Result<f64, String> {
    number_in(s, -100.0, 200.0)
}
