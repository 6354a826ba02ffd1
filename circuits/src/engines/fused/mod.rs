//! The compiled engine: a circuit compiled once ([`FusedCircuit`]) into fused one-qubit
//! blocks, CNOT relabellings and other ops, run on cache-resident batch chunks for the states,
//! `<Z_q>` and the adjoint VJP of `<Z_q>`.
//!
//! **Fusion.** Every run of consecutive one-qubit ops on a wire (in the paper's ansatz: the
//! encoding `RX(x)` then `RX RY RZ`) becomes one [`FusedBlock`]: one 2x2 matrix per layer
//! (one per sample when an input angle is involved), applied in one pass over the state.
//! CNOTs are not applied at all when every other op is a block: a CNOT permutes basis states
//! linearly over GF(2), so it composes into a row relabelling (`Relabel`) through which the
//! following blocks pair their rows, and the state is put back in order once at the end
//! (measured: 17% off the forward pass of the 8-qubit re-uploading ansatz). With other
//! two-qubit gates in the circuit, CNOTs are row swaps and those gates go through
//! [`crate::kernels`]. In the amplitude layout from 14 qubits a CNOT folds into the block on
//! its target next to it (`one_sample`: a 2x2 per control value, one sweep for both).
//!
//! **Gradients from a block.** With `M = U_k ⋯ U_1`, `ψ`/`λ` the state and the adjoint at the
//! block's output and `R = Σ_rest ψ λ^†` (a 2x2 per sample, accumulated in the same pass that
//! uncomputes `ψ ← M^†ψ`, `λ ← M^†λ`), every constituent angle's derivative is
//!
//! `∂E/∂θ_{j,s} = 2 Re <λ| U_k⋯U_{j+1} ∂U_j/∂θ_s U_{j-1}⋯U_1 |M^†ψ> = 2 c Im Tr(G R_j)`,
//!
//! with `dU_j/dθ_s = -i c G U_j` ([`crate::ir::gate::Gate::generator`]), `R_k = R` and
//! `R_{j-1} = U_j^† R_j U_j`. So a block costs one pass over memory in the backward sweep
//! however many angles it holds; the per-angle work is 2x2 algebra per sample. The sweep
//! accumulates only `R`'s anti-Hermitian part (4 reals per sample: `Im Tr(G R)` does not see
//! the Hermitian part), and with the parameters held fixed ([`Wanted::InputsOnly`]) a block
//! whose input drives its first rotation accumulates just that rotation's trace, at the
//! block's input, and a block without inputs only uncomputes. The walk `R_k → R_1` runs on
//! that part in the Pauli basis (`pauli`): 4 reals per sample, a trace is a dot product and a
//! step back a 3x3 rotation.
//!
//! **Per-sample matrices.** A block `V exp(-i c x G)` (the ansatz's: encoding first) is
//! `cos(c x) V + sin(c x) W` per sample with `W = -i V G` evaluated once per call
//! (`RotFactor`); other per-sample blocks multiply their keys' lanes.
//!
//! **Chunks and register blocks.** [`FusedCircuit`] runs the batch in chunks of `C` samples
//! (about 32 KiB of state: 16 samples of an 8-qubit state in f32) that stay in L1 through
//! the whole circuit, inside `pulp` runtime dispatch (AVX-512 or AVX2+FMA where present).
//! Within a chunk the cores (`rot2_lanes`, `back2_lanes`) take one register block of
//! samples (one vector: 16 f32 under AVX-512) at a time and sweep every row pair with the
//! block's 2x2 coefficients, and in the backward sweep its `R` accumulators, held in
//! registers; the gradient walk and the per-sample block matrices run on the same register
//! blocks. Chunks are independent, so they run on rayon threads above a work threshold;
//! per-chunk partial sums are combined in chunk order, so results do not depend on the thread
//! count. Padding lanes of the last chunk carry zero inputs and zero upstream weights and are
//! dropped. Samples whose upstream gradient row is zero contribute nothing and are left out of
//! the backward sweep.
//!
//! The per-gate path of [`crate::engines::reference`] is the oracle the tests hold this engine to; the
//! ops the engine does not fuse run through the reference's own adjoint step
//! ([`crate::engines::reference::adjoint::step`]), as the tape's gate nodes do.
//!
//! **Where things are**, in the order of the dependencies:
//! - `trig`: `sin`/`cos` over lanes;
//! - `lane_passes`: the 2x2 lane algebra, the state cores and the `pulp`-dispatched passes over a
//!   chunk's row pairs, the row moves;
//! - `pauli`: the gradient walk's algebra;
//! - `block`: [`FusedBlock`], the public primitive (one block on a whole batch);
//! - `layout`: what is worked out once per circuit: the fusion into steps, keys, pairs,
//!   relabelling;
//! - `plan`: what is evaluated once per call (the blocks' matrices, and for a backward call the
//!   constituents' rotations) and per chunk (the keys' lanes);
//! - `sweep`: one chunk's forward pass and backward sweep;
//! - `tiles`: cache blocking for large states: steps grouped into passes over cache-sized
//!   tiles of one sample's state, and the split of the state into the tiles' segments;
//! - `amplitude_passes`: the amplitude layout's cores (a 2x2 on a tile bit, its backward step, a CNOT);
//! - `low_avx2`: the AVX2 form of the forward core on tile bits 0-2 (the same bits);
//! - `one_sample`: the amplitude layout (small batches of small states where it was measured
//!   faster, and large states at a batch of at most one register block): one sample at a time
//!   through the tiled passes, tiles on rayon threads, forward, backward and the `<Z_q>`
//!   readout;
//! - `state_pool`: the large states a call is done with, kept for the next call;
//! - `compiled`: [`FusedCircuit`], the batch in chunks and threads, or through `one_sample`;
//! - `explain`: the steps, layout and passes of one call, in words ([`Explanation`]).
//!
//! Two `pulp` passes run on what a call evaluated rather than on the state, and so sit with
//! what they read instead of in `lane_passes`, which is below both: the keys' lanes and per-sample
//! block matrices (`LanesPass`, in `plan`) and the gradient walk (`WalkPass`, in `sweep`).

mod amplitude_passes;
mod block;
mod compiled;
mod engine;
mod explain;
mod lane_passes;
mod layout;
#[cfg(target_arch = "x86_64")]
mod low_avx2;
mod one_sample;
mod options;
mod pauli;
mod plan;
#[cfg(test)]
mod simd_level_tests;
mod state_pool;
mod sweep;
mod tiles;
mod trig;

pub use crate::grad::Wanted;
pub use block::{BlockSlot, FusedBlock};
pub use compiled::{FinalStates, FusedCircuit};
pub use explain::{ExplainedLayout, ExplainedPass, ExplainedStep, Explanation};
pub use one_sample::AmplitudeLayout;
pub use options::{CnotFolding, EngineOptions};
