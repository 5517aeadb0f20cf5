//! What happened to the walker beside a recording: `RECORDING-events.csv` next to
//! `RECORDING.csv`, an event a line, its time on the recording's own clock. The walker's
//! keys (a replay presses them again at the same moment, so its alarm does what the
//! live session's did), the alarm's changes, the post's orders as they arrived and the
//! walker's answers (every export shows them where and when they happened).
//!
//! ```text
//! # pdr events v1
//! t_s,kind,what,detail
//! 61.250,key,mayday,
//! 61.250,alarm,MAYDAY,MAYDAY called
//! 75.100,order,roll-call,p-2 ROLL-CALL (all) at 2026-12-22T10:01:15Z
//! 80.020,answer,roll-call,p-2
//! ```
//! `kind` is `key` (`what`: fine, mayday, cancel, answer, ack), `alarm` (`what`: the
//! level, QUIET, PRE-ALARM, ALARM or MAYDAY; `detail` in words), `order` (`what`: the
//! order; `detail`: its id and words), `answer` (`what`: the order answered; `detail`:
//! its id) or `checkin` (`what`: the known point's name; `detail`: `X_M Y_M SIGMA_M`
//! in the walk's local frame). Commas and line breaks in a field are written as spaces.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

pub const EVENTS_MAGIC: &str = "# pdr events v1";
pub const EVENTS_COLUMNS: &str = "t_s,kind,what,detail";

/// What kind of event a line records.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EventKind {
    /// A key the walker pressed (or its signal, or its standard-input line).
    Key,
    /// The alarm's level changed.
    Alarm,
    /// An order from the post arrived.
    Order,
    /// The walker answered or acknowledged an order.
    Answer,
    /// The walker checked in at a known point (`what`: its name; `detail`: `X_M Y_M
    /// SIGMA_M`, the local frame): a replay and an export check in there again.
    CheckIn,
}

impl EventKind {
    pub fn name(self) -> &'static str {
        match self {
            EventKind::Key => "key",
            EventKind::Alarm => "alarm",
            EventKind::Order => "order",
            EventKind::Answer => "answer",
            EventKind::CheckIn => "checkin",
        }
    }

    fn parse(s: &str) -> Option<Self> {
        [
            EventKind::Key,
            EventKind::Alarm,
            EventKind::Order,
            EventKind::Answer,
            EventKind::CheckIn,
        ]
        .into_iter()
        .find(|k| k.name() == s)
    }
}

/// One line of the file.
#[derive(Debug, Clone, PartialEq)]
pub struct WalkerEvent {
    pub t_s: f64,
    pub kind: EventKind,
    pub what: String,
    pub detail: String,
}

impl WalkerEvent {
    /// Its name on a map or in a table: "MAYDAY", "ORDER evacuate", "answered
    /// roll-call" (a key is no event of its own there: its effect is).
    pub fn label(&self) -> Option<String> {
        match self.kind {
            EventKind::Key => None,
            EventKind::Alarm => Some(self.detail.clone()),
            EventKind::Order => Some(format!("ORDER {}", self.detail)),
            EventKind::Answer => Some(format!("answered {} {}", self.what, self.detail)),
            EventKind::CheckIn => Some(format!("CHECK-IN {}", self.what)),
        }
    }

    /// A check-in's point: (x, y, sigma) in the local frame, m.
    pub fn check_in_at(&self) -> Option<crate::nav::CheckIn> {
        if self.kind != EventKind::CheckIn {
            return None;
        }
        let v: Vec<f64> = self
            .detail
            .split_whitespace()
            .filter_map(|x| x.parse().ok())
            .filter(|x: &f64| x.is_finite())
            .collect();
        let (x_m, y_m, sigma_m, floor) = match v[..] {
            [x, y, s] if s >= 0.0 => (x, y, s, None),
            // The point's floor after its place (a whole number of floors).
            [x, y, s, f] if s >= 0.0 && f.fract() == 0.0 && f.abs() <= 1000.0 => {
                (x, y, s, Some(f as i32))
            }
            _ => return None,
        };
        Some(crate::nav::CheckIn {
            t_s: self.t_s,
            x_m,
            y_m,
            sigma_m,
            floor,
        })
    }
}

/// A check-in at the point `name` as a line of the events file: its place, its
/// uncertainty and, when it has one, its floor (`X Y SIGMA [FLOOR]`, as
/// [`WalkerEvent::check_in_at`] reads it).
pub fn check_in_event(name: &str, c: &crate::nav::CheckIn) -> WalkerEvent {
    let mut detail = format!("{:.4} {:.4} {:.4}", c.x_m, c.y_m, c.sigma_m);
    if let Some(f) = c.floor {
        detail.push_str(&format!(" {f}"));
    }
    WalkerEvent {
        t_s: c.t_s,
        kind: EventKind::CheckIn,
        what: name.to_string(),
        detail,
    }
}

/// The check-ins of a walk's events, as the navigation takes them.
pub fn check_ins(events: &[WalkerEvent]) -> Vec<crate::nav::CheckIn> {
    events.iter().filter_map(WalkerEvent::check_in_at).collect()
}

/// An events file that cannot be read: the place and what is wrong there.
pub use super::companion::CompanionError as EventsLogError;

/// The events file of a recording: `walk.csv` -> `walk-events.csv`.
pub fn events_path_for(recording: &Path) -> PathBuf {
    super::companion::beside(recording, "events")
}

/// The events beside `recording` (none when it has no events file). A bad line is
/// skipped and said as a warning naming its file and line.
pub fn read_events_beside(recording: &Path) -> Result<Vec<WalkerEvent>, EventsLogError> {
    let p = events_path_for(recording);
    if !p.is_file() {
        return Ok(Vec::new());
    }
    let text =
        crate::files::read_regular(&p, crate::files::MAX_SETTINGS_BYTES).map_err(|source| {
            EventsLogError::Io {
                path: p.clone(),
                source,
            }
        })?;
    let (events, skipped) = parse_events(&String::from_utf8_lossy(&text), &p)?;
    for m in skipped.iter().take(5) {
        tracing::warn!("{m}: skipped");
    }
    if skipped.len() > 5 {
        tracing::warn!(
            "{}: {} bad lines skipped in all",
            p.display(),
            skipped.len()
        );
    }
    Ok(events)
}

/// The events of a file's text, in time order, and the bad lines (`FILE:LINE: what`).
/// A file that is not an events file at all (its first line, its columns) is an error;
/// a last line cut short by a crash is dropped without a word.
pub fn parse_events(
    text: &str,
    path: &Path,
) -> Result<(Vec<WalkerEvent>, Vec<String>), EventsLogError> {
    let bad = |line: usize, message: String| EventsLogError::Bad {
        path: path.to_path_buf(),
        line,
        message,
    };
    let rows = super::companion::companion_lines(text, EVENTS_MAGIC, EVENTS_COLUMNS, "events")
        .map_err(|(n, m)| bad(n, m))?;
    let (mut events, mut skipped) = (Vec::new(), Vec::new());
    for (n, line, cut) in rows {
        match parse_line(line) {
            Ok(e) => events.push(e),
            Err(_) if cut => {}
            Err(m) => skipped.push(bad(n, m).to_string()),
        }
    }
    events.sort_by(|a: &WalkerEvent, b| a.t_s.total_cmp(&b.t_s));
    Ok((events, skipped))
}

fn parse_line(line: &str) -> Result<WalkerEvent, String> {
    let f: Vec<&str> = line.splitn(4, ',').map(str::trim).collect();
    if f.len() != 4 {
        return Err(format!(
            "{} fields, the columns are 4 ({EVENTS_COLUMNS})",
            f.len()
        ));
    }
    let quoted = || crate::files::quote(f[0]);
    let t_s: f64 = f[0]
        .parse()
        .map_err(|_| format!("t_s {} is not a number", quoted()))?;
    if !t_s.is_finite() || t_s.abs() > 1e10 {
        return Err(format!("t_s {} is not a time", quoted()));
    }
    let kind = EventKind::parse(f[1]).ok_or_else(|| {
        format!(
            "kind {} is not key, alarm, order, answer or checkin",
            crate::files::quote(f[1])
        )
    })?;
    Ok(WalkerEvent {
        t_s,
        kind,
        what: crate::files::printable(f[2]).into_owned(),
        detail: crate::files::printable(f[3]).into_owned(),
    })
}

/// A field as the file holds it: no comma, no line break, nothing unprintable.
fn field(s: &str) -> String {
    crate::files::printable(&s.replace([',', '\n', '\r'], " ")).into_owned()
}

/// One event as a line of the file (with its newline).
pub fn format_event(e: &WalkerEvent) -> String {
    format!(
        "{:.4},{},{},{}\n",
        e.t_s,
        e.kind.name(),
        field(&e.what),
        field(&e.detail)
    )
}

/// Writes events as they happen, each flushed and synced to the disk at once (an
/// alarm is the line that must survive a crash). The file is created with the first
/// event: a walk without any has none.
pub struct EventsLogWriter {
    path: PathBuf,
    w: Option<BufWriter<File>>,
    pub events: u64,
    /// The first error writing (said once; the session goes on).
    pub failed: Option<String>,
}

impl EventsLogWriter {
    /// The writer of the events file beside `recording` (not created yet).
    pub fn beside(recording: &Path) -> Self {
        Self {
            path: events_path_for(recording),
            w: None,
            events: 0,
            failed: None,
        }
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes `e` (creating the file, never over another, with the first). A failure
    /// is kept in `failed` and said once; the session goes on.
    pub fn write(&mut self, e: &WalkerEvent) {
        if self.failed.is_some() {
            return;
        }
        if let Err(err) = self.try_write(e) {
            let m = format!("{}: cannot write: {err}", self.path.display());
            tracing::error!("{m}");
            self.failed = Some(m);
        }
    }

    fn try_write(&mut self, e: &WalkerEvent) -> std::io::Result<()> {
        if self.w.is_none() {
            let file = File::options()
                .write(true)
                .create_new(true)
                .open(&self.path)?;
            let mut w = BufWriter::new(file);
            write!(w, "{EVENTS_MAGIC}\n{EVENTS_COLUMNS}\n")?;
            self.w = Some(w);
        }
        if let Some(w) = self.w.as_mut() {
            w.write_all(format_event(e).as_bytes())?;
            w.flush()?;
            w.get_ref().sync_data()?;
            self.events += 1;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ev(t: f64, kind: EventKind, what: &str, detail: &str) -> WalkerEvent {
        WalkerEvent {
            t_s: t,
            kind,
            what: what.into(),
            detail: detail.into(),
        }
    }

    #[test]
    fn events_round_trip_and_bad_lines_are_named() {
        let d = std::env::temp_dir().join(format!("pdr-events-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let rec = d.join("walk.csv");
        assert!(read_events_beside(&rec).unwrap().is_empty());
        let mut w = EventsLogWriter::beside(&rec);
        assert!(!w.path().exists(), "no file before the first event");
        let evs = [
            ev(61.25, EventKind::Key, "mayday", ""),
            ev(61.25, EventKind::Alarm, "MAYDAY", "MAYDAY called"),
            ev(
                75.1,
                EventKind::Order,
                "roll-call",
                "p-2 ROLL-CALL (all), now\nx",
            ),
            ev(80.0, EventKind::Answer, "roll-call", "p-2"),
        ];
        for e in &evs {
            w.write(e);
        }
        assert_eq!(w.events, 4);
        let back = read_events_beside(&rec).unwrap();
        assert_eq!(back.len(), 4);
        assert_eq!(back[2].detail, "p-2 ROLL-CALL (all)  now x");
        assert_eq!(back[3], evs[3]);
        assert_eq!(back[1].label().unwrap(), "MAYDAY called");
        assert_eq!(back[3].label().unwrap(), "answered roll-call p-2");
        assert!(back[0].label().is_none());
        // A second writer never replaces the file.
        let mut again = EventsLogWriter::beside(&rec);
        again.write(&evs[0]);
        assert!(again.failed.is_some());
        assert_eq!(read_events_beside(&rec).unwrap().len(), 4);

        let p = Path::new("walk-events.csv");
        let text = format!(
            "{EVENTS_MAGIC}\n{EVENTS_COLUMNS}\nabc,key,mayday,\n5,shout,x,\n7,key,fine,\n9,ala"
        );
        let (e, skipped) = parse_events(&text, p).unwrap();
        assert_eq!(e.len(), 1);
        assert_eq!(skipped.len(), 2, "{skipped:?}");
        assert!(
            skipped[0].starts_with("walk-events.csv:3: t_s"),
            "{skipped:?}"
        );
        assert!(skipped[1].contains("kind \"shout\""), "{skipped:?}");
        assert!(parse_events("t_s,kind\n", p).is_err());
        std::fs::remove_dir_all(&d).unwrap();
    }
}
