//! Reading a file whole, never more than a limit, whatever it is (a regular file, a
//! symlink to `/dev/zero`, a FIFO, a device): the size a file claims is not trusted,
//! at most `limit + 1` bytes are read, and more than `limit` is an error naming the
//! file, what it was meant to be and the limit.

use std::io::Read;
use std::path::{Path, PathBuf};

/// Why a file was not read.
#[derive(Debug)]
pub enum ReadError {
    /// It could not be opened or read.
    Io {
        /// The file.
        path: PathBuf,
        /// What it was meant to be, with its article (`a study spec`, `a key file`).
        what: String,
        /// Why.
        source: std::io::Error,
    },
    /// It holds more than `limit` bytes.
    TooLarge {
        /// The file.
        path: PathBuf,
        /// What it was meant to be.
        what: String,
        /// The limit, bytes.
        limit: u64,
    },
    /// It is not UTF-8 text (for [`read_capped_text`]): the byte offset of the first
    /// bad byte.
    NotText {
        /// The file.
        path: PathBuf,
        /// What it was meant to be.
        what: String,
        /// Offset of the first byte that is not UTF-8.
        at: usize,
    },
}

/// A byte count as a user reads it (`1 GiB`, `64 KiB`, `100 bytes`).
fn bytes_text(n: u64) -> String {
    for (unit, size) in [("GiB", 1u64 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)] {
        if n >= size && n.is_multiple_of(size) {
            return format!("{} {unit}", n / size);
        }
    }
    format!("{n} bytes")
}

impl std::fmt::Display for ReadError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Io { path, source, .. } => write!(f, "{}: cannot read: {source}", path.display()),
            Self::TooLarge { path, what, limit } => write!(
                f,
                "{}: larger than {what} can be ({} at most)",
                path.display(),
                bytes_text(*limit)
            ),
            Self::NotText { path, what, at } => write!(
                f,
                "{}: not {what}: byte {at} is not UTF-8 text",
                path.display()
            ),
        }
    }
}

impl std::error::Error for ReadError {}

/// The bytes of `path`, if at most `limit`; `what` names the file in errors.
pub fn read_capped(path: &Path, limit: u64, what: &str) -> Result<Vec<u8>, ReadError> {
    let io = |source| ReadError::Io {
        path: path.to_path_buf(),
        what: what.to_string(),
        source,
    };
    let file = std::fs::File::open(path).map_err(io)?;
    let mut bytes = Vec::new();
    file.take(limit.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(io)?;
    if bytes.len() as u64 > limit {
        return Err(ReadError::TooLarge {
            path: path.to_path_buf(),
            what: what.to_string(),
            limit,
        });
    }
    Ok(bytes)
}

/// [`read_capped`] for a text file: its bytes must be UTF-8.
pub fn read_capped_text(path: &Path, limit: u64, what: &str) -> Result<String, ReadError> {
    let bytes = read_capped(path, limit, what)?;
    String::from_utf8(bytes).map_err(|e| ReadError::NotText {
        path: path.to_path_buf(),
        what: what.to_string(),
        at: e.utf8_error().valid_up_to(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn at_the_limit_reads_one_more_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f");
        std::fs::write(&p, b"12345").unwrap();
        assert_eq!(read_capped(&p, 5, "a spec").unwrap(), b"12345");
        let e = read_capped(&p, 4, "a spec").unwrap_err().to_string();
        assert!(
            e.ends_with("larger than a spec can be (4 bytes at most)"),
            "{e}"
        );
    }

    #[cfg(unix)]
    #[test]
    fn an_endless_device_is_refused_at_the_limit() {
        let e = read_capped(Path::new("/dev/zero"), 1 << 20, "a key file")
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "/dev/zero: larger than a key file can be (1 MiB at most)"
        );
    }

    #[test]
    fn text_that_is_not_utf8_names_the_byte() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f");
        std::fs::write(&p, b"ab\xffc").unwrap();
        let e = read_capped_text(&p, 10, "a spec").unwrap_err().to_string();
        assert!(e.ends_with("not a spec: byte 2 is not UTF-8 text"), "{e}");
    }
}
