//! The command-line subcommands: argument structs (clap) and `run` functions. `anyhow` lives
//! here, at the edge; the library modules return `thiserror` errors.

pub mod bench;
pub mod campaign;
pub mod circuit;
pub mod compare;
pub mod eta;
pub mod eval;
pub mod heap;
pub mod ik_benchmark;
pub mod limits;
pub mod models;
pub mod noise_arg;
pub mod plot;
pub mod reproduce;
pub mod robustness;
pub mod signals;
pub mod train;

/// The scalar type a simulation runs in (`qsac bench gradients`, `qsac circuit explain`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Precision {
    /// Single precision (what the hybrid models train in).
    F32,
    /// Double precision.
    F64,
}

/// The compiled engine's tuning options from the environment, read here at the edge and never
/// inside the libraries: `QSAC_CHUNK` (samples per batch chunk) and `QSAC_TILE_BITS` (bits per
/// tile of the amplitude layout); unset, the defaults. `qsac bench gradients` runs with them.
pub fn engine_options_from_env() -> anyhow::Result<qsac_circuits::EngineOptions> {
    let read = |name: &str| -> anyhow::Result<Option<usize>> {
        match std::env::var(name) {
            Ok(v) => match v.parse::<usize>() {
                Ok(n) => Ok(Some(n)),
                Err(_) => anyhow::bail!("{name}={v:?}: expected a whole number"),
            },
            Err(_) => Ok(None),
        }
    };
    Ok(qsac_circuits::EngineOptions {
        chunk: read("QSAC_CHUNK")?,
        tile_bits: read("QSAC_TILE_BITS")?,
        ..Default::default()
    })
}
