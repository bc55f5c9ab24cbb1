//! Opening and decoding input files: the one place scene, mesh and material files are read.
//!
//! - Only regular files are read. A FIFO blocks `open` until someone writes to it, and a
//!   device such as `/dev/zero` never ends, so both are refused before they are opened (and
//!   checked again on the open handle).
//! - A file larger than the memory limit is refused before it is read: it would not fit.
//! - Text must be UTF-8; an invalid byte is reported with its line. OBJ and MTL files written
//!   by old tools often carry Latin-1 bytes in comments: those (after `#`) are accepted, since
//!   comments are dropped before anything parses the file.

use std::fs::File;
use std::io::Read;
use std::path::Path;

use crate::error::{Error, Result};

/// What kind of file system object `meta` is, for messages.
fn kind(meta: &std::fs::Metadata) -> &'static str {
    let t = meta.file_type();
    if t.is_dir() {
        return "a directory";
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if t.is_fifo() {
            return "a FIFO (named pipe)";
        } else if t.is_socket() {
            return "a socket";
        } else if t.is_char_device() || t.is_block_device() {
            return "a device";
        }
    }
    "a special file"
}

fn not_regular(path: &Path, meta: &std::fs::Metadata) -> Error {
    Error::scene(
        path,
        None,
        format!(
            "is {}, not a regular file: scene, mesh and material inputs must be regular files",
            kind(meta)
        ),
    )
}

/// Open `path` for reading if it is a regular file of at most `max_bytes`; returns the file
/// and its length.
pub(crate) fn open(path: &Path, max_bytes: u64) -> Result<(File, u64)> {
    // `metadata` follows symbolic links, so a link to a regular file is fine.
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    if !meta.is_file() {
        return Err(not_regular(path, &meta));
    }
    if meta.len() > max_bytes {
        return Err(Error::scene(
            path,
            None,
            format!(
                "is {} bytes, more than the memory limit of {} bytes (raise it with --max-memory)",
                meta.len(),
                max_bytes
            ),
        ));
    }
    let file = File::open(path).map_err(|e| Error::io(path, e))?;
    // The path may have been replaced between the two calls: check what was opened.
    let meta = file.metadata().map_err(|e| Error::io(path, e))?;
    if !meta.is_file() {
        return Err(not_regular(path, &meta));
    }
    Ok((file, meta.len()))
}

/// The bytes of the regular file `path` (at most `max_bytes`).
pub(crate) fn read(path: &Path, max_bytes: u64) -> Result<Vec<u8>> {
    let (file, len) = open(path, max_bytes)?;
    let mut bytes = Vec::with_capacity(len as usize);
    // A file that grows while we read it is cut at the size it had (and the limit).
    file.take(len)
        .read_to_end(&mut bytes)
        .map_err(|e| Error::io(path, e))?;
    Ok(bytes)
}

/// `bytes` as text; an invalid UTF-8 sequence is an error naming its line and column.
pub(crate) fn text<'a>(path: &Path, bytes: &'a [u8]) -> Result<&'a str> {
    std::str::from_utf8(bytes).map_err(|e| {
        let at = e.valid_up_to();
        let line = bytes[..at].iter().filter(|&&b| b == b'\n').count() + 1;
        let column = at
            - bytes[..at]
                .iter()
                .rposition(|&b| b == b'\n')
                .map_or(0, |i| i + 1);
        Error::scene(
            path,
            Some(line),
            format!(
                "byte 0x{:02x} at column {} is not UTF-8 text",
                bytes[at],
                column + 1
            ),
        )
    })
}

/// The lines of an OBJ or MTL file without their comments (from `#` on), trimmed, with the
/// keyword and its arguments separated by one space, in order and one per line, so that line
/// numbers stay those of the file. Comments may hold any bytes (old tools write Latin-1
/// there); everything else must be UTF-8.
pub(crate) fn uncommented(path: &Path, bytes: &[u8]) -> Result<String> {
    let mut out = String::with_capacity(bytes.len());
    let body = bytes.strip_suffix(b"\n").unwrap_or(bytes);
    for (n, line) in body.split(|&b| b == b'\n').enumerate() {
        let code = line.split(|&b| b == b'#').next().unwrap_or_default();
        let code = std::str::from_utf8(code).map_err(|e| {
            let at = e.valid_up_to();
            Error::scene(
                path,
                Some(n + 1),
                format!(
                    "byte 0x{:02x} at column {} is not UTF-8 text",
                    code[at],
                    at + 1
                ),
            )
        })?;
        let code = code.trim();
        match code.split_once(|c: char| c.is_whitespace()) {
            Some((keyword, rest)) => {
                out.push_str(keyword);
                out.push(' ');
                out.push_str(rest.trim_start());
            }
            None => out.push_str(code),
        }
        out.push('\n');
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn invalid_utf8_names_the_line_unless_in_a_comment() {
        let p = Path::new("x.obj");
        let t = uncommented(p, b"v 0 0 0 # caf\xe9\n  usemtl \t a  b \r\n").unwrap();
        assert_eq!(t, "v 0 0 0\nusemtl a  b\n");
        let e = uncommented(p, b"v 0 0 0\nusemtl caf\xe9\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("x.obj:2") && e.contains("0xe9") && e.contains("column 11"),
            "{e}"
        );
        // Without comments (TOML) every invalid byte is an error.
        assert_eq!(text(p, b"a = 1\n").unwrap(), "a = 1\n");
        let e = text(p, b"a = 1\n# caf\xe9\n").unwrap_err().to_string();
        assert!(e.contains("x.obj:2") && e.contains("column 6"), "{e}");
    }

    #[test]
    fn only_regular_files_are_opened() {
        let e = read(Path::new("/dev/zero"), 1 << 20)
            .unwrap_err()
            .to_string();
        assert!(e.contains("a device"), "{e}");
        let e = read(Path::new("/tmp"), 1 << 20).unwrap_err().to_string();
        assert!(e.contains("a directory"), "{e}");
    }
}
