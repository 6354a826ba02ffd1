//! [`EngineOptions`]: the compiled engine's performance options as one explicit value, the way
//! faer passes `Parallelism`: the layout rule, the chunk size and the tile size, with today's
//! measured values as the defaults. Threads are the per-call [`crate::Parallelism`]. The
//! library reads no environment variable; the CLI maps `QSAC_CHUNK` and `QSAC_TILE_BITS` onto
//! these fields at its edge.

use super::one_sample::AmplitudeLayout;

/// How a [`super::FusedCircuit`] runs its calls, set once with
/// [`super::FusedCircuit::with_options`]. The values agree with any options up to rounding
/// (the chunk size regroups the batch sums); the defaults give the pinned bits.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct EngineOptions {
    /// Where small batches take the amplitude layout ([`AmplitudeLayout::Measured`] by default).
    pub amplitude_layout: AmplitudeLayout,
    /// Samples per batch chunk; `None`: about 32 KiB of state per chunk, at least one
    /// 512-bit register block.
    pub chunk: Option<usize>,
    /// Bits per tile of the amplitude layout's passes (at least 2); `None`: 256 KiB tiles.
    pub tile_bits: Option<usize>,
    /// Whether the amplitude layout folds CNOTs into blocks on their targets from 14 qubits
    /// ([`CnotFolding::Measured`] by default; [`CnotFolding::Off`] for before/after timings).
    pub cnot_folding: CnotFolding,
}

/// Whether large states' passes fold a CNOT into the block on its target next to it (one
/// sweep of the tile for both, a 2x2 per control value) instead of swapping rows on its own,
/// sweep a block whose 2x2 has a rotation's zeros without their terms, and in the forward
/// sweep two consecutive gates on bits from 3 up as one (the same bits).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum CnotFolding {
    /// Wherever the control value's runs fill a register, from 14 qubits; sparse 2x2 forms
    /// there too.
    #[default]
    Measured,
    /// Never: every CNOT a row swap of its own, every 2x2 taken whole and swept on its own,
    /// as before.
    Off,
}
