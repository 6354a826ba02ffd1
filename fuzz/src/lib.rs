//! What each fuzz target does with one input, shared with the corpus replay test
//! (`tests/it/fuzz_corpus.rs` includes this file with `#[path]`), so that CI replays exactly
//! the calls the fuzzer made. Every function takes raw bytes and returns what the reader said
//! (`Ok` or the error's message); it panics only where the reader broke a promise: a panic in
//! the reader itself, or an accepted input that violates an invariant checked here.
//!
//! Only `qsac`, `qsac_circuits` and `xxhash_rust` are used (all three are dependencies of the
//! root package too, so the replay test compiles this file unchanged).

use std::path::Path;

use qsac_circuits::ir::circuit::MAX_QUBITS;
use qsac_circuits::kernels::Parallelism;
use qsac_circuits::{Observable, evaluate, io::json, io::qasm};

/// What one call of a reader returned.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Outcome {
    /// The reader accepted the input (and the follow-up checks passed).
    Accepted,
    /// The reader rejected the input with this message.
    Rejected(String),
    /// Not UTF-8: the text readers never see such bytes (the CLI reads with `read_to_string`).
    NotText,
}

fn reject(e: impl std::fmt::Display) -> Outcome {
    Outcome::Rejected(e.to_string())
}

/// The input as the CLI's file readers see it (`qsac::input::text_of_bytes`: the 64 MiB cap,
/// UTF-8, a byte order mark dropped): the text, or what the reader said.
fn as_read_text(data: &[u8]) -> Result<String, Outcome> {
    qsac::input::text_of_bytes(data.to_vec()).map_err(|e| match e.kind() {
        std::io::ErrorKind::InvalidData => Outcome::NotText,
        _ => reject(e),
    })
}

/// Circuits up to this size are also simulated and differentiated (the `qsac circuit eval`
/// path); larger ones only parse, export and re-import (a 30-qubit state is 16 GiB).
pub const SIMULATE_MAX_QUBITS: usize = 8;
pub const SIMULATE_MAX_OPS: usize = 256;

/// `qsac_circuits::io::json::parse`, then on an accepted file: the register is within
/// [`MAX_QUBITS`] (a huge `"qubits"` must be an error, never an allocation), the parameters
/// fit the circuit, the file round-trips through `to_json`, the QASM export re-imports to the
/// bound circuit, and small circuits simulate and differentiate.
pub fn circuit_json(data: &[u8]) -> Outcome {
    let Ok(text) = std::str::from_utf8(data) else {
        return Outcome::NotText;
    };
    let f = match json::parse(text) {
        Ok(f) => f,
        Err(e) => return reject(e),
    };
    let c = &f.circuit;
    assert!(
        (1..=MAX_QUBITS).contains(&c.n_qubits()),
        "accepted a register of {} qubits",
        c.n_qubits()
    );
    assert_eq!(c.n_params(), f.params.len(), "parameter count");
    assert_eq!(c.n_inputs(), 0, "a circuit file has no input features");
    c.check_args(&f.params, &[], 1)
        .expect("an accepted file's own params fit its circuit");
    if let Some(o) = &f.observable {
        o.validate(c.n_qubits())
            .expect("an accepted observable validates");
    }
    let written = json::to_json(&f).expect("an accepted file can be written");
    let back = json::parse(&written)
        .unwrap_or_else(|e| panic!("to_json wrote a file parse rejects ({e}): {written}"));
    assert_eq!(back, f, "to_json then parse");
    let text = qasm::export(c, &f.params, &[]).expect("an accepted file exports to QASM");
    let imported = qasm::import(&text)
        .unwrap_or_else(|e| panic!("export wrote QASM import rejects ({e}):\n{text}"));
    let bound = c.bind(&f.params, &[]).expect("bind");
    assert_eq!(imported, bound, "QASM export then import");
    if c.n_qubits() <= SIMULATE_MAX_QUBITS && c.ops().len() <= SIMULATE_MAX_OPS {
        let obs = f
            .observable
            .clone()
            .unwrap_or_else(|| Observable::sum_z(c.n_qubits()));
        let state = evaluate::forward(c, &f.params, &[], 1, Parallelism::Serial)
            .expect("an accepted circuit simulates");
        let _ = obs.expectation(&state);
        let g = evaluate::adjoint_gradient(c, &obs, &f.params, &[], 1, Parallelism::Serial)
            .expect("an accepted circuit differentiates");
        assert_eq!(
            g.d_params.len(),
            f.params.len(),
            "one derivative per parameter"
        );
    }
    Outcome::Accepted
}

/// `qsac_circuits::io::qasm::import`, then on an accepted program: the register is within
/// [`MAX_QUBITS`] and the circuit exports and re-imports unchanged.
pub fn qasm_import(data: &[u8]) -> Outcome {
    let Ok(text) = std::str::from_utf8(data) else {
        return Outcome::NotText;
    };
    let c = match qasm::import(text) {
        Ok(c) => c,
        Err(e) => return reject(e),
    };
    assert!(
        (1..=MAX_QUBITS).contains(&c.n_qubits()),
        "accepted a register of {} qubits",
        c.n_qubits()
    );
    assert_eq!(
        (c.n_params(), c.n_inputs()),
        (0, 0),
        "imported angles are constants"
    );
    let text = qasm::export(&c, &[], &[]).expect("an imported circuit exports");
    let back = qasm::import(&text)
        .unwrap_or_else(|e| panic!("export wrote QASM import rejects ({e}):\n{text}"));
    assert_eq!(back, c, "import, export, import");
    Outcome::Accepted
}

/// The text as `load_config` reads it ([`as_read_text`]), `qsac::experiments::parse_config`,
/// then on an accepted config: the `[sac]` check the trainer runs (`SacConfig::validate`, Ok
/// or Err).
pub fn config_toml(data: &[u8]) -> Outcome {
    let text = match as_read_text(data) {
        Ok(t) => t,
        Err(out) => return out,
    };
    match qsac::experiments::parse_config(&text, Path::new("fuzz.toml")) {
        Ok(c) => match c.sac.validate() {
            Ok(()) => Outcome::Accepted,
            Err(e) => reject(e),
        },
        Err(e) => reject(e),
    }
}

/// `qsac::experiments::campaign::Campaign::parse` (which loads and builds every arm), then on
/// an accepted campaign: its cells are every arm's seeds, each once. `path` names the campaign file; arm
/// configs resolve against its directory (the callers pass `<repo>/campaigns/fuzz.toml`, so
/// `../configs/sac.toml` names a real config of the repository).
pub fn campaign_toml(data: &[u8], path: &Path) -> Outcome {
    // As `Campaign::load` reads it: see [`as_read_text`].
    let text = match as_read_text(data) {
        Ok(t) => t,
        Err(out) => return out,
    };
    match qsac::experiments::campaign::Campaign::parse(&text, path) {
        Ok(c) => {
            let cells = c.cells();
            assert_eq!(cells.len(), c.cells_declared(), "cells");
            for (k, cell) in cells.iter().enumerate() {
                assert_eq!(cell.index, k, "cell index");
                assert!(c.arms[cell.arm].seeds.contains(&cell.seed), "cell seed");
            }
            Outcome::Accepted
        }
        Err(e) => reject(e),
    }
}

/// `qsac::rl::train::check_checkpoint_bytes` on the input as a whole file.
pub fn checkpoint(data: &[u8]) -> Outcome {
    match qsac::rl::train::check_checkpoint_bytes(Path::new("fuzz.qsac"), data) {
        Ok(_) => Outcome::Accepted,
        Err(e) => reject(e),
    }
}

/// A checkpoint's envelope: magic, format version 2 (LE), payload, XXH3-64 of all before.
pub const CHECKPOINT_MAGIC: &[u8; 8] = b"QSACCKPT";
pub const CHECKPOINT_VERSION: u32 = 2;
pub const CHECKPOINT_HEADER: usize = 12;
pub const CHECKPOINT_TRAILER: usize = 8;

/// `payload` sealed as a checkpoint file (what `FileKind::seal` writes for checkpoints).
pub fn seal_checkpoint(payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(CHECKPOINT_HEADER + payload.len() + CHECKPOINT_TRAILER);
    out.extend_from_slice(CHECKPOINT_MAGIC);
    out.extend_from_slice(&CHECKPOINT_VERSION.to_le_bytes());
    out.extend_from_slice(payload);
    let sum = xxhash_rust::xxh3::xxh3_64(&out);
    out.extend_from_slice(&sum.to_le_bytes());
    out
}

/// The input as a checkpoint's payload (JSON length, JSON state, replay rows), sealed with a
/// valid checksum, so that the checks behind the checksum are what gets fuzzed.
pub fn checkpoint_payload(data: &[u8]) -> Outcome {
    checkpoint(&seal_checkpoint(data))
}
