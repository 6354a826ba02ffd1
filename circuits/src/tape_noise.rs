//! A noisy circuit's `<Z_q>` as ONE node on the autodiff tape, simulated exactly on the
//! density-matrix backend ([`crate::density`]): a `batch x n_qubits` tensor from a
//! `1 x n_params` row of trainable angles and a `batch x n_inputs` tensor of per-sample
//! angles, the same interface as [`crate::tape_ops::fused_expect_z`], so a hybrid layer swaps
//! one for the other when it has noise.
//!
//! When a gradient will flow, the forward pass keeps its checkpoints (the memory bound of
//! [`crate::density`]: about `2⌈√N⌉` density batches for `N` gates and channels) and backward
//! runs the checkpointed reverse sweep from the cotangent `Σ_q g_{b,q} Z_q`, returning
//! `Σ_{b,q} g_{b,q} ∂<Z_q>_b/∂θ_k` to the angle row and `Σ_q g_{b,q} ∂<Z_q>_b/∂x_{b,i}` to the
//! inputs; otherwise it keeps nothing.

use crate::density::{self, Checkpoints};
use crate::kernels::Parallelism;
use crate::noise::NoisyCircuit;
use crate::tape_ops::{TapeOpError, circuit_args};
use qsac_autodiff::{BackwardCtx, Op, Scalar, Tape, Tensor, Var};
use std::sync::Arc;

/// `<Z_q>` of `circ` for every sample, as one tape node (see the module docs).
pub fn density_expect_z<T: Scalar>(
    tape: &mut Tape<T>,
    circ: &Arc<NoisyCircuit>,
    params: Option<Var>,
    inputs: Option<Var>,
    batch: usize,
    par: Parallelism,
) -> Result<Var, TapeOpError> {
    // Shapes are checked here; lengths, finiteness and the batch by the backend.
    let (p, x, vars, tracked) = circuit_args(
        tape,
        [params, inputs],
        [(1, circ.n_params()), (batch, circ.n_inputs())],
        |var, (rows, cols), (expected_rows, expected_cols)| TapeOpError::NoisyShape {
            var,
            rows,
            cols,
            expected_rows,
            expected_cols,
        },
    )?;
    let (z, checkpoints) = if tracked {
        let (rho, cp) = density::forward_keep(circ, &p, &x, batch, par)?;
        (rho.expect_z(), Some(cp))
    } else {
        (density::z_expectations(circ, &p, &x, batch, par)?, None)
    };
    let y = Tensor::from_vec(batch, circ.n_qubits(), z.clone()).expect("batch x n values");
    let op = DensityExpectZ {
        circ: circ.clone(),
        params: p,
        inputs: x,
        z,
        par,
        has_params: params.is_some(),
        checkpoints,
    };
    Ok(tape.record(y, &vars, op))
}

struct DensityExpectZ<T: Scalar> {
    circ: Arc<NoisyCircuit>,
    params: Vec<T>,
    inputs: Vec<T>,
    z: Vec<T>,
    par: Parallelism,
    has_params: bool,
    /// The forward pass's checkpoints (taken by backward).
    checkpoints: Option<Checkpoints<T>>,
}

impl<T: Scalar> Op<T> for DensityExpectZ<T> {
    fn name(&self) -> &'static str {
        "density_expect_z"
    }
    fn backward(&mut self, ctx: &mut BackwardCtx<'_, T>) {
        let g = ctx.output_grad_tensor().data().to_vec();
        let batch = self.z.len() / self.circ.n_qubits();
        let checkpoints = match self.checkpoints.take() {
            Some(cp) => cp,
            // Recorded untracked and differentiated anyway: redo the forward pass.
            None => {
                density::forward_keep(&self.circ, &self.params, &self.inputs, batch, self.par)
                    .expect("arguments were checked at forward")
                    .1
            }
        };
        let vjp = density::vjp_z_from(
            &self.circ,
            &self.params,
            &self.inputs,
            self.z.clone(),
            &g,
            checkpoints,
            self.par,
        );
        let mut slot = 0;
        if self.has_params {
            if ctx.needs_grad(slot) {
                let d =
                    Tensor::from_vec(1, self.circ.n_params(), vjp.d_params).expect("1 x n_params");
                ctx.accumulate(slot, d);
            }
            slot += 1;
        }
        if slot < ctx.num_inputs() && ctx.needs_grad(slot) {
            let d = Tensor::from_vec(batch, self.circ.n_inputs(), vjp.d_inputs)
                .expect("batch x n_inputs");
            ctx.accumulate(slot, d);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::circuit::Circuit;
    use crate::noise::NoiseModel;
    use crate::templates;
    use qsac_autodiff::gradcheck::{GradcheckOptions, gradcheck, uniform_tensor};

    fn noisy_reuploading() -> Arc<NoisyCircuit> {
        let model = NoiseModel {
            depolarizing: 0.02,
            depolarizing2: 0.05,
            amplitude_damping: 0.01,
            phase_damping: 0.02,
            readout_p01: 0.03,
            readout_p10: 0.04,
        };
        let c: Circuit = templates::reuploading(3, 2);
        Arc::new(model.apply(&c).unwrap())
    }

    #[test]
    fn the_node_matches_the_backend_vjp() {
        let circ = noisy_reuploading();
        let batch = 3;
        let p0 = uniform_tensor(1, circ.n_params(), -2.0, 2.0, 1);
        let x0 = uniform_tensor(batch, circ.n_inputs(), -2.0, 2.0, 2);
        let g = uniform_tensor(batch, circ.n_qubits(), -1.0, 1.0, 3);
        let mut tape = Tape::<f64>::new();
        let p = tape.leaf_with_grad(p0.clone());
        let x = tape.leaf_with_grad(x0.clone());
        let par = Parallelism::Serial;
        let z = density_expect_z(&mut tape, &circ, Some(p), Some(x), batch, par).unwrap();
        let w = tape.constant(g.clone());
        let zw = tape.mul(z, w);
        let loss = tape.sum(zw);
        let grads = tape.backward(loss).unwrap();
        let r = density::vjp_z(&circ, p0.data(), x0.data(), batch, g.data(), par).unwrap();
        assert_eq!(tape.tensor(z).data(), &r.z[..]);
        assert_eq!(grads.tensor(p).unwrap().data(), &r.d_params[..]);
        assert_eq!(grads.tensor(x).unwrap().data(), &r.d_inputs[..]);
    }

    #[test]
    fn the_node_passes_gradcheck() {
        // Central differences of a weighted sum of the outputs, parameters and inputs.
        let circ = noisy_reuploading();
        let batch = 2;
        let inputs = vec![
            uniform_tensor(1, circ.n_params(), -2.0, 2.0, 4).into(),
            uniform_tensor(batch, circ.n_inputs(), -2.0, 2.0, 5).into(),
        ];
        let f = |t: &mut Tape<f64>, v: &[Var]| {
            density_expect_z(t, &circ, Some(v[0]), Some(v[1]), batch, Parallelism::Serial).unwrap()
        };
        let r = gradcheck(f, &inputs, GradcheckOptions::default()).unwrap();
        assert_eq!(r.checked, circ.n_params() + batch * circ.n_inputs());
    }
}
