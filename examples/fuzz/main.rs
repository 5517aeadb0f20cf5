//! Fuzzes the readers and decoders: `cargo run --release --example fuzz -- [INPUTS]
//! [TARGET...]` runs INPUTS mutated inputs (default 100 000) through each target (all by
//! default: recording, manifest, scenario, config, memsense, csv, mip, xsens). A panic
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
    let only: Vec<&str> = args.iter().skip(1).map(String::as_str).collect();
    // The panics are caught and reported here; their default message would flood.
    std::panic::set_hook(Box::new(|_| {}));
    let mut total = 0u64;
    let t0 = Instant::now();
    for t in fuzz_targets::targets() {
        if !only.is_empty() && !only.contains(&t.name) {
            continue;
        }
        let start = Instant::now();
        let out = fuzz_targets::run(&t, n, 0x5eed ^ t.name.len() as u64);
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
        println!(
            "fuzz {:<10} {n} inputs, no panic, {:.0} % accepted, {:.1} s",
            t.name,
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
