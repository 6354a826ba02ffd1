//! Adjoint differentiation (Jones & Gacon 2020), op by op: one forward pass, then one
//! backward sweep that uncomputes the state with inverse gates while pulling the adjoint state
//! back, so memory is two statevectors per sample whatever the depth.
//!
//! With `ψ_N` the final state and `λ_N = O ψ_N` (or `(Σ_q g_q Z_q) ψ_N` for the VJP), the
//! sweep over ops `i = N..1` does ([`step`]): `ψ_{i-1} = U_i^† ψ_i`; for each angle slot `k`
//! of op `i`, `∂E/∂θ_{i,k} += 2 Re <λ_i| ∂U_i/∂θ_k |ψ_{i-1}>`
//! ([`kernels::gate_angle_derivative`]); `λ_{i-1} = U_i^† λ_i`. A slot's value is added to its
//! parameter (chain rule over shared parameters, summed over the batch for the VJP) or to its
//! sample's input feature. The uncomputation accumulates rounding of order `depth * ε` (f64:
//! far below 1e-10 here).

use crate::engines::reference::simulate;
use crate::grad::{self, ExpectationGradient, ZVjp};
use crate::ir::circuit::{Angle, Circuit, Op};
use crate::ir::error::CircuitError;
use crate::ir::gate::Gate;
use crate::ir::observable::{self, Observable};
use crate::kernels::{self, GateAngles, Parallelism, PreparedGate};
use qsac_autodiff::{Scalar, StateBatch};

/// A gate as one adjoint step applies it: the gate, its wires and its angles resolved for
/// the batch.
pub struct AppliedGate<'a> {
    /// The gate applied at this step.
    pub gate: Gate,
    /// The wires it acts on.
    pub wires: &'a [usize],
    /// Its angles, resolved for the batch (shared, or one set per sample).
    pub angles: &'a GateAngles,
}

/// The states one adjoint step works on: `ψ` (pulled back to the gate's input), `λ` (the
/// adjoint) and a per-sample scratch for the angle derivative.
pub struct SweepStates<'a, T: Scalar> {
    /// The forward state, pulled back to the gate's input by the step.
    pub psi: &'a mut StateBatch<T>,
    /// The adjoint state `λ`.
    pub lam: &'a mut StateBatch<T>,
    /// Scratch for the angle derivative, one value per sample (`batch` long).
    pub scratch: &'a mut [T],
}

/// One op of the sweep, run backwards: [`gate_step`] over every non-constant angle slot of
/// `op`, the gradient handed on with the slot's [`Angle`]. `angles` are `op`'s, resolved for
/// the batch. The compiled engine runs the ops it does not fuse through this same step.
pub fn step<T: Scalar>(
    op: &Op,
    angles: &GateAngles,
    psi: &mut StateBatch<T>,
    lam: &mut StateBatch<T>,
    scratch: &mut [T],
    par: Parallelism,
    mut gradient: impl FnMut(Angle, &[T]),
) {
    let wanted = |k: usize| !matches!(op.angles[k], Angle::Const(_));
    let gate = AppliedGate {
        gate: op.gate,
        wires: &op.wires,
        angles,
    };
    let states = SweepStates { psi, lam, scratch };
    gate_step(gate, states, par, true, wanted, |k, g| {
        gradient(op.angles[k], g)
    });
}

/// One gate of the sweep, run backwards: `ψ ← U^†ψ` (the gate's input state), then for every
/// angle slot `k` with `wanted(k)`, `gradient(k, g)` with `g[b] = 2 Re <λ_b| ∂U/∂θ_k |ψ_b>`
/// (held in `scratch`, one value per sample), then `λ ← U^†λ` if `pull_back_lam` (the tape
/// skips it when nothing before the gate needs the state's gradient). The one adjoint step of
/// the crate: the reference sweep, the compiled engine's unfused ops and the tape's gate
/// nodes all run it.
pub fn gate_step<T: Scalar>(
    applied: AppliedGate<'_>,
    states: SweepStates<'_, T>,
    par: Parallelism,
    pull_back_lam: bool,
    wanted: impl Fn(usize) -> bool,
    mut gradient: impl FnMut(usize, &[T]),
) {
    let AppliedGate {
        gate,
        wires,
        angles,
    } = applied;
    let SweepStates { psi, lam, scratch } = states;
    let inv = PreparedGate::inverse(gate, angles, psi.batch);
    inv.apply(psi, wires, par);
    for k in (0..gate.n_angles()).filter(|&k| wanted(k)) {
        scratch.fill(T::zero());
        kernels::gate_angle_derivative(lam, psi, gate, wires, angles, k, scratch);
        gradient(k, scratch);
    }
    if pull_back_lam {
        inv.apply(lam, wires, par);
    }
}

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
        step(op, &a, &mut psi, &mut lam, &mut tmp, par, |angle, g| {
            let (target, stride, offset) = match angle {
                Angle::Const(_) => return,
                Angle::Param(p) => (&mut d_params, np, p),
                Angle::Input(i) => (&mut d_inputs, ni, i),
            };
            for (b, &v) in g.iter().enumerate() {
                target[b * stride + offset] += v;
            }
        });
    }
    (d_params, d_inputs)
}

/// `<O>` per sample and its gradient w.r.t. parameters (per sample) and inputs, from the
/// final state `psi` of `circ` (consumed).
pub fn expectation_gradient_from<T: Scalar>(
    circ: &Circuit,
    obs: &Observable,
    params: &[T],
    inputs: &[T],
    psi: StateBatch<T>,
    par: Parallelism,
) -> ExpectationGradient<T> {
    let values = obs.expectation(&psi);
    let lam = obs.apply(&psi);
    let (d_params, d_inputs) = sweep(circ, params, inputs, psi, lam, par);
    ExpectationGradient {
        values,
        d_params,
        d_inputs,
    }
}

/// `<O>` per sample and its gradient w.r.t. parameters (per sample) and inputs.
pub fn expectation_gradient<T: Scalar>(
    circ: &Circuit,
    obs: &Observable,
    params: &[T],
    inputs: &[T],
    batch: usize,
    par: Parallelism,
) -> Result<ExpectationGradient<T>, CircuitError> {
    obs.validate(circ.n_qubits())?;
    let psi = simulate::forward(circ, params, inputs, batch, par)?;
    Ok(expectation_gradient_from(
        circ, obs, params, inputs, psi, par,
    ))
}

/// One forward and one adjoint sweep for the gradient of `Σ_b Σ_q g[b, q] <Z_q>_b`,
/// `g` sample-major `batch x n_qubits`.
pub fn vjp_z<T: Scalar>(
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
    let psi = simulate::forward(circ, params, inputs, batch, par)?;
    let z = observable::expect_z(&psi);
    let lam = observable::apply_weighted_z(&psi, g);
    let (per_sample, d_inputs) = sweep(circ, params, inputs, psi, lam, par);
    Ok(ZVjp {
        z,
        d_params: grad::sum_rows(&per_sample, circ.n_params()),
        d_inputs,
    })
}
