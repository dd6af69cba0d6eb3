//! Files in and out of every command: outputs written whole or not at all, never over
//! an input; inputs read with bounds; offending text quoted short in errors.
//!
//! Outputs:
//! - [`check_outputs`], called before anything is opened for writing, refuses an
//!   output that is the same file as an input (device and inode, so hard links and
//!   symlinks count), one file named as two outputs, and an existing output unless
//!   the caller passed `force`.
//! - [`Output`] writes a temporary file beside its target (`.<name>.<random>.<ext>` in
//!   the same folder, so the rename is atomic) through a buffer; [`Output::commit`]
//!   syncs it to disk and renames it over the target. Dropped without a commit (an
//!   error on the way), the temporary file is removed and the target is as it was. A
//!   symlink at the target is replaced, not written through.
//! - [`create_in_place`] is for a live recording, which must stay readable under its
//!   own name if the process dies: the file itself, created new.
//! - A target that exists and is not a regular file or a folder (`/dev/null`, a
//!   terminal, a FIFO) is written directly: it holds no content to destroy or to
//!   replace, and a rename would replace the device itself.
//!
//! Inputs:
//! - [`read_config`]: a configuration-like file (model TOML, service configuration,
//!   column map) of at most [`MAX_CONFIG_BYTES`]; checked on the metadata and by
//!   reading at most one byte more, so `/dev/zero` and FIFOs are bounded too.
//! - [`LineReader`]: a table's lines, each at most [`MAX_LINE_BYTES`]; a longer line
//!   is refused with its number after reading at most that much of it.
//!
//! [`excerpt`] quotes offending text in errors: at most [`EXCERPT_CHARS`] characters,
//! then `…`.

use std::borrow::Cow;
use std::ffi::OsString;
use std::io::{BufRead, BufReader, Read, Write};
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};

/// Largest configuration-like file, bytes (1 MiB; the paper model is 20 KB).
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;
/// Longest line of a table, bytes, its end of line not counted (64 KiB; a row of 16
/// sensors' orientations, rates and accelerations is about 2 KB).
pub const MAX_LINE_BYTES: usize = 1 << 16;
/// Longest excerpt of offending text in an error, characters.
pub const EXCERPT_CHARS: usize = 80;
/// Longest message taken from a parser that may quote the input itself (TOML),
/// characters.
pub const MESSAGE_CHARS: usize = 400;

/// Buffer of an [`Output`], bytes.
const BUFFER: usize = 1 << 16;

/// Why an output was refused or could not be written.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    #[error("{output}: is the input {input} (the same file); refusing to write over it")]
    SameFile { output: String, input: String },
    #[error("{file}: given twice as an output")]
    Twice { file: String },
    #[error("{file}: exists (give --force to replace it)")]
    Exists { file: String },
    #[error("{file}: is not a file name")]
    NotAFile { file: String },
    #[error("creating {file}")]
    Create {
        file: String,
        #[source]
        source: std::io::Error,
    },
    #[error("writing {file}")]
    Write {
        file: String,
        #[source]
        source: std::io::Error,
    },
}

/// Why an input was refused or could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("reading {file}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}: larger than {MAX_CONFIG_BYTES} bytes, the limit of a configuration file")]
    TooLarge { file: String },
    #[error("{file}:{line}: line longer than {MAX_LINE_BYTES} bytes")]
    LineTooLong { file: String, line: usize },
    #[error("{file}:{line}: not UTF-8 text")]
    NotUtf8 { file: String, line: usize },
    #[error("{file}: UTF-16 text ({order}); save it as UTF-8")]
    Utf16 { file: String, order: &'static str },
    #[error("{file}:{line}: lines end in a carriage return alone (old Mac line endings); save it with LF or CRLF line endings")]
    CrLineEndings { file: String, line: usize },
}

impl ReadError {
    /// The error a [`LineReader`] passed through an `std::io` interface, or `e` as a
    /// read error of `file`.
    pub fn from_io(e: std::io::Error, file: &str) -> ReadError {
        if e.get_ref().is_some_and(|inner| inner.is::<ReadError>()) {
            let inner = e.into_inner().expect("checked above");
            return *inner.downcast::<ReadError>().expect("checked above");
        }
        ReadError::Io {
            file: file.into(),
            source: e,
        }
    }

    /// The read error under a CSV reader's error, or the CSV error itself.
    pub fn from_csv(e: csv::Error, file: &str) -> Result<ReadError, csv::Error> {
        if !e.is_io_error() {
            return Err(e);
        }
        match e.into_kind() {
            csv::ErrorKind::Io(io) => Ok(ReadError::from_io(io, file)),
            _ => unreachable!("checked above"),
        }
    }
}

/// What makes two paths one file: device and inode of an existing file, else the
/// absolute path it would be created at.
#[derive(Debug, PartialEq, Eq)]
enum Identity {
    Inode(u64, u64),
    Path(PathBuf),
}

fn identity(path: &Path) -> Identity {
    if let Ok(m) = std::fs::metadata(path) {
        return Identity::Inode(m.dev(), m.ino());
    }
    let dir = parent_of(path);
    let absolute = match (dir.canonicalize(), path.file_name()) {
        (Ok(d), Some(name)) => d.join(name),
        _ => path.to_path_buf(),
    };
    Identity::Path(absolute)
}

/// The folder a file `path` is in (`.` for a bare name).
fn parent_of(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// Refuses `outputs` that are one of `inputs` (the same file through any name), that
/// name one file twice, that are folders, or that exist while `force` is false.
/// Special files pass (see the module). Inputs that do not exist are left to their
/// readers to report.
pub fn check_outputs(inputs: &[&Path], outputs: &[&Path], force: bool) -> Result<(), WriteError> {
    let name = |p: &Path| p.display().to_string();
    let input_ids: Vec<(Identity, &Path)> = inputs
        .iter()
        .filter_map(|p| match identity(p) {
            id @ Identity::Inode(..) => Some((id, *p)),
            Identity::Path(_) => None,
        })
        .collect();
    let mut seen = Vec::with_capacity(outputs.len());
    for &out in outputs {
        let id = identity(out);
        if is_special(out) {
            continue;
        }
        if let Some((_, input)) = input_ids.iter().find(|(i, _)| *i == id) {
            return Err(WriteError::SameFile {
                output: name(out),
                input: name(input),
            });
        }
        if seen.contains(&id) {
            return Err(WriteError::Twice { file: name(out) });
        }
        if out.file_name().is_none() || std::fs::metadata(out).is_ok_and(|m| m.is_dir()) {
            return Err(WriteError::NotAFile { file: name(out) });
        }
        // A symlink counts as existing even when it points nowhere.
        if !force && std::fs::symlink_metadata(out).is_ok() {
            return Err(WriteError::Exists { file: name(out) });
        }
        seen.push(id);
    }
    Ok(())
}

/// Whether `path` exists (through symlinks) and is neither a regular file nor a folder.
fn is_special(path: &Path) -> bool {
    std::fs::metadata(path).is_ok_and(|m| !m.is_file() && !m.is_dir())
}

/// A file being written: a temporary file beside its target until [`Output::commit`]
/// (a special file as target: the target itself).
#[derive(Debug)]
pub struct Output {
    target: PathBuf,
    out: std::io::BufWriter<Sink>,
}

/// Where an [`Output`]'s bytes go.
#[derive(Debug)]
enum Sink {
    Temp(tempfile::NamedTempFile),
    Special(std::fs::File),
}

impl Write for Sink {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        match self {
            Sink::Temp(f) => f.write(buf),
            Sink::Special(f) => f.write(buf),
        }
    }

    fn flush(&mut self) -> std::io::Result<()> {
        match self {
            Sink::Temp(f) => f.flush(),
            Sink::Special(f) => f.flush(),
        }
    }
}

impl Output {
    /// Creates the temporary file in `target`'s folder (permissions as a new file's),
    /// or opens a special file.
    pub fn create(target: &Path) -> Result<Output, WriteError> {
        let file = || target.display().to_string();
        if is_special(target) {
            let f = std::fs::OpenOptions::new()
                .write(true)
                .open(target)
                .map_err(|source| WriteError::Create { file: file(), source })?;
            return Ok(Output {
                target: target.to_path_buf(),
                out: std::io::BufWriter::with_capacity(BUFFER, Sink::Special(f)),
            });
        }
        let name = target
            .file_name()
            .ok_or_else(|| WriteError::NotAFile { file: file() })?;
        let mut prefix = OsString::from(".");
        prefix.push(name);
        prefix.push(".");
        // The target's extension last: writers that choose a format by it (the plot).
        let suffix = target
            .extension()
            .map(|e| {
                let mut s = OsString::from(".");
                s.push(e);
                s
            })
            .unwrap_or_default();
        let temp = tempfile::Builder::new()
            .prefix(&prefix)
            .suffix(&suffix)
            .permissions(std::fs::Permissions::from_mode(0o666))
            .tempfile_in(parent_of(target))
            .map_err(|source| WriteError::Create { file: file(), source })?;
        Ok(Output {
            target: target.to_path_buf(),
            out: std::io::BufWriter::with_capacity(BUFFER, Sink::Temp(temp)),
        })
    }

    pub fn target(&self) -> &Path {
        &self.target
    }

    /// The temporary file (or the special file), for writers that take a path (the
    /// plot); what they write there is committed like the buffered writes.
    pub fn temp_path(&self) -> &Path {
        match self.out.get_ref() {
            Sink::Temp(f) => f.path(),
            Sink::Special(_) => &self.target,
        }
    }

    /// Flushes, syncs and renames the temporary file over the target (a special file:
    /// flushes).
    pub fn commit(self) -> Result<(), WriteError> {
        let file = self.target.display().to_string();
        let write = |source| WriteError::Write {
            file: file.clone(),
            source,
        };
        let temp = match self.out.into_inner().map_err(|e| write(e.into_error()))? {
            Sink::Temp(temp) => temp,
            Sink::Special(_) => return Ok(()),
        };
        temp.as_file().sync_all().map_err(write)?;
        temp.persist(&self.target).map_err(|e| write(e.error))?;
        // The rename itself on disk; a folder that cannot be opened was still renamed in.
        if let Ok(dir) = std::fs::File::open(parent_of(&self.target)) {
            let _ = dir.sync_all();
        }
        Ok(())
    }
}

impl Write for Output {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.out.write(buf)
    }

    fn write_all(&mut self, buf: &[u8]) -> std::io::Result<()> {
        self.out.write_all(buf)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()
    }
}

/// Creates `target` itself, new: an existing file is refused, or with `force` its name
/// is removed first (other hard links keep their content; a symlink is removed, not
/// followed). A special file is opened as it is.
pub fn create_in_place(target: &Path, force: bool) -> Result<std::fs::File, WriteError> {
    let file = || target.display().to_string();
    if is_special(target) {
        return std::fs::OpenOptions::new()
            .write(true)
            .open(target)
            .map_err(|source| WriteError::Create { file: file(), source });
    }
    if force && std::fs::symlink_metadata(target).is_ok_and(|m| !m.is_dir()) {
        std::fs::remove_file(target).map_err(|source| WriteError::Create { file: file(), source })?;
    }
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(target)
        .map_err(|source| match source.kind() {
            std::io::ErrorKind::AlreadyExists => WriteError::Exists { file: file() },
            _ => WriteError::Create { file: file(), source },
        })
}

/// The text of a configuration-like file of at most [`MAX_CONFIG_BYTES`].
pub fn read_config(path: &Path) -> Result<String, ReadError> {
    let file = || path.display().to_string();
    let io = |source| ReadError::Io { file: file(), source };
    let f = std::fs::File::open(path).map_err(io)?;
    if f.metadata()
        .is_ok_and(|m| m.is_file() && m.len() > MAX_CONFIG_BYTES)
    {
        return Err(ReadError::TooLarge { file: file() });
    }
    let mut bytes = Vec::new();
    f.take(MAX_CONFIG_BYTES + 1).read_to_end(&mut bytes).map_err(io)?;
    if bytes.len() as u64 > MAX_CONFIG_BYTES {
        return Err(ReadError::TooLarge { file: file() });
    }
    String::from_utf8(bytes).map_err(|e| {
        let valid = &e.as_bytes()[..e.utf8_error().valid_up_to()];
        ReadError::NotUtf8 {
            file: file(),
            line: 1 + valid.iter().filter(|&&b| b == b'\n').count(),
        }
    })
}

/// The byte order of text that starts as UTF-16 does: a byte-order mark, or a zero byte
/// in every other place of its first characters (ASCII text in UTF-16).
fn utf16_order(head: &[u8]) -> Option<&'static str> {
    match head {
        [0xff, 0xfe, ..] => return Some("little-endian, byte-order mark FF FE"),
        [0xfe, 0xff, ..] => return Some("big-endian, byte-order mark FE FF"),
        _ => {}
    }
    let pairs: Vec<&[u8]> = head.chunks_exact(2).take(8).collect();
    if pairs.len() < 4 {
        return None;
    }
    if pairs.iter().all(|p| p[1] == 0 && p[0] != 0) {
        Some("little-endian, no byte-order mark")
    } else if pairs.iter().all(|p| p[0] == 0 && p[1] != 0) {
        Some("big-endian, no byte-order mark")
    } else {
        None
    }
}

/// A table's lines, each at most [`MAX_LINE_BYTES`], as UTF-8 text (undecodable bytes
/// replaced by U+FFFD, see [`LineReader::replaced`]; a UTF-8 byte-order mark at the
/// start skipped). Read line by line ([`LineReader::next_line`]) or as a byte stream
/// of those lines (`Read`/`BufRead`, for a CSV reader; a line too long is then an
/// `std::io::Error` that [`ReadError::from_io`] turns back into
/// [`ReadError::LineTooLong`]).
#[derive(Debug)]
pub struct LineReader<R> {
    input: BufReader<R>,
    file: String,
    /// Number of the line in `line` (0 before the first).
    number: usize,
    /// The current line with its end of line.
    line: Vec<u8>,
    /// Bytes of `line` handed out.
    used: usize,
    replaced: bool,
}

impl<R: Read> LineReader<R> {
    /// `file` names the input in errors.
    pub fn new(input: R, file: &str) -> Self {
        LineReader {
            input: BufReader::with_capacity(BUFFER, input),
            file: file.into(),
            number: 0,
            line: Vec::with_capacity(4096),
            used: 0,
            replaced: false,
        }
    }

    /// Reads the next line into `line`; false at the end of the input.
    fn load(&mut self) -> Result<bool, ReadError> {
        self.line.clear();
        self.used = 0;
        let too_long = |s: &Self| ReadError::LineTooLong {
            file: s.file.clone(),
            line: s.number + 1,
        };
        loop {
            let chunk = match self.input.fill_buf() {
                Ok(c) => c,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(source) => {
                    return Err(ReadError::Io {
                        file: self.file.clone(),
                        source,
                    })
                }
            };
            if chunk.is_empty() {
                break;
            }
            let end = chunk.iter().position(|&b| b == b'\n');
            let take = end.map_or(chunk.len(), |i| i + 1);
            if self.number == 0 && self.line.is_empty() {
                if let Some(order) = utf16_order(chunk) {
                    return Err(ReadError::Utf16 {
                        file: self.file.clone(),
                        order,
                    });
                }
            }
            // Room for the longest line and its `\r\n`.
            if self.line.len() + take > MAX_LINE_BYTES + 2 {
                if self.line.iter().chain(&chunk[..take]).any(|&b| b == b'\r') {
                    return Err(self.cr_line_endings());
                }
                return Err(too_long(self));
            }
            self.line.extend_from_slice(&chunk[..take]);
            self.input.consume(take);
            if end.is_some() {
                break;
            }
        }
        if self.line.is_empty() {
            return Ok(false);
        }
        if self.content().contains(&b'\r') {
            return Err(self.cr_line_endings());
        }
        if self.content().len() > MAX_LINE_BYTES {
            return Err(too_long(self));
        }
        self.number += 1;
        if self.number == 1 && self.line.starts_with("\u{feff}".as_bytes()) {
            self.line.drain(..3);
        }
        if std::str::from_utf8(&self.line).is_err() {
            self.line = String::from_utf8_lossy(&self.line).into_owned().into_bytes();
            self.replaced = true;
        }
        Ok(true)
    }

    fn cr_line_endings(&self) -> ReadError {
        ReadError::CrLineEndings {
            file: self.file.clone(),
            line: self.number + 1,
        }
    }

    /// The current line without its end of line (`\n` or `\r\n`).
    fn content(&self) -> &[u8] {
        let l = self.line.strip_suffix(b"\n").unwrap_or(&self.line);
        l.strip_suffix(b"\r").unwrap_or(l)
    }

    /// The next line's number (1-based) and text without its end of line; `None` at
    /// the end of the input.
    pub fn next_line(&mut self) -> Result<Option<(usize, &str)>, ReadError> {
        if self.used >= self.line.len() && !self.load()? {
            return Ok(None);
        }
        self.used = self.line.len();
        let text = std::str::from_utf8(self.content()).expect("made UTF-8 by load");
        Ok(Some((self.number, text)))
    }

    /// Hands back the line [`Self::next_line`] returned last: the next read starts
    /// with it again.
    pub fn unread(&mut self) {
        self.used = 0;
    }

    /// Number of the line read last (0 before the first).
    pub fn line(&self) -> usize {
        self.number
    }

    /// Whether undecodable bytes were replaced so far.
    pub fn replaced(&self) -> bool {
        self.replaced
    }
}

impl<R: Read> BufRead for LineReader<R> {
    fn fill_buf(&mut self) -> std::io::Result<&[u8]> {
        if self.used >= self.line.len() {
            self.load().map_err(std::io::Error::other)?;
        }
        Ok(&self.line[self.used..])
    }

    fn consume(&mut self, n: usize) {
        self.used = (self.used + n).min(self.line.len());
    }
}

impl<R: Read> Read for LineReader<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let available = self.fill_buf()?;
        let n = available.len().min(buf.len());
        buf[..n].copy_from_slice(&available[..n]);
        self.consume(n);
        Ok(n)
    }
}

/// Offending text as an error quotes it: at most `max_chars` characters, then `…`;
/// control characters escaped (`\u{0}`), so a line of NUL bytes shows as such.
pub fn shortened(text: &str, max_chars: usize) -> Cow<'_, str> {
    let long = text.chars().nth(max_chars).is_some();
    if !long && !text.chars().any(char::is_control) {
        return Cow::Borrowed(text);
    }
    let mut out = String::with_capacity(max_chars + 3);
    for c in text.chars().take(max_chars) {
        if c.is_control() {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    if long {
        out.push('…');
    }
    Cow::Owned(out)
}

/// [`shortened`] to [`EXCERPT_CHARS`]: how errors quote a cell, a name or a line.
pub fn excerpt(text: &str) -> Cow<'_, str> {
    shortened(text, EXCERPT_CHARS)
}

/// A TOML error in `text`: 1-based line and column of its span ((0, 0) without one)
/// and its message, [`shortened`] to [`MESSAGE_CHARS`] (toml's `Display` would quote
/// the whole line).
pub fn toml_error(text: &str, e: &toml::de::Error) -> (usize, usize, String) {
    let (line, column) = e.span().map_or((0, 0), |s| {
        let before = &text[..s.start.min(text.len())];
        let line = before.matches('\n').count() + 1;
        let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
        (line, column)
    });
    (line, column, shortened(e.message(), MESSAGE_CHARS).into_owned())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::FileTypeExt;

    fn lines_of(input: &[u8]) -> Vec<Result<(usize, String), String>> {
        let mut r = LineReader::new(input, "t");
        let mut out = Vec::new();
        loop {
            match r.next_line() {
                Ok(Some((n, l))) => out.push(Ok((n, l.to_string()))),
                Ok(None) => return out,
                Err(e) => {
                    out.push(Err(e.to_string()));
                    return out;
                }
            }
        }
    }

    #[test]
    fn lines_end_at_newlines_and_skip_a_leading_bom() {
        let got = lines_of("\u{feff}a\r\nb\n\nc".as_bytes());
        let want = [(1, "a"), (2, "b"), (3, ""), (4, "c")].map(|(n, l)| Ok((n, l.to_string())));
        assert_eq!(got, want);
    }

    #[test]
    fn cr_only_line_endings_are_named_as_such_short_or_long() {
        let got = lines_of(b"time,a\r0,1\r1,2\r");
        assert_eq!(got.len(), 1);
        let e = got[0].as_ref().unwrap_err();
        assert!(e.starts_with("t:1: lines end in a carriage return alone"), "{e}");
        let mut long = Vec::new();
        while long.len() <= MAX_LINE_BYTES + 10 {
            long.extend_from_slice(b"0.001,0.002,0.003\r");
        }
        let e = lines_of(&long).pop().unwrap().unwrap_err();
        assert!(e.contains("carriage return alone"), "{e}");
    }

    #[test]
    fn utf16_text_is_named_with_its_byte_order() {
        let utf16le: Vec<u8> = "time,a\n0,1\n"
            .encode_utf16()
            .flat_map(|u| u.to_le_bytes())
            .collect();
        let with_bom: Vec<u8> = [0xff, 0xfe].into_iter().chain(utf16le.iter().copied()).collect();
        let be: Vec<u8> = "PacketCounter\tAcc_X\n"
            .encode_utf16()
            .flat_map(|u| u.to_be_bytes())
            .collect();
        for (bytes, order) in [
            (&with_bom, "byte-order mark FF FE"),
            (&utf16le, "little-endian, no byte-order mark"),
            (&be, "big-endian, no byte-order mark"),
        ] {
            let e = lines_of(bytes).pop().unwrap().unwrap_err();
            assert_eq!(e.matches("UTF-16").count(), 1, "{e}");
            assert!(e.contains(order) && e.ends_with("save it as UTF-8"), "{e}");
        }
        // UTF-8 text with a UTF-8 byte-order mark is still text.
        assert_eq!(lines_of("\u{feff}ab\n".as_bytes()), [Ok((1, "ab".to_string()))]);
    }

    #[test]
    fn a_line_at_the_limit_is_read_and_one_byte_more_is_refused() {
        let mut text = vec![b'x'; MAX_LINE_BYTES];
        text.extend_from_slice(b"\r\nok\n");
        assert_eq!(lines_of(&text).len(), 2);
        let mut text = vec![b'x'; MAX_LINE_BYTES + 1];
        text.insert(0, b'\n');
        text.push(b'\n');
        let got = lines_of(&text);
        assert_eq!(
            got[1],
            Err(format!("t:2: line longer than {MAX_LINE_BYTES} bytes"))
        );
    }

    #[test]
    fn undecodable_bytes_are_replaced_and_noted() {
        let mut r = LineReader::new(&b"a\xffb\n"[..], "t");
        assert_eq!(r.next_line().unwrap(), Some((1, "a\u{fffd}b")));
        assert!(r.replaced());
    }

    #[test]
    fn a_line_handed_back_is_read_again_as_bytes() {
        let mut r = LineReader::new(&b"# c\nh1,h2\n1,2\n"[..], "t");
        assert_eq!(r.next_line().unwrap(), Some((1, "# c")));
        assert_eq!(r.next_line().unwrap(), Some((2, "h1,h2")));
        r.unread();
        let mut rest = String::new();
        r.read_to_string(&mut rest).unwrap();
        assert_eq!(rest, "h1,h2\n1,2\n");
        assert_eq!(r.line(), 3);
    }

    #[test]
    fn a_line_too_long_survives_the_csv_reader() {
        let mut text = b"a,b\n1,2\n".to_vec();
        text.extend(std::iter::repeat_n(b'9', MAX_LINE_BYTES + 10));
        let mut csv = csv::Reader::from_reader(LineReader::new(&text[..], "t"));
        let mut rows = csv.records();
        assert!(rows.next().unwrap().is_ok());
        let e = ReadError::from_csv(rows.next().unwrap().unwrap_err(), "t").unwrap();
        assert!(matches!(e, ReadError::LineTooLong { line: 3, .. }), "{e}");
    }

    #[test]
    fn excerpts_are_bounded_and_show_control_characters() {
        assert_eq!(excerpt("abc"), "abc");
        let long = "é".repeat(200);
        assert_eq!(excerpt(&long), format!("{}…", "é".repeat(EXCERPT_CHARS)));
        assert_eq!(excerpt("a\0b"), "a\\u{0}b");
    }

    #[test]
    fn outputs_are_checked_against_inputs_and_each_other() {
        let dir = tempfile::tempdir().unwrap();
        let input = dir.path().join("in.csv");
        std::fs::write(&input, "x").unwrap();
        let link = dir.path().join("link.csv");
        std::fs::hard_link(&input, &link).unwrap();
        let new = dir.path().join("new.csv");
        let same = |o: &Path| check_outputs(&[&input], &[o], true);
        assert!(matches!(same(&link), Err(WriteError::SameFile { .. })));
        assert!(same(&new).is_ok());
        let dotted = dir.path().join(".").join("new.csv");
        assert!(matches!(
            check_outputs(&[], &[&new, &dotted], true),
            Err(WriteError::Twice { .. })
        ));
        assert!(matches!(
            check_outputs(&[], &[&link], false),
            Err(WriteError::Exists { .. })
        ));
        assert!(matches!(
            check_outputs(&[], &[dir.path()], true),
            Err(WriteError::NotAFile { .. })
        ));
    }

    #[test]
    fn an_output_reaches_its_target_only_when_committed() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("t.png");
        std::fs::write(&target, "old").unwrap();
        let mut out = Output::create(&target).unwrap();
        assert!(out.temp_path().to_string_lossy().ends_with(".png"));
        out.write_all(b"new").unwrap();
        drop(out);
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "old");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        let mut out = Output::create(&target).unwrap();
        out.write_all(b"new").unwrap();
        out.commit().unwrap();
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "new");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn a_special_file_is_written_directly_and_never_replaced() {
        let null = Path::new("/dev/null");
        assert!(check_outputs(&[null], &[null], false).is_ok());
        let mut out = Output::create(null).unwrap();
        assert_eq!(out.temp_path(), null);
        out.write_all(b"gone").unwrap();
        out.commit().unwrap();
        assert!(create_in_place(null, true).is_ok());
        assert!(std::fs::metadata(null).unwrap().file_type().is_char_device());
    }

    #[test]
    fn configuration_files_are_bounded() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("big.toml");
        std::fs::File::create(&p)
            .unwrap()
            .set_len(MAX_CONFIG_BYTES + 1)
            .unwrap();
        assert!(matches!(read_config(&p), Err(ReadError::TooLarge { .. })));
        std::fs::write(&p, b"a = 1\nb = \"\xff\"\n").unwrap();
        assert!(matches!(read_config(&p), Err(ReadError::NotUtf8 { line: 2, .. })));
    }
}
