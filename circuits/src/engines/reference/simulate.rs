//! The per-gate forward simulator: run a [`Circuit`] on a batch of inputs, in place, one
//! [`kernels::apply_gate`] per op.

use crate::grad::shift::SlotShift;
use crate::ir::circuit::Circuit;
use crate::ir::error::CircuitError;
use crate::ir::observable::{self, Observable};
use crate::kernels::{self, Parallelism};
use qsac_autodiff::{Scalar, StateBatch};

/// Apply every op of `circ` to `state` in place (arguments already checked), with one angle
/// slot shifted if `shift` says so.
pub(crate) fn run_ops<T: Scalar>(
    circ: &Circuit,
    state: &mut StateBatch<T>,
    params: &[T],
    inputs: &[T],
    shift: SlotShift,
    par: Parallelism,
) {
    let batch = state.batch;
    for (i, op) in circ.ops().iter().enumerate() {
        let mut a = op.resolve(params, inputs, circ.n_inputs(), batch);
        if let Some((j, slot, d)) = shift
            && j == i
        {
            a.shift_slot(slot, d, op.gate.n_angles());
        }
        kernels::apply_gate(state, op.gate, &op.wires, &a, par);
    }
}

/// Run `circ` from `|0...0>` for a batch: `params` (length `n_params`), `inputs` sample-major
/// (`batch x n_inputs`).
pub fn forward<T: Scalar>(
    circ: &Circuit,
    params: &[T],
    inputs: &[T],
    batch: usize,
    par: Parallelism,
) -> Result<StateBatch<T>, CircuitError> {
    circ.check_args(params, inputs, batch)?;
    let mut s = StateBatch::zero_state(circ.n_qubits(), batch);
    run_ops(circ, &mut s, params, inputs, None, par);
    Ok(s)
}

/// Run `circ` on a given initial batch, in place.
pub fn forward_from<T: Scalar>(
    circ: &Circuit,
    state: &mut StateBatch<T>,
    params: &[T],
    inputs: &[T],
    par: Parallelism,
) -> Result<(), CircuitError> {
    circ.check_args(params, inputs, state.batch)?;
    if state.n_qubits != circ.n_qubits() {
        return Err(CircuitError::WireOutOfRange {
            op: 0,
            wire: circ.n_qubits() - 1,
            n_qubits: state.n_qubits,
        });
    }
    run_ops(circ, state, params, inputs, None, par);
    Ok(())
}

/// `<Z_q>` for every sample and qubit (`[b * n_qubits + q]`).
pub fn z_expectations<T: Scalar>(
    circ: &Circuit,
    params: &[T],
    inputs: &[T],
    batch: usize,
    par: Parallelism,
) -> Result<Vec<T>, CircuitError> {
    Ok(observable::expect_z(&forward(
        circ, params, inputs, batch, par,
    )?))
}

/// `<O>` for every sample.
pub fn expectation<T: Scalar>(
    circ: &Circuit,
    obs: &Observable,
    params: &[T],
    inputs: &[T],
    batch: usize,
    par: Parallelism,
) -> Result<Vec<T>, CircuitError> {
    obs.validate(circ.n_qubits())?;
    Ok(obs.expectation(&forward(circ, params, inputs, batch, par)?))
}
