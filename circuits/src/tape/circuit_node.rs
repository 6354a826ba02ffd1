//! A whole circuit's `<Z_q>` as ONE node on the autodiff tape, on any [`Engine`]: a
//! `batch x n_qubits` tensor from a `1 x n_params` row of trainable angles and a
//! `batch x n_inputs` tensor of per-sample angles (`Input(i)` reads column `i`). Three fronts
//! choose the engine, with one interface, so a hybrid layer swaps one for another:
//! - [`fused_expect_z`]: the compiled [`FusedCircuit`] (the fast path of noiseless training);
//! - [`density_expect_z`]: a noisy circuit, exactly, on the density-matrix backend
//!   ([`Density`]);
//! - [`sampled_expect_z`]: a noisy circuit sampled ([`Sampled`]: shots, of the density
//!   matrix when the circuit has channels, or trajectories); backward is the sampled
//!   parameter-shift VJP, an unbiased estimate of the exact one.
//!
//! One node type (`CircuitExpectZ`) runs them all through the trait. When a gradient will
//! flow, forward calls [`Engine::z_expectations_keep`] and keeps the engine's
//! [`ForwardMemory`] (the compiled engine's final states: one state, whatever the depth; the
//! density backend's checkpoints: about `2⌈√N⌉` density batches for `N` gates and channels),
//! and backward calls [`Engine::vjp_z_kept`] from it, returning
//! `Σ_{b,q} g_{b,q} ∂<Z_q>_b/∂θ_k` to the angle row and `Σ_q g_{b,q} ∂<Z_q>_b/∂x_{b,i}` to the
//! inputs; otherwise forward keeps nothing. The one-node-per-gate path
//! ([`crate::tape::ops::circuit`] then [`crate::tape::ops::expect_z`]) is the reference the
//! compiled node is tested against.
//!
//! The sampled node's random streams are a function of the caller's seed and of the node's
//! arguments (the bits of the angles and inputs), so a rerun, or a run resumed from a
//! checkpoint that reproduces the arguments, draws the same samples without any counter to
//! save; backward draws from another stream than forward.

use crate::engines::density::Density;
use crate::engines::estimator::{Sampled, Sampler};
use crate::engines::fused::FusedCircuit;
use crate::engines::{Engine, ForwardMemory};
use crate::grad::Wanted;
use crate::ir::circuit::{Bound, Circuit};
use crate::ir::noise::NoisyCircuit;
use crate::kernels::Parallelism;
use crate::tape::ops::{TapeOpError, circuit_args};
use qsac_autodiff::{BackwardCtx, Op, Scalar, Tape, Tensor, Var};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

/// `<Z_q>` of the compiled `fused` circuit for every sample, as one tape node (see the
/// module docs).
pub fn fused_expect_z<T: Scalar>(
    tape: &mut Tape<T>,
    fused: &Arc<FusedCircuit>,
    params: Option<Var>,
    inputs: Option<Var>,
    batch: usize,
    par: Parallelism,
) -> Result<Var, TapeOpError> {
    let circ = fused.circuit();
    // Shapes are checked here; lengths, finiteness and the batch by the engine.
    let args = circuit_args(
        tape,
        [params, inputs],
        [(1, circ.n_params()), (batch, circ.n_inputs())],
        |var, (rows, cols), (expected_rows, expected_cols)| TapeOpError::FusedShape {
            var,
            rows,
            cols,
            expected_rows,
            expected_cols,
        },
    )?;
    let engine = NodeEngine::Fused(fused.clone());
    record(tape, engine, args, params.is_some(), batch, par)
}

/// `<Z_q>` of the noisy `circ` for every sample, exactly on the density-matrix backend, as
/// one tape node (see the module docs).
pub fn density_expect_z<T: Scalar>(
    tape: &mut Tape<T>,
    circ: &Arc<NoisyCircuit>,
    params: Option<Var>,
    inputs: Option<Var>,
    batch: usize,
    par: Parallelism,
) -> Result<Var, TapeOpError> {
    let args = noisy_args(tape, circ, params, inputs, batch)?;
    let engine = NodeEngine::Density(circ.clone());
    record(tape, engine, args, params.is_some(), batch, par)
}

/// A sampler with the caller's seed (one per layer), as [`sampled_expect_z`] takes it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SeededSampler {
    /// How the expectation is estimated: shots per term, or trajectories per sample.
    pub sampler: Sampler,
    /// Seed of this layer's ChaCha8 stream (the same seed gives the same estimate, bit for bit).
    pub seed: u64,
}

/// `<Z_q>` of `circ` for every sample, sampled by `sampler` (see the module docs), as one
/// tape node: forward a seeded sample, backward the sampled parameter-shift VJP. `seed` is
/// the caller's (one per layer); the streams also depend on the arguments' bits.
pub fn sampled_expect_z<T: Scalar>(
    tape: &mut Tape<T>,
    circ: &Arc<NoisyCircuit>,
    seeded: SeededSampler,
    params: Option<Var>,
    inputs: Option<Var>,
    batch: usize,
    par: Parallelism,
) -> Result<Var, TapeOpError> {
    let SeededSampler { sampler, seed } = seeded;
    let args = noisy_args(tape, circ, params, inputs, batch)?;
    let forward_seed = argument_seed(seed, &args.0, &args.1);
    let engine = NodeEngine::Sampled {
        circ: circ.clone(),
        sampler,
        forward_seed,
        // The backward stream is another one than the forward's.
        backward_seed: mix(forward_seed, 0x6261_636b_7761_7264),
    };
    record(tape, engine, args, params.is_some(), batch, par)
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

/// The engine a circuit node runs, as the node owns it; each pass builds the engine from it
/// ([`NodeEngine::with`]).
enum NodeEngine {
    /// The compiled circuit, shared by every node of the layer.
    Fused(Arc<FusedCircuit>),
    /// A noisy circuit on the density-matrix backend.
    Density(Arc<NoisyCircuit>),
    /// A noisy circuit sampled, forward and backward from streams of their own.
    Sampled {
        circ: Arc<NoisyCircuit>,
        sampler: Sampler,
        forward_seed: u64,
        backward_seed: u64,
    },
}

/// Which pass of the node an engine is built for (the sampled engine's stream).
#[derive(Clone, Copy)]
enum Pass {
    Forward,
    Backward,
}

impl NodeEngine {
    /// The node's name on the tape.
    fn op_name(&self) -> &'static str {
        match self {
            NodeEngine::Fused(_) => "fused_expect_z",
            NodeEngine::Density(_) => "density_expect_z",
            NodeEngine::Sampled { .. } => "sampled_expect_z",
        }
    }

    /// The gate circuit (its parameter, input and qubit counts).
    fn gates(&self) -> &Circuit {
        match self {
            NodeEngine::Fused(fused) => fused.circuit(),
            NodeEngine::Density(circ) | NodeEngine::Sampled { circ, .. } => circ.gates(),
        }
    }

    /// `f` on the engine for `pass`.
    fn with<T: Scalar, R>(&self, pass: Pass, f: impl FnOnce(&dyn Engine<T>) -> R) -> R {
        match self {
            NodeEngine::Fused(fused) => f(&**fused),
            NodeEngine::Density(circ) => f(&Density(circ)),
            NodeEngine::Sampled {
                circ,
                sampler,
                forward_seed,
                backward_seed,
            } => {
                let seed = match pass {
                    Pass::Forward => *forward_seed,
                    Pass::Backward => *backward_seed,
                };
                f(&Sampled::new(
                    circ,
                    *sampler,
                    ChaCha8Rng::seed_from_u64(seed),
                ))
            }
        }
    }
}

/// Run `engine` forward on the node's arguments (`(params, inputs, tape inputs, tracked)`
/// from [`circuit_args`]) and record the node.
fn record<T: Scalar>(
    tape: &mut Tape<T>,
    engine: NodeEngine,
    (params, inputs, vars, tracked): (Vec<T>, Vec<T>, Vec<Var>, bool),
    has_params: bool,
    batch: usize,
    par: Parallelism,
) -> Result<Var, TapeOpError> {
    let args = Bound::new(&params, &inputs, batch);
    let (z, memory) = engine.with(Pass::Forward, |e| {
        if tracked {
            e.z_expectations_keep(args, par)
        } else {
            e.z_expectations(args, par)
                .map(|z| (z, ForwardMemory::none()))
        }
    })?;
    let n_qubits = engine.gates().n_qubits();
    let y = Tensor::from_vec(batch, n_qubits, z).expect("batch x n values");
    let op = CircuitExpectZ {
        engine,
        params,
        inputs,
        batch,
        par,
        has_params,
        memory,
    };
    Ok(tape.record(y, &vars, op))
}

/// The one whole-circuit node (see the module docs).
struct CircuitExpectZ<T: Scalar> {
    engine: NodeEngine,
    params: Vec<T>,
    inputs: Vec<T>,
    batch: usize,
    par: Parallelism,
    has_params: bool,
    /// The forward pass's memory (taken by backward; empty when it was not tracked).
    memory: ForwardMemory,
}

impl<T: Scalar> Op<T> for CircuitExpectZ<T> {
    fn name(&self) -> &'static str {
        self.engine.op_name()
    }

    fn backward(&mut self, ctx: &mut BackwardCtx<'_, T>) {
        let g = ctx.output_grad_tensor().data().to_vec();
        let wanted = if self.has_params && ctx.needs_grad(0) {
            Wanted::All
        } else {
            Wanted::InputsOnly
        };
        let memory = std::mem::take(&mut self.memory);
        let args = Bound::new(&self.params, &self.inputs, self.batch);
        let vjp = self
            .engine
            .with(Pass::Backward, |e| {
                e.vjp_z_kept(args, &g, memory, wanted, self.par)
            })
            .expect("arguments were checked at forward");
        let circ = self.engine.gates();
        let mut slot = 0;
        if self.has_params {
            if ctx.needs_grad(slot) {
                let d = Tensor::from_vec(1, circ.n_params(), vjp.d_params).expect("1 x n_params");
                ctx.accumulate(slot, d);
            }
            slot += 1;
        }
        if slot < ctx.num_inputs() && ctx.needs_grad(slot) {
            let d = Tensor::from_vec(self.batch, circ.n_inputs(), vjp.d_inputs)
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
    use crate::engines::density;
    use crate::ir::noise::NoiseModel;
    use crate::ir::templates;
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
                sampled_expect_z(
                    &mut tape,
                    &circ,
                    SeededSampler { sampler: s, seed },
                    Some(p),
                    Some(x),
                    batch,
                    par,
                )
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
