//! Central finite differences, the method-independent check, written once over any evaluator:
//! `∂f/∂x ≈ [f(x + h) - f(x - h)] / (2h)`, error `O(h^2 f''') + O(ε / h)`; with `f64` and
//! `h = 1e-5` both terms stay near 1e-10 for the circuits tested here. Meant for `f64`.
//! Shifting a parameter shifts every slot that uses it; shifting input feature `i` shifts it
//! for all samples at once, which is exact per sample because samples are independent.

use crate::grad::ExpectationGradient;
use crate::ir::circuit::Circuit;
use crate::ir::error::CircuitError;
use qsac_autodiff::Scalar;

/// Default step for `f64`.
pub const DEFAULT_STEP: f64 = 1e-5;

/// Central differences of `eval(params, inputs)` (one value per sample of the batch) with
/// respect to every parameter and input feature of `circ`: `2 (n_params + n_inputs) + 1`
/// evaluations, the unshifted one first.
pub fn central_differences<T: Scalar>(
    circ: &Circuit,
    params: &[T],
    inputs: &[T],
    batch: usize,
    h: f64,
    mut eval: impl FnMut(&[T], &[T]) -> Result<Vec<T>, CircuitError>,
) -> Result<ExpectationGradient<T>, CircuitError> {
    let values = eval(params, inputs)?;
    let (np, ni) = (circ.n_params(), circ.n_inputs());
    let two_h = T::from_f64(2.0 * h);
    let hh = T::from_f64(h);
    let mut d_params = vec![T::zero(); batch * np];
    let mut p = params.to_vec();
    for k in 0..np {
        p[k] = params[k] + hh;
        let plus = eval(&p, inputs)?;
        p[k] = params[k] - hh;
        let minus = eval(&p, inputs)?;
        p[k] = params[k];
        for b in 0..batch {
            d_params[b * np + k] = (plus[b] - minus[b]) / two_h;
        }
    }
    let mut d_inputs = vec![T::zero(); batch * ni];
    let mut x = inputs.to_vec();
    for i in 0..ni {
        for b in 0..batch {
            x[b * ni + i] = inputs[b * ni + i] + hh;
        }
        let plus = eval(params, &x)?;
        for b in 0..batch {
            x[b * ni + i] = inputs[b * ni + i] - hh;
        }
        let minus = eval(params, &x)?;
        for b in 0..batch {
            x[b * ni + i] = inputs[b * ni + i];
            d_inputs[b * ni + i] = (plus[b] - minus[b]) / two_h;
        }
    }
    Ok(ExpectationGradient {
        values,
        d_params,
        d_inputs,
    })
}
