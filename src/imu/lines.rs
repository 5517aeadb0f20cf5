//! Lines from a recording file: one reused buffer, the line-length limit checked as
//! the line is read (a file without newlines cannot fill the memory), and the file
//! opened only if it is a regular file within the size a reader takes.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};

use super::import::ImportError;
use crate::files::MAX_LINE;

/// The largest recording read, bytes (a day at 1 kHz is about 8 GB).
pub const MAX_RECORDING_BYTES: u64 = 16 << 30;
/// Read buffer of a file reader, bytes.
const READ_BUFFER: usize = 256 * 1024;

/// What [`LineReader::next_record`] read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Line {
    /// A line within the limit (then [`LineReader::current`]); whether it ended with a
    /// newline.
    Whole(bool),
    /// A line over the limit, passed over.
    TooLong,
}

/// Lines of at most [`MAX_LINE`] bytes from a reader, into one reused buffer.
pub struct LineReader<R> {
    input: R,
    pub(super) line: Vec<u8>,
    /// 1-based number of the line in `line`.
    pub(super) number: usize,
    pub(super) path: PathBuf,
}

impl<R: BufRead> LineReader<R> {
    pub fn new(input: R, path: &Path) -> Self {
        Self {
            input,
            line: Vec::with_capacity(256),
            number: 0,
            path: path.to_path_buf(),
        }
    }

    /// Reads the next line (then [`LineReader::current`], without its `\n` and `\r`);
    /// whether it ended with a newline, or `None` at the end of the input. A line over
    /// the limit is an error.
    pub fn next_line(&mut self) -> Result<Option<bool>, ImportError> {
        match self.read(false)? {
            Some(Line::Whole(t)) => Ok(Some(t)),
            Some(Line::TooLong) => Err(ImportError::Row {
                path: self.path.clone(),
                line: self.number,
                message: format!("the line is longer than {} KiB", MAX_LINE / 1024),
            }),
            None => Ok(None),
        }
    }

    /// Like [`LineReader::next_line`], but a line over the limit is passed over to its
    /// end and said ([`Line::TooLong`], its number counted) instead of ending the read:
    /// for files whose lines are independent records.
    pub fn next_record(&mut self) -> Result<Option<Line>, ImportError> {
        self.read(true)
    }

    fn read(&mut self, skip_long: bool) -> Result<Option<Line>, ImportError> {
        self.line.clear();
        let mut terminated = false;
        let mut too_long = false;
        loop {
            let buf = match self.input.fill_buf() {
                Ok(b) => b,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(source) => {
                    return Err(ImportError::Io {
                        path: self.path.clone(),
                        source,
                    });
                }
            };
            if buf.is_empty() {
                break;
            }
            let (take, done) = match memchr::memchr(b'\n', buf) {
                Some(i) => (i, true),
                None => (buf.len(), false),
            };
            if !too_long && self.line.len() + take > MAX_LINE {
                too_long = true;
                self.line.clear();
                if !skip_long {
                    break;
                }
            }
            if !too_long {
                self.line.extend_from_slice(&buf[..take]);
            }
            self.input.consume(take + usize::from(done));
            if done {
                terminated = true;
                break;
            }
        }
        if too_long {
            self.number += 1;
            return Ok(Some(Line::TooLong));
        }
        if !terminated && self.line.is_empty() {
            return Ok(None);
        }
        self.number += 1;
        if self.line.last() == Some(&b'\r') {
            self.line.pop();
        }
        Ok(Some(Line::Whole(terminated)))
    }

    /// The line last read.
    pub fn current(&self) -> &[u8] {
        &self.line
    }

    /// The number of the last line returned.
    pub fn line_number(&self) -> usize {
        self.number
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Opens a recording file for streaming: a regular file of at most `max` bytes.
pub fn open_file(path: &Path, max: u64) -> Result<BufReader<std::fs::File>, ImportError> {
    let io = |source| ImportError::Io {
        path: path.to_path_buf(),
        source,
    };
    let f = crate::files::open_regular(path).map_err(io)?;
    let len = f.metadata().map_err(io)?.len();
    if len > max {
        return Err(ImportError::File {
            path: path.to_path_buf(),
            message: format!("is {len} bytes, more than the {max} this reader takes"),
        });
    }
    Ok(BufReader::with_capacity(READ_BUFFER, f))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn long_lines_are_refused_as_they_are_read() {
        let big = vec![b'1'; MAX_LINE + 10];
        let mut r = LineReader::new(&big[..], Path::new("x.csv"));
        let e = r.next_line().unwrap_err().to_string();
        assert!(e.contains("x.csv:1") && e.contains("longer than"), "{e}");
    }

    #[test]
    fn a_record_reader_passes_over_a_long_line() {
        let mut text = b"a\n".to_vec();
        text.extend(vec![b'x'; MAX_LINE + 10]);
        text.extend_from_slice(b"\nb\nc");
        let mut r = LineReader::new(&text[..], Path::new("x.jsonl"));
        assert_eq!(r.next_record().unwrap(), Some(Line::Whole(true)));
        assert_eq!(r.current(), b"a");
        assert_eq!(r.next_record().unwrap(), Some(Line::TooLong));
        assert_eq!(r.line_number(), 2);
        assert_eq!(r.next_record().unwrap(), Some(Line::Whole(true)));
        assert_eq!(r.current(), b"b");
        assert_eq!(r.next_record().unwrap(), Some(Line::Whole(false)));
        assert_eq!((r.current(), r.line_number()), (&b"c"[..], 4));
        assert_eq!(r.next_record().unwrap(), None);
    }
}
