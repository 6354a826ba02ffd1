//! Reading the files qsac is given (configs, campaigns, circuits, checkpoints, policies, logs,
//! a campaign cell's files): only regular files, and never more than a cap, so that
//! `/dev/zero`, a FIFO or a directory given as a file is a clear error at once instead of a
//! process that grows without bound or blocks. Text is capped at [`MAX_TEXT_BYTES`]; binary
//! files (checkpoints, policies) at [`MAX_BINARY_BYTES`], and a regular file's size is known
//! before a byte is read, so the buffer is sized once. A UTF-8 byte order mark at the start
//! of a text file is dropped (editors on Windows write one; TOML and JSON parsers reject it).
//!
//! The readers return [`std::io::Error`] (wrapping an [`InputError`]), so they replace
//! `std::fs::read` / `read_to_string` in the errors that already name the file: the message
//! never repeats the path.

use std::fs::{File, FileType};
use std::io::{ErrorKind, Read};
use std::os::unix::fs::FileTypeExt;
use std::path::Path;

/// The most a text input (config, campaign, circuit, CSV log, JSON record) may hold: 64 MiB.
/// The shipped ones are a few KiB; a 5000-episode log is about 300 KiB.
pub const MAX_TEXT_BYTES: u64 = 64 << 20;

/// The most a binary input (a checkpoint or a policy file) may hold: 8 GiB. A checkpoint is
/// its replay memory (`buffer_capacity` rows of a few dozen bytes, at most 2^28 rows checked
/// by the config) plus the networks' JSON; the paper's largest arm writes about 100 MiB.
pub const MAX_BINARY_BYTES: u64 = 8 << 30;

/// A byte count for messages: `16 GiB`, `512 MiB`.
pub fn human_bytes(bytes: u128) -> String {
    const UNITS: [&str; 6] = ["B", "KiB", "MiB", "GiB", "TiB", "PiB"];
    let mut v = bytes as f64;
    let mut unit = 0;
    while v >= 1024.0 && unit + 1 < UNITS.len() {
        v /= 1024.0;
        unit += 1;
    }
    if unit == 0 {
        format!("{bytes} B")
    } else {
        format!("{v:.1} {}", UNITS[unit])
    }
}

/// Why an input file is refused (carried inside the `std::io::Error` the readers return).
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    /// A directory, device or other non-file.
    #[error("is {kind}, not a regular file")]
    NotRegular {
        /// What it is ("a directory", ...).
        kind: &'static str,
    },
    #[error(
        "is {len} bytes, more than the limit of {limit} bytes ({}) for {what}",
        human_bytes(*.limit as u128)
    )]
    /// A file larger than qsac reads for its kind.
    TooLarge {
        /// Its size in bytes.
        len: u64,
        /// The limit in bytes.
        limit: u64,
        /// What kind of file it was read as.
        what: &'static str,
    },
    /// A text file that is not UTF-8.
    #[error("is not UTF-8 text (invalid byte at offset {offset})")]
    NotUtf8 {
        /// Byte offset of the first invalid byte.
        offset: usize,
    },
}

impl From<InputError> for std::io::Error {
    fn from(e: InputError) -> Self {
        let kind = match e {
            InputError::NotRegular { .. } => ErrorKind::InvalidInput,
            InputError::TooLarge { .. } => ErrorKind::FileTooLarge,
            InputError::NotUtf8 { .. } => ErrorKind::InvalidData,
        };
        std::io::Error::new(kind, e)
    }
}

fn kind_name(t: FileType) -> &'static str {
    if t.is_dir() {
        "a directory"
    } else if t.is_char_device() {
        "a character device"
    } else if t.is_block_device() {
        "a block device"
    } else if t.is_fifo() {
        "a named pipe (FIFO)"
    } else if t.is_socket() {
        "a socket"
    } else {
        "not a regular file"
    }
}

/// The bytes of the regular file `path`, refused when longer than `limit` (`what` names
/// the kind of input in that message).
pub fn read_bytes(path: &Path, limit: u64, what: &'static str) -> std::io::Result<Vec<u8>> {
    // Checked before opening: opening a FIFO blocks until a writer comes.
    let meta = std::fs::metadata(path)?;
    if !meta.is_file() {
        return Err(InputError::NotRegular {
            kind: kind_name(meta.file_type()),
        }
        .into());
    }
    let file = File::open(path)?;
    // The opened file's own size: the path may have been replaced meanwhile.
    let len = file.metadata()?.len();
    if len > limit {
        return Err(InputError::TooLarge { len, limit, what }.into());
    }
    let mut bytes = Vec::with_capacity(len as usize);
    // One byte past the limit tells a file that grew while being read.
    file.take(limit + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > limit {
        return Err(InputError::TooLarge {
            len: bytes.len() as u64,
            limit,
            what,
        }
        .into());
    }
    Ok(bytes)
}

/// The text of the regular file `path` (at most [`MAX_TEXT_BYTES`], UTF-8, a leading byte
/// order mark dropped).
pub fn read_text(path: &Path) -> std::io::Result<String> {
    text_of_bytes(read_bytes(path, MAX_TEXT_BYTES, "a text input")?)
}

/// What [`read_text`] makes of a file's `bytes`: at most [`MAX_TEXT_BYTES`], UTF-8, a leading
/// byte order mark dropped (also what the fuzz targets of the text readers call first).
pub fn text_of_bytes(bytes: Vec<u8>) -> std::io::Result<String> {
    if bytes.len() as u64 > MAX_TEXT_BYTES {
        return Err(InputError::TooLarge {
            len: bytes.len() as u64,
            limit: MAX_TEXT_BYTES,
            what: "a text input",
        }
        .into());
    }
    let mut text = String::from_utf8(bytes).map_err(|e| InputError::NotUtf8 {
        offset: e.utf8_error().valid_up_to(),
    })?;
    if text.starts_with('\u{feff}') {
        text.drain(..'\u{feff}'.len_utf8());
    }
    Ok(text)
}

/// The bytes of a checkpoint or policy file `path` (at most [`MAX_BINARY_BYTES`]).
pub fn read_binary(path: &Path) -> std::io::Result<Vec<u8>> {
    read_bytes(path, MAX_BINARY_BYTES, "a checkpoint or policy file")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn devices_directories_and_oversized_files_are_refused() {
        let e = read_text(Path::new("/dev/zero")).unwrap_err();
        assert_eq!(e.to_string(), "is a character device, not a regular file");
        let e = read_binary(Path::new("/")).unwrap_err();
        assert_eq!(e.to_string(), "is a directory, not a regular file");
        let dir = std::env::temp_dir().join(format!("qsac-input-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("big.txt");
        std::fs::write(&f, vec![b'a'; 2000]).unwrap();
        let e = read_bytes(&f, 1000, "a test input").unwrap_err();
        assert_eq!(e.kind(), ErrorKind::FileTooLarge);
        assert!(
            e.to_string()
                .contains("2000 bytes, more than the limit of 1000 bytes"),
            "{e}"
        );
        assert_eq!(read_bytes(&f, 2000, "x").unwrap().len(), 2000);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_byte_order_mark_is_dropped_and_invalid_utf8_is_named() {
        let dir = std::env::temp_dir().join(format!("qsac-input-bom-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("bom.toml");
        std::fs::write(&f, "\u{feff}name = \"x\"\n").unwrap();
        assert_eq!(read_text(&f).unwrap(), "name = \"x\"\n");
        std::fs::write(&f, b"ab\xffcd").unwrap();
        let e = read_text(&f).unwrap_err().to_string();
        assert!(e.contains("not UTF-8") && e.contains("offset 2"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
