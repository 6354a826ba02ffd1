//! TensorBoard event files: the TFRecord framing (length, masked CRC-32C of the length, the
//! payload, its masked CRC-32C) around a hand-encoded protobuf `Event` holding scalar
//! `Summary` values, and the per-episode scalars of a training run.
//!
//! Written by hand because the crates that do it pull a protobuf code generator and image
//! stacks for the few fields a scalar needs (`Event.wall_time = 1`, `step = 2`,
//! `file_version = 3`, `summary = 5`; `Summary.value = 1`; `Value.tag = 1`,
//! `simple_value = 2`, as in TensorFlow's `event.proto` and `summary.proto`). Only written,
//! never read back by qsac: nothing here touches the training numerics.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use qsac_autodiff::Scalar;
use thiserror::Error;

use crate::rl::env::Env;
use crate::rl::train::Trainer;

/// Errors of writing event files.
#[derive(Debug, Error)]
pub enum TensorBoardError {
    /// Creating or writing an event file failed.
    #[error("tensorboard: {path}: {source}")]
    Io {
        /// The directory or event file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
}

/// TFRecord's CRC: CRC-32C, rotated right by 15 bits, plus a constant (so that a CRC of data
/// that holds CRCs does not degenerate).
pub fn masked_crc32c(data: &[u8]) -> u32 {
    let crc = crc32c::crc32c(data);
    crc.rotate_right(15).wrapping_add(0xa282_ead8)
}

/// One TFRecord: `u64` length, masked CRC of those 8 bytes, the payload, its masked CRC (all
/// little-endian).
pub fn record(payload: &[u8]) -> Vec<u8> {
    let len = (payload.len() as u64).to_le_bytes();
    let mut out = Vec::with_capacity(payload.len() + 16);
    out.extend_from_slice(&len);
    out.extend_from_slice(&masked_crc32c(&len).to_le_bytes());
    out.extend_from_slice(payload);
    out.extend_from_slice(&masked_crc32c(payload).to_le_bytes());
    out
}

fn varint(mut v: u64, out: &mut Vec<u8>) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

/// A length-delimited field (wire type 2).
fn bytes_field(field: u32, data: &[u8], out: &mut Vec<u8>) {
    varint(u64::from(field << 3 | 2), out);
    varint(data.len() as u64, out);
    out.extend_from_slice(data);
}

/// An `Event` (wall time, step) with either the file version or scalar summary values.
pub fn event(wall_time: f64, step: i64, body: EventBody) -> Vec<u8> {
    let mut out = Vec::new();
    out.push(1 << 3 | 1); // wall_time: double
    out.extend_from_slice(&wall_time.to_le_bytes());
    out.push(2 << 3); // step: int64 varint (two's complement for negatives, as protobuf)
    varint(step as u64, &mut out);
    match body {
        EventBody::FileVersion(v) => bytes_field(3, v.as_bytes(), &mut out),
        EventBody::Scalars(values) => {
            let mut summary = Vec::new();
            for (tag, v) in values {
                let mut value = Vec::new();
                bytes_field(1, tag.as_bytes(), &mut value);
                value.push(2 << 3 | 5); // simple_value: float
                value.extend_from_slice(&v.to_le_bytes());
                bytes_field(1, &value, &mut summary);
            }
            bytes_field(5, &summary, &mut out);
        }
    }
    out
}

/// What an [`event`] carries.
pub enum EventBody<'a> {
    /// The `file_version` record that opens every event file (`"brain.Event:2"`).
    FileVersion(&'a str),
    /// Scalar summary values `(tag, value)`.
    Scalars(&'a [(&'a str, f32)]),
}

fn now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// An event file `events.out.tfevents.<seconds>.<host>.<pid>.<n>` in a directory, opened with
/// the version record TensorBoard expects first. A resumed run adds a new file beside the old
/// ones; TensorBoard reads them all in order.
pub struct EventWriter {
    path: PathBuf,
    out: BufWriter<File>,
}

impl EventWriter {
    /// Create a new event file in `dir` (made if missing) and write its version record.
    pub fn create(dir: &Path) -> Result<Self, TensorBoardError> {
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |source| TensorBoardError::Io { path, source }
        };
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        let host = std::fs::read_to_string("/etc/hostname")
            .ok()
            .map(|h| h.trim().to_string())
            .filter(|h| !h.is_empty() && h.chars().all(|c| c.is_ascii_alphanumeric() || c == '-'))
            .unwrap_or_else(|| "qsac".into());
        let secs = now() as u64;
        // Never on top of another writer's file (two runs started in the same second).
        let (path, file) = (0..)
            .map(|n| {
                dir.join(format!(
                    "events.out.tfevents.{secs}.{host}.{}.{n}",
                    std::process::id()
                ))
            })
            .find_map(
                |p| match File::options().write(true).create_new(true).open(&p) {
                    Ok(f) => Some(Ok((p, f))),
                    Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => None,
                    Err(e) => Some(Err(io(&p)(e))),
                },
            )
            .expect("an unbounded range of names")?;
        let mut w = Self {
            path,
            out: BufWriter::new(file),
        };
        w.write(&event(now(), 0, EventBody::FileVersion("brain.Event:2")))?;
        Ok(w)
    }

    /// The event file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn write(&mut self, event: &[u8]) -> Result<(), TensorBoardError> {
        let path = &self.path;
        let io = |source| TensorBoardError::Io {
            path: path.clone(),
            source,
        };
        self.out.write_all(&record(event)).map_err(io)?;
        // Flushed per event, so that a running TensorBoard sees each episode as it ends.
        self.out.flush().map_err(io)
    }

    /// Scalars `(tag, value)` at `step`, stamped with the current time.
    pub fn scalars(&mut self, step: i64, values: &[(&str, f32)]) -> Result<(), TensorBoardError> {
        self.write(&event(now(), step, EventBody::Scalars(values)))
    }

    /// The scalars of the episode `tr` just finished, at its episode number: return, steps,
    /// failed (0/1) and the failed fraction of the last 100, the mean critic and actor
    /// losses of its updates (once learning has started), alpha, and its env steps per
    /// second.
    pub fn episode<E: Env>(&mut self, tr: &Trainer<E>) -> Result<(), TensorBoardError> {
        let Some(e) = tr.log.last() else {
            return Ok(());
        };
        let n = tr.log.len();
        let last100 = &tr.log[n.saturating_sub(100)..];
        let failed100 = last100.iter().filter(|e| !e.reached).count() as f64 / last100.len() as f64;
        let before = if n >= 2 { tr.log[n - 2].wall_s } else { 0.0 };
        let seconds = e.wall_s - before;
        let mut values = vec![
            ("episode/return", e.ret as f32),
            ("episode/steps", e.steps as f32),
            ("episode/failed", if e.reached { 0.0 } else { 1.0 }),
            ("episode/failed_fraction_100", failed100 as f32),
            ("train/alpha", tr.sac.alpha().to_f64() as f32),
        ];
        if seconds > 0.0 {
            values.push(("time/steps_per_s", (e.steps as f64 / seconds) as f32));
        }
        if let Some(l) = e.critic_loss {
            values.push(("loss/critic", l as f32));
        }
        if let Some(l) = e.actor_loss {
            values.push(("loss/actor", l as f32));
        }
        self.scalars(e.episode as i64, &values)
    }
}

/// Writes the episodes of a run to an [`EventWriter`] and, when a write fails (a full disk),
/// says so once and stops writing: the event file is advisory and never stops training.
pub struct EpisodeLogger {
    state: LoggerState,
}

enum LoggerState {
    Off,
    /// Opened at the first episode (a campaign cell that turns out done or locked writes
    /// nothing).
    Lazy(PathBuf),
    On(EventWriter),
}

impl EpisodeLogger {
    /// Logs to `writer` (none: a no-op).
    pub fn new(writer: Option<EventWriter>) -> Self {
        Self {
            state: writer.map_or(LoggerState::Off, LoggerState::On),
        }
    }

    /// Logs to a new event file in `dir`, made when the first episode ends (none: a no-op).
    pub fn lazy(dir: Option<PathBuf>) -> Self {
        Self {
            state: dir.map_or(LoggerState::Off, LoggerState::Lazy),
        }
    }

    /// Log the episode `tr` just finished ([`EventWriter::episode`]); opens the lazy file first.
    /// A failure is printed once and turns the logger off.
    pub fn episode<E: Env>(&mut self, tr: &Trainer<E>) {
        if let LoggerState::Lazy(dir) = &self.state {
            self.state = match EventWriter::create(dir) {
                Ok(w) => LoggerState::On(w),
                Err(e) => {
                    eprintln!("warning: {e}; this run writes no TensorBoard events");
                    LoggerState::Off
                }
            };
        }
        if let LoggerState::On(w) = &mut self.state
            && let Err(e) = w.episode(tr)
        {
            eprintln!("warning: {e}; no further TensorBoard events are written for this run");
            self.state = LoggerState::Off;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Splits a TFRecord stream, checking both CRCs of every record.
    fn read_records(mut data: &[u8]) -> Vec<Vec<u8>> {
        let mut out = Vec::new();
        while !data.is_empty() {
            let len_bytes: [u8; 8] = data[..8].try_into().unwrap();
            let crc = u32::from_le_bytes(data[8..12].try_into().unwrap());
            assert_eq!(crc, masked_crc32c(&len_bytes), "length CRC");
            let len = u64::from_le_bytes(len_bytes) as usize;
            let payload = &data[12..12 + len];
            let crc = u32::from_le_bytes(data[12 + len..16 + len].try_into().unwrap());
            assert_eq!(crc, masked_crc32c(payload), "payload CRC");
            out.push(payload.to_vec());
            data = &data[16 + len..];
        }
        out
    }

    #[test]
    fn crc32c_and_its_mask() {
        // The CRC-32C check value (RFC 3720, B.4), and TFRecord's mask undone by hand.
        assert_eq!(crc32c::crc32c(b"123456789"), 0xe306_9283);
        let masked = masked_crc32c(b"123456789");
        assert_eq!(
            masked.wrapping_sub(0xa282_ead8).rotate_left(15),
            0xe306_9283
        );
    }

    #[test]
    fn record_framing() {
        let r = record(b"abc");
        assert_eq!(r.len(), 3 + 16);
        assert_eq!(&r[..8], &3u64.to_le_bytes());
        assert_eq!(&r[12..15], b"abc");
        let mut two = r.clone();
        two.extend(record(&[]));
        assert_eq!(read_records(&two), vec![b"abc".to_vec(), vec![]]);
    }

    #[test]
    fn a_scalar_event_encodes_as_protobuf() {
        let e = event(1.5, 300, EventBody::Scalars(&[("a/b", 2.0)]));
        let mut want = vec![0x09];
        want.extend_from_slice(&1.5f64.to_le_bytes());
        want.extend_from_slice(&[0x10, 0xac, 0x02]); // step 300 as a varint
        // summary (5) { value (1) { tag (1) "a/b", simple_value (2) 2.0f } }
        let mut value = vec![0x0a, 3, b'a', b'/', b'b', 0x15];
        value.extend_from_slice(&2.0f32.to_le_bytes());
        let mut summary = vec![0x0a, value.len() as u8];
        summary.extend(value);
        want.extend([0x2a, summary.len() as u8]);
        want.extend(summary);
        assert_eq!(e, want);
        let v = event(0.0, 0, EventBody::FileVersion("brain.Event:2"));
        assert_eq!(&v[9..13], &[0x10, 0x00, 0x1a, 13]);
        assert_eq!(&v[13..], b"brain.Event:2");
    }

    #[test]
    fn the_writer_starts_with_the_version_and_appends_checked_records() {
        let dir = std::env::temp_dir().join(format!("qsac-tb-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut w = EventWriter::create(&dir).unwrap();
        w.scalars(1, &[("episode/return", -3.25)]).unwrap();
        let second = EventWriter::create(&dir).unwrap();
        assert_ne!(second.path(), w.path(), "a second writer gets its own file");
        let records = read_records(&std::fs::read(w.path()).unwrap());
        assert_eq!(records.len(), 2);
        assert!(records[0].ends_with(b"brain.Event:2"));
        assert!(records[1].ends_with(&(-3.25f32).to_le_bytes()));
        let name = w.path().file_name().unwrap().to_str().unwrap();
        assert!(name.starts_with("events.out.tfevents."), "{name}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
