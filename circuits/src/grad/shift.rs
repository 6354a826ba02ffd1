//! The parameter-shift rule, written once: each use of a parameter (or input feature) in an
//! op's angle slot is differentiated with that gate's exact shift rule
//! ([`crate::ir::gate::Gate::shift_rule`]: two-term or four-term), shifting only that slot; a
//! parameter used by several slots gets the sum (chain rule). Any engine supplies the shifted
//! evaluations ([`shift_rule`]'s `eval`): the per-gate reference, the density matrix, shots or
//! trajectories. Cost: `Σ_slots 2 * n_terms` evaluations.

use crate::ir::circuit::{Angle, Bound, Circuit};
use crate::ir::error::CircuitError;
use crate::ir::observable::Observable;
use qsac_autodiff::Scalar;

/// A shift of one angle slot of one gate op: `(op index, slot, delta)`, `None` for the
/// unshifted circuit. Engines apply it with [`crate::GateAngles::shift_slot`].
pub type SlotShift = Option<(usize, usize, f64)>;

/// Whether `shift` names an angle slot of one of `circ`'s ops.
pub fn check_shift(circ: &Circuit, shift: SlotShift) -> Result<(), CircuitError> {
    match shift {
        Some((op, slot, _)) if circ.ops().get(op).is_none_or(|o| slot >= o.gate.n_angles()) => {
            Err(CircuitError::ShiftOutOfRange {
                op,
                slot,
                n_ops: circ.ops().len(),
            })
        }
        _ => Ok(()),
    }
}

/// The checks of one shifted evaluation of `<O>`: the batch's arguments against `circ`, the
/// observable against its register, and the shift against its ops.
pub fn check_shifted<T: Scalar>(
    circ: &Circuit,
    obs: &Observable,
    args: Bound<'_, T>,
    shift: SlotShift,
) -> Result<(), CircuitError> {
    circ.check_args(args.params, args.inputs, args.batch)?;
    obs.validate(circ.n_qubits())?;
    check_shift(circ, shift)
}

/// The parameter-shift rule over every angle slot of `circ`, with `eval(shift)` any
/// (possibly sampled) estimate of `width` values per sample: per-sample
/// `(d_params [b * n_params + k], d_inputs [b * n_inputs + i])` of `Σ_q w[b, q] f_q` (`w`
/// empty: all weights 1). Shifted circuits are evaluated in a fixed order (op, slot, rule
/// term, plus before minus), so a sampled `eval` on one stream is deterministic.
pub fn shift_rule<T: Scalar>(
    circ: &Circuit,
    batch: usize,
    width: usize,
    w: &[T],
    eval: &mut dyn FnMut(SlotShift) -> Vec<T>,
) -> (Vec<T>, Vec<T>) {
    let (np, ni) = (circ.n_params(), circ.n_inputs());
    let mut d_params = vec![T::zero(); batch * np];
    let mut d_inputs = vec![T::zero(); batch * ni];
    for (j, op) in circ.ops().iter().enumerate() {
        for (slot, angle) in op.angles.iter().enumerate() {
            let (target, stride, col) = match *angle {
                Angle::Const(_) => continue,
                Angle::Param(k) => (&mut d_params, np, k),
                Angle::Input(i) => (&mut d_inputs, ni, i),
            };
            for &(coef, s) in op.gate.shift_rule(slot).terms {
                let plus = eval(Some((j, slot, s)));
                let minus = eval(Some((j, slot, -s)));
                let c = T::from_f64(coef);
                for b in 0..batch {
                    let mut diff = T::zero();
                    for q in 0..width {
                        let wq = if w.is_empty() {
                            T::one()
                        } else {
                            w[b * width + q]
                        };
                        diff += wq * (plus[b * width + q] - minus[b * width + q]);
                    }
                    target[b * stride + col] += c * diff;
                }
            }
        }
    }
    (d_params, d_inputs)
}
