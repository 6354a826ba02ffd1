//! [`FusedCircuit`]: a circuit compiled once into fused blocks, CNOTs and other ops
//! ([`super::layout`]), and run on a batch in cache-resident chunks, each chunk through
//! [`super::sweep`]: the states, `<Z_q>`, and the VJP of `<Z_q>` (from scratch, or from the
//! final states a forward pass kept). Chunks run on rayon threads above a work threshold and
//! their partial sums are combined in chunk order, so results do not depend on the thread
//! count.

use super::block::FusedBlock;
use super::layout::{Layout, Step, fuse};
use super::one_sample::{self, Blocking, Fold, Passes, takes_amplitude_layout};
use super::options::{CnotFolding, EngineOptions};
use super::plan::{KeyCache, Plan};
use super::state_pool::StatePool;
use super::sweep::{ChunkGrads, backward_chunk, forward_chunk};
use crate::grad::{Wanted, ZVjp};
use crate::ir::circuit::{Bound, Circuit};
use crate::ir::error::CircuitError;
use crate::ir::observable;
use crate::kernels::Parallelism;
use qsac_autodiff::{Concrete, OverScalar, Scalar, StateBatch};
use rayon::prelude::*;
use std::marker::PhantomData;
use std::sync::Arc;

/// The final states of a batch, as the chunks [`FusedCircuit`] simulated them (padding lanes
/// included), kept by [`FusedCircuit::z_expectations_keep`] for [`FusedCircuit::vjp_z_from`].
pub struct FinalStates<T: Scalar> {
    pub(super) batch: usize,
    pub(super) chunks: Vec<StateBatch<T>>,
}

/// A [`Circuit`] compiled into fused blocks, CNOT swaps and plain ops, run in cache-resident
/// batch chunks. Build it once per circuit ([`FusedCircuit::new`]) and keep it: it serves any
/// parameters and batch, and holds no parameters itself.
pub struct FusedCircuit {
    pub(super) circ: Circuit,
    pub(super) steps: Vec<Step>,
    pub(super) layout: Arc<Layout>,
    /// The layout rule, chunk size and tile size ([`EngineOptions`]).
    pub(super) options: EngineOptions,
    /// Large one-sample states a call is done with, for the next call ([`StatePool`]).
    pub(super) states: StatePool,
}

/// Samples per chunk for `n_qubits` and `T`: about 32 KiB per state, so that the chunk stays
/// in L1 (48 KiB here) through the whole circuit while the lane-blocked cores
/// ([`super::lane_passes::rot2_lanes`]) sweep its row pairs one register block at a time; at least
/// one 512-bit register block (16 samples in f32). Measured on the re-uploading ansatz (f32,
/// batch 256, one core): 8 qubits ran fastest at 16 samples, 6 qubits at 64, 8 qubits in f64
/// at 8.
/// [`EngineOptions::chunk`] overrides it for tuning.
fn chunk_size<T: Scalar>(n_qubits: usize, batch: usize, chunk: Option<usize>) -> usize {
    if let Some(c) = chunk {
        return c.max(1);
    }
    let bytes = (1usize << n_qubits) * 2 * std::mem::size_of::<T>();
    let block = 64 / std::mem::size_of::<T>();
    let c = (32 * 1024 / bytes).clamp(block, 256);
    let c = 1 << c.ilog2();
    c.min(batch.next_power_of_two())
}

/// Real flops of one dense apply of an `arity`-qubit gate over `batch` samples of a `dim`-row
/// state: a 2x2 on one amplitude pair is 28 (4 complex multiplies of 6, 2 complex adds of 2), a
/// 4x4 on a group of four is 4 x (4 x 6 + 3 x 2) = 120.
fn apply_flops(arity: usize, dim: f64, batch: f64) -> f64 {
    match arity {
        1 => 28.0 * dim / 2.0 * batch,
        _ => 120.0 * dim / 4.0 * batch,
    }
}

impl FusedCircuit {
    /// Compile `circ`: fuse every maximal run of one-qubit ops on each wire into a block
    /// (`layout::fuse`) and work out the layout of the steps. Done once per
    /// circuit; the result serves any parameters and batch.
    pub fn new(circ: &Circuit) -> Self {
        let steps = fuse(circ);
        let layout = Arc::new(Layout::new(circ.n_qubits(), &steps));
        FusedCircuit {
            circ: circ.clone(),
            steps,
            layout,
            options: EngineOptions::default(),
            states: StatePool::default(),
        }
    }

    /// Free the large states (from 23 qubits in f32 and 22 in f64, at most two: a
    /// gradient's state and adjoint) that calls keep for the next call, so that it need not
    /// have new memory faulted in and zeroed.
    pub fn release_states(&self) {
        self.states.clear();
    }

    /// Bytes of the states kept for the next call ([`FusedCircuit::release_states`]).
    pub fn kept_state_bytes(&self) -> usize {
        self.states.bytes()
    }

    /// This circuit run with `options` (layout rule, chunk size, tile size) instead of the
    /// defaults.
    pub fn with_options(mut self, options: EngineOptions) -> Self {
        self.options = options;
        self
    }

    /// The options this circuit runs with.
    pub fn options(&self) -> EngineOptions {
        self.options
    }

    /// Whether a call on `batch` samples runs in the amplitude layout ([`super::one_sample`])
    /// rather than in batch chunks.
    pub(super) fn amplitude_layout<T: Scalar>(&self, batch: usize) -> bool {
        takes_amplitude_layout::<T>(self.circ.n_qubits(), batch, self.options.amplitude_layout)
    }

    /// The circuit this was compiled from.
    pub fn circuit(&self) -> &Circuit {
        &self.circ
    }

    /// The fused blocks in application order (for inspection and for tape nodes).
    pub fn blocks(&self) -> impl Iterator<Item = &FusedBlock> {
        self.steps.iter().filter_map(|s| match s {
            Step::Block(b) => Some(b),
            _ => None,
        })
    }

    /// Real flops of one forward pass over `batch` samples (state work only), counted as:
    /// a dense 2x2 on one amplitude pair of one sample = 28 (4 complex multiplies of 6 and 2
    /// complex adds of 2); CNOT swaps = 0; other ops by their kernels' dense count
    /// (1q: 28 per pair, 2q: 4x4 dense = 4 x (4 x 6 + 3 x 2) = 120 per group of 4).
    pub fn forward_flops(&self, batch: usize) -> f64 {
        let dim = (1u64 << self.circ.n_qubits()) as f64;
        let b = batch as f64;
        self.steps
            .iter()
            .map(|s| match s {
                Step::Block(_) => apply_flops(1, dim, b),
                Step::Cx { .. } => 0.0,
                Step::Op(i) => apply_flops(self.circ.ops()[*i].gate.arity(), dim, b),
            })
            .sum()
    }

    /// Real flops of one backward sweep with [`Wanted::All`]: per block and pair 28 x 2
    /// (uncompute ψ and λ) + 24 (accumulate `R`'s anti-Hermitian part: 12 FMAs); other ops:
    /// two uncomputes and one contraction per angle (same count as their apply), ignoring the
    /// `O(samples)` 2x2 algebra per slot.
    pub fn backward_flops(&self, batch: usize) -> f64 {
        let dim = (1u64 << self.circ.n_qubits()) as f64;
        let b = batch as f64;
        self.steps
            .iter()
            .map(|s| match s {
                Step::Block(_) => 80.0 * dim / 2.0 * b,
                Step::Cx { .. } => 0.0,
                Step::Op(i) => {
                    let op = &self.circ.ops()[*i];
                    apply_flops(op.gate.arity(), dim, b) * (2 + op.gate.n_angles()) as f64
                }
            })
            .sum()
    }

    /// The work of one pass, compared with [`Parallelism`]'s threshold: amplitudes times
    /// steps, so that a deep circuit at batch 32 (two chunks of 16) runs on two threads while
    /// a batch-1 action stays on one.
    fn work(&self, batch: usize) -> usize {
        (batch << self.circ.n_qubits()) * self.steps.len().max(1)
    }

    pub(super) fn chunks<T: Scalar>(&self, batch: usize) -> (usize, usize) {
        let c = chunk_size::<T>(self.circ.n_qubits(), batch, self.options.chunk);
        (c, batch.div_ceil(c))
    }

    /// Chunk-local sample-major inputs (padding lanes: 0).
    fn chunk_inputs<T: Scalar>(&self, inputs: &[T], batch: usize, b0: usize, c: usize) -> Vec<T> {
        let ni = self.circ.n_inputs();
        let mut v = vec![T::zero(); c * ni];
        let valid = c.min(batch - b0);
        v[..valid * ni].copy_from_slice(&inputs[b0 * ni..(b0 + valid) * ni]);
        v
    }

    /// The final states of chunk `ci` (samples `ci * c ..`, padded to `c`).
    fn simulate_chunk<T: Scalar>(
        &self,
        plan: &Plan<T>,
        inputs: &[T],
        batch: usize,
        ci: usize,
        c: usize,
    ) -> StateBatch<T> {
        let mut s = StateBatch::zeros(self.circ.n_qubits(), c);
        let chunk = self.chunk_inputs(inputs, batch, ci * c, c);
        let mut cache = KeyCache::new(chunk, self.circ.n_inputs(), c);
        forward_chunk(&self.circ, plan, &mut cache, &mut s);
        s
    }

    /// The final states (same values as [`crate::engines::reference::simulate::forward`] up to
    /// rounding).
    pub fn forward<T: Scalar>(
        &self,
        params: &[T],
        inputs: &[T],
        batch: usize,
        par: Parallelism,
    ) -> Result<StateBatch<T>, CircuitError> {
        let out = self.forward_compiled(T::concrete::<Args>((params, inputs)), batch, par);
        T::from_concrete::<StatesOut>(out)
    }

    fn forward_at<T: Scalar>(
        &self,
        params: &[T],
        inputs: &[T],
        batch: usize,
        par: Parallelism,
    ) -> Result<StateBatch<T>, CircuitError> {
        self.circ.check_args(params, inputs, batch)?;
        let n = self.circ.n_qubits();
        if self.amplitude_layout::<T>(batch) {
            return Ok(self.forward_amplitudes(params, inputs, batch, par));
        }
        let (c, nc) = self.chunks::<T>(batch);
        let plan = Plan::new(&self.steps, &self.layout, params);
        let run = |ci: usize| self.simulate_chunk(&plan, inputs, batch, ci, c);
        let parts = map_chunks(nc, par, self.work(batch), run);
        let mut out = StateBatch::zeros(n, batch);
        for (ci, s) in parts.into_iter().enumerate() {
            let b0 = ci * c;
            let valid = c.min(batch - b0);
            for k in 0..out.dim() {
                out.re[k * batch + b0..k * batch + b0 + valid]
                    .copy_from_slice(&s.re[k * c..k * c + valid]);
                out.im[k * batch + b0..k * batch + b0 + valid]
                    .copy_from_slice(&s.im[k * c..k * c + valid]);
            }
        }
        Ok(out)
    }

    /// `<Z_q>` per sample and qubit (`[b * n_qubits + q]`), without materialising the batch.
    pub fn z_expectations<T: Scalar>(
        &self,
        params: &[T],
        inputs: &[T],
        batch: usize,
        par: Parallelism,
    ) -> Result<Vec<T>, CircuitError> {
        self.z_expectations_inner(params, inputs, batch, par, false)
            .map(|(z, _)| z)
    }

    /// [`FusedCircuit::z_expectations`] that also keeps the final states, chunk by chunk, so
    /// that [`FusedCircuit::vjp_z_from`] can start the backward sweep without simulating the
    /// circuit again (one state of memory, whatever the depth).
    pub fn z_expectations_keep<T: Scalar>(
        &self,
        params: &[T],
        inputs: &[T],
        batch: usize,
        par: Parallelism,
    ) -> Result<(Vec<T>, FinalStates<T>), CircuitError> {
        self.z_expectations_inner(params, inputs, batch, par, true)
            .map(|(z, s)| (z, FinalStates { batch, chunks: s }))
    }

    fn z_expectations_inner<T: Scalar>(
        &self,
        params: &[T],
        inputs: &[T],
        batch: usize,
        par: Parallelism,
        keep: bool,
    ) -> Result<(Vec<T>, Vec<StateBatch<T>>), CircuitError> {
        let args = T::concrete::<Args>((params, inputs));
        T::from_concrete::<ZOut>(self.z_expectations_compiled(args, batch, par, keep))
    }

    fn z_expectations_at<T: Scalar>(
        &self,
        params: &[T],
        inputs: &[T],
        batch: usize,
        par: Parallelism,
        keep: bool,
    ) -> Result<(Vec<T>, Vec<StateBatch<T>>), CircuitError> {
        self.circ.check_args(params, inputs, batch)?;
        let n = self.circ.n_qubits();
        if self.amplitude_layout::<T>(batch) {
            return Ok(self.z_amplitudes(params, inputs, batch, par, keep));
        }
        let (c, nc) = self.chunks::<T>(batch);
        let plan = Plan::new(&self.steps, &self.layout, params);
        let run = |ci: usize| {
            let s = self.simulate_chunk(&plan, inputs, batch, ci, c);
            let z = observable::expect_z(&s);
            (z, keep.then_some(s))
        };
        let parts = map_chunks(nc, par, self.work(batch), run);
        let mut z = Vec::with_capacity(batch * n);
        let mut states = Vec::with_capacity(if keep { nc } else { 0 });
        for (ci, (p, s)) in parts.into_iter().enumerate() {
            let valid = c.min(batch - ci * c);
            z.extend_from_slice(&p[..valid * n]);
            states.extend(s);
        }
        Ok((z, states))
    }

    /// The VJP of the `<Z_q>` readout (see [`crate::engines::reference::adjoint::vjp_z`]): one chunked
    /// forward and one fused backward sweep.
    pub fn vjp_z<T: Scalar>(
        &self,
        params: &[T],
        inputs: &[T],
        batch: usize,
        g: &[T],
        par: Parallelism,
    ) -> Result<ZVjp<T>, CircuitError> {
        self.check_vjp_args(params, inputs, batch, g)?;
        self.vjp_z_inner(Bound::new(params, inputs, batch), g, par, None, Wanted::All)
    }

    /// [`FusedCircuit::vjp_z`] from the final states of [`FusedCircuit::z_expectations_keep`]
    /// with the same `params`, `inputs` and `batch`: the backward sweep only, for the
    /// gradients `wanted` asks for.
    pub fn vjp_z_from<T: Scalar>(
        &self,
        params: &[T],
        inputs: &[T],
        g: &[T],
        states: FinalStates<T>,
        par: Parallelism,
        wanted: Wanted,
    ) -> Result<ZVjp<T>, CircuitError> {
        let batch = states.batch;
        let n = self.circ.n_qubits();
        if self.amplitude_layout::<T>(batch) {
            // The amplitude layout keeps one state per sample.
            let fits = states.chunks.len() == batch
                && states
                    .chunks
                    .iter()
                    .all(|s| s.batch == 1 && s.n_qubits == n);
            if !fits {
                return Err(CircuitError::UpstreamShape {
                    expected: batch,
                    got: states.chunks.iter().map(|s| s.batch).sum(),
                });
            }
            self.check_vjp_args(params, inputs, batch, g)?;
            let kept = Some(states.chunks);
            return self.vjp_z_inner(Bound::new(params, inputs, batch), g, par, kept, wanted);
        }
        let (c, nc) = self.chunks::<T>(batch);
        let fits = states.chunks.len() == nc
            && states
                .chunks
                .iter()
                .all(|s| s.batch == c && s.n_qubits == self.circ.n_qubits());
        if !fits {
            return Err(CircuitError::UpstreamShape {
                expected: nc * c,
                got: states.chunks.iter().map(|s| s.batch).sum(),
            });
        }
        self.check_vjp_args(params, inputs, batch, g)?;
        let live: Vec<usize> = (0..batch)
            .filter(|&b| g[b * n..(b + 1) * n].iter().any(|v| *v != T::zero()))
            .collect();
        if 4 * live.len() > 3 * batch {
            let kept = Some(states.chunks);
            return self.vjp_z_inner(Bound::new(params, inputs, batch), g, par, kept, wanted);
        }
        self.vjp_z_live(
            Bound::new(params, inputs, batch),
            g,
            &states,
            &live,
            par,
            wanted,
        )
    }

    /// [`FusedCircuit::vjp_z_from`] when at least a quarter of the samples have a zero
    /// upstream gradient row (a caller that routes each sample's gradient to one of several
    /// circuits leaves the others' rows zero): sweep back only the `live` samples, their kept
    /// states gathered into a compact batch. The others contribute nothing; their `z` comes
    /// from the kept states.
    fn vjp_z_live<T: Scalar>(
        &self,
        args: Bound<'_, T>,
        g: &[T],
        states: &FinalStates<T>,
        live: &[usize],
        par: Parallelism,
        wanted: Wanted,
    ) -> Result<ZVjp<T>, CircuitError> {
        let Bound {
            params,
            inputs,
            batch,
        } = args;
        let (n, ni) = (self.circ.n_qubits(), self.circ.n_inputs());
        let c = states.chunks[0].batch;
        let mut z = Vec::with_capacity(batch * n);
        for (ci, s) in states.chunks.iter().enumerate() {
            let valid = c.min(batch - ci * c);
            z.extend_from_slice(&observable::expect_z(s)[..valid * n]);
        }
        let mut d_inputs = vec![T::zero(); batch * ni];
        if live.is_empty() {
            let d_params = vec![T::zero(); wanted.params_len(self.circ.n_params())];
            return Ok(ZVjp {
                z,
                d_params,
                d_inputs,
            });
        }
        let nl = live.len();
        let (lc, nlc) = self.chunks::<T>(nl);
        let mut kept: Vec<StateBatch<T>> = (0..nlc).map(|_| StateBatch::zeros(n, lc)).collect();
        for (j, &b) in live.iter().enumerate() {
            let (dst, l) = (&mut kept[j / lc], j % lc);
            let (src, sl) = (&states.chunks[b / c], b % c);
            for k in 0..1usize << n {
                dst.re[k * lc + l] = src.re[k * c + sl];
                dst.im[k * lc + l] = src.im[k * c + sl];
            }
        }
        let rows = |v: &[T], w: usize| -> Vec<T> {
            live.iter()
                .flat_map(|&b| v[b * w..(b + 1) * w].iter().copied())
                .collect()
        };
        let (gl, il) = (rows(g, n), rows(inputs, ni));
        let part = self.vjp_z_inner(Bound::new(params, &il, nl), &gl, par, Some(kept), wanted)?;
        for (j, &b) in live.iter().enumerate() {
            d_inputs[b * ni..(b + 1) * ni].copy_from_slice(&part.d_inputs[j * ni..(j + 1) * ni]);
        }
        Ok(ZVjp {
            z,
            d_params: part.d_params,
            d_inputs,
        })
    }

    /// The argument checks of [`FusedCircuit::vjp_z`]; `vjp_z_inner` takes checked arguments.
    fn check_vjp_args<T: Scalar>(
        &self,
        params: &[T],
        inputs: &[T],
        batch: usize,
        g: &[T],
    ) -> Result<(), CircuitError> {
        let n = self.circ.n_qubits();
        if g.len() != batch * n {
            return Err(CircuitError::UpstreamShape {
                expected: batch * n,
                got: g.len(),
            });
        }
        self.circ.check_args(params, inputs, batch)
    }

    fn vjp_z_inner<T: Scalar>(
        &self,
        args: Bound<'_, T>,
        g: &[T],
        par: Parallelism,
        states: Option<Vec<StateBatch<T>>>,
        wanted: Wanted,
    ) -> Result<ZVjp<T>, CircuitError> {
        let args = T::concrete::<VjpArgs>((args, g, states));
        T::from_concrete::<VjpOut>(self.vjp_z_compiled(args, par, wanted))
    }

    fn vjp_z_at<T: Scalar>(
        &self,
        args: Bound<'_, T>,
        g: &[T],
        par: Parallelism,
        states: Option<Vec<StateBatch<T>>>,
        wanted: Wanted,
    ) -> Result<ZVjp<T>, CircuitError> {
        let Bound {
            params,
            inputs,
            batch,
        } = args;
        let n = self.circ.n_qubits();
        // (Kept states of chunks of several samples, from the compacted sweep, stay on the
        // chunks.)
        let per_sample = states
            .as_ref()
            .is_none_or(|v| v.iter().all(|s| s.batch == 1));
        if self.amplitude_layout::<T>(batch) && per_sample {
            return Ok(self.vjp_amplitudes(args, g, par, states, wanted));
        }
        let (np, ni) = (self.circ.n_params(), self.circ.n_inputs());
        let (c, nc) = self.chunks::<T>(batch);
        let plan = Plan::with_walk(&self.steps, &self.layout, params);
        let run = |ci: usize, kept: Option<StateBatch<T>>| {
            let b0 = ci * c;
            let valid = c.min(batch - b0);
            let mut cache = KeyCache::new(self.chunk_inputs(inputs, batch, b0, c), ni, c);
            let mut cg = vec![T::zero(); c * n];
            cg[..valid * n].copy_from_slice(&g[b0 * n..(b0 + valid) * n]);
            let psi = kept.unwrap_or_else(|| {
                let mut psi = StateBatch::zeros(n, c);
                forward_chunk(&self.circ, &plan, &mut cache, &mut psi);
                psi
            });
            let mut dp = vec![T::zero(); np];
            let mut di = vec![T::zero(); c * ni];
            let z = observable::expect_z(&psi);
            let lam = observable::apply_weighted_z(&psi, &cg);
            let mut grads = ChunkGrads {
                params: &mut dp,
                inputs: &mut di,
                n_inputs: ni,
            };
            backward_chunk(&self.circ, &plan, &mut cache, psi, lam, wanted, &mut grads);
            (z, dp, di)
        };
        let items: Vec<Option<StateBatch<T>>> = match states {
            Some(v) => v.into_iter().map(Some).collect(),
            None => (0..nc).map(|_| None).collect(),
        };
        let parts = map_items(items, par, self.work(batch), run);
        let mut z = Vec::with_capacity(batch * n);
        let mut d_params = vec![T::zero(); np];
        let mut d_inputs = Vec::with_capacity(batch * ni);
        for (ci, (pz, pdp, pdi)) in parts.into_iter().enumerate() {
            let valid = c.min(batch - ci * c);
            z.extend_from_slice(&pz[..valid * n]);
            d_inputs.extend_from_slice(&pdi[..valid * ni]);
            for (a, v) in d_params.iter_mut().zip(pdp) {
                *a += v;
            }
        }
        d_params.truncate(wanted.params_len(np));
        Ok(ZVjp {
            z,
            d_params,
            d_inputs,
        })
    }
}

// The entry points compiled here once. The passes are generic over the scalar, and an
// optimised build compiles a generic function again in every crate that instantiates it:
// qsac, its unit and integration tests, each example and the Python module each compiled the
// whole engine again. These three are not generic (their arguments and results go through
// [`Concrete`]), so the engine under them is compiled for `f32` and `f64` in this crate only;
// the generic methods above are a conversion and a call.

/// `(params, inputs)`.
struct Args<'a>(PhantomData<&'a ()>);
impl<'a> OverScalar for Args<'a> {
    type Of<T: Scalar> = (&'a [T], &'a [T]);
}

/// [`FusedCircuit::forward`]'s result.
struct StatesOut;
impl OverScalar for StatesOut {
    type Of<T: Scalar> = Result<StateBatch<T>, CircuitError>;
}

/// `<Z_q>` and the kept states.
struct ZOut;
impl OverScalar for ZOut {
    type Of<T: Scalar> = Result<(Vec<T>, Vec<StateBatch<T>>), CircuitError>;
}

/// A VJP's arguments, upstream gradient and kept states.
struct VjpArgs<'a>(PhantomData<&'a ()>);
impl<'a> OverScalar for VjpArgs<'a> {
    type Of<T: Scalar> = (Bound<'a, T>, &'a [T], Option<Vec<StateBatch<T>>>);
}

/// A VJP's result.
struct VjpOut;
impl OverScalar for VjpOut {
    type Of<T: Scalar> = Result<ZVjp<T>, CircuitError>;
}

impl FusedCircuit {
    #[inline(never)]
    fn forward_compiled(
        &self,
        args: Concrete<Args<'_>>,
        batch: usize,
        par: Parallelism,
    ) -> Concrete<StatesOut> {
        match args {
            Concrete::F32((p, i)) => Concrete::F32(self.forward_at(p, i, batch, par)),
            Concrete::F64((p, i)) => Concrete::F64(self.forward_at(p, i, batch, par)),
        }
    }

    #[inline(never)]
    fn z_expectations_compiled(
        &self,
        args: Concrete<Args<'_>>,
        batch: usize,
        par: Parallelism,
        keep: bool,
    ) -> Concrete<ZOut> {
        match args {
            Concrete::F32((p, i)) => Concrete::F32(self.z_expectations_at(p, i, batch, par, keep)),
            Concrete::F64((p, i)) => Concrete::F64(self.z_expectations_at(p, i, batch, par, keep)),
        }
    }

    #[inline(never)]
    fn vjp_z_compiled(
        &self,
        args: Concrete<VjpArgs<'_>>,
        par: Parallelism,
        wanted: Wanted,
    ) -> Concrete<VjpOut> {
        match args {
            Concrete::F32((a, g, s)) => Concrete::F32(self.vjp_z_at(a, g, par, s, wanted)),
            Concrete::F64((a, g, s)) => Concrete::F64(self.vjp_z_at(a, g, par, s, wanted)),
        }
    }
}

/// The amplitude layout (`one_sample.rs`): one sample at a time, each through tiled passes.
impl FusedCircuit {
    /// The passes of one call (`plan` with or without the walk's rotations).
    pub(super) fn passes<'a, T: Scalar>(
        &'a self,
        plan: &'a Plan<T>,
        par: Parallelism,
    ) -> Passes<'a, T> {
        let mut passes = Passes::new(
            &self.circ,
            &self.steps,
            plan,
            Blocking::for_type::<T>(self.options.tile_bits, self.circ.n_qubits()),
            par,
        );
        if self.options.cnot_folding == CnotFolding::Off {
            passes.fold = Fold::Never;
        }
        passes
    }

    /// Full passes over one sample's state in a forward pass of the amplitude layout (its
    /// groups; the small-state path makes one per step).
    pub fn large_state_passes<T: Scalar>(&self) -> usize {
        let params = vec![T::zero(); self.circ.n_params()];
        let plan = Plan::new(&self.steps, &self.layout, &params);
        self.passes(&plan, Parallelism::Serial).groups.len()
    }

    fn forward_amplitudes<T: Scalar>(
        &self,
        params: &[T],
        inputs: &[T],
        batch: usize,
        par: Parallelism,
    ) -> StateBatch<T> {
        let ni = self.circ.n_inputs();
        let plan = Plan::new(&self.steps, &self.layout, params);
        let passes = self.passes(&plan, par);
        if batch == 1 {
            return passes.forward(&inputs[..ni]);
        }
        let n = self.circ.n_qubits();
        let mut out = StateBatch::zeros(n, batch);
        let mut s = self.states.take(n);
        for b in 0..batch {
            passes.forward_into(&inputs[b * ni..(b + 1) * ni], &mut s);
            for (k, (r, i)) in s.re.iter().zip(&s.im).enumerate() {
                out.re[k * batch + b] = *r;
                out.im[k * batch + b] = *i;
            }
        }
        self.states.give(s);
        out
    }

    /// `<Z_q>` per sample and, with `keep`, each sample's final state (batch 1).
    fn z_amplitudes<T: Scalar>(
        &self,
        params: &[T],
        inputs: &[T],
        batch: usize,
        par: Parallelism,
        keep: bool,
    ) -> (Vec<T>, Vec<StateBatch<T>>) {
        let ni = self.circ.n_inputs();
        let plan = Plan::new(&self.steps, &self.layout, params);
        let passes = self.passes(&plan, par);
        let n = self.circ.n_qubits();
        let (mut z, mut kept) = (Vec::new(), Vec::new());
        for b in 0..batch {
            // A kept state comes back to the pool from `vjp_amplitudes`.
            let mut s = self.states.take(n);
            passes.forward_into(&inputs[b * ni..(b + 1) * ni], &mut s);
            z.extend(one_sample::expect_z(&s, passes.threads));
            if keep {
                kept.push(s);
            } else {
                self.states.give(s);
            }
        }
        (z, kept)
    }

    /// The VJP of `<Z_q>`, sample after sample: `d_params` summed in sample order.
    fn vjp_amplitudes<T: Scalar>(
        &self,
        args: Bound<'_, T>,
        g: &[T],
        par: Parallelism,
        states: Option<Vec<StateBatch<T>>>,
        wanted: Wanted,
    ) -> ZVjp<T> {
        let Bound {
            params,
            inputs,
            batch,
        } = args;
        let (n, np, ni) = (
            self.circ.n_qubits(),
            self.circ.n_params(),
            self.circ.n_inputs(),
        );
        let plan = Plan::with_walk(&self.steps, &self.layout, params);
        let passes = self.passes(&plan, par);
        let mut kept = states.map(|v| v.into_iter());
        let mut z = Vec::with_capacity(batch * n);
        let mut d_params = vec![T::zero(); np];
        let mut d_inputs = vec![T::zero(); batch * ni];
        let mut lam = self.states.take(n);
        for b in 0..batch {
            let row = &inputs[b * ni..(b + 1) * ni];
            let mut psi = match kept.as_mut() {
                Some(it) => it.next().expect("one kept state per sample"),
                None => {
                    let mut psi = self.states.take(n);
                    passes.forward_into(row, &mut psi);
                    psi
                }
            };
            z.extend(one_sample::expect_z(&psi, passes.threads));
            let gb = &g[b * n..(b + 1) * n];
            // A zero upstream row contributes nothing.
            if gb.iter().any(|v| *v != T::zero()) {
                one_sample::weighted_z(&psi, gb, passes.threads, &mut lam);
                let di = &mut d_inputs[b * ni..(b + 1) * ni];
                passes.backward(row, &mut psi, &mut lam, &mut d_params, di);
            }
            self.states.give(psi);
        }
        self.states.give(lam);
        d_params.truncate(wanted.params_len(np));
        ZVjp {
            z,
            d_params,
            d_inputs,
        }
    }
}

/// Run `f(index, item)` for every item (one per chunk), on rayon threads when `par` allows
/// and the work (`elems`, see [`FusedCircuit::work`]) is above its threshold; results in
/// item order.
fn map_items<I: Send, R: Send>(
    items: Vec<I>,
    par: Parallelism,
    elems: usize,
    f: impl Fn(usize, I) -> R + Sync + Send,
) -> Vec<R> {
    match par {
        Parallelism::Rayon { min_elems } if items.len() > 1 && elems >= min_elems => items
            .into_par_iter()
            .enumerate()
            .map(|(i, x)| f(i, x))
            .collect(),
        _ => items
            .into_iter()
            .enumerate()
            .map(|(i, x)| f(i, x))
            .collect(),
    }
}

/// Run `f(chunk)` for every chunk, on rayon threads when `par` allows and the work
/// (`elems`, see [`FusedCircuit::work`]) is above its threshold; results in chunk order.
fn map_chunks<R: Send>(
    nc: usize,
    par: Parallelism,
    elems: usize,
    f: impl Fn(usize) -> R + Sync + Send,
) -> Vec<R> {
    match par {
        Parallelism::Rayon { min_elems } if nc > 1 && elems >= min_elems => {
            (0..nc).into_par_iter().map(f).collect()
        }
        _ => (0..nc).map(f).collect(),
    }
}

#[cfg(test)]
mod tests {
    //! The compiled engine against the per-gate reference, on seeded random circuits over
    //! every gate (constants, reused parameters and input angles), batch sizes that cross
    //! chunk boundaries, serial and threaded.
    use super::super::plan::Plan;
    use super::*;
    use crate::engines::reference::{adjoint, simulate};
    use crate::ir::circuit::Angle;
    use crate::ir::gate::Gate;
    use crate::tests::{max_diff, random_circuit, vals};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// `fc`'s forward and VJP on random arguments (4 params, 3 inputs per sample) against the
    /// per-gate path; returns the arguments and the fused VJP.
    #[allow(clippy::type_complexity)]
    fn check_against_per_gate(
        rng: &mut ChaCha8Rng,
        fc: &FusedCircuit,
        batch: usize,
    ) -> (Vec<f64>, Vec<f64>, Vec<f64>, ZVjp<f64>) {
        let circ = fc.circuit();
        let n = circ.n_qubits();
        let params = vals(rng, 4);
        let inputs = vals(rng, batch * 3);
        let g = vals(rng, batch * n);
        let want = simulate::forward(circ, &params, &inputs, batch, Parallelism::Serial).unwrap();
        let got = fc
            .forward(&params, &inputs, batch, Parallelism::Serial)
            .unwrap();
        // Same unitary, different rounding order: |Δ| ~ depth * ε.
        assert!(got.max_abs_diff(&want) < 1e-12, "n={n}");
        let v0 = adjoint::vjp_z(circ, &params, &inputs, batch, &g, Parallelism::Serial).unwrap();
        let v1 = fc
            .vjp_z(&params, &inputs, batch, &g, Parallelism::Serial)
            .unwrap();
        assert!(max_diff(&v1.z, &v0.z) < 1e-12);
        assert!(max_diff(&v1.d_params, &v0.d_params) < 1e-10, "n={n}");
        assert!(max_diff(&v1.d_inputs, &v0.d_inputs) < 1e-10, "n={n}");
        (params, inputs, g, v1)
    }

    #[test]
    fn fused_forward_and_vjp_match_the_per_gate_path() {
        let mut rng = ChaCha8Rng::seed_from_u64(71);
        for (n, n_ops, batch) in [(1, 12, 1), (2, 20, 3), (3, 40, 9), (4, 60, 70), (5, 50, 33)] {
            let circ = random_circuit(&mut rng, n, n_ops, 4, 3);
            let fc = FusedCircuit::new(&circ);
            let (params, inputs, g, v1) = check_against_per_gate(&mut rng, &fc, batch);
            assert!(v1.d_params.iter().any(|x| x.abs() > 1e-3));
            // Threads over chunks change nothing, bit for bit.
            let v2 = fc
                .vjp_z(
                    &params,
                    &inputs,
                    batch,
                    &g,
                    Parallelism::Rayon { min_elems: 0 },
                )
                .unwrap();
            assert_eq!(v1, v2);
            // Starting backward from the kept final states changes nothing either.
            let (z, kept) = fc
                .z_expectations_keep(&params, &inputs, batch, Parallelism::Serial)
                .unwrap();
            assert_eq!(z, v1.z);
            let v3 = fc
                .vjp_z_from(&params, &inputs, &g, kept, Parallelism::Serial, Wanted::All)
                .unwrap();
            assert_eq!(v1, v3);
        }
    }

    #[test]
    fn skipping_the_zero_pairs_from_the_start_changes_no_bit() {
        // The forward pass sweeps only the pairs that can hold a nonzero amplitude while the
        // state is still near |0..0> (`BlockLayout::live_pairs`); every other pair is 0 and
        // stays 0, so the states must equal those of sweeping every pair, bit for bit.
        let mut rng = ChaCha8Rng::seed_from_u64(77);
        let reupload = crate::ir::templates::reuploading(4, 3);
        let mut circuits = vec![reupload.clone()];
        for (n, n_ops) in [(2, 20), (3, 40), (5, 50)] {
            circuits.push(random_circuit(&mut rng, n, n_ops, 4, 3));
        }
        for circ in &circuits {
            let fc = FusedCircuit::new(circ);
            let mut every = FusedCircuit::new(circ);
            let layout = std::sync::Arc::get_mut(&mut every.layout).expect("not shared yet");
            for bl in layout.blocks.iter_mut().flatten() {
                bl.live_pairs = None;
            }
            let batch = 21;
            let params = vals(&mut rng, circ.n_params());
            let inputs = vals(&mut rng, batch * circ.n_inputs());
            let par = Parallelism::Serial;
            let got = fc.forward(&params, &inputs, batch, par).unwrap();
            let want = every.forward(&params, &inputs, batch, par).unwrap();
            assert_eq!(got, want);
            let p32: Vec<f32> = params.iter().map(|&v| v as f32).collect();
            let i32: Vec<f32> = inputs.iter().map(|&v| v as f32).collect();
            let got = fc.forward(&p32, &i32, batch, par).unwrap();
            let want = every.forward(&p32, &i32, batch, par).unwrap();
            assert_eq!(got, want);
        }
        // The re-uploading ansatz's first layer starts from |0..0>: its blocks sweep 1, 2, 4
        // and 8 of a 4-qubit state's 8 pairs, and the blocks after it every pair.
        let fc = FusedCircuit::new(&reupload);
        let swept: Vec<usize> = fc
            .layout
            .blocks
            .iter()
            .flatten()
            .map(|bl| bl.forward_pairs().len())
            .collect();
        assert_eq!(swept[..4], [1, 2, 4, 8]);
        assert!(swept[4..].iter().all(|&k| k == 8));
    }

    #[test]
    fn inputs_only_sweep_gives_the_full_sweeps_input_gradients() {
        let mut rng = ChaCha8Rng::seed_from_u64(76);
        let p = Angle::Param;
        let x = Angle::Input;
        // Blocks whose input is the first constituent's (probed: RX, RY, RZ), later in the
        // block or twice (swept with R), or absent (only uncomputed).
        let mut own = Circuit::new(3).unwrap();
        own.reserve_params(4);
        own.reserve_inputs(3);
        let ops: [(Gate, &[usize], Vec<Angle>); 12] = [
            (Gate::Ry, &[0], vec![x(0)]),
            (Gate::Rx, &[0], vec![p(0)]),
            (Gate::Rz, &[1], vec![x(1)]),
            (Gate::Rx, &[2], vec![p(1)]),
            (Gate::Ry, &[2], vec![x(2)]),
            (Gate::Cx, &[0, 1], vec![]),
            (Gate::Cx, &[1, 2], vec![]),
            (Gate::Rx, &[0], vec![x(1)]),
            (Gate::Rz, &[1], vec![p(2)]),
            (Gate::Ry, &[1], vec![p(3)]),
            (Gate::Rx, &[2], vec![x(0)]),
            (Gate::Rz, &[2], vec![x(2)]),
        ];
        for (g, w, a) in ops {
            own.push(g, w, &a).unwrap();
        }
        let mut circuits = vec![own, crate::ir::templates::reuploading(4, 3)];
        circuits.extend((0..4).map(|_| random_circuit(&mut rng, 3, 30, 3, 3)));
        let mut probed = 0;
        for (k, circ) in circuits.iter().enumerate() {
            let fc = FusedCircuit::new(circ);
            probed += fc
                .layout
                .blocks
                .iter()
                .flatten()
                .filter(|b| b.probe.is_some())
                .count();
            // Batch 3: the row-by-row cores; 70: register blocks; zero rows: the compacted
            // sweep.
            for (batch, live) in [(3usize, 1usize), (70, 1), (70, 2)] {
                let (np, ni, n) = (circ.n_params(), circ.n_inputs(), circ.n_qubits());
                let params = vals(&mut rng, np);
                let inputs = vals(&mut rng, batch * ni);
                let mut g = vals(&mut rng, batch * n);
                for b in (0..batch).filter(|b| b % live != 0) {
                    g[b * n..(b + 1) * n].fill(0.0);
                }
                let run = |wanted| {
                    let (_, kept) = fc
                        .z_expectations_keep(&params, &inputs, batch, Parallelism::Serial)
                        .unwrap();
                    fc.vjp_z_from(&params, &inputs, &g, kept, Parallelism::Serial, wanted)
                        .unwrap()
                };
                let (all, only) = (run(Wanted::All), run(Wanted::InputsOnly));
                assert_eq!(only.z, all.z);
                assert!(only.d_params.is_empty());
                assert_eq!(all.d_params.len(), np);
                assert_eq!(only.d_inputs.len(), all.d_inputs.len());
                assert!(max_diff(&only.d_inputs, &all.d_inputs) < 1e-12);
                // (A random circuit may have no input that reaches the readout.)
                if k < 2 {
                    assert!(all.d_inputs.iter().any(|v| v.abs() > 1e-3), "circuit {k}");
                }
            }
        }
        // The own circuit probes 4 blocks, the re-uploading one every encoding block.
        assert!(probed >= 4 + 12, "{probed} probed blocks");
    }

    #[test]
    fn zero_upstream_samples_are_skipped_with_the_same_gradients() {
        let mut rng = ChaCha8Rng::seed_from_u64(73);
        let circ = crate::ir::templates::reuploading(4, 3);
        let fc = FusedCircuit::new(&circ);
        // Every other sample, every third, only the first, or none, with a nonzero upstream row:
        // the compacted sweep matches the full one.
        for (batch, live) in [(70usize, 2usize), (70, 70), (37, 0), (40, 3)] {
            let params = vals(&mut rng, circ.n_params());
            let inputs = vals(&mut rng, batch * circ.n_inputs());
            let mut g = vals(&mut rng, batch * 4);
            for b in 0..batch {
                if live == 0 || b % live != 0 {
                    g[b * 4..(b + 1) * 4].fill(0.0);
                }
            }
            let full = fc
                .vjp_z(&params, &inputs, batch, &g, Parallelism::Serial)
                .unwrap();
            let (_, kept) = fc
                .z_expectations_keep(&params, &inputs, batch, Parallelism::Serial)
                .unwrap();
            let part = fc
                .vjp_z_from(&params, &inputs, &g, kept, Parallelism::Serial, Wanted::All)
                .unwrap();
            assert_eq!(part.z, full.z, "batch {batch}, live every {live}");
            assert!(max_diff(&part.d_params, &full.d_params) < 1e-12);
            assert_eq!(part.d_inputs.len(), full.d_inputs.len());
            assert!(max_diff(&part.d_inputs, &full.d_inputs) < 1e-12);
            if live == 2 {
                assert!(part.d_params.iter().any(|x| x.abs() > 1e-3));
            }
        }
    }

    #[test]
    fn fused_paper_circuits_f32_close_to_f64_reference() {
        let mut rng = ChaCha8Rng::seed_from_u64(72);
        let (n, batch) = (6, 40);
        let circ = crate::ir::templates::reuploading(n, 5);
        let params = vals(&mut rng, circ.n_params());
        let inputs = vals(&mut rng, batch * n);
        let g = vals(&mut rng, batch * n);
        let f = |x: &[f64]| x.iter().map(|&v| v as f32).collect::<Vec<f32>>();
        let v0 = adjoint::vjp_z(&circ, &params, &inputs, batch, &g, Parallelism::Serial).unwrap();
        let v1 = FusedCircuit::new(&circ)
            .vjp_z(&f(&params), &f(&inputs), batch, &f(&g), Parallelism::Serial)
            .unwrap();
        let up = |x: &[f32]| x.iter().map(|&v| v as f64).collect::<Vec<f64>>();
        // f32 rounding over ~100 gates and sums over 40 samples: a few 1e-5.
        assert!(max_diff(&up(&v1.d_params), &v0.d_params) < 1e-3);
        assert!(max_diff(&up(&v1.d_inputs), &v0.d_inputs) < 1e-4);
        assert!(max_diff(&up(&v1.z), &v0.z) < 1e-5);
    }

    #[test]
    fn cnots_as_relabellings_match_the_per_gate_path() {
        // Only one-qubit gates and CNOTs: the plan relabels rows instead of swapping them.
        let mut rng = ChaCha8Rng::seed_from_u64(73);
        let one_q: Vec<Gate> = Gate::ALL.into_iter().filter(|g| g.arity() == 1).collect();
        for (n, n_ops, batch) in [(2, 30, 3), (3, 60, 5), (5, 120, 17), (7, 150, 9)] {
            let mut circ = Circuit::new(n).unwrap();
            circ.reserve_params(4);
            circ.reserve_inputs(3);
            for _ in 0..n_ops {
                if rng.random_range(0..3) == 0 {
                    let c = rng.random_range(0..n);
                    let t = (c + rng.random_range(1..n)) % n;
                    circ.push(Gate::Cx, &[c, t], &[]).unwrap();
                    continue;
                }
                let g = one_q[rng.random_range(0..one_q.len())];
                let a: Vec<Angle> = (0..g.n_angles())
                    .map(|_| match rng.random_range(0..3) {
                        0 => Angle::Const(rng.random_range(-3.0..3.0)),
                        1 => Angle::Param(rng.random_range(0..4)),
                        _ => Angle::Input(rng.random_range(0..3)),
                    })
                    .collect();
                circ.push(g, &[rng.random_range(0..n)], &a).unwrap();
            }
            let fc = FusedCircuit::new(&circ);
            let plan = Plan::new(&fc.steps, &fc.layout, &[0.0f64; 4]);
            assert!(plan.layout.final_map.is_some(), "n={n}: relabelling in use");
            check_against_per_gate(&mut rng, &fc, batch);
        }
    }
}
