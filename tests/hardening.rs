//! The hardening issue's reproductions, each as a test: the file survives or the
//! command fails clearly; no panic (exit 101) or abort (134); every command stops on
//! SIGTERM and SIGINT within 2 s; a closed stdout ends quietly.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_pdr");

fn demo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/demo/walk.csv")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pdr-hard-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn pdr(args: &[&str]) -> Output {
    Command::new(BIN)
        .args(args)
        .env("XDG_DATA_HOME", std::env::temp_dir().join("pdr-hard-data"))
        .output()
        .expect("run pdr")
}

/// Failed clearly: exit 1 (not a panic or an abort) with `want` in the message.
fn fails_with(out: &Output, want: &str) -> String {
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(err.contains(want), "wanted {want:?} in: {err}");
    err
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn an_export_never_overwrites_its_input() {
    let d = tmp("self");
    let w = d.join("w.csv");
    std::fs::copy(demo(), &w).unwrap();
    let before = std::fs::read(&w).unwrap();
    let marks = d.join("w-marks.csv");
    std::fs::write(&marks, "t_s,label\n5.0,start\n").unwrap();
    std::fs::hard_link(&w, d.join("link.csv")).unwrap();
    for (out, fmt) in [
        (w.clone(), "csv"),
        (d.join("./w.csv"), "local"),
        (marks.clone(), "csv"),
        (d.join("link.csv"), "geojson"),
    ] {
        let o = pdr(&[
            "export",
            s(&w),
            "-f",
            fmt,
            "-o",
            s(&out),
            "--origin",
            "0,0,0,0",
        ]);
        fails_with(&o, "would destroy it");
    }
    let o = pdr(&["plot", s(&w), "-o", s(&w)]);
    assert_eq!(o.status.code(), Some(1));
    assert_eq!(std::fs::read(&w).unwrap(), before, "the recording is whole");
    assert_eq!(
        std::fs::read_to_string(&marks).unwrap(),
        "t_s,label\n5.0,start\n"
    );
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn a_planted_temporary_symlink_is_not_followed() {
    let d = tmp("symlink");
    let precious = d.join("precious.txt");
    std::fs::write(&precious, "keep me").unwrap();
    for name in ["out.csv.tmp", ".out.csv.tmp"] {
        std::os::unix::fs::symlink(&precious, d.join(name)).unwrap();
    }
    let out = d.join("out.csv");
    let o = pdr(&["export", s(&demo()), "-f", "csv", "-o", s(&out)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read_to_string(&precious).unwrap(), "keep me");
    assert!(std::fs::read_to_string(&out).unwrap().starts_with("step,"));
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn two_exports_to_one_path_never_mix() {
    let d = tmp("race");
    let out = d.join("out");
    for _ in 0..5 {
        let spawn = |fmt: &str| {
            Command::new(BIN)
                .args(["export", s(&demo()), "-f", fmt, "-o", s(&out)])
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .unwrap()
        };
        let (mut a, mut b) = (spawn("local"), spawn("csv"));
        a.wait().unwrap();
        b.wait().unwrap();
        let text = std::fs::read_to_string(&out).unwrap();
        let xml = text.starts_with("<?xml") && text.trim_end().ends_with("</pdrtrack>");
        let csv = text.starts_with("step,") && !text.contains('<');
        assert!(xml ^ csv, "one writer's file, whole: {}", &text[..80]);
    }
    let left: Vec<_> = std::fs::read_dir(&d).unwrap().collect();
    assert_eq!(left.len(), 1, "no temporaries left: {left:?}");
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn read_only_and_special_targets_are_refused() {
    let d = tmp("targets");
    let ro = d.join("ro.csv");
    std::fs::write(&ro, "old").unwrap();
    let mut p = std::fs::metadata(&ro).unwrap().permissions();
    p.set_readonly(true);
    std::fs::set_permissions(&ro, p).unwrap();
    let o = pdr(&["export", s(&demo()), "-f", "csv", "-o", s(&ro)]);
    fails_with(&o, "read-only");
    assert_eq!(std::fs::read_to_string(&ro).unwrap(), "old");
    let o = pdr(&["export", s(&demo()), "-f", "csv", "-o", s(&ro), "--force"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(std::fs::read_to_string(&ro).unwrap().starts_with("step,"));
    let o = pdr(&["export", s(&demo()), "-f", "csv", "-o", s(&d)]);
    fails_with(&o, "directory");
    if Path::new("/dev/full").exists() {
        let o = pdr(&["export", s(&demo()), "-f", "csv", "-o", "/dev/full"]);
        fails_with(&o, "device");
        use std::os::unix::fs::FileTypeExt;
        let ft = std::fs::metadata("/dev/full").unwrap().file_type();
        assert!(ft.is_char_device(), "/dev/full is still a device");
    }
    std::fs::remove_dir_all(&d).unwrap();
}

/// Sends `sig` to a child and waits for it: its exit code and how long it took.
fn signal(child: &mut Child, sig: &str) -> (Option<i32>, Duration) {
    let t0 = Instant::now();
    Command::new("kill")
        .args([&format!("-{sig}"), &child.id().to_string()])
        .status()
        .unwrap();
    loop {
        if let Some(st) = child.try_wait().unwrap() {
            return (st.code(), t0.elapsed());
        }
        if t0.elapsed() > Duration::from_secs(5) {
            let _ = child.kill();
            panic!("still running 5 s after SIG{sig}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A long simulated walk (about 200 000 samples).
fn long_walk(d: &Path) -> PathBuf {
    let sc = d.join("long.toml");
    std::fs::write(
        &sc,
        "seed = 3\nrate_hz = 200\nloops = 6\nspeed_mps = 1.3\nstart_still_s = 5\n\
         [path]\nshape = \"rectangle\"\nwidth_m = 30\nheight_m = 20\n",
    )
    .unwrap();
    let o = pdr(&["simulate", s(&sc), "-o", s(&d.join("sim"))]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    d.join("sim/walk.csv")
}

#[test]
fn every_command_stops_on_sigterm_and_sigint() {
    let d = tmp("signals");
    let walk = long_walk(&d);
    let sc = d.join("long.toml");
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec![
                "replay".into(),
                s(&demo()).into(),
                "--no-tui".into(),
                "--speed".into(),
                "1".into(),
            ],
            "TERM",
        ),
        (
            vec![
                "demo".into(),
                "--no-tui".into(),
                "--speed".into(),
                "1".into(),
            ],
            "INT",
        ),
        (
            vec![
                "simulate".into(),
                s(&sc).into(),
                "-o".into(),
                s(&d.join("sim2")).into(),
            ],
            "TERM",
        ),
        (
            vec![
                "export".into(),
                s(&walk).into(),
                "-f".into(),
                "local".into(),
                "-o".into(),
                s(&d.join("x.xml")).into(),
            ],
            "TERM",
        ),
        (
            vec!["replay".into(), s(&walk).into(), "--no-tui".into()],
            "HUP",
        ),
    ];
    for (args, sig) in cases {
        let mut c = Command::new(BIN)
            .args(&args)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(300));
        let (code, took) = signal(&mut c, sig);
        let mut err = String::new();
        c.stderr.take().unwrap().read_to_string(&mut err).unwrap();
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert!(
            took < Duration::from_secs(2),
            "{args:?}: {took:?} after SIG{sig}"
        );
        // Stopped by the signal (128 + its number), or finished just before it.
        let want = match sig {
            "INT" => 130,
            "TERM" => 143,
            _ => 129,
        };
        assert!(
            code == Some(want) || code == Some(0),
            "{args:?}: {code:?} {err}"
        );
    }
    // No temporary left behind by the interrupted export and simulation.
    for dir in [d.clone(), d.join("sim2")] {
        if let Ok(rd) = std::fs::read_dir(&dir) {
            for e in rd.flatten() {
                let n = e.file_name().to_string_lossy().into_owned();
                assert!(!n.ends_with(".tmp"), "{} left behind", e.path().display());
            }
        }
    }
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn a_fifo_or_a_device_is_refused_not_waited_on() {
    let d = tmp("fifo");
    let fifo = d.join("walk.csv");
    let made = Command::new("mkfifo").arg(&fifo).status();
    if made.is_ok_and(|s| s.success()) {
        let t0 = Instant::now();
        let o = pdr(&["replay", s(&fifo), "--no-tui"]);
        fails_with(&o, "FIFO");
        assert!(t0.elapsed() < Duration::from_secs(2));
    }
    let o = pdr(&["replay", "/dev/zero", "--no-tui"]);
    fails_with(&o, "device");
    let o = pdr(&["replay", s(&d), "--no-tui"]);
    fails_with(&o, "directory");
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn a_closed_stdout_ends_quietly() {
    let d = tmp("pipe");
    let m = d.join("manifest.toml");
    std::fs::copy(demo(), d.join("walk.csv")).unwrap();
    std::fs::write(
        &m,
        "[[recording]]\nname = \"w\"\nfile = \"walk.csv\"\nrate_hz = 200.0\nskip_lines = 7\n\
         time = { column = 0, unit = \"s\" }\ngyro = { columns = [1, 2, 3], unit = \"rad/s\" }\n\
         accel = { columns = [4, 5, 6], unit = \"m/s^2\" }\ntruth = { kind = \"closed-loop\" }\n",
    )
    .unwrap();
    for args in [
        vec!["demo", "--no-tui"],
        vec!["eval", s(&m)],
        vec!["loops", s(&demo())],
        vec!["export", s(&demo()), "-f", "csv", "-o", s(&d.join("o.csv"))],
    ] {
        let mut c = Command::new(BIN)
            .args(&args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        // Like `| head -c 10`: read a little, then close.
        let mut head = [0u8; 10];
        let _ = c.stdout.as_mut().unwrap().read(&mut head);
        drop(c.stdout.take());
        let st = c.wait().unwrap();
        let mut err = String::new();
        c.stderr.take().unwrap().read_to_string(&mut err).unwrap();
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert!(
            matches!(st.code(), Some(0) | Some(141)),
            "{args:?}: {st:?} {err}"
        );
    }
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn huge_numbers_in_files_are_errors_not_panics() {
    let d = tmp("huge");
    let demo_text = std::fs::read_to_string(demo()).unwrap();
    // Recording headers.
    for rate in ["1e300", "1e10", "0", "nan", "-5"] {
        let p = d.join(format!("rate-{rate}.csv"));
        let t = demo_text.replacen("# rate_hz: 200", &format!("# rate_hz: {rate}"), 1);
        assert_ne!(t, demo_text);
        std::fs::write(&p, t).unwrap();
        fails_with(&pdr(&["replay", s(&p), "--no-tui"]), "rate_hz");
    }
    // A row at t = 1e30.
    let mut lines: Vec<&str> = demo_text.lines().collect();
    let row = lines[10].to_string();
    let bad = format!("1e30{}", &row[row.find(',').unwrap()..]);
    lines.insert(11, &bad);
    let p = d.join("jump.csv");
    std::fs::write(&p, lines.join("\n") + "\n").unwrap();
    fails_with(&pdr(&["replay", s(&p), "--no-tui"]), "clock is broken");
    // A rate that disagrees with the timestamps.
    let p = d.join("rate400.csv");
    std::fs::write(
        &p,
        demo_text.replacen("# rate_hz: 200", "# rate_hz: 400", 1),
    )
    .unwrap();
    let e = fails_with(&pdr(&["replay", s(&p), "--no-tui"]), "400 Hz");
    assert!(e.contains("200.0 Hz"), "{e}");
    // Manifests.
    std::fs::copy(demo(), d.join("walk.csv")).unwrap();
    let manifest = |extra: &str, rate: &str| {
        format!(
            "[[recording]]\nname = \"w\"\nfile = \"walk.csv\"\nrate_hz = {rate}\nskip_lines = 7\n\
             {extra}\ngyro = {{ columns = [1, 2, 3], unit = \"rad/s\" }}\n\
             accel = {{ columns = [4, 5, 6], unit = \"m/s^2\" }}\n"
        )
    };
    let m = d.join("m.toml");
    for (extra, rate, want) in [
        ("time = { column = 0, unit = \"s\" }", "1e300", "rate_hz"),
        (
            "time = { column = 9223372036854775807, unit = \"s\" }",
            "200.0",
            "column",
        ),
        (
            "time = { column = 0, unit = \"s\" }\nmin_fields = 99999999",
            "200.0",
            "min_fields",
        ),
    ] {
        std::fs::write(&m, manifest(extra, rate)).unwrap();
        fails_with(&pdr(&["eval", s(&m)]), want);
    }
    // Waypoints with a NaN time.
    std::fs::write(
        &m,
        manifest("time = { column = 0, unit = \"s\" }", "200.0")
            + "truth = { kind = \"waypoints\", file = \"wp.csv\" }\n",
    )
    .unwrap();
    std::fs::write(d.join("wp.csv"), "time_s,x_m,y_m\n0,0,0\nnan,1,1\n5,2,2\n").unwrap();
    fails_with(&pdr(&["eval", s(&m)]), "wp.csv:3");
    // Scenario numbers.
    for (k, v) in [("start_still_s", "1e15"), ("loops", "1000")] {
        let sc = d.join("s.toml");
        std::fs::write(
            &sc,
            format!("{k} = {v}\n[path]\nshape = \"rectangle\"\nwidth_m = 1000\nheight_m = 1000\n"),
        )
        .unwrap();
        fails_with(&pdr(&["simulate", s(&sc), "-o", s(&d.join("o"))]), k);
    }
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn inputs_are_bounded_and_manifests_stay_in_their_folder() {
    let d = tmp("bounded");
    // A 2 GB sparse file: refused in its first 64 KiB.
    let sparse = d.join("sparse.csv");
    std::fs::File::create(&sparse)
        .unwrap()
        .set_len(2 << 30)
        .unwrap();
    let t0 = Instant::now();
    fails_with(
        &pdr(&["replay", s(&sparse), "--no-tui"]),
        "longer than 64 KiB",
    );
    assert!(t0.elapsed() < Duration::from_secs(3));
    // A 50 KB bad field: the message quotes 200 characters of it.
    let demo_text = std::fs::read_to_string(demo()).unwrap();
    let mut lines: Vec<String> = demo_text.lines().map(String::from).collect();
    lines[12] = format!("0.04,{},0,0,0,0,9.8,22.0", "x".repeat(50_000));
    let p = d.join("long-field.csv");
    std::fs::write(&p, lines.join("\n") + "\n").unwrap();
    let e = fails_with(&pdr(&["replay", s(&p), "--no-tui"]), "long-field.csv:13");
    assert!(e.len() < 600, "{} bytes of message", e.len());
    // Manifest paths.
    let m = d.join("m.toml");
    for (file, want) in [
        ("/etc/passwd", "absolute"),
        ("../../etc/passwd", ".."),
        ("/dev/zero", "absolute"),
    ] {
        std::fs::write(
            &m,
            format!(
                "[[recording]]\nname = \"w\"\nfile = \"{file}\"\nrate_hz = 200.0\n\
                 gyro = {{ columns = [1, 2, 3], unit = \"rad/s\" }}\n\
                 accel = {{ columns = [4, 5, 6], unit = \"m/s^2\" }}\n"
            ),
        )
        .unwrap();
        let e = fails_with(&pdr(&["eval", s(&m)]), want);
        assert!(!e.contains("root:"), "nothing of the file is echoed: {e}");
    }
    fails_with(&pdr(&["eval", s(&m), "--allow-outside"]), "device");
    std::fs::remove_dir_all(&d).unwrap();
}
