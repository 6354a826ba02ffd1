//! The exact backend for noisy circuits: a batched density-matrix simulator
//! ([`DensityBatch`], batch innermost like the statevector), expectations of Pauli sums and
//! `<Z_q>`, and gradients with respect to parameters and inputs through gates and channels:
//! reverse mode ([`adjoint_gradient`], [`vjp_z`]), and parameter shift and central
//! differences as the [`crate::Engine`] trait's on [`Density`]. `f32` and `f64`.
//!
//! # Size
//! A density matrix on `n` qubits is a `2n`-qubit vector: `4^n · batch` complex numbers,
//! 16 MiB per sample at `n = 10` in `f64`, 256 MiB at the limit [`MAX_DENSITY_QUBITS`] = 12.
//!
//! # Reverse mode through channels: checkpointing
//! For `f = Tr(O ρ_N)` with `ρ_k = E_k(ρ_{k-1})`, the cotangent runs backwards in the
//! Heisenberg picture, `σ_N = O`, `σ_{k-1} = E_k†(σ_k)` (the adjoint channel
//! `Σ_j K_j† σ K_j`; `U† σ U` for a gate). For a gate `U(θ)` with input `ρ`,
//! `df/dθ = 2 Re Tr(σ_k ∂U ρ U†)`, where `ρ U†` is the input with only the column half of the
//! gate applied; that is [`crate::kernels::gate_angle_derivative`] on the `2n`-qubit vectors
//! (`<σ|(∂U ⊗ I)|ρ U†>`, the Hilbert-Schmidt inner product, as `σ` is Hermitian).
//!
//! Channels are not invertible, so the backward pass cannot uncompute `ρ` the way the
//! statevector adjoint does. It uses checkpointing instead: the forward pass stores `ρ` at the
//! start of every segment of `K = ⌈√N⌉` steps (`N` = gates + channels); backward recomputes
//! each segment from its checkpoint, keeping that segment's `K` step inputs, and sweeps it in
//! reverse. **Memory**: at most `⌈N/K⌉ + K + 3 ≤ 2⌈√N⌉ + 4` density batches
//! (checkpoints, one segment's inputs, `σ`, a scratch copy and the running state). **Time**:
//! two forward passes and one backward pass (each gate backward costs about two gate
//! applications plus one contraction). Results do not depend on `K` beyond rounding.
//!
//! Threads: gate kernels use the given [`Parallelism`] (bit-identical results); channels and
//! contractions run serially.

mod engine;
mod gradient;
mod state;
#[cfg(test)]
pub(crate) mod tests;

pub use engine::Density;
pub use gradient::{Checkpoints, adjoint_gradient, backward, forward_keep, vjp_z, vjp_z_from};
pub use state::DensityBatch;

use crate::grad::shift::SlotShift;
use crate::ir::error::CircuitError;
use crate::ir::noise::{NoisyCircuit, Step};
use crate::ir::observable::Observable;
use crate::kernels::{GateAngles, Parallelism};
use qsac_autodiff::Scalar;

/// Largest register of the density-matrix backend (`4^12` amplitudes per sample).
pub const MAX_DENSITY_QUBITS: usize = 12;

/// Check a batch's arguments against a noisy circuit and the backend's size limit.
pub(crate) fn check_args<T: Scalar>(
    circ: &NoisyCircuit,
    params: &[T],
    inputs: &[T],
    batch: usize,
) -> Result<(), CircuitError> {
    if circ.n_qubits() > MAX_DENSITY_QUBITS {
        return Err(CircuitError::DensityTooManyQubits {
            n_qubits: circ.n_qubits(),
            max: MAX_DENSITY_QUBITS,
        });
    }
    circ.gates().check_args(params, inputs, batch)
}

/// The angles of gate `index` (`op`), with `shift` applied if it names this gate.
pub(crate) fn angles_of<T: Scalar>(
    circ: &NoisyCircuit,
    index: usize,
    op: &crate::ir::circuit::Op,
    params: &[T],
    inputs: &[T],
    batch: usize,
    shift: SlotShift,
) -> GateAngles {
    let mut a = op.resolve(params, inputs, circ.n_inputs(), batch);
    if let Some((j, slot, delta)) = shift
        && j == index
    {
        a.shift_slot(slot, delta, op.gate.n_angles());
    }
    a
}

/// Apply one step to `rho` in place.
pub(crate) fn apply_step<T: Scalar>(
    circ: &NoisyCircuit,
    rho: &mut DensityBatch<T>,
    step: Step<'_>,
    params: &[T],
    inputs: &[T],
    shift: SlotShift,
    par: Parallelism,
) {
    match step {
        Step::Gate { index, op } => {
            let a = angles_of(circ, index, op, params, inputs, rho.batch(), shift);
            rho.apply_gate(op, &a, par);
        }
        Step::Channel(c) => rho.apply_channel(c),
    }
}

/// The final density matrices of `circ` from `|0…0><0…0|` for a batch: `params` (length
/// `n_params`), `inputs` sample-major (`batch x n_inputs`).
pub fn forward<T: Scalar>(
    circ: &NoisyCircuit,
    params: &[T],
    inputs: &[T],
    batch: usize,
    par: Parallelism,
) -> Result<DensityBatch<T>, CircuitError> {
    check_args(circ, params, inputs, batch)?;
    Ok(run(circ, params, inputs, batch, None, par))
}

pub(crate) fn run<T: Scalar>(
    circ: &NoisyCircuit,
    params: &[T],
    inputs: &[T],
    batch: usize,
    shift: SlotShift,
    par: Parallelism,
) -> DensityBatch<T> {
    let mut rho = DensityBatch::zero_state(circ.n_qubits(), batch);
    for step in circ.steps() {
        apply_step(circ, &mut rho, step, params, inputs, shift, par);
    }
    rho
}

/// `Tr(O ρ_b)` for every sample.
pub fn expectation<T: Scalar>(
    circ: &NoisyCircuit,
    obs: &Observable,
    params: &[T],
    inputs: &[T],
    batch: usize,
    par: Parallelism,
) -> Result<Vec<T>, CircuitError> {
    obs.validate(circ.n_qubits())?;
    Ok(forward(circ, params, inputs, batch, par)?.expectation(obs))
}

/// `<Z_q>` for every sample and qubit (`[b * n_qubits + q]`).
pub fn z_expectations<T: Scalar>(
    circ: &NoisyCircuit,
    params: &[T],
    inputs: &[T],
    batch: usize,
    par: Parallelism,
) -> Result<Vec<T>, CircuitError> {
    Ok(forward(circ, params, inputs, batch, par)?.expect_z())
}
