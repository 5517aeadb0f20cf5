//! Fuzzes the readers and decoders: `cargo run --release --example fuzz -- [INPUTS]
//! [TARGET...]` runs INPUTS mutated inputs (default 100 000) through each target (all by
//! default: recording, manifest, scenario, config, memsense, csv, mip, xsens; `NAME:K` runs
//! the target's K-th stream of inputs, other mutations than stream 0's, so that one
//! target's inputs can be shared between processes, one a core). A panic
//! stops it with the input saved under `tests/fuzz-corpus/` (kept as a regression
//! case: `tests/fuzz.rs` runs every file there) and exit status 1.

#[path = "targets.rs"]
mod fuzz_targets;

use std::time::Instant;

fn main() -> std::process::ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let n: u64 = args
        .first()
        .and_then(|a| a.replace('_', "").parse().ok())
        .unwrap_or(100_000);
    // The targets asked for, each with its stream of inputs (0 unless `NAME:K`).
    let only: Vec<(&str, u64)> = args
        .iter()
        .skip(1)
        .map(|a| match a.split_once(':') {
            Some((name, k)) => (name, k.parse().unwrap_or(0)),
            None => (a.as_str(), 0),
        })
        .collect();
    if let Some((name, _)) = only
        .iter()
        .find(|(n, _)| !fuzz_targets::targets().iter().any(|t| t.name == *n))
    {
        eprintln!("fuzz: no target {name}");
        return std::process::ExitCode::FAILURE;
    }
    // The panics are caught and reported here; their default message would flood.
    std::panic::set_hook(Box::new(|_| {}));
    let mut total = 0u64;
    let t0 = Instant::now();
    let all: Vec<(fuzz_targets::Target, u64)> = fuzz_targets::targets()
        .into_iter()
        .flat_map(|t| {
            let streams: Vec<u64> = if only.is_empty() {
                vec![0]
            } else {
                only.iter()
                    .filter(|(n, _)| *n == t.name)
                    .map(|&(_, k)| k)
                    .collect()
            };
            streams.into_iter().map(move |k| (t.clone(), k))
        })
        .collect();
    for (t, stream) in all {
        let start = Instant::now();
        let out = fuzz_targets::run(
            &t,
            n,
            (0x5eed ^ t.name.len() as u64) ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15),
        );
        if let Some(input) = out.panic {
            let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz-corpus");
            let _ = std::fs::create_dir_all(&dir);
            let path = dir.join(format!("{}-crash-{}", t.name, input.len()));
            let _ = std::fs::write(&path, &input);
            eprintln!(
                "fuzz {}: PANIC on an input saved to {}",
                t.name,
                path.display()
            );
            return std::process::ExitCode::FAILURE;
        }
        total += n;
        let name = match stream {
            0 => t.name.to_string(),
            k => format!("{}:{k}", t.name),
        };
        println!(
            "fuzz {:<10} {n} inputs, no panic, {:.0} % accepted, {:.1} s",
            name,
            100.0 * out.accepted as f64 / n.max(1) as f64,
            start.elapsed().as_secs_f64()
        );
    }
    println!(
        "fuzz: {total} inputs in total without a panic, {:.0} s",
        t0.elapsed().as_secs_f64()
    );
    std::process::ExitCode::SUCCESS
}
