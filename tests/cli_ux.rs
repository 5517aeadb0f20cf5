//! What a user meets first on the command line: help, completions, the manual, config
//! discovery, `-o -`, and results that say what happened.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn demo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/demo/walk.csv")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pdr-ux-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// pdr with a clean environment for config discovery (no user config, no PDR_CONFIG).
fn pdr_in(home: &Path, env: &[(&str, &Path)], args: &[&str]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_pdr"));
    c.args(args)
        .env_remove("PDR_CONFIG")
        .env("HOME", home)
        .env("XDG_CONFIG_HOME", home.join(".config"))
        .env("XDG_DATA_HOME", home.join("data"));
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("run pdr")
}

fn text(o: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

#[test]
fn completions_manual_version_and_help() {
    let d = tmp("help");
    let o = pdr_in(&d, &[], &["completions", "bash"]);
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        out.contains("complete -F") && out.contains("export"),
        "{out}"
    );
    let o = pdr_in(&d, &[], &["man"]);
    assert!(o.status.success() && text(&o).0.contains(".TH pdr 1"));
    let (out, _) = text(&pdr_in(&d, &[], &["--version"]));
    assert!(out.starts_with("pdr ") && out.contains("commit "), "{out}");
    // Every subcommand's help lists its values and an example.
    for sub in ["export", "live", "feed", "replay", "eval", "paper", "plot"] {
        let (out, _) = text(&pdr_in(&d, &[], &[sub, "--help"]));
        assert!(out.contains("Examples:"), "{sub}: {out}");
        assert!(
            !out.contains("shared/"),
            "{sub}: points outside the repository"
        );
    }
    let (out, _) = text(&pdr_in(&d, &[], &["export", "--help"]));
    assert!(out.contains("local") && out.contains("geojson") && out.contains("$PDR_CONFIG"));
    let (out, _) = text(&pdr_in(&d, &[], &["live", "--help"]));
    assert!(out.contains("memsense") && out.contains("xsens"), "{out}");
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn the_config_is_found_without_a_flag() {
    let d = tmp("config");
    let user = d.join(".config/pdr");
    std::fs::create_dir_all(&user).unwrap();
    std::fs::write(user.join("pdr.toml"), "[nav.shoe]\nthreshold = 1.5\n").unwrap();
    let o = pdr_in(&d, &[], &["config"]);
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    assert!(out.contains("the user's config file"), "{out}");
    assert!(out.contains("threshold = 1.5"), "{out}");
    assert!(
        out.contains("# [nav.shoe]: ") && out.contains("(threshold)"),
        "{out}"
    );
    assert!(out.contains("# [live]: defaults"), "{out}");
    // It takes effect: a bad value there is an error naming that file.
    std::fs::write(user.join("pdr.toml"), "[tui]\nfps = 99\n").unwrap();
    let o = pdr_in(&d, &[], &["replay", demo().to_str().unwrap(), "--no-tui"]);
    let (_, err) = text(&o);
    assert!(
        !o.status.success() && err.contains(".config/pdr/pdr.toml") && err.contains("tui.fps"),
        "{err}"
    );
    // $PDR_CONFIG comes before it, --config before both.
    let env_cfg = d.join("env.toml");
    std::fs::write(&env_cfg, "[export]\ntrack_rate_hz = 3.0\n").unwrap();
    let (out, _) = text(&pdr_in(&d, &[("PDR_CONFIG", &env_cfg)], &["config"]));
    assert!(
        out.contains("($PDR_CONFIG)") && out.contains("track_rate_hz = 3.0"),
        "{out}"
    );
    let flag = d.join("flag.toml");
    std::fs::write(&flag, "[export]\ntrack_rate_hz = 4.0\n").unwrap();
    let (out, _) = text(&pdr_in(
        &d,
        &[("PDR_CONFIG", &env_cfg)],
        &["config", "--config", flag.to_str().unwrap()],
    ));
    assert!(
        out.contains("(--config)") && out.contains("track_rate_hz = 4.0"),
        "{out}"
    );
    // Without any: the defaults, said so.
    std::fs::remove_file(user.join("pdr.toml")).unwrap();
    let (out, _) = text(&pdr_in(&d, &[], &["config"]));
    assert!(out.contains("built-in defaults"), "{out}");
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn dash_is_standard_output() {
    let d = tmp("stdout");
    let o = pdr_in(
        &d,
        &[],
        &["export", demo().to_str().unwrap(), "-f", "csv", "-o", "-"],
    );
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        out.starts_with("step,t_s,") && out.lines().count() == 89,
        "{out}"
    );
    assert!(err.contains("exported") && !d.join("-").exists());
    let o = pdr_in(&d, &[], &["plot", demo().to_str().unwrap(), "-o", "-"]);
    let (out, err) = text(&o);
    assert!(o.status.success() && out.contains("<svg"), "{err}");
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn results_say_what_happened() {
    let d = tmp("results");
    // A filter matching nothing is an error naming the pattern.
    let (_, err) = text(&pdr_in(&d, &[], &["paper", "--filter", "nomatch"]));
    assert!(err.contains("\"nomatch\" matches no table"), "{err}");
    // A stray mark: reported and ignored, and the closing check still applies.
    let w = d.join("w.csv");
    std::fs::copy(demo(), &w).unwrap();
    std::fs::write(d.join("w-marks.csv"), "t_s,label\n40.0,loop start\n").unwrap();
    let o = pdr_in(&d, &[], &["loops", w.to_str().unwrap()]);
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("40.0 s has no partner"), "{err}");
    assert!(out.contains("average (1 loop)"), "{out}");
    // A walk with no loop among others: a note, and the others' table.
    let open = d.join("open.csv");
    let demo_text = std::fs::read_to_string(demo()).unwrap();
    let cut: Vec<&str> = demo_text.lines().take(7 + 200 * 40).collect();
    std::fs::write(&open, cut.join("\n") + "\n").unwrap();
    let o = pdr_in(
        &d,
        &[],
        &["loops", w.to_str().unwrap(), open.to_str().unwrap()],
    );
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("note: ") && err.contains("open.csv: no loop") && !err.contains("pdr: "),
        "{err}"
    );
    assert!(
        err.contains("ends ") && err.contains(" m from where it started"),
        "{err}"
    );
    assert!(out.contains("average (1 loop)"), "{out}");
    std::fs::remove_dir_all(&d).unwrap();
}
