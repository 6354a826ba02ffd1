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
//!
//! [`sampled_expect_z`] is the sampled counterpart (same interface): its forward value is a
//! seeded sample ([`crate::estimator`]: shots, of the density matrix when the circuit has
//! channels, or trajectories) and its backward the sampled parameter-shift VJP, an unbiased
//! estimate of the exact one. Its random streams are a function of the caller's seed and of
//! the node's arguments (the bits of the angles and inputs), so a rerun, or a run resumed
//! from a checkpoint that reproduces the arguments, draws the same samples without any
//! counter to save.

use crate::density::{self, Checkpoints};
use crate::estimator::{self, Sampler};
use crate::kernels::Parallelism;
use crate::noise::NoisyCircuit;
use crate::tape_ops::{TapeOpError, circuit_args};
use qsac_autodiff::{BackwardCtx, Op, Scalar, Tape, Tensor, Var};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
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
    let (p, x, vars, tracked) = noisy_args(tape, circ, params, inputs, batch)?;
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

/// `<Z_q>` of `circ` for every sample, sampled by `sampler` (see the module docs), as one
/// tape node: forward a seeded sample, backward the sampled parameter-shift VJP. `seed` is
/// the caller's (one per layer); the streams also depend on the arguments' bits.
#[allow(clippy::too_many_arguments)] // the interface of density_expect_z, plus sampler and seed
pub fn sampled_expect_z<T: Scalar>(
    tape: &mut Tape<T>,
    circ: &Arc<NoisyCircuit>,
    sampler: Sampler,
    seed: u64,
    params: Option<Var>,
    inputs: Option<Var>,
    batch: usize,
    par: Parallelism,
) -> Result<Var, TapeOpError> {
    let (p, x, vars, _) = noisy_args(tape, circ, params, inputs, batch)?;
    let seed = argument_seed(seed, &p, &x);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let z = estimator::z_expectations(circ, sampler, &p, &x, batch, &mut rng, par)?.mean;
    let y = Tensor::from_vec(batch, circ.n_qubits(), z).expect("batch x n values");
    let op = SampledExpectZ {
        circ: circ.clone(),
        sampler,
        // The backward stream is another one than the forward's.
        seed: mix(seed, 0x6261_636b_7761_7264),
        params: p,
        inputs: x,
        batch,
        par,
        has_params: params.is_some(),
    };
    Ok(tape.record(y, &vars, op))
}

/// SplitMix64's finaliser: a cheap bijective mix, so nearby inputs give unrelated seeds.
fn mix(h: u64, v: u64) -> u64 {
    let mut z = (h ^ v).wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The node's seed: the caller's seed mixed with the bits of every angle and input.
fn argument_seed<T: Scalar>(seed: u64, params: &[T], inputs: &[T]) -> u64 {
    let mut h = mix(seed, (params.len() as u64) << 32 | inputs.len() as u64);
    for v in params.iter().chain(inputs) {
        h = mix(h, Scalar::to_f64(*v).to_bits());
    }
    h
}

struct SampledExpectZ<T: Scalar> {
    circ: Arc<NoisyCircuit>,
    sampler: Sampler,
    seed: u64,
    params: Vec<T>,
    inputs: Vec<T>,
    batch: usize,
    par: Parallelism,
    has_params: bool,
}

impl<T: Scalar> Op<T> for SampledExpectZ<T> {
    fn name(&self) -> &'static str {
        "sampled_expect_z"
    }
    fn backward(&mut self, ctx: &mut BackwardCtx<'_, T>) {
        let g = ctx.output_grad_tensor().data().to_vec();
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        let (d_params, d_inputs) = estimator::shift_vjp_z(
            &self.circ,
            self.sampler,
            &self.params,
            &self.inputs,
            self.batch,
            &g,
            &mut rng,
            self.par,
        )
        .expect("arguments were checked at forward");
        let mut slot = 0;
        if self.has_params {
            if ctx.needs_grad(slot) {
                let d = Tensor::from_vec(1, self.circ.n_params(), d_params).expect("1 x n_params");
                ctx.accumulate(slot, d);
            }
            slot += 1;
        }
        if slot < ctx.num_inputs() && ctx.needs_grad(slot) {
            let d = Tensor::from_vec(self.batch, self.circ.n_inputs(), d_inputs)
                .expect("batch x n_inputs");
            ctx.accumulate(slot, d);
        }
    }
}

/// The angle row and per-sample inputs of a noisy-circuit node, shape-checked against
/// `circ` (the one reading of both noisy nodes): `(params, inputs, vars, tracked)`.
#[allow(clippy::type_complexity)]
fn noisy_args<T: Scalar>(
    tape: &Tape<T>,
    circ: &NoisyCircuit,
    params: Option<Var>,
    inputs: Option<Var>,
    batch: usize,
) -> Result<(Vec<T>, Vec<T>, Vec<Var>, bool), TapeOpError> {
    circuit_args(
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
    )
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

    #[test]
    fn the_sampled_node_is_seeded_and_its_gradient_unbiased() {
        // Same arguments and seed: the same bits; another seed: other values. Over 30
        // seeds, the mean gradient of a weighted sum is within 5 standard errors (+1e-9) of
        // the exact node's.
        let circ = noisy_reuploading();
        let batch = 2;
        let p0 = uniform_tensor(1, circ.n_params(), -2.0, 2.0, 1);
        let x0 = uniform_tensor(batch, circ.n_inputs(), -2.0, 2.0, 2);
        let g = uniform_tensor(batch, circ.n_qubits(), -1.0, 1.0, 3);
        let par = Parallelism::Serial;
        let run = |seed: u64, sampled: bool| {
            let mut tape = Tape::<f64>::new();
            let p = tape.leaf_with_grad(p0.clone());
            let x = tape.leaf_with_grad(x0.clone());
            let z = if sampled {
                let s = Sampler::Trajectories(40);
                sampled_expect_z(&mut tape, &circ, s, seed, Some(p), Some(x), batch, par)
            } else {
                density_expect_z(&mut tape, &circ, Some(p), Some(x), batch, par)
            }
            .unwrap();
            let w = tape.constant(g.clone());
            let zw = tape.mul(z, w);
            let loss = tape.sum(zw);
            let value = tape.tensor(z).data().to_vec();
            let grads = tape.backward(loss).unwrap();
            let mut d = grads.tensor(p).unwrap().data().to_vec();
            d.extend_from_slice(grads.tensor(x).unwrap().data());
            (value, d)
        };
        assert_eq!(run(1, true), run(1, true));
        assert_ne!(run(1, true).0, run(2, true).0);
        let (_, exact) = run(0, false);
        let runs: Vec<Vec<f64>> = (0..30).map(|k| run(100 + k, true).1).collect();
        for (i, &x) in exact.iter().enumerate() {
            let n = runs.len() as f64;
            let m = runs.iter().map(|r| r[i]).sum::<f64>() / n;
            let var = runs.iter().map(|r| (r[i] - m).powi(2)).sum::<f64>() / (n - 1.0);
            let se = (var / n).sqrt();
            assert!((m - x).abs() < 5.0 * se + 1e-9, "{i}: {m} vs {x} ({se})");
        }
    }
}
