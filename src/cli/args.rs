//! The command line's definitions (clap).

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

/// Where the config file comes from, said in `--help`.
pub const CONFIG_HELP: &str = "Config file (TOML). Without it: $PDR_CONFIG, else \
$XDG_CONFIG_HOME/pdr/pdr.toml (~/.config/pdr/pdr.toml), else the built-in defaults \
(`pdr config` shows which, and every value)";

#[derive(Parser)]
#[command(
    name = "pdr",
    version = concat!(env!("CARGO_PKG_VERSION"), " (commit ", env!("PDR_COMMIT"), ")"),
    about = "Personal dead reckoning from a boot-mounted IMU",
    long_about = "Personal dead reckoning from a boot-mounted IMU: steps, distance and a \
live track from a foot-mounted gyro and accelerometer, with no GPS. With no command, \
plays the bundled demo walk (on the screen in a terminal).",
    after_help = "Examples:\n  pdr                                 the demo walk on the screen\n  \
pdr live --port /dev/ttyUSB0 --protocol mip\n  pdr replay walk.csv\n  \
pdr export walk.csv -f gpx -o walk.gpx --origin 45.07,7.68,240,0\n\n\
Config: --config FILE, else $PDR_CONFIG, else $XDG_CONFIG_HOME/pdr/pdr.toml, else defaults."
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
    /// Play the bundled demo walk through the navigation pipeline (what `pdr` with no
    /// arguments does): on the screen in a terminal, else status lines.
    #[command(after_help = "Examples:\n  pdr demo\n  pdr demo --no-tui --speed 0")]
    Demo(DemoArgs),
    /// Score recordings with ground truth (the accuracy yardstick).
    #[command(
        after_help = "Examples:\n  pdr eval datasets/manifest.toml\n  pdr eval manifest.toml --json --filter 'run'\n\n\
The manifest format and the metrics are in the README (\"Manifest schema\")."
    )]
    Eval(EvalArgs),
    /// Replay a recording in the project's format: on the screen in a terminal (with
    /// pause), else status lines and a summary; its alarms and keys again, and to the
    /// team and TAK as a live walker.
    #[command(
        after_help = "Examples:\n  pdr replay walk.csv\n  pdr replay walk.csv --no-tui --speed 0\n  \
pdr replay walk.csv --no-tui --speed 20 --publish mqtt://127.0.0.1:1883 --team t --walker w1"
    )]
    Replay(ReplayArgs),
    /// Navigate live from the IMU on a serial port, recording the session: the screen,
    /// the no-motion alarm and mayday, GNSS, check-ins, the team uplink and TAK.
    #[command(
        after_help = "Examples:\n  pdr live --port /dev/ttyUSB0 --protocol memsense\n  \
pdr live --port /dev/ttyACM0 --protocol csv --no-tui --duration 60"
    )]
    Live(LiveArgs),
    /// Export a recording's walk: local-frame GPX-like XML, GPX 1.1, CSV, GeoJSON or
    /// KML, with its alarms, orders and check-ins.
    #[command(
        after_help = "Examples:\n  pdr export walk.csv -f local -o walk.xml\n  \
pdr export walk.csv -f gpx -o walk.gpx --origin 45.07,7.68,240,0\n  pdr export walk.csv -f csv -o -"
    )]
    Export(ExportArgs),
    /// The closed-loop calibration table of recordings (marked loops, or walks that end
    /// where they started), in the seed paper's layout.
    #[command(after_help = "Examples:\n  pdr loops cw.csv ccw.csv\n  pdr loops walk.csv --json")]
    Loops(LoopsArgs),
    /// Plot a recording's walk for a debrief report (.svg or .png).
    #[command(
        after_help = "Examples:\n  pdr plot walk.csv -o walk.png\n  pdr plot walk.csv -o walk.svg --origin 45.07,7.68,240,0"
    )]
    Plot(PlotArgs),
    /// The way back from a recorded walker's position to its entry: directions, or the
    /// legs of a `pdr simulate` scenario.
    #[command(
        after_help = "Examples:\n  pdr way walk.csv\n  pdr way walk.csv --at 120 --legs --building"
    )]
    Way(WayArgs),
    /// Characterise an IMU from a static recording: Allan deviation per axis, angle and
    /// velocity random walk, bias instability, and a config snippet.
    #[command(
        after_help = "Examples:\n  pdr allan still-2h.csv\n  pdr allan still-2h.csv --plot allan.png --json"
    )]
    Allan(AllanArgs),
    /// Calibration fits, written as config snippets.
    #[command(
        after_help = "Examples:\n  pdr calibrate poses poses.csv\n  pdr calibrate sweep sweep.csv --temp-ref 25"
    )]
    Calibrate(CalibrateArgs),
    /// Stream a recording out of a serial port at its real rate (demos and training
    /// without hardware).
    #[command(
        after_help = "Examples:\n  pdr feed --port /dev/pts/3 --protocol memsense walk.csv\n  pdr feed --port /dev/ttyUSB1 --protocol xsens --speed 2 walk.csv"
    )]
    Feed(FeedArgs),
    /// Simulate a walk from a scenario file: writes DIR/walk.csv (a pdr recording),
    /// DIR/manifest.toml with its truth, DIR/footprints.csv and DIR/truth.csv.
    #[command(
        after_help = "Examples:\n  pdr simulate config/scenarios/demo.toml -o sim\n  pdr simulate my.toml -o sim --seed 4"
    )]
    Simulate(SimulateArgs),
    /// Convert recordings a manifest describes (a vendor's CSV) into the project's
    /// format: DIR/NAME.csv each (SI units, the manifest's rate, sensor and source), and
    /// DIR/manifest.toml describing them with their truth.
    #[command(
        after_help = "Examples:\n  pdr import logs/manifest.toml -o converted\n  pdr import logs/manifest.toml --name walk-3 -o converted\n\n\
Every command that reads a recording also takes MANIFEST#NAME directly, without converting:\n  \
pdr export logs/manifest.toml#walk-3 -f gpx -o walk.gpx"
    )]
    Import(ImportArgs),
    /// Regenerate the seed paper's closed-loop experiments (Tables 2-6) on simulated walks.
    #[command(
        after_help = "Examples:\n  pdr paper\n  pdr paper --filter 'table-6' --sensor siimu01 --json"
    )]
    Paper(PaperArgs),
    /// The command post: every walker of a team on one screen, live, through the MQTT
    /// broker they publish to (`pdr live --publish`); maydays, orders (evacuate, roll
    /// call, check-in, a rescuer's way to a downed walker), TAK; the walks exported.
    #[command(
        after_help = "Examples:\n  pdr team --broker mqtt://192.168.1.10:1883 --team alpha\n  \
pdr team --broker mqtts://post.example:8883 --team alpha --no-tui --record debrief\n  \
pdr team export debrief -f gpx -o alpha.gpx"
    )]
    Team(TeamArgs),
    /// Print the effective config (TOML) and where each section came from.
    #[command(after_help = "Examples:\n  pdr config\n  pdr config --config field.toml > mine.toml")]
    Config(ConfigArgs),
    /// Print a shell completion script.
    #[command(
        after_help = "Examples:\n  pdr completions bash > ~/.local/share/bash-completion/completions/pdr\n  pdr completions zsh > ~/.zfunc/_pdr"
    )]
    Completions(CompletionsArgs),
    /// Print the manual page (roff).
    #[command(after_help = "Examples:\n  pdr man > pdr.1 && man ./pdr.1")]
    Man,
}

#[derive(Subcommand)]
pub enum CalibrateCmd {
    /// A static multi-pose recording (each face up and down, 5 s each): accelerometer
    /// bias and scale, gyro g-sensitivity.
    Poses {
        /// The multi-pose recording (pdr format).
        recording: PathBuf,
        /// Print exactly one JSON object on stdout.
        #[arg(long)]
        json: bool,
    },
    /// A rate-table or temperature-sweep CSV (axis,reference_dps,measured_dps,temp_c):
    /// per-axis cubic scale factor in temperature.
    Sweep {
        /// The sweep CSV: a header line `axis,reference_dps,measured_dps,temp_c`, then rows.
        file: PathBuf,
        /// Temperature the polynomials are about, degC.
        #[arg(long, default_value_t = 25.0, value_parser = temperature)]
        temp_ref: f64,
        /// Print exactly one JSON object on stdout.
        #[arg(long)]
        json: bool,
    },
}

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
    /// Manifest (TOML) describing the recordings and their ground truth.
    pub manifest: PathBuf,
    /// Print exactly one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// Only recordings whose name matches this regular expression.
    #[arg(long, value_name = "REGEX")]
    pub filter: Option<String>,
    /// Let the manifest name files outside its own folder.
    #[arg(long)]
    pub allow_outside: bool,
    #[arg(long, help = CONFIG_HELP)]
    pub config: Option<PathBuf>,
    /// Heading aid for buildings (HDE): `[nav.heading] mode = "building"`.
    #[arg(long)]
    pub building: bool,
    /// Check in at the truth waypoint nearest each EVERY_M metres of the path (a
    /// surveyed mark, known to 0.1 m) and score on the other waypoints.
    #[arg(long, value_name = "EVERY_M", value_parser = check_in_every)]
    pub check_ins: Option<f64>,
}

fn check_in_every(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && (1.0..=100_000.0).contains(&v) => Ok(v),
        _ => Err(format!("{s:?} is not a distance in metres (1 to 100000)")),
    }
}

/// The team uplink's options (off unless a broker is given).
#[derive(Args, Clone, Default)]
pub struct UplinkArgs {
    /// Transmit to the team through this MQTT broker: mqtt://HOST:PORT or
    /// mqtts://HOST:PORT (overrides `uplink.broker`; without it and without the key,
    /// pdr transmits nothing)
    #[arg(long, value_name = "URL")]
    pub publish: Option<String>,
    /// The team (a topic level: letters, digits, '-', '_', '.'; overrides `uplink.team`)
    #[arg(long, value_name = "NAME")]
    pub team: Option<String>,
    /// This walker's name in the team (overrides `uplink.walker`; the TAK callsign
    /// unless `cot.callsign` says otherwise)
    #[arg(long, value_name = "NAME")]
    pub walker: Option<String>,
    /// Put this walker on the TAK map: tls://HOST:PORT (a TAK Server: 8089, the one
    /// input a stock one enables), tcp://HOST:PORT (FreeTAKServer 8087, OpenTAKServer
    /// 8088), udp://HOST:PORT (mesh SA; overrides `cot.url`)
    #[arg(long, value_name = "URL")]
    pub cot: Option<String>,
    /// LAT,LON,ALT_M,HEADING_DEG of the start: places the walk on the earth for the
    /// uplink's lat/lon and the TAK map (overrides `export.origin`)
    #[arg(long, value_name = "ORIGIN")]
    pub origin: Option<String>,
}

#[derive(Args)]
pub struct ReplayArgs {
    /// The recording: the project's format (from `pdr live`, `pdr simulate` or `pdr
    /// import`), or MANIFEST#NAME for one a manifest describes.
    pub file: PathBuf,
    /// Playback speed relative to real time, 0.001-100000 (0 = as fast as possible;
    /// default 1 on the screen, 0 with status lines).
    #[arg(long, value_parser = replay_speed)]
    pub speed: Option<f64>,
    /// Status lines instead of the screen.
    #[arg(long)]
    pub no_tui: bool,
    #[arg(long, help = CONFIG_HELP)]
    pub config: Option<PathBuf>,
    /// Heading aid for buildings (HDE): `[nav.heading] mode = "building"`.
    #[arg(long)]
    pub building: bool,
    #[command(flatten)]
    pub uplink: UplinkArgs,
}

#[derive(Args)]
pub struct LiveArgs {
    /// Serial port (overrides `live.port`).
    #[arg(long, value_name = "PATH")]
    pub port: Option<String>,
    /// Baud rate (overrides `live.baud`).
    #[arg(long)]
    pub baud: Option<u32>,
    /// The IMU's protocol (overrides `live.protocol`).
    #[arg(long, value_enum)]
    pub protocol: Option<pdr::imu::Protocol>,
    /// Record into this folder (overrides `live.data_dir`).
    #[arg(long, value_name = "DIR")]
    pub record: Option<PathBuf>,
    /// Do not record this session.
    #[arg(long)]
    pub no_record: bool,
    /// Status lines (one per second) instead of the screen.
    #[arg(long)]
    pub no_tui: bool,
    /// Stop after this many seconds (default: until Ctrl-C).
    #[arg(long, value_parser = duration_s, value_name = "S")]
    pub duration: Option<f64>,
    #[arg(long, help = CONFIG_HELP)]
    pub config: Option<PathBuf>,
    /// Heading aid for buildings (HDE): `[nav.heading] mode = "building"`.
    #[arg(long)]
    pub building: bool,
    /// A GNSS receiver beside the IMU: gpsd://HOST:PORT (gpsd) or nmea:PATH (its serial
    /// port, at `gnss.baud`); overrides `gnss.source`. Fixes go beside the recording.
    #[arg(long, value_name = "URL")]
    pub gnss: Option<String>,
    #[command(flatten)]
    pub uplink: UplinkArgs,
}

#[derive(Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct TeamArgs {
    /// The broker the team's walkers publish to: mqtt://HOST:PORT or mqtts://HOST:PORT
    /// (default `uplink.broker`)
    #[arg(long, value_name = "URL")]
    pub broker: Option<String>,
    /// The team to follow (default `uplink.team`)
    #[arg(long, value_name = "NAME")]
    pub team: Option<String>,
    /// Status lines (a table a second) instead of the screen; orders on standard input
    #[arg(long)]
    pub no_tui: bool,
    /// Store every message received in DIR/team-TEAM.jsonl (for `pdr team export`)
    #[arg(long, value_name = "DIR")]
    pub record: Option<PathBuf>,
    /// Stop after this many seconds (default: until Ctrl-C or q)
    #[arg(long, value_parser = duration_s, value_name = "S")]
    pub duration: Option<f64>,
    /// A TAK gateway: every walker heard, on the TAK map (tcp://HOST:PORT,
    /// tls://HOST:PORT or udp://HOST:PORT; overrides `cot.url`)
    #[arg(long, value_name = "URL")]
    pub cot: Option<String>,
    #[arg(long, help = CONFIG_HELP)]
    pub config: Option<PathBuf>,
    #[command(subcommand)]
    pub command: Option<TeamCmd>,
}

#[derive(Subcommand)]
pub enum TeamCmd {
    /// Write the team's recorded walks (from `pdr team --record DIR`) into one file: a
    /// track per walker, each way sent to a rescuer a route
    Export {
        /// The folder `pdr team --record` wrote
        dir: PathBuf,
        /// gpx, geojson or kml
        #[arg(short, long, value_enum)]
        format: TeamFormat,
        /// The file to write (`-`: standard output)
        #[arg(short, long, value_name = "FILE")]
        output: PathBuf,
        /// LAT,LON,ALT_M,HEADING_DEG of the shared start, for walkers that sent local
        /// positions only (default: each walker's own origin)
        #[arg(long, allow_hyphen_values = true)]
        origin: Option<String>,
    },
}

/// What `pdr team export` writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum TeamFormat {
    /// GPX 1.1: a track per walker, a segment per session
    Gpx,
    /// GeoJSON: a LineString per walker and session
    #[value(name = "geojson")]
    GeoJson,
    /// KML 2.2 (ATAK, Google Earth): a folder per walker
    Kml,
}

#[derive(Args)]
pub struct ExportArgs {
    /// The recording: the project's format, or MANIFEST#NAME for one a manifest
    /// describes.
    pub recording: PathBuf,
    /// The format to write.
    #[arg(short, long, value_enum)]
    pub format: pdr::walk::export::Format,
    /// The file to write (`-`: standard output).
    #[arg(short, long, value_name = "FILE")]
    pub output: PathBuf,
    /// LAT,LON,ALT_M,HEADING_DEG of the start (GPX and GeoJSON need one; default
    /// `export.origin`).
    #[arg(long, allow_hyphen_values = true)]
    pub origin: Option<String>,
    /// CSV: a row per sample instead of per footfall.
    #[arg(long)]
    pub samples: bool,
    #[arg(long, help = CONFIG_HELP)]
    pub config: Option<PathBuf>,
}

#[derive(Args)]
pub struct LoopsArgs {
    /// Recordings (the project's format, or MANIFEST#NAME); their marks files are read
    /// beside them.
    #[arg(required = true)]
    pub recordings: Vec<PathBuf>,
    /// Print exactly one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    #[arg(long, help = CONFIG_HELP)]
    pub config: Option<PathBuf>,
}

#[derive(Args)]
pub struct PlotArgs {
    /// The recording: the project's format, or MANIFEST#NAME for one a manifest
    /// describes.
    pub recording: PathBuf,
    /// The picture to write: .svg or .png (`-`: SVG on standard output).
    #[arg(short, long, value_name = "FILE")]
    pub output: PathBuf,
    /// LAT,LON,ALT_M,HEADING_DEG of the start: draws north (default `export.origin`).
    #[arg(long, allow_hyphen_values = true)]
    pub origin: Option<String>,
    #[arg(long, help = CONFIG_HELP)]
    pub config: Option<PathBuf>,
}

#[derive(Args)]
pub struct WayArgs {
    /// The recording: the project's format, or MANIFEST#NAME for one a manifest
    /// describes.
    pub recording: PathBuf,
    /// From the walker's position this long into the recording, s (default: its end).
    #[arg(long, value_name = "T_S")]
    pub at: Option<f64>,
    /// The entry to go back to: a mark's label or a check-in's point name (the last one
    /// before the time), or `start` (the default).
    #[arg(long, value_name = "NAME")]
    pub from: Option<String>,
    /// The legs of a `pdr simulate` scenario instead of directions.
    #[arg(long)]
    pub legs: bool,
    #[arg(long, help = CONFIG_HELP)]
    pub config: Option<PathBuf>,
    /// Heading aid for buildings (HDE): `[nav.heading] mode = "building"`.
    #[arg(long)]
    pub building: bool,
}

#[derive(Args)]
pub struct AllanArgs {
    /// A static recording (the project's format, or MANIFEST#NAME): minutes to hours of
    /// the IMU lying still.
    pub recording: PathBuf,
    /// Print exactly one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// Log-log plot of the curves (.svg or .png).
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
}

#[derive(Args)]
pub struct CalibrateArgs {
    #[command(subcommand)]
    pub what: CalibrateCmd,
}

#[derive(Args)]
pub struct FeedArgs {
    /// The serial port to write to (e.g. one end of a pseudo-terminal pair).
    #[arg(long, value_name = "PATH")]
    pub port: String,
    /// The protocol to send in.
    #[arg(long, value_enum)]
    pub protocol: pdr::imu::Protocol,
    /// Baud rate.
    #[arg(long, default_value_t = 115_200)]
    pub baud: u32,
    /// Playback speed relative to real time, 0.001-100000.
    #[arg(long, default_value_t = 1.0, value_parser = feed_speed)]
    pub speed: f64,
    /// The recording to send (the project's format, or MANIFEST#NAME).
    pub file: PathBuf,
    #[arg(long, help = CONFIG_HELP)]
    pub config: Option<PathBuf>,
}

#[derive(Args)]
pub struct ImportArgs {
    /// Manifest (TOML) describing the recordings (the schema: the README's "Manifest
    /// schema").
    pub manifest: PathBuf,
    /// Only the recording of this name.
    #[arg(long, value_name = "NAME")]
    pub name: Option<String>,
    /// Output folder (created if needed).
    #[arg(short, long, value_name = "DIR")]
    pub output: PathBuf,
    /// Let the manifest name files outside its own folder.
    #[arg(long)]
    pub allow_outside: bool,
}

#[derive(Args)]
pub struct SimulateArgs {
    /// Scenario (TOML; examples in config/scenarios/).
    pub scenario: PathBuf,
    /// Output folder (created if needed).
    #[arg(short, long, value_name = "DIR")]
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
    #[arg(long, help = CONFIG_HELP)]
    pub config: Option<PathBuf>,
    /// Run every walk with this sensor profile instead.
    #[arg(long, value_parser = ["ideal", "nimu", "siimu01"])]
    pub sensor: Option<String>,
    /// Only the tables whose name matches (e.g. "table-[23]").
    #[arg(long, value_name = "REGEX")]
    pub filter: Option<String>,
    /// Heading aid for buildings (HDE): `[nav.heading] mode = "building"`.
    #[arg(long)]
    pub building: bool,
    /// Use the simulated GNSS receiver of the scenarios that have one (`[gnss]`; the
    /// long walks of Table 6): fixes under open sky, none inside.
    #[arg(long)]
    pub gnss: bool,
}

#[derive(Args)]
pub struct ConfigArgs {
    #[arg(long, help = CONFIG_HELP)]
    pub config: Option<PathBuf>,
}

#[derive(Args)]
pub struct CompletionsArgs {
    /// The shell.
    #[arg(value_enum)]
    pub shell: clap_complete::Shell,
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

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    /// Every argument of every subcommand says what it is.
    #[test]
    fn every_argument_has_help() {
        fn walk(c: &clap::Command, path: &str, missing: &mut Vec<String>) {
            for a in c.get_arguments() {
                let id = a.get_id().as_str();
                if id == "help" || id == "version" {
                    continue;
                }
                if a.get_help().is_none() && a.get_long_help().is_none() {
                    missing.push(format!("{path} {id}"));
                }
            }
            for s in c.get_subcommands() {
                if s.get_about().is_none() {
                    missing.push(format!("{path} {} (no about)", s.get_name()));
                }
                walk(s, &format!("{path} {}", s.get_name()), missing);
            }
        }
        let mut missing = Vec::new();
        walk(&Cli::command(), "pdr", &mut missing);
        assert!(missing.is_empty(), "no help: {missing:?}");
        Cli::command().debug_assert();
    }
}
