//! The screen's loop: draw the latest state at a fixed rate, handle keys in between.
//! Side effects (terminal backend, input events, the state source) come in as
//! arguments, so whole sessions run in tests with scripted keys.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use ratatui::Terminal;
use ratatui::backend::Backend;
use ratatui::crossterm::event::{self, Event, KeyEventKind};

use super::effects::Effects;
use super::{App, render};
use crate::live::LiveState;
use crate::live::{LinkState, StateSource};

/// Input events: `Ok(None)` when `timeout` passed without one.
pub trait EventSource {
    fn next(&mut self, timeout: Duration) -> std::io::Result<Option<Event>>;
}

/// The terminal's own events.
pub struct TerminalEvents;

impl EventSource for TerminalEvents {
    fn next(&mut self, timeout: Duration) -> std::io::Result<Option<Event>> {
        if event::poll(timeout)? {
            Ok(Some(event::read()?))
        } else {
            Ok(None)
        }
    }
}

/// Scripted events for tests: `None` entries end a frame.
pub struct ScriptedEvents(pub std::collections::VecDeque<Option<Event>>);

impl EventSource for ScriptedEvents {
    fn next(&mut self, _timeout: Duration) -> std::io::Result<Option<Event>> {
        Ok(self.0.pop_front().flatten())
    }
}

/// Runs the screen until the user quits, `stop` is set (SIGTERM), or `max_frames`.
pub fn run<B: Backend>(
    terminal: &mut Terminal<B>,
    app: &mut App,
    source: &dyn StateSource,
    events: &mut dyn EventSource,
    stop: &AtomicBool,
    max_frames: Option<u64>,
) -> std::io::Result<()>
where
    B::Error: std::fmt::Display,
{
    let fps = app
        .cfg
        .fps
        .clamp(*super::FPS_RANGE.start(), *super::FPS_RANGE.end());
    let period = Duration::from_secs_f64(1.0 / fps);
    let mut next = Instant::now();
    let mut frames = 0u64;
    let mut last_state: Option<LinkState> = None;
    let mut last_alarm = crate::alarm::AlarmLevel::Quiet;
    let effects = Effects::start()?;
    // The screen's copy of the state: each frame brings in only what is new.
    let mut st = LiveState::default();
    loop {
        source.refresh(&mut st);
        if let Some(m) = effects.finished().pop() {
            app.message = Some(m);
        }
        if last_state != Some(st.link.state) {
            tracing::info!(
                "link {} ({}){}",
                st.link.state.label(),
                st.link.port,
                st.link
                    .last_error
                    .as_ref()
                    .map_or(String::new(), |e| format!(": {e}"))
            );
            last_state = Some(st.link.state);
        }
        // The terminal bell when the alarm rises (a pre-alarm, an alarm, a mayday).
        if st.alarm.level != last_alarm {
            if st.alarm.level != crate::alarm::AlarmLevel::Quiet {
                use std::io::Write as _;
                let _ = std::io::stdout().write_all(b"\x07");
                let _ = std::io::stdout().flush();
            }
            last_alarm = st.alarm.level;
        }
        terminal
            .draw(|f| render::draw(f, app, &st))
            .map_err(|e| std::io::Error::other(e.to_string()))?;
        frames += 1;
        if app.quit || stop.load(Ordering::Relaxed) || max_frames.is_some_and(|m| frames >= m) {
            break;
        }
        next += period;
        let now = Instant::now();
        if next < now {
            next = now;
        }
        loop {
            let now = Instant::now();
            if now >= next {
                break;
            }
            match events.next(next - now)? {
                Some(Event::Key(k)) if k.kind == KeyEventKind::Press => {
                    for a in app.on_key(k, &st, source) {
                        if let Some(m) = effects.send(a) {
                            app.message = Some(m);
                        }
                    }
                    if app.quit {
                        break;
                    }
                }
                // A resize: draw right away.
                Some(Event::Resize(..)) => break,
                Some(_) => {}
                None => break,
            }
        }
    }
    // Marks and exports asked for before quitting are finished, not dropped.
    if let Some(m) = effects.close().pop() {
        app.message = Some(m);
    }
    tracing::info!("screen closed");
    Ok(())
}

/// Opens the screen on the real terminal, runs it, and restores the terminal (also on
/// panic: ratatui's hook; SIGTERM and SIGINT set `stop`).
pub fn run_terminal(
    app: &mut App,
    source: &dyn StateSource,
    stop: &AtomicBool,
) -> std::io::Result<()> {
    let mut terminal = ratatui::try_init()?;
    let r = run(&mut terminal, app, source, &mut TerminalEvents, stop, None);
    ratatui::try_restore()?;
    r
}
