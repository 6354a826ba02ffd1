//! Central finite differences, the method-independent check:
//! `∂f/∂x ≈ [f(x + h) - f(x - h)] / (2h)`, error `O(h^2 f''') + O(ε / h)`; with `f64` and
//! `h = 1e-5` both terms stay near 1e-10 for the circuits tested here. Meant for `f64`.
//! Shifting a parameter shifts every slot that uses it; shifting input feature `i` shifts it
//! for all samples at once, which is exact per sample because samples are independent.

use crate::circuit::Circuit;
use crate::error::CircuitError;
use crate::kernels::Parallelism;
use crate::observable::Observable;
use crate::simulate::{self, ExpectationGradient};
use qsac_autodiff::Scalar;

/// Default step for `f64`.
pub const DEFAULT_STEP: f64 = 1e-5;

/// `<O>` per sample and its gradient by central differences with step `h`.
pub fn expectation_gradient<T: Scalar>(
    circ: &Circuit,
    obs: &Observable,
    params: &[T],
    inputs: &[T],
    batch: usize,
    h: f64,
) -> Result<ExpectationGradient<T>, CircuitError> {
    let par = Parallelism::Serial;
    let values = simulate::expectation(circ, obs, params, inputs, batch, par)?;
    let (np, ni) = (circ.n_params(), circ.n_inputs());
    let two_h = T::from_f64(2.0 * h);
    let hh = T::from_f64(h);
    let mut d_params = vec![T::zero(); batch * np];
    let mut p = params.to_vec();
    for k in 0..np {
        p[k] = params[k] + hh;
        let plus = simulate::expectation(circ, obs, &p, inputs, batch, par)?;
        p[k] = params[k] - hh;
        let minus = simulate::expectation(circ, obs, &p, inputs, batch, par)?;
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
        let plus = simulate::expectation(circ, obs, params, &x, batch, par)?;
        for b in 0..batch {
            x[b * ni + i] = inputs[b * ni + i] - hh;
        }
        let minus = simulate::expectation(circ, obs, params, &x, batch, par)?;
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
