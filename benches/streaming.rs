//! Long walks: import alone, the pipeline alone, whole `pdr eval` against `wc -l`, and
//! the peak memory of a 4-hour replay, export and evaluation (read from the kernel:
//! `VmHWM`, which `pdr` reports with `PDR_PEAK_MEMORY` set). The walks are simulated
//! once into `target/bench-data`. Run with `cargo bench --bench streaming`.
//!
//! Bars (issue 15): peak memory <= 64 MB for replay --no-tui, export -f gpx and eval of
//! a 2-hour 400 Hz walk; eval <= 12 x `wc -l` of the same file; the pipeline >= 3 M
//! samples/s.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use pdr::imu::{Prefetch, open_pdr_recording};
use pdr::nav::{NavConfig, Pipeline};

#[path = "../tests/common/peak.rs"]
mod peak;

const PDR: &str = env!("CARGO_BIN_EXE_pdr");

fn data_dir() -> PathBuf {
    let d = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/bench-data");
    std::fs::create_dir_all(&d).expect("bench data dir");
    d
}

/// A rectangle walk of `hours` at 400 Hz, simulated once.
fn walk(hours: f64) -> PathBuf {
    let d = data_dir();
    let name = format!("walk-{hours}h");
    let out = d.join(&name);
    let file = out.join("walk.csv");
    if file.exists() {
        return file;
    }
    // A lap of the 40 x 20 m rectangle takes about 96 s with its pause.
    let loops = (hours * 3600.0 / 96.2).round() as u32;
    let toml = format!(
        "name = \"{name}\"\nseed = 11\nrate_hz = 400\nloops = {loops}\nspeed_mps = 1.3\n\
         start_still_s = 10\nloop_still_s = 5\n[path]\nshape = \"rectangle\"\n\
         width_m = 40\nheight_m = 20\n"
    );
    let scen = d.join(format!("{name}.toml"));
    std::fs::write(&scen, toml).expect("scenario");
    let o = Command::new(PDR)
        .arg("simulate")
        .arg(&scen)
        .arg("-o")
        .arg(&out)
        .output()
        .expect("pdr simulate");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    file
}

/// Wall time and peak resident memory (MB) of a `pdr` command.
fn run(args: &[&str]) -> (f64, f64) {
    let t = Instant::now();
    let o = Command::new(PDR)
        .args(args)
        .env(peak::PEAK_ENV, "1")
        .output()
        .expect("run pdr");
    let wall = t.elapsed().as_secs_f64();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{args:?}: {err}");
    let kb = peak::peak_kb(&err).unwrap_or(f64::NAN);
    (wall, kb / 1024.0)
}

/// Best of three.
fn best(mut f: impl FnMut() -> f64) -> f64 {
    (0..3).map(|_| f()).fold(f64::INFINITY, f64::min)
}

fn wc_l(path: &Path) -> f64 {
    best(|| {
        let t = Instant::now();
        let o = Command::new("wc").arg("-l").arg(path).output().expect("wc");
        assert!(o.status.success());
        t.elapsed().as_secs_f64()
    })
}

fn main() {
    let two = walk(2.0);
    let path = two.to_string_lossy().to_string();
    let manifest = two.with_file_name("manifest.toml");
    let bytes = std::fs::metadata(&two).map_or(0, |m| m.len());

    // Import alone: the streaming reader, on its own, one core.
    let mut rows = 0;
    let import_s = best(|| {
        let t = Instant::now();
        let (_, mut r) = open_pdr_recording(&two).expect("open");
        rows = r.by_ref().count();
        r.finish().expect("read");
        t.elapsed().as_secs_f64()
    });
    println!(
        "import: {rows} rows ({:.0} MB) in {import_s:.3} s: {:.0} ns/row",
        bytes as f64 / 1e6,
        import_s * 1e9 / rows as f64
    );

    // The pipeline alone, on the samples in memory.
    let (h, rec) = pdr::imu::read_recording(&two).expect("read");
    let pipe_s = best(|| {
        let t = Instant::now();
        let mut p = Pipeline::new(NavConfig::default(), h.rate_hz);
        let mut ev = Vec::new();
        for s in &rec.samples {
            p.push_into(s, &mut ev);
            ev.clear();
        }
        p.finish();
        std::hint::black_box(p.position_n());
        t.elapsed().as_secs_f64()
    });
    println!(
        "pipeline: {:.2} M samples/s ({:.0} ns/sample)",
        rec.samples.len() as f64 / pipe_s / 1e6,
        pipe_s * 1e9 / rec.samples.len() as f64
    );
    drop(rec);

    // Streamed in-process: reader thread + pipeline.
    let stream_s = best(|| {
        let t = Instant::now();
        let (_, r) = open_pdr_recording(&two).expect("open");
        let mut s = Prefetch::start(r);
        let mut p = Pipeline::new(NavConfig::default(), h.rate_hz);
        let mut ev = Vec::new();
        for x in s.by_ref() {
            p.push_into(&x, &mut ev);
            ev.clear();
        }
        s.finish().expect("read");
        t.elapsed().as_secs_f64()
    });
    println!(
        "import + pipeline streamed (2 threads): {:.0} ns/sample",
        stream_s * 1e9 / rows as f64
    );

    // Whole eval against wc -l, back to back.
    let wc = wc_l(&two);
    let m = manifest.to_string_lossy().to_string();
    let eval_s = best(|| run(&["eval", &m]).0);
    println!(
        "eval of the 2-hour walk: {eval_s:.2} s, wc -l {wc:.3} s: {:.1} x wc -l ({:.0} ns/sample)",
        eval_s / wc,
        eval_s * 1e9 / rows as f64
    );
    for set in ["manifest.toml", "gaits/manifest.toml"] {
        let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../shared/datasets")
            .join(set);
        if p.exists() {
            let ps = p.to_string_lossy().to_string();
            let (s, mb) = run(&["eval", &ps]);
            println!("eval {set} of the shared datasets: {s:.2} s, peak {mb:.1} MB");
        }
    }

    // Peak memory: 2 and 4 hours.
    for (hours, file) in [
        (2.0, path.clone()),
        (4.0, walk(4.0).to_string_lossy().into()),
    ] {
        let gpx = data_dir().join("out.gpx").to_string_lossy().to_string();
        let man = Path::new(&file)
            .with_file_name("manifest.toml")
            .to_string_lossy()
            .to_string();
        for (what, args) in [
            ("replay --no-tui", vec!["replay", "--no-tui", &file]),
            (
                "export -f gpx",
                vec![
                    "export",
                    "-f",
                    "gpx",
                    "--origin",
                    "45,7,300,0",
                    &file,
                    "-o",
                    &gpx,
                ],
            ),
            ("eval", vec!["eval", &man]),
        ] {
            let (s, mb) = run(&args);
            println!("{hours} h walk, {what}: {s:.2} s, peak {mb:.1} MB");
        }
    }
}
