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
