//! The envelope of every binary file qsac writes and later reads back (training checkpoints, a
//! campaign cell's policy): an 8-byte magic naming the kind of file, a little-endian `u32`
//! format version, the payload, and the XXH3-64 checksum of everything before it (`u64`, LE).
//! A flipped bit, a truncation, another kind of file or another format version is an
//! [`IntegrityError`] that names the file and what is wrong. Text files that are read back
//! (a campaign cell's JSON and CSV) are covered by a `checksums.txt` of [`xxh3_hex`] digests.
//! A JSON file meant to stay readable (a saved model) is sealed by [`JsonKind`]: an object
//! `{"format", "version", "xxh3", "body"}` whose `xxh3` is the digest of the body's exact text.

use std::path::{Path, PathBuf};

use serde::Deserialize;
use serde_json::value::RawValue;
use xxhash_rust::xxh3::xxh3_64;

/// What can be wrong with a file read back.
#[derive(Debug, thiserror::Error)]
pub enum IntegrityError {
    /// The file does not start with its kind's magic bytes.
    #[error("{path} is not a {what} (it does not start with {magic:?})")]
    WrongKind {
        /// The file.
        path: PathBuf,
        /// What it was read as.
        what: &'static str,
        /// The expected magic, for the message.
        magic: String,
    },
    #[error("{path}: {what} format version {found}{}; this build reads version {expected}",
        .written_by.map(|w| format!(" ({w})")).unwrap_or_default())]
    /// A format version this build does not read.
    Version {
        /// The file.
        path: PathBuf,
        /// What it was read as.
        what: &'static str,
        /// The version in the file.
        found: u32,
        /// The version this build reads.
        expected: u32,
        /// What wrote the found version, when it is a known older one.
        written_by: Option<&'static str>,
    },
    /// The file is shorter than its header and checksum.
    #[error("{path}: {what} is truncated or damaged ({len} bytes, the smallest is {min})")]
    Truncated {
        /// The file.
        path: PathBuf,
        /// What it was read as.
        what: &'static str,
        /// Its length in bytes.
        len: usize,
        /// The smallest valid length.
        min: usize,
    },
    #[error(
        "{path}: {what} is damaged: its checksum is {found:016x}, its content hashes to \
         {computed:016x} (a flipped bit or a partial write)"
    )]
    /// The stored checksum does not match the content.
    Checksum {
        /// The file.
        path: PathBuf,
        /// What it was read as.
        what: &'static str,
        /// The xxh3 checksum stored in the file.
        found: u64,
        /// The xxh3 of its content.
        computed: u64,
    },
    /// A JSON file without its kind's `format` field, or damaged.
    #[error("{path} is not a {what}, or is damaged: {detail}")]
    NotJsonKind {
        /// The file.
        path: PathBuf,
        /// What it was read as.
        what: &'static str,
        /// What is wrong.
        detail: String,
    },
}

/// The kind of a sealed file: its magic, the current format version, and what older versions
/// were (for the error message).
#[derive(Clone, Copy, Debug)]
pub struct FileKind {
    /// Name of the kind, for messages ("checkpoint", "policy").
    pub what: &'static str,
    /// The 8 bytes a file of this kind starts with.
    pub magic: &'static [u8; 8],
    /// The format version this build writes and reads.
    pub version: u32,
    /// `(version, who wrote it)` of older formats this build no longer reads.
    pub older: &'static [(u32, &'static str)],
}

const HEADER: usize = 12;
const TRAILER: usize = 8;

impl FileKind {
    /// `payload` in its envelope: magic, version, payload, checksum.
    pub fn seal(&self, payload: &[u8]) -> Vec<u8> {
        let mut out = Vec::with_capacity(HEADER + payload.len() + TRAILER);
        out.extend_from_slice(self.magic);
        out.extend_from_slice(&self.version.to_le_bytes());
        out.extend_from_slice(payload);
        let sum = xxh3_64(&out);
        out.extend_from_slice(&sum.to_le_bytes());
        out
    }

    /// The payload of `bytes` (read from `path`, which only names the file in errors), after
    /// checking magic, version and checksum.
    pub fn open<'a>(&self, path: &Path, bytes: &'a [u8]) -> Result<&'a [u8], IntegrityError> {
        let path = || path.to_path_buf();
        if bytes.len() < 8 || &bytes[..8] != self.magic {
            return Err(IntegrityError::WrongKind {
                path: path(),
                what: self.what,
                magic: String::from_utf8_lossy(self.magic).into_owned(),
            });
        }
        if bytes.len() < HEADER + TRAILER {
            return Err(IntegrityError::Truncated {
                path: path(),
                what: self.what,
                len: bytes.len(),
                min: HEADER + TRAILER,
            });
        }
        let found = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
        if found != self.version {
            return Err(IntegrityError::Version {
                path: path(),
                what: self.what,
                found,
                expected: self.version,
                written_by: self
                    .older
                    .iter()
                    .find(|(v, _)| *v == found)
                    .map(|(_, who)| *who),
            });
        }
        let (body, trailer) = bytes.split_at(bytes.len() - TRAILER);
        let found = u64::from_le_bytes(trailer.try_into().expect("8 bytes"));
        let computed = xxh3_64(body);
        if found != computed {
            return Err(IntegrityError::Checksum {
                path: path(),
                what: self.what,
                found,
                computed,
            });
        }
        Ok(&body[HEADER..])
    }
}

/// The kind of a sealed JSON file: the `format` string it names, the current version, and
/// what older versions were (for the error message).
#[derive(Clone, Copy, Debug)]
pub struct JsonKind {
    /// Name of the kind, for messages.
    pub what: &'static str,
    /// The value of the file's `format` field.
    pub format: &'static str,
    /// The version this build writes and reads.
    pub version: u32,
    /// `(version, who wrote it)` of older formats this build no longer reads.
    pub older: &'static [(u32, &'static str)],
}

/// The fields of a sealed JSON file, the body kept as the exact text the file holds.
/// Unknown fields are allowed so that an older version's file reaches the version check.
#[derive(Deserialize)]
struct JsonEnvelope<'a> {
    format: String,
    version: u32,
    #[serde(default)]
    xxh3: Option<String>,
    #[serde(default, borrow)]
    body: Option<&'a RawValue>,
}

impl JsonKind {
    /// The text of a file holding `body` (a JSON value's text) under this kind.
    pub fn seal(&self, body: &str) -> String {
        format!(
            "{{\"format\":{},\"version\":{},\"xxh3\":\"{}\",\"body\":{body}}}",
            serde_json::Value::from(self.format),
            self.version,
            xxh3_hex(body.as_bytes())
        )
    }

    /// The body's text of `text` (read from `path`, which only names the file in errors),
    /// after checking format, version and checksum.
    pub fn open<'a>(&self, path: &Path, text: &'a str) -> Result<&'a str, IntegrityError> {
        let not_kind = |detail: String| IntegrityError::NotJsonKind {
            path: path.to_path_buf(),
            what: self.what,
            detail,
        };
        let env: JsonEnvelope<'a> =
            serde_json::from_str(text).map_err(|e| not_kind(e.to_string()))?;
        if env.format != self.format {
            return Err(not_kind(format!(
                "its format is {:?}, expected {:?}",
                env.format, self.format
            )));
        }
        if env.version != self.version {
            return Err(IntegrityError::Version {
                path: path.to_path_buf(),
                what: self.what,
                found: env.version,
                expected: self.version,
                written_by: self
                    .older
                    .iter()
                    .find(|(v, _)| *v == env.version)
                    .map(|(_, who)| *who),
            });
        }
        let (Some(found), Some(body)) = (env.xxh3, env.body) else {
            return Err(not_kind("it has no `xxh3` or no `body`".into()));
        };
        let body = body.get();
        let computed = xxh3_64(body.as_bytes());
        // Compared as text, so that a flipped case bit in the digest is caught too.
        if found == format!("{computed:016x}") {
            return Ok(body);
        }
        match u64::from_str_radix(&found, 16) {
            Ok(found) => Err(IntegrityError::Checksum {
                path: path.to_path_buf(),
                what: self.what,
                found,
                computed,
            }),
            Err(_) => Err(not_kind(format!("its xxh3 {found:?} is not 16 hex digits"))),
        }
    }
}

/// The XXH3-64 digest of `bytes` as 16 hex digits (the form of `checksums.txt`).
pub fn xxh3_hex(bytes: &[u8]) -> String {
    format!("{:016x}", xxh3_64(bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    const KIND: FileKind = FileKind {
        what: "test file",
        magic: b"QSACTEST",
        version: 3,
        older: &[(2, "written by an older qsac")],
    };

    #[test]
    fn every_flipped_bit_and_every_truncation_is_caught() {
        let sealed = KIND.seal(b"some payload bytes");
        let p = Path::new("x.bin");
        assert_eq!(KIND.open(p, &sealed).unwrap(), b"some payload bytes");
        for i in 0..sealed.len() {
            for bit in 0..8 {
                let mut bad = sealed.clone();
                bad[i] ^= 1 << bit;
                assert!(KIND.open(p, &bad).is_err(), "byte {i} bit {bit}");
            }
        }
        for n in 0..sealed.len() {
            let e = KIND.open(p, &sealed[..n]).unwrap_err().to_string();
            assert!(e.contains("x.bin"), "{e}");
        }
    }

    const JSON_KIND: JsonKind = JsonKind {
        what: "test model",
        format: "qsac-test",
        version: 2,
        older: &[(1, "written by a qsac from before checksums")],
    };

    #[test]
    fn sealed_json_catches_every_flipped_bit_and_truncation() {
        let body = r#"{"a":[1.5,-2e-7],"b":"text"}"#;
        let sealed = JSON_KIND.seal(body);
        let p = Path::new("m.json");
        assert_eq!(JSON_KIND.open(p, &sealed).unwrap(), body);
        serde_json::from_str::<serde_json::Value>(&sealed).expect("the sealed file is JSON");
        let bytes = sealed.as_bytes();
        for i in 0..bytes.len() {
            for bit in 0..8 {
                let mut bad = bytes.to_vec();
                bad[i] ^= 1 << bit;
                if let Ok(text) = std::str::from_utf8(&bad) {
                    assert!(
                        JSON_KIND.open(p, text).is_err(),
                        "byte {i} bit {bit}: {text}"
                    );
                }
            }
        }
        for n in 0..sealed.len() {
            let e = JSON_KIND.open(p, &sealed[..n]).unwrap_err().to_string();
            assert!(e.contains("m.json"), "{e}");
        }
        let old = r#"{"format":"qsac-test","version":1,"body":{}}"#;
        let e = JSON_KIND.open(p, old).unwrap_err().to_string();
        assert!(
            e.contains("version 1") && e.contains("before checksums"),
            "{e}"
        );
        let other = JsonKind {
            format: "qsac-other",
            ..JSON_KIND
        }
        .seal(body);
        let e = JSON_KIND.open(p, &other).unwrap_err().to_string();
        assert!(
            e.contains("not a test model") && e.contains("qsac-other"),
            "{e}"
        );
    }

    #[test]
    fn errors_say_what_is_wrong() {
        let p = Path::new("dir/ckpt");
        let e = KIND.open(p, b"NOTQSAC!....").unwrap_err().to_string();
        assert!(
            e.contains("dir/ckpt") && e.contains("not a test file"),
            "{e}"
        );
        let mut old = KIND.seal(b"x");
        old[8..12].copy_from_slice(&2u32.to_le_bytes());
        let e = KIND.open(p, &old).unwrap_err().to_string();
        assert!(
            e.contains("version 2") && e.contains("older qsac") && e.contains("reads version 3"),
            "{e}"
        );
        let mut flipped = KIND.seal(b"payload");
        flipped[13] ^= 4;
        let e = KIND.open(p, &flipped).unwrap_err().to_string();
        assert!(e.contains("damaged") && e.contains("checksum"), "{e}");
    }
}
