//! Adjoint differentiation (Jones & Gacon 2020): one forward pass, then one backward sweep
//! that uncomputes the state with inverse gates while pulling the adjoint state back, so
//! memory is two statevectors per sample whatever the depth.
//!
//! With `ψ_N` the final state and `λ_N = O ψ_N` (or `(Σ_q g_q Z_q) ψ_N` for the VJP), the
//! sweep over ops `i = N..1` does: `ψ_{i-1} = U_i^† ψ_i`; for each angle slot `k` of op `i`,
//! `∂E/∂θ_{i,k} += 2 Re <λ_i| ∂U_i/∂θ_k |ψ_{i-1}>` ([`kernels::gate_angle_derivative`]);
//! `λ_{i-1} = U_i^† λ_i`. A slot's value is added to its parameter (chain rule over shared
//! parameters, summed over the batch for the VJP) or to its sample's input feature.
//! The uncomputation accumulates rounding of order `depth * ε` (f64: far below 1e-10 here).

use crate::circuit::{Angle, Circuit};
use crate::error::CircuitError;
use crate::kernels::{self, Parallelism, PreparedGate};
use crate::observable::{self, Observable};
use crate::simulate::{self, ExpectationGradient};
use qsac_autodiff::{Scalar, StateBatch};

/// The backward sweep: returns per-sample `(d_params [b * n_params + k], d_inputs)`.
/// `psi` is the final state (consumed), `lam` the adjoint at the output.
pub fn sweep<T: Scalar>(
    circ: &Circuit,
    params: &[T],
    inputs: &[T],
    mut psi: StateBatch<T>,
    mut lam: StateBatch<T>,
    par: Parallelism,
) -> (Vec<T>, Vec<T>) {
    let batch = psi.batch;
    let (np, ni) = (circ.n_params(), circ.n_inputs());
    let mut d_params = vec![T::zero(); batch * np];
    let mut d_inputs = vec![T::zero(); batch * ni];
    let mut tmp = vec![T::zero(); batch];
    for op in circ.ops().iter().rev() {
        let a = op.resolve(params, inputs, ni, batch);
        let inv = PreparedGate::inverse(op.gate, &a, batch);
        inv.apply(&mut psi, &op.wires, par);
        for (k, angle) in op.angles.iter().enumerate() {
            let (target, stride, offset) = match *angle {
                Angle::Const(_) => continue,
                Angle::Param(p) => (&mut d_params, np, p),
                Angle::Input(i) => (&mut d_inputs, ni, i),
            };
            tmp.iter_mut().for_each(|x| *x = T::zero());
            kernels::gate_angle_derivative(&lam, &psi, op.gate, &op.wires, &a, k, &mut tmp);
            for (b, &v) in tmp.iter().enumerate() {
                target[b * stride + offset] += v;
            }
        }
        inv.apply(&mut lam, &op.wires, par);
    }
    (d_params, d_inputs)
}

/// `<O>` per sample and its gradient w.r.t. parameters (per sample) and inputs.
pub fn expectation_gradient<T: Scalar>(
    circ: &Circuit,
    obs: &Observable,
    params: &[T],
    inputs: &[T],
    batch: usize,
) -> Result<ExpectationGradient<T>, CircuitError> {
    expectation_gradient_par(circ, obs, params, inputs, batch, Parallelism::Serial)
}

/// [`expectation_gradient`] with an explicit [`Parallelism`].
pub fn expectation_gradient_par<T: Scalar>(
    circ: &Circuit,
    obs: &Observable,
    params: &[T],
    inputs: &[T],
    batch: usize,
    par: Parallelism,
) -> Result<ExpectationGradient<T>, CircuitError> {
    obs.validate(circ.n_qubits())?;
    let psi = simulate::forward(circ, params, inputs, batch, par)?;
    let values = obs.expectation(&psi);
    let lam = obs.apply(&psi);
    let (d_params, d_inputs) = sweep(circ, params, inputs, psi, lam, par);
    Ok(ExpectationGradient {
        values,
        d_params,
        d_inputs,
    })
}

/// The tape's vector-Jacobian product for the `<Z_q>` readout.
#[derive(Clone, Debug, PartialEq)]
pub struct ZVjp<T> {
    /// The forward outputs `<Z_q>_b` at `[b * n_qubits + q]`.
    pub z: Vec<T>,
    /// `Σ_b Σ_q g[b, q] ∂<Z_q>_b / ∂params[k]` (summed over the batch).
    pub d_params: Vec<T>,
    /// `Σ_q g[b, q] ∂<Z_q>_b / ∂inputs[b, i]` at `[b * n_inputs + i]`.
    pub d_inputs: Vec<T>,
}

/// One forward and one adjoint sweep for the gradient of `Σ_b Σ_q g[b, q] <Z_q>_b`,
/// `g` sample-major `batch x n_qubits`. Runs the fused, chunked fast path
/// ([`crate::fused::FusedCircuit::vjp_z`]: one pass per fused block, every constituent
/// angle's gradient from it); [`vjp_z_unfused`] is the per-gate reference.
pub fn vjp_z<T: Scalar>(
    circ: &Circuit,
    params: &[T],
    inputs: &[T],
    batch: usize,
    g: &[T],
    par: Parallelism,
) -> Result<ZVjp<T>, CircuitError> {
    crate::fused::FusedCircuit::new(circ).vjp_z(params, inputs, batch, g, par)
}

/// [`vjp_z`] through the per-gate sweep ([`sweep`]): the reference path.
pub fn vjp_z_unfused<T: Scalar>(
    circ: &Circuit,
    params: &[T],
    inputs: &[T],
    batch: usize,
    g: &[T],
    par: Parallelism,
) -> Result<ZVjp<T>, CircuitError> {
    let n = circ.n_qubits();
    if g.len() != batch * n {
        return Err(CircuitError::UpstreamShape {
            expected: batch * n,
            got: g.len(),
        });
    }
    let psi = simulate::forward_unfused(circ, params, inputs, batch, par)?;
    let z = observable::expect_z(&psi);
    let lam = observable::apply_weighted_z(&psi, g);
    let (per_sample, d_inputs) = sweep(circ, params, inputs, psi, lam, par);
    let np = circ.n_params();
    let mut d_params = vec![T::zero(); np];
    for row in per_sample.chunks(np.max(1)) {
        for (a, &v) in d_params.iter_mut().zip(row) {
            *a += v;
        }
    }
    Ok(ZVjp {
        z,
        d_params,
        d_inputs,
    })
}
