//! [`Prefetch`]: a [`SampleReader`] on its own thread, one block of samples ahead, so
//! parsing and navigation share the two cores.

use std::io::BufRead;
use std::path::PathBuf;
use std::sync::mpsc;

use super::import::{ImportError, ImportStats};
use super::stream::SampleReader;
use crate::nav::ImuSample;

/// Samples sent between the reading thread and the consumer.
const BLOCK: usize = 4096;
/// Blocks in flight (bounds the memory: about 0.4 MB a block).
const BLOCKS_AHEAD: usize = 3;

/// A [`SampleReader`] on its own thread, a few blocks of samples ahead of the consumer.
/// The samples and their order are the reader's; [`Prefetch::finish`] returns its
/// result.
pub struct Prefetch {
    rx: Option<mpsc::Receiver<Vec<ImuSample>>>,
    block: std::vec::IntoIter<ImuSample>,
    /// The reading thread, or why there is none.
    thread: Result<std::thread::JoinHandle<Result<ImportStats, ImportError>>, std::io::Error>,
    path: PathBuf,
}

impl Prefetch {
    pub fn start<R: BufRead + Send + 'static>(mut reader: SampleReader<R>) -> Self {
        let path = reader.path().to_path_buf();
        let (tx, rx) = mpsc::sync_channel::<Vec<ImuSample>>(BLOCKS_AHEAD);
        let thread = std::thread::Builder::new()
            .name("pdr-read".into())
            .spawn(move || {
                loop {
                    let block: Vec<ImuSample> = reader.by_ref().take(BLOCK).collect();
                    let last = block.len() < BLOCK;
                    if !block.is_empty() && tx.send(block).is_err() {
                        break;
                    }
                    if last {
                        break;
                    }
                }
                reader.finish()
            });
        // Without a thread the stream is empty, and `finish` says why.
        Self {
            rx: thread.is_ok().then_some(rx),
            block: Vec::new().into_iter(),
            thread,
            path,
        }
    }

    pub fn finish(mut self) -> Result<ImportStats, ImportError> {
        self.rx = None;
        match self.thread {
            Ok(t) => t.join().unwrap_or_else(|_| {
                Err(ImportError::File {
                    path: self.path.clone(),
                    message: "the reading thread failed".into(),
                })
            }),
            Err(source) => Err(ImportError::Io {
                path: self.path,
                source,
            }),
        }
    }
}

impl Iterator for Prefetch {
    type Item = ImuSample;

    fn next(&mut self) -> Option<ImuSample> {
        loop {
            if let Some(s) = self.block.next() {
                return Some(s);
            }
            let block = self.rx.as_ref()?.recv().ok()?;
            self.block = block.into_iter();
        }
    }
}
