//! Files, safely: outputs written whole or not at all, and inputs that are what they
//! claim to be.
//!
//! An output is written to a temporary file in the same directory, created exclusively
//! (a unique name, `O_EXCL`, so a symlink planted at that name is never followed),
//! synced, and renamed over the target. Two writers to one path: each renames a whole
//! file, the last one wins whole. A failed write removes its temporary; so does
//! [`remove_temporaries`], which the binary calls when a signal ends it early. The
//! target must be a regular file (or absent), and a read-only one is refused unless
//! overwriting is allowed ([`allow_read_only_overwrite`], `--force`).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// Temporary files being written (removed on failure and by [`remove_temporaries`]).
static TEMPORARIES: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());
static FORCE: AtomicBool = AtomicBool::new(false);
static COUNTER: AtomicU64 = AtomicU64::new(0);

/// Lets writes replace read-only targets (`--force`).
pub fn allow_read_only_overwrite(yes: bool) {
    FORCE.store(yes, Ordering::Relaxed);
}

fn temporaries() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    match TEMPORARIES.lock() {
        Ok(g) => g,
        Err(p) => p.into_inner(),
    }
}

/// Removes every temporary file still being written (a signal is ending the process).
pub fn remove_temporaries() {
    for t in temporaries().drain(..) {
        let _ = std::fs::remove_file(t);
    }
}

fn err(kind: std::io::ErrorKind, msg: String) -> std::io::Error {
    std::io::Error::new(kind, msg)
}

/// What kind of file this is, in words (for "is a FIFO, not a regular file").
fn kind_name(ft: std::fs::FileType) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    if ft.is_dir() {
        "a directory"
    } else if ft.is_fifo() {
        "a FIFO"
    } else if ft.is_char_device() || ft.is_block_device() {
        "a device"
    } else if ft.is_socket() {
        "a socket"
    } else if ft.is_symlink() {
        "a symbolic link"
    } else {
        "not a regular file"
    }
}

/// Checks that an output may be written at `path`: absent, or a regular file that is
/// writable (or `--force`).
pub fn check_output(path: &Path) -> std::io::Result<()> {
    match std::fs::metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(e),
        Ok(m) if !m.is_file() => Err(err(
            std::io::ErrorKind::InvalidInput,
            format!(
                "is {}, not a regular file: refusing to replace it",
                kind_name(m.file_type())
            ),
        )),
        Ok(m) if m.permissions().readonly() && !FORCE.load(Ordering::Relaxed) => Err(err(
            std::io::ErrorKind::PermissionDenied,
            "is read-only: refusing to replace it (--force to replace it anyway)".into(),
        )),
        Ok(_) => Ok(()),
    }
}

/// Whether two paths name the same file (device and inode); false if either is absent.
pub fn same_file(a: &Path, b: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (std::fs::metadata(a), std::fs::metadata(b)) {
        (Ok(x), Ok(y)) => x.dev() == y.dev() && x.ino() == y.ino(),
        _ => false,
    }
}

/// Refuses an output that is one of the inputs (the same file by device and inode, so a
/// link or another spelling of the path is caught too).
pub fn refuse_input_as_output(output: &Path, inputs: &[&Path]) -> std::io::Result<()> {
    match inputs.iter().find(|i| same_file(output, i)) {
        Some(i) => Err(err(
            std::io::ErrorKind::InvalidInput,
            format!(
                "{} is the input {}: writing it would destroy it (choose another -o)",
                output.display(),
                i.display()
            ),
        )),
        None => Ok(()),
    }
}

/// The files this process has read as inputs (device, inode, path): no output may
/// replace one of them. Readers register what they open ([`open_regular`]); a command
/// that knows its inputs before reading them (an import's vendor files, a recording's
/// companions) declares them with [`declare_input`].
static INPUTS: Mutex<Vec<(u64, u64, PathBuf)>> = Mutex::new(Vec::new());
/// The most inputs remembered (a process reads a few dozen; a manifest of thousands
/// still fits).
const INPUTS_KEPT: usize = 100_000;

fn inputs() -> std::sync::MutexGuard<'static, Vec<(u64, u64, PathBuf)>> {
    match INPUTS.lock() {
        Ok(g) => g,
        Err(p) => p.into_inner(),
    }
}

/// `path` is an input of this process (if it exists): no output may replace it.
pub fn declare_input(path: &Path) {
    use std::os::unix::fs::MetadataExt;
    if let Ok(m) = std::fs::metadata(path) {
        let mut g = inputs();
        if g.len() < INPUTS_KEPT && !g.iter().any(|(d, i, _)| *d == m.dev() && *i == m.ino()) {
            g.push((m.dev(), m.ino(), path.to_path_buf()));
        }
    }
}

/// Refuses an output that would replace a file this process read (or declared) as an
/// input, by device and inode: a link or another spelling of the path is caught too.
pub fn refuse_known_inputs(output: &Path) -> std::io::Result<()> {
    use std::os::unix::fs::MetadataExt;
    let Ok(m) = std::fs::metadata(output) else {
        return Ok(());
    };
    let g = inputs();
    match g.iter().find(|(d, i, _)| *d == m.dev() && *i == m.ino()) {
        Some((_, _, p)) => Err(err(
            std::io::ErrorKind::InvalidInput,
            if p == output {
                "is an input of this command: writing it would destroy it (choose another output)"
                    .to_string()
            } else {
                format!(
                    "is the input {}: writing it would destroy it (choose another output)",
                    p.display()
                )
            },
        )),
        None => Ok(()),
    }
}

/// Takes the lock `path` (created if absent, never truncated) with `flock`, without
/// waiting: the file, held for as long as it is kept; `None` when another process (or
/// another open of it here) holds it.
pub fn try_lock_file(path: &Path) -> std::io::Result<Option<std::fs::File>> {
    let f = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)?;
    match f.try_lock() {
        Ok(()) => Ok(Some(f)),
        Err(std::fs::TryLockError::WouldBlock) => Ok(None),
        Err(std::fs::TryLockError::Error(e)) => Err(e),
    }
}

/// Whether an output path means standard output (`-o -`).
pub fn is_stdout(path: &Path) -> bool {
    path.as_os_str() == "-"
}

/// Writes `path` whole or not at all (see the module); `-` is standard output.
pub fn write_output(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> std::io::Result<()> {
    if is_stdout(path) {
        let out = std::io::stdout();
        let mut w = std::io::BufWriter::new(out.lock());
        write(&mut w)?;
        return w.flush();
    }
    refuse_known_inputs(path)?;
    write_atomic(path, write)
}

/// Writes `path` whole or not at all (see the module).
pub fn write_atomic(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> std::io::Result<()> {
    check_output(path)?;
    let name = path.file_name().ok_or_else(|| {
        err(
            std::io::ErrorKind::InvalidInput,
            "names no file (it ends in `..` or `/`)".into(),
        )
    })?;
    let (tmp, file) = loop {
        let mut n = std::ffi::OsString::from(".");
        n.push(name);
        n.push(format!(
            ".{}-{}.tmp",
            std::process::id(),
            COUNTER.fetch_add(1, Ordering::Relaxed)
        ));
        let tmp = path.with_file_name(n);
        match std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)
        {
            Ok(f) => break (tmp, f),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e),
        }
    };
    temporaries().push(tmp.clone());
    let result = (|| -> std::io::Result<()> {
        // Keep the permissions of the file being replaced (the file is open for
        // writing already, so a read-only mode replaced with --force stays read-only).
        if let Ok(m) = std::fs::metadata(path) {
            file.set_permissions(m.permissions())?;
        }
        let mut w = std::io::BufWriter::new(file);
        write(&mut w)?;
        let f = w.into_inner().map_err(|e| e.into_error())?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)?;
        // The rename itself is durable once the directory is synced.
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty())
            && let Ok(d) = std::fs::File::open(dir)
        {
            let _ = d.sync_all();
        }
        Ok(())
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    temporaries().retain(|t| t != &tmp);
    result
}

/// The longest line a reader accepts (a longer one is an error, not a buffer to grow).
pub const MAX_LINE: usize = 64 * 1024;

/// A line of input as an error message quotes it: at most 200 characters.
pub fn quote(line: &str) -> String {
    const MAX: usize = 200;
    if line.chars().count() <= MAX {
        format!("{line:?}")
    } else {
        let head: String = line.chars().take(MAX).collect();
        format!("{head:?}... ({} bytes)", line.len())
    }
}

/// A character no text from outside may bring to a terminal or a file: a control
/// character (escape sequences, BEL, carriage returns), a noncharacter (U+FFFE,
/// U+FFFF and the rest, which XML 1.0 cannot carry), or a bidirectional control
/// (U+202A-U+202E, U+2066-U+2069, the marks U+200E, U+200F, U+061C), which reorders
/// the rest of a line on a terminal that honours it.
pub fn is_unsafe_char(c: char) -> bool {
    let u = u32::from(c);
    c.is_control()
        || (0xFDD0..=0xFDEF).contains(&u)
        || (u & 0xFFFE) == 0xFFFE
        || (0x202A..=0x202E).contains(&u)
        || (0x2066..=0x2069).contains(&u)
        || matches!(u, 0x200E | 0x200F | 0x061C)
}

/// Text safe to print on a terminal: unsafe characters ([`is_unsafe_char`]) become
/// `?`, so what someone else sent cannot drive or reorder the screen.
pub fn printable(s: &str) -> std::borrow::Cow<'_, str> {
    if s.chars().any(is_unsafe_char) {
        s.chars()
            .map(|c| if is_unsafe_char(c) { '?' } else { c })
            .collect::<String>()
            .into()
    } else {
        s.into()
    }
}

/// Opens an input that must be a regular file (a FIFO would block, a device never
/// end, a directory is no recording).
pub fn open_regular(path: &Path) -> std::io::Result<std::fs::File> {
    let m = std::fs::metadata(path)?;
    if !m.is_file() {
        return Err(err(
            std::io::ErrorKind::InvalidInput,
            format!("is {}, not a regular file", kind_name(m.file_type())),
        ));
    }
    let f = std::fs::File::open(path)?;
    declare_input(path);
    Ok(f)
}

/// The largest settings file (config, scenario, manifest, marks, waypoints) read.
pub const MAX_SETTINGS_BYTES: u64 = 16 << 20;

/// Reads a whole input that must be a regular file of at most `max` bytes, none of
/// whose lines is longer than [`MAX_LINE`] (checked as it is read, so a file of one
/// endless line fails in its first 64 KiB, not after filling memory).
pub fn read_regular(path: &Path, max: u64) -> std::io::Result<Vec<u8>> {
    use std::io::Read;
    let f = open_regular(path)?;
    let len = f.metadata()?.len();
    if len > max {
        return Err(err(
            std::io::ErrorKind::InvalidData,
            format!("is {len} bytes, more than the {max} this reader takes"),
        ));
    }
    let mut r = f.take(max + 1);
    let mut buf = Vec::with_capacity(len.min(max) as usize);
    let mut chunk = vec![0u8; 1 << 20];
    let (mut line, mut since_newline) = (1u64, 0usize);
    loop {
        let n = match r.read(&mut chunk) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e),
        };
        let too_long = |line: u64| {
            err(
                std::io::ErrorKind::InvalidData,
                format!("line {line} is longer than {} KiB", MAX_LINE / 1024),
            )
        };
        // The stretches between newlines (memchr: this runs at memory speed).
        let mut start = 0;
        for nl in memchr::memchr_iter(b'\n', &chunk[..n]) {
            if since_newline + (nl - start) > MAX_LINE {
                return Err(too_long(line));
            }
            line += 1;
            since_newline = 0;
            start = nl + 1;
        }
        since_newline += n - start;
        if since_newline > MAX_LINE {
            return Err(too_long(line));
        }
        buf.extend_from_slice(&chunk[..n]);
        if buf.len() as u64 > max {
            return Err(err(
                std::io::ErrorKind::InvalidData,
                format!("grew past the {max} bytes this reader takes while being read"),
            ));
        }
    }
    Ok(buf)
}

/// Reads a settings file: a regular file of at most [`MAX_SETTINGS_BYTES`], UTF-8 text.
pub fn read_settings(path: &Path) -> std::io::Result<String> {
    let bytes = read_regular(path, MAX_SETTINGS_BYTES)?;
    String::from_utf8(bytes).map_err(|e| {
        err(
            std::io::ErrorKind::InvalidData,
            format!("is not UTF-8 text (byte {})", e.utf8_error().valid_up_to()),
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("pdr-files-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_planted_symlink_is_never_followed() {
        let d = dir("symlink");
        let precious = d.join("precious.txt");
        std::fs::write(&precious, "keep").unwrap();
        // Every name the old writer would have used, and a few guesses more.
        std::os::unix::fs::symlink(&precious, d.join("out.csv.tmp")).unwrap();
        std::os::unix::fs::symlink(&precious, d.join(".out.csv.tmp")).unwrap();
        write_atomic(&d.join("out.csv"), |w| w.write_all(b"new")).unwrap();
        assert_eq!(std::fs::read_to_string(&precious).unwrap(), "keep");
        assert_eq!(std::fs::read_to_string(d.join("out.csv")).unwrap(), "new");
        let left: Vec<_> = std::fs::read_dir(&d)
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
            .filter(|e| !e.path().is_symlink())
            .collect();
        assert!(left.is_empty(), "{left:?}");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn concurrent_writers_each_write_whole() {
        let d = dir("race");
        let out = d.join("out.txt");
        let threads: Vec<_> = (0..8u8)
            .map(|k| {
                let out = out.clone();
                std::thread::spawn(move || {
                    write_atomic(&out, |w| {
                        for _ in 0..2000 {
                            w.write_all(&[b'a' + k; 64])?;
                        }
                        Ok(())
                    })
                })
            })
            .collect();
        for t in threads {
            t.join().unwrap().unwrap();
        }
        let text = std::fs::read(&out).unwrap();
        assert_eq!(text.len(), 64 * 2000);
        assert!(
            text.iter().all(|c| *c == text[0]),
            "one writer's file, whole"
        );
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn read_only_and_special_targets_are_refused() {
        let d = dir("ro");
        let ro = d.join("ro.txt");
        std::fs::write(&ro, "old").unwrap();
        let mut p = std::fs::metadata(&ro).unwrap().permissions();
        p.set_readonly(true);
        std::fs::set_permissions(&ro, p).unwrap();
        let e = write_atomic(&ro, |w| w.write_all(b"new")).unwrap_err();
        assert!(e.to_string().contains("read-only"), "{e}");
        assert_eq!(std::fs::read_to_string(&ro).unwrap(), "old");
        // A replaced file keeps its mode.
        use std::os::unix::fs::PermissionsExt;
        let rw = d.join("rw.txt");
        std::fs::write(&rw, "old").unwrap();
        std::fs::set_permissions(&rw, std::fs::Permissions::from_mode(0o640)).unwrap();
        write_atomic(&rw, |w| w.write_all(b"new")).unwrap();
        let mode = std::fs::metadata(&rw).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o640);
        std::fs::remove_file(&rw).unwrap();
        let e = write_atomic(&d, |w| w.write_all(b"x")).unwrap_err();
        assert!(e.to_string().contains("directory"), "{e}");
        if Path::new("/dev/null").exists() {
            let e = write_atomic(Path::new("/dev/null"), |w| w.write_all(b"x")).unwrap_err();
            assert!(e.to_string().contains("device"), "{e}");
        }
        let e =
            write_atomic(&d.join("x"), |_| Err(std::io::Error::other("disk full"))).unwrap_err();
        assert!(e.to_string().contains("disk full"));
        assert_eq!(
            std::fs::read_dir(&d).unwrap().count(),
            1,
            "no temporary left"
        );
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn inputs_must_be_regular_and_outputs_not_inputs() {
        let d = dir("in");
        let a = d.join("a.csv");
        std::fs::write(&a, "x").unwrap();
        std::fs::hard_link(&a, d.join("b.csv")).unwrap();
        assert!(refuse_input_as_output(&d.join("b.csv"), &[&a]).is_err());
        assert!(refuse_input_as_output(&d.join("./a.csv"), &[&a]).is_err());
        assert!(refuse_input_as_output(&d.join("c.csv"), &[&a]).is_ok());
        let e = open_regular(&d).unwrap_err();
        assert!(e.to_string().contains("directory"), "{e}");
        assert!(read_regular(&a, 0).is_err());
        assert_eq!(read_regular(&a, 1).unwrap(), b"x");
        let long = d.join("long.csv");
        std::fs::write(&long, vec![0u8; 200_000]).unwrap();
        let e = read_regular(&long, 1 << 30).unwrap_err();
        assert!(
            e.to_string().contains("line 1 is longer than 64 KiB"),
            "{e}"
        );
        std::fs::write(&long, [0xff, 0xfe]).unwrap();
        assert!(
            read_settings(&long)
                .unwrap_err()
                .to_string()
                .contains("UTF-8")
        );
        assert_eq!(
            quote(&"y".repeat(1000)).len(),
            200 + 2 + " ... (1000 bytes)".len() - 1
        );
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn nothing_unsafe_reaches_a_terminal_or_a_file() {
        for c in [
            '\u{1b}',
            '\u{7}',
            '\r',
            '\u{85}',
            '\u{FFFE}',
            '\u{FFFF}',
            '\u{1FFFF}',
            '\u{FDD0}',
            '\u{202E}',
            '\u{2066}',
            '\u{2069}',
            '\u{200F}',
        ] {
            assert!(is_unsafe_char(c), "{:?}", c);
            assert_eq!(printable(&format!("w{c}x")), "w?x");
        }
        for c in ['a', 'é', '漢', '\u{FFFD}', '\u{2010}', '\u{1F600}'] {
            assert!(!is_unsafe_char(c), "{:?}", c);
        }
        assert_eq!(
            crate::walk::xml::xml_escape("w\u{FFFF}\u{202E}x<"),
            "wx&lt;"
        );
    }
}
