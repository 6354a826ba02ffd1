//! The front door: one-shot evaluations of a [`Circuit`], each on the [`Engine`] that has the
//! pass: the compiled [`FusedCircuit`] for forward passes, the `<Z_q>` VJP, the adjoint
//! gradient (its backward sweep per gate) and exact parameter shift and finite differences
//! (every shifted circuit a row of one batch, [`crate::engines::batched_shift`]); the per-gate
//! [`crate::engines::reference`] for sampled parameter shift. Each call compiles the circuit
//! at most once and drops it; a caller that evaluates one circuit many times builds a
//! [`FusedCircuit`] once and keeps it, and calls it through [`Engine`].

use crate::engines::Engine;
use crate::engines::batched_shift;
use crate::engines::fused::FusedCircuit;
use crate::engines::reference::shift;
use crate::engines::sampling::Shots;
use crate::grad::{ExpectationGradient, ZVjp};
use crate::ir::circuit::{Bound, Circuit};
use crate::ir::error::CircuitError;
use crate::ir::observable::Observable;
use crate::kernels::Parallelism;
use qsac_autodiff::{Scalar, StateBatch};

/// The final states of `circ` from `|0...0>` for a batch: `params` (length `n_params`),
/// `inputs` sample-major (`batch x n_inputs`). Compiled engine.
pub fn forward<T: Scalar>(
    circ: &Circuit,
    params: &[T],
    inputs: &[T],
    batch: usize,
    par: Parallelism,
) -> Result<StateBatch<T>, CircuitError> {
    FusedCircuit::new(circ).forward(params, inputs, batch, par)
}

/// `<Z_q>` for every sample and qubit (`[b * n_qubits + q]`). Compiled engine.
pub fn z_expectations<T: Scalar>(
    circ: &Circuit,
    params: &[T],
    inputs: &[T],
    batch: usize,
    par: Parallelism,
) -> Result<Vec<T>, CircuitError> {
    FusedCircuit::new(circ).z_expectations(params, inputs, batch, par)
}

/// `<O>` for every sample. Compiled engine.
pub fn expectation<T: Scalar>(
    circ: &Circuit,
    obs: &Observable,
    params: &[T],
    inputs: &[T],
    batch: usize,
    par: Parallelism,
) -> Result<Vec<T>, CircuitError> {
    let args = Bound::new(params, inputs, batch);
    Engine::expectations(&FusedCircuit::new(circ), obs, args, par)
}

/// One forward pass and one adjoint sweep for the gradient of `Σ_b Σ_q g[b, q] <Z_q>_b`,
/// `g` sample-major `batch x n_qubits`. Compiled engine ([`FusedCircuit::vjp_z`]).
pub fn vjp_z<T: Scalar>(
    circ: &Circuit,
    params: &[T],
    inputs: &[T],
    batch: usize,
    g: &[T],
    par: Parallelism,
) -> Result<ZVjp<T>, CircuitError> {
    FusedCircuit::new(circ).vjp_z(params, inputs, batch, g, par)
}

/// `<O>` per sample and its gradient w.r.t. parameters (per sample) and inputs by the adjoint
/// method: the forward pass on the compiled engine, the backward sweep per gate
/// ([`Engine::adjoint_gradient`] of [`FusedCircuit`]).
pub fn adjoint_gradient<T: Scalar>(
    circ: &Circuit,
    obs: &Observable,
    params: &[T],
    inputs: &[T],
    batch: usize,
    par: Parallelism,
) -> Result<ExpectationGradient<T>, CircuitError> {
    let args = Bound::new(params, inputs, batch);
    Engine::adjoint_gradient(&FusedCircuit::new(circ), obs, args, par)
}

/// `<O>` per sample and its gradient by parameter shift: exact, every shifted circuit a row of
/// one batch on the compiled engine ([`batched_shift::shift_gradient`]); sampled with `shots`, per
/// gate ([`shift::expectation_gradient`]: each shifted circuit sampled in a fixed order from
/// one seeded stream).
pub fn shift_gradient<T: Scalar>(
    circ: &Circuit,
    obs: &Observable,
    params: &[T],
    inputs: &[T],
    batch: usize,
    shots: Option<Shots>,
) -> Result<ExpectationGradient<T>, CircuitError> {
    match shots {
        None => batched_shift::shift_gradient(circ, obs, params, inputs, batch),
        Some(_) => shift::expectation_gradient(circ, obs, params, inputs, batch, shots),
    }
}

/// `<O>` per sample and its gradient by central differences with step `h`, every perturbed
/// circuit a row of one batch on the compiled engine ([`batched_shift::finite_diff_gradient`]).
pub fn finite_diff_gradient<T: Scalar>(
    circ: &Circuit,
    obs: &Observable,
    params: &[T],
    inputs: &[T],
    batch: usize,
    h: f64,
) -> Result<ExpectationGradient<T>, CircuitError> {
    batched_shift::finite_diff_gradient(circ, obs, params, inputs, batch, h)
}
