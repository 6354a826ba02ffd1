//! Parameter-shift gradients: each use of a parameter (or input feature) in an op's angle
//! slot is differentiated with that gate's exact shift rule ([`crate::gate::Gate::shift_rule`]:
//! two-term or four-term), shifting only that slot; a parameter used by several slots gets the
//! sum (chain rule). Works with exact expectations or with shots (each shifted circuit
//! sampled with `shots` shots per term from one seeded stream, in a fixed order).
//! Cost: `Σ_slots 2 * n_terms` forward passes.

use crate::circuit::{Angle, Circuit};
use crate::error::CircuitError;
use crate::gradient::ExpectationGradient;
use crate::kernels::Parallelism;
use crate::observable::Observable;
use crate::reference::simulate::{self, SlotShift};
use crate::sampling::{self, Shots};
use qsac_autodiff::{Scalar, StateBatch};
use rand_chacha::ChaCha8Rng;

fn evaluate<T: Scalar>(
    circ: &Circuit,
    obs: &Observable,
    params: &[T],
    inputs: &[T],
    batch: usize,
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
    let values = evaluate(circ, obs, params, inputs, batch, None, &mut rng);
    let (np, ni) = (circ.n_params(), circ.n_inputs());
    let mut d_params = vec![T::zero(); batch * np];
    let mut d_inputs = vec![T::zero(); batch * ni];
    for (j, op) in circ.ops().iter().enumerate() {
        for (slot, angle) in op.angles.iter().enumerate() {
            let (target, stride, offset) = match *angle {
                Angle::Const(_) => continue,
                Angle::Param(p) => (&mut d_params, np, p),
                Angle::Input(i) => (&mut d_inputs, ni, i),
            };
            for &(coef, s) in op.gate.shift_rule(slot).terms {
                let plus = evaluate(
                    circ,
                    obs,
                    params,
                    inputs,
                    batch,
                    Some((j, slot, s)),
                    &mut rng,
                );
                let minus = evaluate(
                    circ,
                    obs,
                    params,
                    inputs,
                    batch,
                    Some((j, slot, -s)),
                    &mut rng,
                );
                let c = T::from_f64(coef);
                for b in 0..batch {
                    target[b * stride + offset] += c * (plus[b] - minus[b]);
                }
            }
        }
    }
    Ok(ExpectationGradient {
        values,
        d_params,
        d_inputs,
    })
}
