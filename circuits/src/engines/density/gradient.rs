//! The checkpointed reverse-mode sweep of noisy circuits on the density-matrix backend (see
//! the [parent module](super) for the rule and the memory bound). Parameter shift (exact
//! through channels: they have no parameters and the map from a gate's input to `f` is
//! linear) and central differences are the [`crate::Engine`] trait's, on [`super::Density`].

use super::state::DensityBatch;
use super::{angles_of, apply_step, check_args};
use crate::grad::{ExpectationGradient, ZVjp, sum_rows};
use crate::ir::circuit::Angle;
use crate::ir::error::CircuitError;
use crate::ir::noise::{NoisyCircuit, Step};
use crate::ir::observable::Observable;
use crate::kernels::{self, Parallelism};
use qsac_autodiff::Scalar;

/// The states a reverse sweep restarts from: `ρ` at the start of every segment of `segment`
/// steps.
pub struct Checkpoints<T: Scalar> {
    segment: usize,
    states: Vec<DensityBatch<T>>,
}

impl<T: Scalar> Checkpoints<T> {
    /// Number of density batches held.
    pub fn len(&self) -> usize {
        self.states.len()
    }
    /// Whether no density batch is held.
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }
}

/// `⌈√N⌉` (at least 1): balances checkpoints against one segment's stored inputs.
fn segment_length(n_steps: usize) -> usize {
    ((n_steps as f64).sqrt().ceil() as usize).max(1)
}

/// The forward pass, keeping a checkpoint at the start of every segment.
pub fn forward_keep<T: Scalar>(
    circ: &NoisyCircuit,
    params: &[T],
    inputs: &[T],
    batch: usize,
    par: Parallelism,
) -> Result<(DensityBatch<T>, Checkpoints<T>), CircuitError> {
    check_args(circ, params, inputs, batch)?;
    let steps = circ.steps();
    let segment = segment_length(steps.len());
    let mut rho = DensityBatch::zero_state(circ.n_qubits(), batch);
    let mut states = Vec::with_capacity(steps.len().div_ceil(segment));
    for (i, &step) in steps.iter().enumerate() {
        if i % segment == 0 {
            states.push(rho.clone());
        }
        apply_step(circ, &mut rho, step, params, inputs, None, par);
    }
    Ok((rho, Checkpoints { segment, states }))
}

/// The reverse sweep from the cotangent `sigma` of the final state (Hermitian per sample):
/// per-sample `(d_params [b * n_params + k], d_inputs [b * n_inputs + i])` of
/// `Re Tr(σ ρ_N)`. `checkpoints` must come from [`forward_keep`] with the same arguments.
pub fn backward<T: Scalar>(
    circ: &NoisyCircuit,
    params: &[T],
    inputs: &[T],
    mut sigma: DensityBatch<T>,
    checkpoints: Checkpoints<T>,
    par: Parallelism,
) -> (Vec<T>, Vec<T>) {
    let batch = sigma.batch();
    let (np, ni) = (circ.n_params(), circ.n_inputs());
    let mut d_params = vec![T::zero(); batch * np];
    let mut d_inputs = vec![T::zero(); batch * ni];
    let steps = circ.steps();
    let Checkpoints { segment, states } = checkpoints;
    let mut per_sample = vec![T::zero(); batch];
    let mut step_inputs: Vec<DensityBatch<T>> = Vec::with_capacity(segment);
    for (seg, start_state) in states.into_iter().enumerate().rev() {
        let start = seg * segment;
        let end = (start + segment).min(steps.len());
        // Recompute this segment's step inputs from its checkpoint.
        // The segment's step inputs go into buffers kept from segment to segment (a fresh
        // 4^n-sized allocation per step costs its page faults every time); the last step's
        // input is the running state itself.
        let mut rho = start_state;
        for (j, &step) in steps[start..end - 1].iter().enumerate() {
            match step_inputs.get_mut(j) {
                Some(buffer) => buffer.copy_from(&rho),
                None => step_inputs.push(rho.clone()),
            }
            apply_step(circ, &mut rho, step, params, inputs, None, par);
        }
        for offset in (0..end - start).rev() {
            let rho_in = if offset == end - start - 1 {
                &mut rho
            } else {
                &mut step_inputs[offset]
            };
            match steps[start + offset] {
                Step::Channel(c) => sigma.apply_channel_adjoint(c),
                Step::Gate { index, op } => {
                    let a = angles_of(circ, index, op, params, inputs, batch, None);
                    if op.angles.iter().any(|x| !matches!(x, Angle::Const(_))) {
                        // ρ U†: the input with the column half of the gate applied (in
                        // place: the input is not needed after this step).
                        let half = rho_in;
                        half.apply_gate_column_side(op, &a, par);
                        for (slot, angle) in op.angles.iter().enumerate() {
                            let (target, width, col) = match *angle {
                                Angle::Const(_) => continue,
                                Angle::Param(k) => (&mut d_params, np, k),
                                Angle::Input(i) => (&mut d_inputs, ni, i),
                            };
                            per_sample.fill(T::zero());
                            kernels::gate_angle_derivative(
                                &sigma.vec,
                                &half.vec,
                                op.gate,
                                &op.wires,
                                &a,
                                slot,
                                &mut per_sample,
                            );
                            for (b, &v) in per_sample.iter().enumerate() {
                                target[b * width + col] += v;
                            }
                        }
                    }
                    sigma.apply_gate_inverse(op, &a, par);
                }
            }
        }
    }
    (d_params, d_inputs)
}

/// `<O>` per sample and its exact gradient by the checkpointed reverse sweep.
pub fn adjoint_gradient<T: Scalar>(
    circ: &NoisyCircuit,
    obs: &Observable,
    params: &[T],
    inputs: &[T],
    batch: usize,
    par: Parallelism,
) -> Result<ExpectationGradient<T>, CircuitError> {
    obs.validate(circ.n_qubits())?;
    let (rho, checkpoints) = forward_keep(circ, params, inputs, batch, par)?;
    let values = rho.expectation(obs);
    drop(rho);
    let sigma = DensityBatch::observable(obs, circ.n_qubits(), batch);
    let (d_params, d_inputs) = backward(circ, params, inputs, sigma, checkpoints, par);
    Ok(ExpectationGradient {
        values,
        d_params,
        d_inputs,
    })
}

/// `<Z_q>` for every sample and qubit and the VJP for upstream weights `g[b, q]`
/// (sample-major `batch x n_qubits`).
pub fn vjp_z<T: Scalar>(
    circ: &NoisyCircuit,
    params: &[T],
    inputs: &[T],
    batch: usize,
    g: &[T],
    par: Parallelism,
) -> Result<ZVjp<T>, CircuitError> {
    let (rho, checkpoints) = forward_keep(circ, params, inputs, batch, par)?;
    let z = rho.expect_z();
    Ok(vjp_z_from(circ, params, inputs, z, g, checkpoints, par))
}

/// The VJP of [`vjp_z`] from a forward pass already made ([`forward_keep`]; `z` its `<Z_q>`).
pub fn vjp_z_from<T: Scalar>(
    circ: &NoisyCircuit,
    params: &[T],
    inputs: &[T],
    z: Vec<T>,
    g: &[T],
    checkpoints: Checkpoints<T>,
    par: Parallelism,
) -> ZVjp<T> {
    let batch = z.len() / circ.n_qubits();
    let sigma = DensityBatch::weighted_z(g, circ.n_qubits(), batch);
    let (d_params, d_inputs) = backward(circ, params, inputs, sigma, checkpoints, par);
    ZVjp {
        z,
        d_params: sum_rows(&d_params, circ.n_params()),
        d_inputs,
    }
}
