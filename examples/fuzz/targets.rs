//! The fuzz targets and their mutator (shared by `examples/fuzz/main.rs`, which runs them at
//! scale, and `tests/fuzz.rs`, which runs the kept corpus and a short burst).
//!
//! Each target takes arbitrary bytes and must return without panicking; an `Err` is a
//! fine answer. Inputs are mutations of valid seeds (byte flips, insertions, cuts,
//! repeated spans, and numbers swapped for hostile ones: 0, -1, NaN, infinities, 1e300,
//! 2^63 - 1), so they reach past the parsers' first checks.

#![allow(dead_code)]

use std::path::Path;

use pdr::imu::protocol::{Protocol, Settings};

pub const DEMO: &str = include_str!("../../assets/demo/walk.csv");
pub const SCENARIO: &str = include_str!("../../config/scenarios/demo.toml");
pub const CONFIG: &str = include_str!("../../config/pdr.toml");
pub const MANIFEST: &str = r#"
[[recording]]
name = "w"
file = "walk.csv"
rate_hz = 200.0
delimiter = ","
skip_lines = 7
min_fields = 7
time = { column = 0, unit = "s" }
gyro = { columns = [1, 2, 3], unit = "rad/s" }
accel = { columns = [4, 5, 6], unit = "m/s^2" }
mag = { columns = [7, 8, 9], unit = "uT" }
temperature = 7
truth = { kind = "closed-loop", tolerance_m = 0.01 }
"#;

/// A small deterministic generator (xorshift64*).
pub struct Rng(pub u64);

impl Rng {
    pub fn next(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.0 = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    pub fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next() % n as u64) as usize
        }
    }
}

const HOSTILE: [&str; 12] = [
    "0",
    "-1",
    "nan",
    "inf",
    "-inf",
    "1e300",
    "1e-300",
    "9223372036854775807",
    "-0",
    "1e10",
    "4294967296",
    "",
];

/// One to four mutations of `seed`.
pub fn mutate(seed: &[u8], rng: &mut Rng) -> Vec<u8> {
    let mut v = seed.to_vec();
    for _ in 0..1 + rng.below(4) {
        let n = v.len();
        match rng.below(8) {
            0 if n > 0 => {
                let i = rng.below(n);
                v[i] ^= 1 << rng.below(8);
            }
            1 => {
                let i = rng.below(n + 1);
                v.insert(i, rng.next() as u8);
            }
            2 if n > 0 => {
                let a = rng.below(n);
                let b = (a + 1 + rng.below(64)).min(n);
                v.drain(a..b);
            }
            3 if n > 0 => {
                let a = rng.below(n);
                let b = (a + 1 + rng.below(256)).min(n);
                let span = v[a..b].to_vec();
                let at = rng.below(v.len() + 1);
                v.splice(at..at, span);
            }
            4 => {
                // A number swapped for a hostile one.
                let starts: Vec<usize> = (0..n)
                    .filter(|&i| v[i].is_ascii_digit() && (i == 0 || !v[i - 1].is_ascii_digit()))
                    .collect();
                if !starts.is_empty() {
                    let a = starts[rng.below(starts.len())];
                    let mut b = a;
                    while b < n && (v[b].is_ascii_digit() || v[b] == b'.' || v[b] == b'e') {
                        b += 1;
                    }
                    let h = HOSTILE[rng.below(HOSTILE.len())].as_bytes().to_vec();
                    v.splice(a..b, h);
                }
            }
            5 if n > 0 => v.truncate(rng.below(n)),
            6 => {
                let i = rng.below(n + 1);
                v.insert(i, b'\n');
            }
            _ => {
                let i = rng.below(n + 1);
                let junk: Vec<u8> = (0..rng.below(16)).map(|_| rng.next() as u8).collect();
                v.splice(i..i, junk);
            }
        }
    }
    v
}

/// A target: its name, its seed, and what it runs.
#[derive(Clone)]
pub struct Target {
    pub name: &'static str,
    pub seed: fn() -> Vec<u8>,
    /// Whether the input was accepted (parsed, or decoded to at least one sample).
    pub run: fn(&[u8]) -> bool,
}

fn text(b: &[u8]) -> std::borrow::Cow<'_, str> {
    String::from_utf8_lossy(b)
}

fn demo_head() -> Vec<u8> {
    DEMO.lines()
        .take(300)
        .collect::<Vec<_>>()
        .join("\n")
        .into_bytes()
}

fn recording(b: &[u8]) -> bool {
    match pdr::imu::recording::parse_pdr_recording(&text(b), Path::new("fuzz.csv")) {
        Ok((h, r)) => {
            // What reads must also navigate.
            let _ = pdr::walk::navigate(&r.samples, &pdr::nav::NavConfig::default(), h.rate_hz);
            true
        }
        Err(_) => false,
    }
}

fn manifest(b: &[u8]) -> bool {
    match pdr::imu::Manifest::parse(&text(b), Path::new("fuzz.toml")) {
        Ok(m) => {
            for spec in &m.recordings {
                let _ =
                    pdr::imu::stream::parse_recording(spec, &DEMO[..20_000], Path::new("w.csv"));
            }
            true
        }
        Err(_) => false,
    }
}

fn scenario(b: &[u8]) -> bool {
    pdr::sim::Scenario::parse(&text(b), Path::new("fuzz.toml")).is_ok()
}

fn config(b: &[u8]) -> bool {
    pdr::config::AppConfig::parse(&text(b), Path::new("fuzz.toml")).is_ok()
}

fn settings_decode(p: Protocol, b: &[u8]) -> bool {
    let live = pdr::live::LiveConfig::default();
    let settings: Settings = live.protocol_settings();
    let mut d = p.imp().decoder(&settings);
    let mut out = Vec::new();
    // In uneven chunks, as a serial port hands them over.
    let mut i = 0;
    let mut k = 1usize;
    while i < b.len() {
        let n = (k % 97 + 1).min(b.len() - i);
        d.push(&b[i..i + n], &mut out);
        i += n;
        k = k.wrapping_mul(31).wrapping_add(7);
    }
    let _ = d.counters();
    !out.is_empty()
}

fn encoded(p: Protocol) -> Vec<u8> {
    let live = pdr::live::LiveConfig::default();
    let settings = live.protocol_settings();
    let (_, rec) =
        pdr::imu::recording::parse_pdr_recording(DEMO, Path::new("demo.csv")).expect("demo");
    rec.samples
        .iter()
        .take(40)
        .flat_map(|s| p.imp().encode(s, &settings))
        .collect()
}

pub fn targets() -> Vec<Target> {
    vec![
        Target {
            name: "recording",
            seed: demo_head,
            run: recording,
        },
        Target {
            name: "manifest",
            seed: || MANIFEST.as_bytes().to_vec(),
            run: manifest,
        },
        Target {
            name: "scenario",
            seed: || SCENARIO.as_bytes().to_vec(),
            run: scenario,
        },
        Target {
            name: "config",
            seed: || CONFIG.as_bytes().to_vec(),
            run: config,
        },
        Target {
            name: "memsense",
            seed: || encoded(Protocol::Memsense),
            run: |b| settings_decode(Protocol::Memsense, b),
        },
        Target {
            name: "csv",
            seed: || encoded(Protocol::Csv),
            run: |b| settings_decode(Protocol::Csv, b),
        },
        Target {
            name: "mip",
            seed: || encoded(Protocol::Mip),
            run: |b| settings_decode(Protocol::Mip, b),
        },
        Target {
            name: "xsens",
            seed: || encoded(Protocol::Xsens),
            run: |b| settings_decode(Protocol::Xsens, b),
        },
    ]
}

/// What a run found.
pub struct Outcome {
    /// The first input that panicked.
    pub panic: Option<Vec<u8>>,
    pub accepted: u64,
}

/// Runs `n` mutated inputs through a target.
pub fn run(t: &Target, n: u64, seed: u64) -> Outcome {
    let base = (t.seed)();
    let mut rng = Rng(seed | 1);
    let mut pool: Vec<Vec<u8>> = vec![base];
    let mut accepted = 0;
    for _ in 0..n {
        let from = &pool[rng.below(pool.len())];
        let input = mutate(from, &mut rng);
        match std::panic::catch_unwind(|| (t.run)(&input)) {
            Err(_) => {
                return Outcome {
                    panic: Some(input),
                    accepted,
                };
            }
            Ok(true) => {
                accepted += 1;
                // Accepted inputs seed further mutations now and then, to reach deeper.
                if pool.len() < 64 && rng.below(50) == 0 {
                    pool.push(input);
                }
            }
            Ok(false) => {}
        }
    }
    Outcome {
        panic: None,
        accepted,
    }
}
