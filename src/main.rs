//! `pdr`: personal dead reckoning from a boot-mounted IMU. Parses the command line and
//! dispatches to `cli`; errors are printed here, with their causes.

use std::process::ExitCode;

use clap::Parser;

mod cli;

fn main() -> ExitCode {
    let cli = cli::Cli::parse();
    cli::logging::init(cli.verbose);
    cli::signals::install();
    let result = cli::run(cli);
    pdr::files::remove_temporaries();
    report_peak_memory();
    // Stopped by a signal: 128 + its number, whatever the command made of it.
    if let Some(code) = cli::signals::exit_code() {
        if let Err(e) = &result {
            eprintln!("pdr: stopped: {e}");
        }
        return ExitCode::from(code);
    }
    match result {
        Ok(()) => ExitCode::SUCCESS,
        // A closed pipe (`pdr | head`) is the reader's choice, not a failure.
        Err(e)
            if e.chain().any(|c| {
                c.downcast_ref::<std::io::Error>()
                    .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
            }) =>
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

/// With `PDR_PEAK_MEMORY` set, the peak resident memory the kernel counted for this
/// process (`VmHWM`), on standard error: how the benchmarks and the memory test
/// measure a command.
fn report_peak_memory() {
    if std::env::var_os("PDR_PEAK_MEMORY").is_none() {
        return;
    }
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    match status.lines().find_map(|l| l.strip_prefix("VmHWM:")) {
        Some(v) => eprintln!("pdr: peak resident memory {}", v.trim()),
        None => eprintln!("pdr: peak resident memory unknown (no /proc/self/status)"),
    }
}
