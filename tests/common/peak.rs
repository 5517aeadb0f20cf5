//! The peak resident memory a `pdr` command reports with `PDR_PEAK_MEMORY=1` (the
//! kernel's `VmHWM`, on standard error): shared by the memory test and the benchmarks.

/// The environment variable that asks for the report.
pub const PEAK_ENV: &str = "PDR_PEAK_MEMORY";

/// The peak in kB from a command's standard error, if it reported one.
pub fn peak_kb(stderr: &str) -> Option<f64> {
    stderr
        .lines()
        .find_map(|l| l.strip_prefix("pdr: peak resident memory "))
        .and_then(|v| v.trim_end_matches(" kB").trim().parse().ok())
}
