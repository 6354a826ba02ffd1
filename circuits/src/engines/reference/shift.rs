//! Parameter-shift gradients on the per-gate simulator: the one rule of
//! [`crate::grad::shift`], with every shifted circuit run per gate, with exact expectations or
//! with shots (each shifted circuit sampled with `shots` shots per term from one seeded
//! stream, in the rule's fixed order). Cost: `Σ_slots 2 * n_terms` forward passes.

use crate::engines::reference::simulate;
use crate::engines::sampling::{self, Shots};
use crate::grad::ExpectationGradient;
use crate::grad::shift::{SlotShift, shift_rule};
use crate::ir::circuit::Circuit;
use crate::ir::error::CircuitError;
use crate::ir::observable::Observable;
use crate::kernels::Parallelism;
use qsac_autodiff::{Scalar, StateBatch};
use rand_chacha::ChaCha8Rng;

fn evaluate<T: Scalar>(
    circ: &Circuit,
    obs: &Observable,
    (params, inputs, batch): (&[T], &[T], usize),
    shift: SlotShift,
    rng: &mut Option<(ChaCha8Rng, usize)>,
) -> Vec<T> {
    let mut s = StateBatch::zero_state(circ.n_qubits(), batch);
    simulate::run_ops(circ, &mut s, params, inputs, shift, Parallelism::Serial);
    match rng {
        None => obs.expectation(&s),
        Some((r, shots)) => sampling::sampled_expectation(&s, obs, *shots, r),
    }
}

/// `<O>` per sample and its gradient by parameter shift (exact, or sampled with `shots`).
pub fn expectation_gradient<T: Scalar>(
    circ: &Circuit,
    obs: &Observable,
    params: &[T],
    inputs: &[T],
    batch: usize,
    shots: Option<Shots>,
) -> Result<ExpectationGradient<T>, CircuitError> {
    circ.check_args(params, inputs, batch)?;
    obs.validate(circ.n_qubits())?;
    let mut rng = match shots {
        Some(s) => Some((s.rng()?, s.shots)),
        None => None,
    };
    let args = (params, inputs, batch);
    let values = evaluate(circ, obs, args, None, &mut rng);
    let (d_params, d_inputs) = shift_rule(circ, batch, 1, &[], &mut |shift| {
        evaluate(circ, obs, args, shift, &mut rng)
    });
    Ok(ExpectationGradient {
        values,
        d_params,
        d_inputs,
    })
}
