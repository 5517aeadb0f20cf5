//! What the screen's keys cause outside the screen: writing a mark or the loop table
//! beside the recording, exporting the recording. A key returns an [`Action`]; the
//! actions run in a worker thread of their own, so the render thread never waits on
//! a disk or re-navigates a recording, and their outcome comes back as a message for
//! the status line. When the screen closes, the actions still queued are finished
//! first (a mark pressed just before quitting is kept).

use std::path::PathBuf;
use std::sync::mpsc::{Receiver, Sender, channel};
use std::thread::JoinHandle;

use crate::nav::NavConfig;
use crate::walk::export::{ExportConfig, Format, Options};

/// A side effect a key asked for.
#[derive(Debug, Clone)]
pub enum Action {
    /// Append a mark to the marks file beside the recording.
    SaveMark {
        recording: PathBuf,
        mark: crate::walk::Mark,
    },
    /// Rewrite the session's loop table beside the recording.
    SaveLoops { recording: PathBuf, csv: String },
    /// Navigate the recording so far and export it to the local-frame format beside it.
    Export {
        recording: PathBuf,
        nav: Box<NavConfig>,
        export: ExportConfig,
    },
}

impl Action {
    /// Runs the action; the message for the status line when it has one to say.
    pub fn run(self) -> Option<String> {
        match self {
            Action::SaveMark { recording, mark } => {
                crate::walk::append_mark(&crate::walk::marks_path(&recording), &mark)
                    .err()
                    .map(|e| format!("cannot save the mark: {e}"))
            }
            Action::SaveLoops { recording, csv } => {
                let path = crate::walk::loops_path(&recording);
                crate::walk::write_output(&path, |w| w.write_all(csv.as_bytes()))
                    .err()
                    .map(|e| format!("cannot save the loop table: {e}"))
            }
            Action::Export {
                recording,
                nav,
                export,
            } => {
                let out = export_path(&recording);
                let options = Options {
                    origin: export.origin(),
                    track_rate_hz: export.track_rate_hz,
                    samples: false,
                    origin_error: nav.uncertainty.typed_origin_error(),
                };
                let result = crate::walk::Walk::load(&recording, &nav, Some(export.track_rate_hz))
                    .and_then(|w| crate::walk::export::export(&w, Format::Local, &options, &out));
                Some(match result {
                    Ok(()) => format!("exported to {}", out.display()),
                    Err(e) => format!("export failed: {e}"),
                })
            }
        }
    }
}

/// Where `e` exports a recording: `walk.csv` -> `walk-local.xml` beside it.
pub fn export_path(recording: &std::path::Path) -> PathBuf {
    let stem = recording
        .file_stem()
        .map_or_else(|| "walk".to_string(), |s| s.to_string_lossy().into_owned());
    recording.with_file_name(format!("{stem}-local.xml"))
}

/// The worker that runs actions in order.
pub struct Effects {
    tx: Option<Sender<Action>>,
    rx: Receiver<String>,
    thread: Option<JoinHandle<()>>,
}

impl Effects {
    pub fn start() -> std::io::Result<Self> {
        let (tx, work) = channel::<Action>();
        let (done, rx) = channel::<String>();
        let thread = std::thread::Builder::new()
            .name("pdr-effects".into())
            .spawn(move || {
                for a in work {
                    if let Some(m) = a.run() {
                        tracing::info!("{m}");
                        if done.send(m).is_err() {
                            break;
                        }
                    }
                }
            })?;
        Ok(Self {
            tx: Some(tx),
            rx,
            thread: Some(thread),
        })
    }

    /// Queues an action; if the worker is gone, runs it here rather than lose it.
    pub fn send(&self, a: Action) -> Option<String> {
        match &self.tx {
            Some(tx) => tx.send(a).err().and_then(|e| e.0.run()),
            None => a.run(),
        }
    }

    /// The messages of actions finished since the last call, oldest first.
    pub fn finished(&self) -> Vec<String> {
        self.rx.try_iter().collect()
    }

    /// Finishes what is queued and returns the messages not yet taken.
    pub fn close(mut self) -> Vec<String> {
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        self.rx.try_iter().collect()
    }
}

impl Drop for Effects {
    fn drop(&mut self) {
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
