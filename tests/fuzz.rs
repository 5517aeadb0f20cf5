//! The fuzz targets (see `examples/fuzz/`, which runs millions of inputs; `.ci/run`
//! runs it): every kept input under `tests/fuzz-corpus/` through every target, and a
//! short burst of fresh mutations, without a panic.

#[path = "../examples/fuzz/targets.rs"]
mod fuzz_targets;

#[test]
fn the_kept_corpus_passes_every_target() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz-corpus");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .collect();
    files.sort();
    assert!(files.len() >= 8, "{} corpus files", files.len());
    for f in &files {
        let bytes = std::fs::read(f).unwrap();
        for t in fuzz_targets::targets() {
            let r = std::panic::catch_unwind(|| (t.run)(&bytes));
            assert!(r.is_ok(), "{} panics on {}", t.name, f.display());
        }
    }
}

#[test]
fn a_short_burst_of_mutations_passes_every_target() {
    for t in fuzz_targets::targets() {
        let out = fuzz_targets::run(&t, 2_000, 0xC0FFEE);
        assert!(out.panic.is_none(), "{} panics", t.name);
        assert!(out.accepted > 0, "{}: no input accepted", t.name);
    }
}
