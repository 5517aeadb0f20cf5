//! Helpers shared by the integration tests (each test file uses some of them).
#![allow(dead_code)]

pub mod broker;
pub mod gait;
pub mod peak;
pub mod slow_link;

use std::io::Write;
use std::path::PathBuf;

/// Says that a test could not run, where the test runner shows it: the runner
/// captures `eprintln!`, not a direct write to the standard error stream. `.ci/run`
/// counts these lines in its closing line.
pub fn skipped(test: &str, why: &str) {
    let _ = writeln!(std::io::stderr(), "SKIPPED {test}: {why}");
}

/// A file of the shared datasets beside the repository, or None (said as SKIPPED) when
/// it is not there. In CI it must be there.
pub fn shared_dataset(rel: &str, test: &str) -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/datasets")
        .join(rel);
    if p.exists() {
        Some(p)
    } else if std::env::var_os("CI").is_some() {
        panic!(
            "{} is missing: CI must have the shared datasets",
            p.display()
        );
    } else {
        skipped(
            test,
            &format!(
                "{} not found (clone beside ../shared to run the accuracy bars)",
                p.display()
            ),
        );
        None
    }
}
