//! Sessions: the demo, replay, live navigation from the serial port, and the feeder.

use std::io::Write;
use std::path::PathBuf;

use anyhow::{Context, Result};
use pdr::config::AppConfig;

use super::args::*;
use super::*;

/// `pdr demo`.
pub(crate) fn demo(a: DemoArgs) -> Result<()> {
    let DemoArgs { speed, no_tui } = a;
    play_demo(speed, screen(no_tui))
}

/// `pdr replay`.
pub(crate) fn replay(a: ReplayArgs) -> Result<()> {
    let ReplayArgs {
        file,
        speed,
        no_tui,
        config,
        building,
        uplink,
    } = a;
    let mut cfg = load_config_building(config.as_ref(), building)?;
    // On the TAK map a replay is a replay: never the live unit, at wall-clock times.
    let on_screen = screen(no_tui);
    cfg.cot.replay_speed = Some(speed.unwrap_or(if on_screen { 1.0 } else { 0.0 }));
    let mut tx = super::transmit::transmitter(&mut cfg, &uplink)?;
    let feed = tx.as_mut().and_then(|t| t.feed());
    let r = if on_screen {
        // The whole file is checked before the screen opens (a bad row is an error
        // here, not a replay that stops half way), then streamed through the screen.
        let (header, reader) = pdr::imu::open_any(&file)?;
        reader.finish()?;
        let (_, reader) = pdr::imu::open_any(&file)?;
        let events = pdr::imu::events_log::read_events_beside(&file)?;
        let src = pdr::live::ReplaySession::start(
            pdr::imu::Prefetch::start(reader),
            header.rate_hz,
            cfg.nav.clone(),
            speed.unwrap_or(1.0),
            &file.display().to_string(),
            pdr::live::ReplayWith {
                uplink: feed,
                fixes: pdr::imu::gnss_log::read_fixes_beside(&file)?.unwrap_or_default(),
                alarm: cfg.alarm.clone(),
                keys: pdr::live::recorded_keys(&events),
                check_ins: pdr::live::recorded_check_ins(&events),
            },
        )?;
        let r = show(&cfg, &src, Some(file.clone()));
        drop(src);
        r
    } else {
        run_replay(&file, speed.unwrap_or(0.0), &cfg, feed)
    };
    // What the uplink still holds is delivered (or left queued) after the session.
    let done = tx.map_or(Ok(()), |t| t.finish());
    r.and(done)
}

/// `pdr live`.
pub(crate) fn live(a: LiveArgs) -> Result<()> {
    let LiveArgs {
        port,
        baud,
        protocol,
        record,
        no_record,
        no_tui,
        duration,
        config,
        building,
        gnss,
        uplink,
    } = a;
    let mut cfg = load_config_building(config.as_ref(), building)?;
    if let Some(p) = port {
        cfg.live.port = p;
    }
    if let Some(g) = gnss {
        pdr::session::gnss::GnssUrl::parse(&g, cfg.gnss.baud)
            .and_then(|u| u.check())
            .map_err(|m| anyhow::anyhow!("--gnss {m}"))?;
        cfg.gnss.source = g;
    }
    if let Some(b) = baud {
        cfg.live.baud = b;
    }
    if let Some(p) = protocol {
        cfg.live.protocol = p;
    }
    // What the command line set is checked as the config file's values are.
    cfg.live
        .validate()
        .map_err(|e| anyhow::anyhow!("--baud/--port/--protocol: {e}"))?;
    let record_dir = if no_record || (!cfg.live.record && record.is_none()) {
        None
    } else {
        Some(record.unwrap_or_else(|| cfg.live.data_dir()))
    };
    let mut tx = super::transmit::transmitter(&mut cfg, &uplink)?;
    let feed = tx.as_mut().and_then(|t| t.feed());
    let r = run_live(cfg, record_dir, duration, screen(no_tui), feed);
    let done = tx.map_or(Ok(()), |t| t.finish());
    r.and(done)
}

/// `pdr feed`.
pub(crate) fn feed(a: FeedArgs) -> Result<()> {
    let FeedArgs {
        port,
        protocol,
        baud,
        speed,
        file,
        config,
    } = a;
    let cfg = load_config(config.as_ref())?;
    run_feed(&port, protocol, baud, speed, &file, &cfg.live)
}

/// Runs the screen on a source until the user quits.
pub(crate) fn show(
    cfg: &AppConfig,
    source: &dyn pdr::live::StateSource,
    recording: Option<PathBuf>,
) -> Result<()> {
    super::signals::stops_by_itself();
    use pdr::tui::App;
    let log_path = if cfg.tui.log_file.is_empty() {
        cfg.live.data_dir().join("pdr.log")
    } else {
        PathBuf::from(&cfg.tui.log_file)
    };
    super::logging::to_file(&log_path);
    tracing::info!("screen opened");
    let open = &super::signals::SCREEN_OPEN;
    open.store(true, std::sync::atomic::Ordering::SeqCst);
    let mut app = App::new(cfg.tui.clone(), App::color_from_env());
    app.recording = recording;
    app.nav = cfg.nav.clone();
    app.export = cfg.export.clone();
    app.points = super::report::known_points(cfg)?;
    let r = pdr::tui::run::run_terminal(&mut app, source, &STOP);
    open.store(false, std::sync::atomic::Ordering::SeqCst);
    r.context("the screen failed")?;
    Ok(())
}

/// The bundled walk copied to `DATA_DIR/demo/walk.csv` (once), so that the demo's
/// marks, loop table and export are saved somewhere a user can find them.
fn demo_copy(cfg: &AppConfig) -> Option<PathBuf> {
    let dir = cfg.live.data_dir().join("demo");
    let path = dir.join("walk.csv");
    let same = std::fs::read(&path).is_ok_and(|b| b == DEMO_WALK.as_bytes());
    if !same {
        let written = std::fs::create_dir_all(&dir)
            .and_then(|()| pdr::files::write_output(&path, |w| w.write_all(DEMO_WALK.as_bytes())));
        if let Err(e) = written {
            tracing::warn!("the demo's copy {}: {e}", path.display());
            return None;
        }
    }
    Some(path)
}

/// Plays the bundled demo walk through the live pipeline.
pub(crate) fn play_demo(speed: Option<f64>, on_screen: bool) -> Result<()> {
    super::signals::stops_by_itself();
    let path = std::path::Path::new("assets/demo/walk.csv");
    let (header, rec) = pdr::imu::recording::parse_pdr_recording(DEMO_WALK, path)?;
    if on_screen {
        let cfg = AppConfig::default();
        let src = pdr::live::ReplaySession::start(
            rec.samples,
            header.rate_hz,
            cfg.nav.clone(),
            speed.unwrap_or(1.0),
            "assets/demo/walk.csv",
            pdr::live::ReplayWith {
                alarm: cfg.alarm.clone(),
                ..Default::default()
            },
        )?;
        // The demo's marks, loops and exports are kept beside a copy of the walk in
        // the data directory (where a live session's would be); without one, the
        // screen says there is nothing to export.
        let copy = demo_copy(&cfg);
        return show(&cfg, &src, copy);
    }
    let speed = speed.unwrap_or(0.0);
    let mut out = std::io::stdout().lock();
    writeln!(
        out,
        "pdr demo: the bundled walk ({}, {:.0} s at {} Hz, {}), no hardware needed",
        header
            .extra
            .iter()
            .find(|(k, _)| k == "description")
            .map_or("a simulated walk", |(_, v)| v.as_str()),
        rec.duration_s(),
        header.rate_hz,
        header.sensor
    )?;
    play(
        &mut out,
        rec.samples.iter().copied(),
        Playback {
            rate_hz: header.rate_hz,
            speed,
            every_s: 5.0,
            nav: &pdr::nav::NavConfig::default(),
            fixes: &[],
            alarm: &pdr::alarm::AlarmConfig::default(),
            keys: &[],
            check_ins: &[],
            origin_error: None,
        },
        None,
        |_| Ok(None),
    )
}

/// `pdr live`: the session thread owns the port; this thread prints a status line a
/// second until Ctrl-C (or `--duration`).
pub(crate) fn run_live(
    cfg: AppConfig,
    record_dir: Option<PathBuf>,
    duration: Option<f64>,
    on_screen: bool,
    uplink: Option<pdr::live::UplinkFeed>,
) -> Result<()> {
    super::signals::stops_by_itself();
    use pdr::live::{LiveSession, LiveState, Opener, SessionSetup, StateSource, serial_opener};
    let stop = &STOP;
    // The port must open now: a wrong name is an error that lists the ports there are,
    // not a session retrying for ever. (Once open, a lost port is reopened.)
    let points = super::report::known_points(&cfg)?;
    let mut reopen = serial_opener(&cfg.live);
    let mut first = Some(reopen().map_err(|e| port_error(&cfg.live.port, &e))?);
    let opener: Opener = Box::new(move || match first.take() {
        Some(s) => Ok(s),
        None => reopen(),
    });
    let session = LiveSession::start(SessionSetup {
        opener,
        live: cfg.live.clone(),
        nav: cfg.nav.clone(),
        record_dir: record_dir.clone(),
        uplink,
        gnss: cfg.gnss.url(),
        alarm: cfg.alarm.clone(),
        points: Some(super::report::point_resolver(&points, &cfg)),
    })
    .with_context(|| match &record_dir {
        Some(d) => format!("cannot start the session (recording into {})", d.display()),
        None => "cannot start the session".to_string(),
    })?;
    if on_screen {
        let rec = session.state().link.recording;
        show(&cfg, &session, rec)?;
        let st = session.stop();
        if let Some(p) = &st.link.recording {
            say!("recorded {} rows to {}", st.link.recorded_rows, p.display());
        }
        return session_verdict(&st, duration);
    }
    // Headless: a terminal that goes away (or `nohup`) does not end the recording, and
    // status lines that can no longer be printed are dropped.
    super::signals::keep_running_on_hangup();
    let mut out = StatusOut(Some(std::io::stdout().lock()));
    // Kept across status lines: each refresh copies only the new footfalls.
    let mut st = LiveState::default();
    session.refresh(&mut st);
    writeln!(
        out,
        "pdr live: {} ({:?}, {} baud){}",
        cfg.live.port,
        cfg.live.protocol,
        cfg.live.baud,
        st.link
            .recording
            .as_ref()
            .map_or(String::new(), |p| format!(", recording to {}", p.display()))
    )?;
    let start = std::time::Instant::now();
    super::signals::read_alarm_keys_from_stdin();
    let mut alarm_said = 0;
    let mut checked_said = 0;
    let mut orders_said: Vec<String> = Vec::new();
    let mut next_line = 1.0;
    while !stop.load(std::sync::atomic::Ordering::Relaxed)
        && duration.is_none_or(|d| start.elapsed().as_secs_f64() < d)
    {
        // The walker's keys (a line on standard input, SIGUSR1/SIGUSR2) are taken
        // within 0.1 s; the alarm's events are said as they come.
        std::thread::sleep(std::time::Duration::from_millis(100));
        for k in super::signals::take_alarm_keys() {
            session.alarm_key(k);
        }
        for name in super::signals::take_check_in_names() {
            match super::report::check_in_ask(&points, &name, cfg.export.origin().as_ref()) {
                Ok(a) => session.check_in(a),
                Err(m) => writeln!(out, "{}", m)?,
            }
        }
        session.refresh(&mut st);
        for c in st.checked_in.get(checked_said..).unwrap_or_default() {
            writeln!(out, "{}", super::report::checked_in_line(c))?;
        }
        checked_said = st.checked_in.len();
        for e in st.alarm_events.get(alarm_said..).unwrap_or_default() {
            writeln!(out, "{}", pdr::alarm::event_line(e))?;
        }
        alarm_said = st.alarm_events.len();
        let own = cfg
            .export
            .origin()
            .or(st.snapshot.gnss.georef.map(|g| g.origin));
        super::rescue::say_orders(&mut out, &st, &mut orders_said, own.as_ref())?;
        if start.elapsed().as_secs_f64() < next_line {
            continue;
        }
        next_line += 1.0;
        let sn = &st.snapshot;
        let l = &st.link;
        writeln!(
            out,
            "{:6.1} s  steps {:4}  distance {:7.1} m  position ({:7.1}, {:7.1}) m  +-{:.1} m{}  floor {}{}  link {} {:.0} Hz{}{}",
            sn.t_s,
            sn.steps,
            sn.distance_m,
            sn.position_n.x,
            sn.position_n.y,
            sn.drift.position_sigma_m,
            super::report::confidence_note(sn, super::report::typed_origin_error(&cfg)),
            sn.floor,
            integrity_note(sn),
            l.state.label(),
            l.rate_hz,
            if l.bad_checksums + l.dropped_packets + l.garbled_lines + l.clock.bad_times > 0
                || l.clock.restarts > 0
            {
                format!(
                    "  errors: {} checksum, {} dropped, {} garbled, {} bad times, {} device restarts",
                    l.bad_checksums,
                    l.dropped_packets,
                    l.garbled_lines,
                    l.clock.bad_times,
                    l.clock.restarts
                )
            } else {
                String::new()
            },
            l.last_error
                .as_ref()
                .filter(|_| l.state != pdr::live::LinkState::Connected)
                .map_or(String::new(), |e| format!("  ({e})"))
        )?;
        for a in l.alerts() {
            writeln!(out, "        {a}")?;
        }
        if st.alarm.level != pdr::alarm::AlarmLevel::Quiet {
            writeln!(
                out,
                "        {} (`fine`, `cancel` or `mayday` on standard input; SIGUSR1 mayday, SIGUSR2 cancel)",
                pdr::alarm::status_word(&st.alarm)
            )?;
        }
        if let Some(u) = &l.uplink {
            writeln!(out, "        {}", u.line())?;
        }
        if let Some(c) = &l.cot {
            writeln!(out, "        {}", c.line())?;
        }
        if let Some(g) = &l.gnss {
            writeln!(out, "        {}", g.line(&sn.gnss))?;
        }
    }
    let st = session.stop();
    let sn = &st.snapshot;
    writeln!(
        out,
        "stopped: {} steps, {:.1} m, position ({:.2}, {:.2}, {:.2}) m, floor {}, {} samples, {} reconnects{}{}",
        sn.steps,
        sn.distance_m,
        sn.position_n.x,
        sn.position_n.y,
        sn.position_n.z,
        sn.floor,
        st.link.samples,
        st.link.reconnects,
        clock_and_gnss_note(&st.link),
        st.link
            .recording
            .as_ref()
            .map_or(String::new(), |p| format!(
                "; recorded {} rows to {}",
                st.link.recorded_rows,
                p.display()
            ))
    )?;
    if let Some(a) = aid_summary(&sn.drift.heading_aids) {
        writeln!(out, "{a}")?;
    }
    if let Some(u) = sn.drift.unreliable {
        writeln!(out, "TRACK UNRELIABLE at the end: {u}")?;
    }
    for a in st.link.alerts() {
        writeln!(out, "{a}")?;
    }
    session_verdict(&st, duration)
}

/// How a live session ended: an error if its recording failed, or if it ran out its
/// `--duration` without a single sample.
fn session_verdict(st: &pdr::live::LiveState, duration: Option<f64>) -> Result<()> {
    if let Some(e) = &st.link.recording_error {
        anyhow::bail!(
            "the recording failed: {e} ({} rows on disk)",
            st.link.recorded_rows
        );
    }
    if st.link.samples == 0 && duration.is_some() && !super::signals::stopping() {
        anyhow::bail!(
            "no sample arrived from {} in the whole session ({}; check the protocol, the baud rate and the cable)",
            st.link.port,
            st.link
                .last_error
                .as_deref()
                .unwrap_or("the port opened, then stayed silent")
        );
    }
    Ok(())
}

/// Status lines on standard output; once it cannot be written (the terminal went away)
/// they are dropped and the session goes on.
struct StatusOut<W: Write>(Option<W>);

impl<W: Write> Write for StatusOut<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        if let Some(w) = self.0.as_mut()
            && w.write_all(buf).is_err()
        {
            tracing::warn!("standard output is gone: status lines dropped, recording on");
            self.0 = None;
        }
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        if let Some(w) = self.0.as_mut()
            && w.flush().is_err()
        {
            self.0 = None;
        }
        Ok(())
    }
}

/// A serial port that would not open, with the ports this machine has.
fn port_error(port: &str, e: &std::io::Error) -> anyhow::Error {
    let ports = match serialport::available_ports() {
        Ok(p) if !p.is_empty() => p
            .iter()
            .map(|p| p.port_name.clone())
            .collect::<Vec<_>>()
            .join(", "),
        Ok(_) => "none found".into(),
        Err(e) => format!("cannot list them: {e}"),
    };
    anyhow::anyhow!(
        "cannot open the serial port {port}: {e} (serial ports here: {ports}; --port or [live] port chooses one)"
    )
}

/// `pdr feed`: a recording out of a serial port, at its own pace.
pub(crate) fn run_feed(
    port: &str,
    protocol: pdr::imu::Protocol,
    baud: u32,
    speed: f64,
    file: &std::path::Path,
    live: &pdr::live::LiveConfig,
) -> Result<()> {
    super::signals::stops_by_itself();
    use std::io::Write as _;
    if !(50..=16_000_000).contains(&baud) {
        anyhow::bail!("--baud {baud} is not a baud rate (50..16000000)");
    }
    let (_h, reader) = pdr::imu::open_any(file)?;
    let mut p = serialport::new(port, baud)
        .timeout(std::time::Duration::from_secs(2))
        .open()
        .with_context(|| format!("cannot open {port}"))?;
    let start = std::time::Instant::now();
    let mut t0 = None;
    let settings = live.protocol_settings();
    let imp = protocol.imp();
    let mut samples = pdr::imu::Prefetch::start(reader);
    for s in samples.by_ref() {
        let t0 = *t0.get_or_insert(s.t_s);
        super::signals::wait_until(start, (s.t_s - t0) / speed)?;
        let bytes = imp.encode(&s, &settings);
        p.write_all(&bytes)
            .with_context(|| format!("writing to {port}"))?;
    }
    let stats = samples.finish()?;
    say!(
        "fed {} samples from {} to {port}",
        stats.rows,
        file.display()
    );
    Ok(())
}

/// `pdr replay`: a recording in the project's format, headless.
pub(crate) fn run_replay(
    file: &std::path::Path,
    speed: f64,
    cfg: &AppConfig,
    uplink: Option<pdr::live::UplinkFeed>,
) -> Result<()> {
    super::signals::stops_by_itself();
    let mut out = std::io::stdout().lock();
    // Streamed: the samples flow from the file through the pipeline, so a walk of any
    // length replays in the same memory; what the file holds is told at the end.
    let (header, reader) = pdr::imu::open_any(file)?;
    let fixes = pdr::imu::gnss_log::read_fixes_beside(file)?.unwrap_or_default();
    let events = pdr::imu::events_log::read_events_beside(file)?;
    let keys = pdr::live::recorded_keys(&events);
    let check_ins = pdr::imu::events_log::check_ins(&events);
    writeln!(
        out,
        "{}: {} Hz, sensor {}",
        file.display(),
        header.rate_hz,
        header.sensor,
    )?;
    play(
        &mut out,
        pdr::imu::Prefetch::start(reader),
        Playback {
            rate_hz: header.rate_hz,
            speed,
            every_s: 10.0,
            nav: &cfg.nav,
            fixes: &fixes,
            alarm: &cfg.alarm,
            keys: &keys,
            check_ins: &check_ins,
            origin_error: super::report::typed_origin_error(cfg),
        },
        uplink,
        |samples| {
            let stats = samples.finish()?;
            Ok(Some(format!(
                "read {} samples, {:.1} s{}",
                stats.rows,
                stats.duration_s,
                if stats.truncated > 0 {
                    format!(", {} cut rows skipped", stats.truncated)
                } else {
                    String::new()
                }
            )))
        },
    )
}

/// The summary's word on the device's clock and the GNSS receiver's lines, when there
/// is one to say.
fn clock_and_gnss_note(l: &pdr::live::LinkStatus) -> String {
    let mut s = String::new();
    if l.clock.restarts + l.clock.bad_times > 0 {
        s.push_str(&format!(
            ", {} device restarts, {} samples with a bad time dropped",
            l.clock.restarts, l.clock.bad_times
        ));
    }
    if let Some(g) = &l.gnss {
        s.push_str(&format!(
            "; GNSS {} lines ({}), {} fixes recorded",
            g.counters.lines,
            g.counters.describe_bad(),
            g.recorded
        ));
        if g.burst_dropped > 0 {
            s.push_str(&format!(", {} past 20 a second dropped", g.burst_dropped));
        }
    }
    s
}
