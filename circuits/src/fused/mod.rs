//! Gate fusion and the cache-resident fast path of the simulator and the adjoint VJP.
//!
//! **Fusion.** Every run of consecutive one-qubit ops on a wire (in the paper's ansatz: the
//! encoding `RX(x)` then `RX RY RZ`) becomes one [`FusedBlock`]: one 2x2 matrix per layer
//! (one per sample when an input angle is involved), applied in one pass over the state.
//! CNOTs are not applied at all when every other op is a block: a CNOT permutes basis states
//! linearly over GF(2), so it composes into a row relabelling (`Relabel`) through which the
//! following blocks pair their rows, and the state is put back in order once at the end
//! (measured: 17% off the critic's forward). With other two-qubit gates in the circuit, CNOTs
//! are row swaps and those gates go through [`crate::kernels`].
//!
//! **Gradients from a block.** With `M = U_k ⋯ U_1`, `ψ`/`λ` the state and the adjoint at the
//! block's output and `R = Σ_rest ψ λ^†` (a 2x2 per sample, accumulated in the same pass that
//! uncomputes `ψ ← M^†ψ`, `λ ← M^†λ`), every constituent angle's derivative is
//!
//! `∂E/∂θ_{j,s} = 2 Re <λ| U_k⋯U_{j+1} ∂U_j/∂θ_s U_{j-1}⋯U_1 |M^†ψ> = 2 c Im Tr(G R_j)`,
//!
//! with `dU_j/dθ_s = -i c G U_j` ([`Gate::generator`]), `R_k = R` and
//! `R_{j-1} = U_j^† R_j U_j`. So a block costs one pass over memory in the backward sweep
//! however many angles it holds; the per-angle work is 2x2 algebra per sample. The sweep
//! accumulates only `R`'s anti-Hermitian part (4 reals per sample: `Im Tr(G R)` does not see
//! the Hermitian part), and with the parameters held fixed ([`Wanted::InputsOnly`]) a block
//! whose input drives its first rotation accumulates just that rotation's trace, at the
//! block's input, and a block without inputs only uncomputes. The walk `R_k → R_1` runs on
//! that part in the Pauli basis (`pauli`): 4 reals per sample, a trace is a dot product and a
//! step back a 3x3 rotation.
//!
//! **Per-sample matrices.** A block `V exp(-i c x G)` (the ansatz's: encoding first) is
//! `cos(c x) V + sin(c x) W` per sample with `W = -i V G` evaluated once per call
//! (`RotFactor`); other per-sample blocks multiply their keys' lanes.
//!
//! **Chunks and register blocks.** [`FusedCircuit`] runs the batch in chunks of `C` samples
//! (about 32 KiB of state: 16 samples of the 8-qubit critic in f32) that stay in L1 through
//! the whole circuit, inside `pulp` runtime dispatch (AVX-512 or AVX2+FMA where present).
//! Within a chunk the cores (`rot2_lanes`, `back2_lanes`) take one register block of
//! samples (one vector: 16 f32 under AVX-512) at a time and sweep every row pair with the
//! block's 2x2 coefficients, and in the backward sweep its `R` accumulators, held in
//! registers; the gradient walk and the per-sample block matrices run on the same register
//! blocks. Chunks are independent, so they run on rayon threads above a work threshold;
//! per-chunk partial sums are combined in chunk order, so results do not depend on the thread
//! count. Padding lanes of the last chunk carry zero inputs and zero upstream weights and are
//! dropped. Samples whose upstream gradient is zero (the actor loss's `min(Q1, Q2)` sends each
//! sample to one critic) are left out of the backward sweep.
//!
//! The plain one-op-per-gate path ([`crate::simulate::forward_unfused`],
//! [`crate::adjoint::sweep`]) stays as the reference the tests compare this module to.
//!
//! **Where things are.** This file: the blocks, the circuit and its passes over a chunk.
//! `cores`: the 2x2 lane algebra and the state cores. `pauli`: the gradient walk's algebra.
//! `layout`: what is worked out once per circuit. `plan`: what is evaluated once per call
//! (the blocks' matrices, and for a backward call the constituents' rotations) and per chunk
//! (the keys' lanes).

use crate::adjoint::ZVjp;
use crate::circuit::{Angle, Circuit};
use crate::error::CircuitError;
use crate::gate::{Gate, Matrix};
use crate::kernels::cores::{Coef, Lane, Shared};
use crate::kernels::{self, Parallelism, PreparedGate};
use crate::observable;
use qsac_autodiff::{Scalar, StateBatch};
use rayon::prelude::*;

mod cores;
mod layout;
mod pauli;
mod plan;

use cores::*;
use layout::*;
use pauli::*;
use plan::*;

// ---------------------------------------------------------------------------------------------
// Fused blocks: the public primitive.

/// Where one angle of a fused block's constituent comes from, and where its gradient goes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BlockSlot {
    /// Index of the constituent gate in the block (application order).
    pub gate: usize,
    /// Angle index within that gate.
    pub k: usize,
    pub angle: Angle,
}

/// Consecutive one-qubit gates on one wire, applied as one 2x2 (per sample when an input
/// angle is involved). Constituents are in application order: the block is
/// `M = U_{last} ⋯ U_0`.
#[derive(Clone, Debug, PartialEq)]
pub struct FusedBlock {
    wire: usize,
    gates: Vec<(Gate, Vec<Angle>)>,
}

/// A factor of a block's matrix: a product of consecutive shared constituents, or one
/// per-sample constituent.
enum Factor {
    Shared([f64; 8]),
    Sample(usize),
}

impl FusedBlock {
    /// A block on `wire` of the given one-qubit gates (application order). Errors name the
    /// offending constituent like circuit ops do.
    pub fn new(wire: usize, gates: Vec<(Gate, Vec<Angle>)>) -> Result<Self, CircuitError> {
        for (op, (g, a)) in gates.iter().enumerate() {
            // One wire of its own: only the gate's arity and angle count can be wrong.
            crate::circuit::check_op_shape(op, *g, &[0], 1, a.len())?;
        }
        Ok(FusedBlock { wire, gates })
    }
    pub fn wire(&self) -> usize {
        self.wire
    }
    pub fn gates(&self) -> &[(Gate, Vec<Angle>)] {
        &self.gates
    }
    /// Whether some constituent reads an input feature (then `M` is one matrix per sample).
    pub fn is_per_sample(&self) -> bool {
        self.gates
            .iter()
            .any(|(_, a)| a.iter().any(|x| matches!(x, Angle::Input(_))))
    }
    /// The non-constant angles, in the order [`FusedBlock::angle_gradients`] returns them.
    pub fn slots(&self) -> Vec<BlockSlot> {
        let mut v = Vec::new();
        for (gate, (_, a)) in self.gates.iter().enumerate() {
            for (k, &angle) in a.iter().enumerate() {
                if !matches!(angle, Angle::Const(_)) {
                    v.push(BlockSlot { gate, k, angle });
                }
            }
        }
        v
    }

    fn angles_of<T: Scalar>(
        a: &[Angle],
        params: &[T],
        inputs: &[T],
        ni: usize,
        b: usize,
    ) -> Vec<f64> {
        a.iter()
            .map(|x| match *x {
                Angle::Const(v) => v,
                Angle::Param(p) => params[p].to_f64(),
                Angle::Input(i) => inputs[b * ni + i].to_f64(),
            })
            .collect()
    }

    fn factors<T: Scalar>(&self, params: &[T]) -> Vec<Factor> {
        let mut f: Vec<Factor> = Vec::new();
        let mut run: Option<Matrix> = None;
        for (j, (g, a)) in self.gates.iter().enumerate() {
            if a.iter().any(|x| matches!(x, Angle::Input(_))) {
                if let Some(m) = run.take() {
                    f.push(Factor::Shared(entries(&m)));
                }
                f.push(Factor::Sample(j));
            } else {
                let m = g.matrix(&Self::angles_of(a, params, &[] as &[T], 0, 0));
                run = Some(match run {
                    Some(r) => m.mul(&r),
                    None => m,
                });
            }
        }
        if let Some(m) = run {
            f.push(Factor::Shared(entries(&m)));
        }
        f
    }

    /// Lane matrices (`8 n` each) of every constituent's `U` and of each slot's `c G`, for
    /// samples `b0 .. b0 + n` (samples past `batch` are padding: angle 0).
    fn lanes<T: Scalar>(
        &self,
        params: &[T],
        inputs: &[T],
        ni: usize,
        b0: usize,
        n: usize,
        batch: usize,
    ) -> (Vec<Vec<T>>, Vec<Vec<T>>) {
        let mut us = Vec::with_capacity(self.gates.len());
        let mut gs = Vec::new();
        for (g, a) in &self.gates {
            let mut u = vec![T::zero(); 8 * n];
            let per = a.iter().any(|x| matches!(x, Angle::Input(_)));
            let mut gens: Vec<Vec<T>> = a
                .iter()
                .filter(|x| !matches!(x, Angle::Const(_)))
                .map(|_| vec![T::zero(); 8 * n])
                .collect();
            let fill = |b: usize, j: usize, u: &mut [T], gens: &mut [Vec<T>]| {
                let ang = if b < batch || !per {
                    Self::angles_of(a, params, inputs, ni, if per { b } else { 0 })
                } else {
                    vec![0.0; a.len()]
                };
                let m = entries::<T>(&g.matrix(&ang));
                for e in 0..8 {
                    u[e * n + j] = m[e];
                }
                let mut s = 0;
                for (k, x) in a.iter().enumerate() {
                    if matches!(x, Angle::Const(_)) {
                        continue;
                    }
                    let (c, gm) = g.generator(&ang, k);
                    let ge = entries::<T>(&gm.scale(num_complex::Complex64::new(c, 0.0)));
                    for e in 0..8 {
                        gens[s][e * n + j] = ge[e];
                    }
                    s += 1;
                }
            };
            if per {
                for j in 0..n {
                    fill(b0 + j, j, &mut u, &mut gens);
                }
            } else {
                fill(0, 0, &mut u, &mut gens);
                for e in 0..8 {
                    let v = u[e * n];
                    u[e * n..(e + 1) * n].fill(v);
                    for gg in gens.iter_mut() {
                        let v = gg[e * n];
                        gg[e * n..(e + 1) * n].fill(v);
                    }
                }
            }
            us.push(u);
            gs.extend(gens);
        }
        (us, gs)
    }

    /// The block's matrix as lanes for samples `b0..b0+n` (shared blocks: broadcast).
    fn matrix_lanes<T: Scalar>(
        &self,
        factors: &[Factor],
        sample_lanes: &dyn Fn(usize) -> Vec<T>,
        n: usize,
    ) -> Vec<T> {
        let mut m = vec![T::zero(); 8 * n];
        let mut tmp = vec![T::zero(); 8 * n];
        let mut first = true;
        for f in factors {
            let fl = match f {
                Factor::Shared(e) => {
                    let e: [T; 8] = e.map(T::from_f64);
                    let mut v = vec![T::zero(); 8 * n];
                    broadcast(&e, n, &mut v);
                    v
                }
                Factor::Sample(j) => sample_lanes(*j),
            };
            if first {
                m = fl;
                first = false;
            } else {
                lm_mul(&fl, &m, &mut tmp, n);
                std::mem::swap(&mut m, &mut tmp);
            }
        }
        if first {
            broadcast(&entries::<T>(&Matrix::identity(2)), n, &mut m);
        }
        m
    }

    /// Apply the block (or its inverse) to `state` in place; `inputs` sample-major
    /// `state.batch x n_inputs`.
    pub fn apply<T: Scalar>(
        &self,
        state: &mut StateBatch<T>,
        params: &[T],
        inputs: &[T],
        n_inputs: usize,
        inverse: bool,
        par: Parallelism,
    ) {
        let batch = state.batch;
        let factors = self.factors(params);
        if !self.is_per_sample() {
            let mut m = Matrix::identity(2);
            for f in &factors {
                if let Factor::Shared(e) = f {
                    m = m_from(e).mul(&m);
                }
            }
            if inverse {
                m = m.dagger();
            }
            kernels::apply_matrix(state, &m, crate::gate::Structure::Dense, &[self.wire], par);
            return;
        }
        let (us, _) = self.lanes(params, inputs, n_inputs, 0, batch, batch);
        let mut m = self.matrix_lanes(&factors, &|j| us[j].clone(), batch);
        if inverse {
            let mut d = vec![T::zero(); 8 * batch];
            lm_dagger(&m, &mut d, batch);
            m = d;
        }
        let coefs: [&[T]; 8] = std::array::from_fn(|e| &m[e * batch..(e + 1) * batch]);
        kernels::drivers::pairs(state, self.wire, par, |(ar, ai), (cr, ci)| {
            pulp::Arch::new().dispatch(PairPass {
                m: coefs,
                rows: [ar, ai, cr, ci],
            })
        });
    }

    /// Every slot's gradient contribution, `out[s * batch + b] = 2 Re <λ_b| ∂M/∂θ_s |ψ_in,b>`
    /// for [`FusedBlock::slots`]`()[s]`, from the state `psi_out` **after** the block and the
    /// adjoint `lambda_out` at the block's output. Serial (the sums keep one order).
    pub fn angle_gradients<T: Scalar>(
        &self,
        psi_out: &StateBatch<T>,
        lambda_out: &StateBatch<T>,
        params: &[T],
        inputs: &[T],
        n_inputs: usize,
    ) -> Vec<T> {
        let (n, batch) = (psi_out.n_qubits, psi_out.batch);
        assert!(lambda_out.batch == batch && lambda_out.n_qubits == n);
        let mut a4 = vec![T::zero(); 4 * batch];
        kernels::drivers::pairs_ro(n, self.wire, |i0, i1| {
            fn row<T: Scalar>(s: &StateBatch<T>, i: usize) -> (&[T], &[T]) {
                let b = s.batch;
                (&s.re[i * b..(i + 1) * b], &s.im[i * b..(i + 1) * b])
            }
            let ((a, b), (c, d)) = (row(psi_out, i0), row(psi_out, i1));
            let ((e, f), (g, h)) = (row(lambda_out, i0), row(lambda_out, i1));
            pulp::Arch::new().dispatch(AccPass {
                psi: [a, b, c, d],
                lam: [e, f, g, h],
                a4: &mut a4,
            });
        });
        let (us, gs) = self.lanes(params, inputs, n_inputs, 0, batch, batch);
        walk_gradients(self, &us, &gs, &a4, batch)
    }
}

fn m_from(e: &[f64; 8]) -> Matrix {
    use num_complex::Complex64 as C;
    Matrix::from_rows([
        [C::new(e[0], e[1]), C::new(e[2], e[3])],
        [C::new(e[4], e[5]), C::new(e[6], e[7])],
    ])
}

/// From the sweep's anti-Hermitian lanes `a4` at the block's output, every slot's per-sample
/// gradient (`out[s * n + b]`), walking the constituents back in Pauli form ([`pauli`]).
fn walk_gradients<T: Scalar>(
    block: &FusedBlock,
    us: &[Vec<T>],
    gs: &[Vec<T>],
    a4: &[T],
    n: usize,
) -> Vec<T> {
    let n_slots_of: Vec<usize> = block
        .gates
        .iter()
        .map(|(_, a)| a.iter().filter(|x| !matches!(x, Angle::Const(_))).count())
        .collect();
    let n_slots: usize = n_slots_of.iter().sum();
    let mut out = vec![T::zero(); n_slots * n];
    for b in 0..n {
        let [s0, mut sx, mut sy, mut sz] = from_anti(std::array::from_fn(|k| a4[k * n + b]));
        let mut slot_end = n_slots;
        for j in (0..block.gates.len()).rev() {
            let first = slot_end - n_slots_of[j];
            for sl in first..slot_end {
                let g = pauli_of(&entries_at(&gs[sl], n, b));
                out[sl * n + b] = trace(&g, [s0, sx, sy, sz]);
            }
            slot_end = first;
            if first > 0 {
                [sx, sy, sz] = turn(&rotation_of(&entries_at(&us[j], n, b)), [sx, sy, sz]);
            }
        }
    }
    out
}

// ---------------------------------------------------------------------------------------------
// Fused circuits.

enum Step {
    Block(FusedBlock),
    Cx {
        control: usize,
        target: usize,
    },
    /// Any other op, by index into the circuit, through the plain kernels.
    Op(usize),
}

/// Which gradients a VJP computes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wanted {
    /// With respect to the trainable angles and the inputs.
    All,
    /// With respect to the inputs only, the parameters held fixed (as the actor loss holds
    /// the critics): [`ZVjp::d_params`] is left empty. A block that reads no input is only
    /// uncomputed, and one whose only input angle is its first constituent, a Pauli rotation
    /// (the re-uploading encoding), accumulates one trace instead of `R`: 36 FMAs per pair
    /// and sample instead of 44.
    InputsOnly,
}

impl Wanted {
    fn params_len(self, n_params: usize) -> usize {
        match self {
            Wanted::All => n_params,
            Wanted::InputsOnly => 0,
        }
    }
}

/// The final states of a batch, as the chunks [`FusedCircuit`] simulated them (padding lanes
/// included), kept by [`FusedCircuit::z_expectations_keep`] for [`FusedCircuit::vjp_z_from`].
pub struct FinalStates<T: Scalar> {
    batch: usize,
    chunks: Vec<StateBatch<T>>,
}

/// A [`Circuit`] compiled into fused blocks, CNOT swaps and plain ops, run in cache-resident
/// batch chunks. Built once per circuit ([`FusedCircuit::new`]), reused for any
/// parameters and batch.
pub struct FusedCircuit {
    circ: Circuit,
    steps: Vec<Step>,
    layout: std::sync::Arc<Layout>,
}

/// Samples per chunk for `n_qubits` and `T`: about 32 KiB per state, so that the chunk stays
/// in L1 (48 KiB here) through the whole circuit while the lane-blocked cores
/// ([`rot2_lanes`]) sweep its row pairs one register block at a time; at least one 512-bit
/// register block (16 samples in f32). Measured (f32, batch 256, one core): the critic
/// (8 qubits) ran fastest at 16 samples, the actor (6 qubits) at 64, f64 critic at 8.
/// `QSAC_CHUNK` overrides it for tuning.
fn chunk_size<T: Scalar>(n_qubits: usize, batch: usize) -> usize {
    if let Some(c) = std::env::var("QSAC_CHUNK")
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
    {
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
    /// Fuse every maximal run of one-qubit ops on each wire (ops on other wires may sit in
    /// between: they commute with it).
    pub fn new(circ: &Circuit) -> Self {
        let n = circ.n_qubits();
        let mut pending: Vec<Vec<(Gate, Vec<Angle>)>> = vec![Vec::new(); n];
        let mut steps = Vec::new();
        let flush =
            |w: usize, pending: &mut Vec<Vec<(Gate, Vec<Angle>)>>, steps: &mut Vec<Step>| {
                if !pending[w].is_empty() {
                    let g = std::mem::take(&mut pending[w]);
                    steps.push(Step::Block(FusedBlock { wire: w, gates: g }));
                }
            };
        for (i, op) in circ.ops().iter().enumerate() {
            if op.gate.arity() == 1 {
                if op.gate.structure() == crate::gate::Structure::Identity {
                    continue;
                }
                pending[op.wires[0]].push((op.gate, op.angles.clone()));
                continue;
            }
            for &w in &op.wires {
                flush(w, &mut pending, &mut steps);
            }
            if op.gate == Gate::Cx {
                steps.push(Step::Cx {
                    control: op.wires[0],
                    target: op.wires[1],
                });
            } else {
                steps.push(Step::Op(i));
            }
        }
        for w in 0..n {
            flush(w, &mut pending, &mut steps);
        }
        let layout = std::sync::Arc::new(Layout::new(n, &steps));
        FusedCircuit {
            circ: circ.clone(),
            steps,
            layout,
        }
    }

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
    /// (uncompute ψ and λ) + 24 (accumulate `R`'s anti-Hermitian part: 12 FMAs); other ops: two uncomputes and
    /// one contraction per angle (same count as their apply), ignoring the `O(samples)` 2x2
    /// algebra per slot.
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

    fn chunks<T: Scalar>(&self, batch: usize) -> (usize, usize) {
        let c = chunk_size::<T>(self.circ.n_qubits(), batch);
        (c, batch.div_ceil(c))
    }

    /// Run one chunk forward from `|0..0>` (`s.batch` = chunk size, `cin` chunk inputs).
    fn forward_chunk<T: Scalar>(
        &self,
        plan: &Plan<T>,
        cache: &mut KeyCache<T>,
        s: &mut StateBatch<T>,
    ) {
        let c = s.batch;
        s.re.fill(T::zero());
        s.im.fill(T::zero());
        s.re[..c].fill(T::one());
        let mut m = vec![T::zero(); 8 * c];
        let mut tmp = vec![T::zero(); 8 * c];
        for step in &plan.steps {
            match step {
                PStep::Block(bp) => match plan.block(bp).shared() {
                    Some(e) => pulp::Arch::new().dispatch(ApplyPass {
                        s,
                        pairs: plan.block(bp).layout.forward_pairs(),
                        m: e.map(Shared),
                    }),
                    None => {
                        LanesPass::run(plan, plan.block(bp), cache, &mut m, &mut tmp);
                        let co: [&[T]; 8] = std::array::from_fn(|e| &m[e * c..(e + 1) * c]);
                        pulp::Arch::new().dispatch(ApplyPass {
                            s,
                            pairs: plan.block(bp).layout.forward_pairs(),
                            m: co.map(Lane),
                        });
                    }
                },
                PStep::Cx { control, target } => cx_swap(s, *control, *target),
                PStep::Op(i) => {
                    let op = &self.circ.ops()[*i];
                    let a = op.resolve(&plan.params, &cache.cin, self.circ.n_inputs(), c);
                    kernels::apply_gate(s, op.gate, &op.wires, &a, Parallelism::Serial);
                }
            }
        }
        if let Some(map) = &plan.layout.final_map {
            permute_rows(s, &map.rows);
        }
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
        self.forward_chunk(plan, &mut cache, &mut s);
        s
    }

    /// The final states (same values as [`crate::simulate::forward_unfused`] up to rounding).
    pub fn forward<T: Scalar>(
        &self,
        params: &[T],
        inputs: &[T],
        batch: usize,
        par: Parallelism,
    ) -> Result<StateBatch<T>, CircuitError> {
        self.circ.check_args(params, inputs, batch)?;
        let n = self.circ.n_qubits();
        let (c, nc) = self.chunks::<T>(batch);
        let plan = Plan::new(self, params);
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
        self.circ.check_args(params, inputs, batch)?;
        let n = self.circ.n_qubits();
        let (c, nc) = self.chunks::<T>(batch);
        let plan = Plan::new(self, params);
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

    /// The tape's VJP of the `<Z_q>` readout (see [`crate::adjoint::vjp_z`]): one chunked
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
        self.vjp_z_inner(params, inputs, batch, g, par, None, Wanted::All)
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
        let n = self.circ.n_qubits();
        let live: Vec<usize> = (0..batch)
            .filter(|&b| g[b * n..(b + 1) * n].iter().any(|v| *v != T::zero()))
            .collect();
        if 4 * live.len() > 3 * batch {
            let kept = Some(states.chunks);
            return self.vjp_z_inner(params, inputs, batch, g, par, kept, wanted);
        }
        self.vjp_z_live(params, inputs, g, &states, &live, par, wanted)
    }

    /// [`FusedCircuit::vjp_z_from`] when many samples have a zero upstream gradient (the
    /// actor loss's `min(Q1, Q2)` sends each sample's gradient to one critic only): sweep
    /// back only the `live` samples, their kept states gathered into a compact batch. The
    /// others contribute nothing; their `z` comes from the kept states.
    #[allow(clippy::too_many_arguments)]
    fn vjp_z_live<T: Scalar>(
        &self,
        params: &[T],
        inputs: &[T],
        g: &[T],
        states: &FinalStates<T>,
        live: &[usize],
        par: Parallelism,
        wanted: Wanted,
    ) -> Result<ZVjp<T>, CircuitError> {
        let (n, ni, batch) = (self.circ.n_qubits(), self.circ.n_inputs(), states.batch);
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
        let part = self.vjp_z_inner(params, &il, nl, &gl, par, Some(kept), wanted)?;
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

    #[allow(clippy::too_many_arguments)]
    fn vjp_z_inner<T: Scalar>(
        &self,
        params: &[T],
        inputs: &[T],
        batch: usize,
        g: &[T],
        par: Parallelism,
        states: Option<Vec<StateBatch<T>>>,
        wanted: Wanted,
    ) -> Result<ZVjp<T>, CircuitError> {
        let n = self.circ.n_qubits();
        let (np, ni) = (self.circ.n_params(), self.circ.n_inputs());
        let (c, nc) = self.chunks::<T>(batch);
        let plan = Plan::with_walk(self, params);
        let run = |ci: usize, kept: Option<StateBatch<T>>| {
            let b0 = ci * c;
            let valid = c.min(batch - b0);
            let mut cache = KeyCache::new(self.chunk_inputs(inputs, batch, b0, c), ni, c);
            let mut cg = vec![T::zero(); c * n];
            cg[..valid * n].copy_from_slice(&g[b0 * n..(b0 + valid) * n]);
            let psi = kept.unwrap_or_else(|| {
                let mut psi = StateBatch::zeros(n, c);
                self.forward_chunk(&plan, &mut cache, &mut psi);
                psi
            });
            let mut dp = vec![T::zero(); np];
            let mut di = vec![T::zero(); c * ni];
            let z = observable::expect_z(&psi);
            let lam = observable::apply_weighted_z(&psi, &cg);
            self.backward_chunk(&plan, &mut cache, psi, lam, wanted, &mut dp, &mut di);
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

    /// The fused backward sweep over one chunk (`psi` final state, `lam` adjoint at the
    /// output). Adds `Σ_lanes ∂/∂params` to `dp` (when `wanted`) and per-lane input
    /// gradients to `di`.
    #[allow(clippy::too_many_arguments)]
    fn backward_chunk<T: Scalar>(
        &self,
        plan: &Plan<T>,
        cache: &mut KeyCache<T>,
        mut psi: StateBatch<T>,
        mut lam: StateBatch<T>,
        wanted: Wanted,
        dp: &mut [T],
        di: &mut [T],
    ) {
        let c = psi.batch;
        let ni = self.circ.n_inputs();
        let mut a = vec![T::zero(); 4 * c];
        let mut m = vec![T::zero(); 8 * c];
        let mut d = vec![T::zero(); 8 * c];
        let mut tmp = vec![T::zero(); 8 * c];
        let mut acc = vec![T::zero(); c];
        if let Some(map) = &plan.layout.final_map {
            permute_rows(&mut psi, &map.table);
            permute_rows(&mut lam, &map.table);
        }
        for step in plan.steps.iter().rev() {
            match step {
                PStep::Block(bp) => {
                    let bp = plan.block(bp);
                    let accum = match (wanted, bp.layout.probe) {
                        (Wanted::All, _) => Accum::Anti,
                        (Wanted::InputsOnly, _) if !bp.layout.reads_inputs => Accum::Skip,
                        (Wanted::InputsOnly, Some(pr)) => Accum::Probe(pr.pauli),
                        (Wanted::InputsOnly, None) => Accum::Anti,
                    };
                    let a = &mut a[..accum_lanes(accum) * c];
                    a.fill(T::zero());
                    LanesPass::run(plan, bp, cache, &mut m, &mut tmp);
                    match bp.shared() {
                        Some(e) => {
                            let dg = dagger8(e);
                            pulp::Arch::new().dispatch(BackPass {
                                psi: &mut psi,
                                lam: &mut lam,
                                pairs: &bp.layout.pairs,
                                d: dg.map(Shared),
                                accum,
                                a,
                            });
                        }
                        None => {
                            lm_dagger(&m, &mut d, c);
                            let co: [&[T]; 8] = std::array::from_fn(|e| &d[e * c..(e + 1) * c]);
                            pulp::Arch::new().dispatch(BackPass {
                                psi: &mut psi,
                                lam: &mut lam,
                                pairs: &bp.layout.pairs,
                                d: co.map(Lane),
                                accum,
                                a,
                            });
                        }
                    }
                    match accum {
                        Accum::Anti => {
                            pulp::Arch::new().dispatch(WalkPass {
                                bp,
                                cache,
                                s: a,
                                acc: &mut acc,
                                dp,
                                di,
                                ni,
                            });
                        }
                        Accum::Probe(_) => {
                            let pr = bp.layout.probe.expect("a probed block has its probe");
                            let two_c = T::from_f64(2.0 * pr.c);
                            for (b, &v) in a.iter().enumerate() {
                                di[b * ni + pr.input] += two_c * v;
                            }
                        }
                        Accum::Skip => {}
                    }
                }
                PStep::Cx { control, target } => {
                    cx_swap(&mut psi, *control, *target);
                    cx_swap(&mut lam, *control, *target);
                }
                PStep::Op(i) => {
                    let op = &self.circ.ops()[*i];
                    let a = op.resolve(&plan.params, &cache.cin, ni, c);
                    let inv = PreparedGate::<T>::inverse(op.gate, &a, c);
                    inv.apply(&mut psi, &op.wires, Parallelism::Serial);
                    for (k, angle) in op.angles.iter().enumerate() {
                        if matches!(angle, Angle::Const(_)) {
                            continue;
                        }
                        acc.fill(T::zero());
                        kernels::gate_angle_derivative(
                            &lam, &psi, op.gate, &op.wires, &a, k, &mut acc,
                        );
                        match *angle {
                            Angle::Param(p) => {
                                for &v in &acc {
                                    dp[p] += v;
                                }
                            }
                            Angle::Input(ii) => {
                                for (b, &v) in acc.iter().enumerate() {
                                    di[b * ni + ii] += v;
                                }
                            }
                            Angle::Const(_) => {}
                        }
                    }
                    inv.apply(&mut lam, &op.wires, Parallelism::Serial);
                }
            }
        }
    }
}

fn dagger8<T: Scalar>(e: [T; 8]) -> [T; 8] {
    [e[0], -e[1], e[4], -e[5], e[2], -e[3], e[6], -e[7]]
}

/// Run `$body` with `$co` bound to the entries of a [`LMRef`] as `[Shared; 8]` or
/// `[Lane; 8]` coefficients, so the lane loops are monomorphised per operand kind.
macro_rules! with_coefs {
    ($r:expr, $n:expr, |$co:ident| $body:expr) => {
        match $r {
            LMRef::S(e) => {
                let $co = e.map(Shared);
                $body
            }
            LMRef::L(v) => {
                let $co: [Lane<'_, T>; 8] = std::array::from_fn(|e| Lane(&v[e * $n..(e + 1) * $n]));
                $body
            }
        }
    };
}

/// `out = a · b` lane-wise.
#[inline(always)]
fn lm_mul_c<T: Scalar, C: Coef<T>>(a: [C; 8], b: &[T], out: &mut [T], n: usize) {
    for r in 0..2 {
        for c in 0..2 {
            let (o, oi) = ((2 * r + c) * 2, (2 * r + c) * 2 + 1);
            for j in 0..n {
                let (xr, xi) = (a[4 * r].at(j), a[4 * r + 1].at(j));
                let (yr, yi) = (a[4 * r + 2].at(j), a[4 * r + 3].at(j));
                let (ur, ui) = (b[(2 * c) * n + j], b[(2 * c + 1) * n + j]);
                let (vr, vi) = (b[(4 + 2 * c) * n + j], b[(5 + 2 * c) * n + j]);
                out[o * n + j] = xr * ur - xi * ui + yr * vr - yi * vi;
                out[oi * n + j] = xr * ui + xi * ur + yr * vi + yi * vr;
            }
        }
    }
}

#[inline(always)]
fn lm_mul_src<T: Scalar>(a: LMRef<'_, T>, b: &[T], out: &mut [T], n: usize) {
    with_coefs!(a, n, |co| lm_mul_c(co, b, out, n))
}

/// The per-slot part of a block's backward step, inside `pulp` dispatch: from the sweep's
/// anti-Hermitian lanes (`s`, `4 c`, turned into the walk's Pauli lanes in place), every
/// slot's gradient, walking the constituents back in Pauli form ([`pauli`]). The walk's
/// state is 4 lanes per sample, so it runs one constituent at a time over the chunk's samples
/// (loops that vectorise at any chunk size, compacted chunks included).
struct WalkPass<'a, T: Scalar> {
    bp: BlockRef<'a, T>,
    cache: &'a KeyCache<T>,
    s: &'a mut [T],
    acc: &'a mut [T],
    dp: &'a mut [T],
    di: &'a mut [T],
    ni: usize,
}

impl<T: Scalar> pulp::WithSimd for WalkPass<'_, T> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let WalkPass {
            bp,
            cache,
            s,
            acc,
            dp,
            di,
            ni,
        } = self;
        let c = acc.len();
        let (s0, rest) = s.split_at_mut(c);
        let (sx, rest) = rest.split_at_mut(c);
        let (sy, sz) = rest.split_at_mut(c);
        for (((u, v), p), q) in s0
            .iter_mut()
            .zip(sx.iter_mut())
            .zip(sy.iter_mut())
            .zip(sz.iter_mut())
        {
            [*u, *v, *p, *q] = from_anti([*u, *v, *p, *q]);
        }
        let bl = bp.layout;
        let mut s_end = bl.slots.len();
        for j in (0..bl.key_of.len()).rev() {
            let first = slots_of(bl, j, s_end);
            for (_, gsrc, angle) in &bl.slots[first..s_end] {
                let lanes = acc
                    .iter_mut()
                    .zip(s0.iter())
                    .zip(sx.iter())
                    .zip(sy.iter())
                    .zip(sz.iter());
                match bp.generator(cache, gsrc) {
                    PRef::S(g) => {
                        for ((((a, &w), &x), &y), &z) in lanes {
                            *a = trace(&g, [w, x, y, z]);
                        }
                    }
                    PRef::L(m) => {
                        for (b, ((((a, &w), &x), &y), &z)) in lanes.enumerate() {
                            *a = trace(&pauli_of(&entries_at(m, c, b)), [w, x, y, z]);
                        }
                    }
                }
                match *angle {
                    Angle::Param(p) => {
                        let mut t = T::zero();
                        for &v in acc.iter() {
                            t += v;
                        }
                        dp[p] += t;
                    }
                    Angle::Input(i) => {
                        for (b, &v) in acc.iter().enumerate() {
                            di[b * ni + i] += v;
                        }
                    }
                    Angle::Const(_) => {}
                }
            }
            s_end = first;
            if first == 0 {
                break;
            }
            let lanes = sx.iter_mut().zip(sy.iter_mut()).zip(sz.iter_mut());
            match bp.rotation(cache, j) {
                PRef::S(m) => {
                    for ((x, y), z) in lanes {
                        [*x, *y, *z] = turn(&m, [*x, *y, *z]);
                    }
                }
                PRef::L(u) => {
                    for (b, ((x, y), z)) in lanes.enumerate() {
                        [*x, *y, *z] = turn(&rotation_of(&entries_at(u, c, b)), [*x, *y, *z]);
                    }
                }
            }
        }
    }
}

/// A 2x2 lane matrix held in registers: entries `[re, im]` row-major, `W` samples each.
type LaneMat<T, const W: usize> = [[T; W]; 8];

#[inline(always)]
fn lane_mat<T: Scalar, const W: usize>(m: LMRef<'_, T>, c: usize, o: usize) -> LaneMat<T, W> {
    match m {
        LMRef::S(e) => e.map(|v| [v; W]),
        LMRef::L(v) => {
            std::array::from_fn(|e| v[e * c + o..e * c + o + W].try_into().expect("W samples"))
        }
    }
}

/// `a b` on register blocks.
#[inline(always)]
fn lane_mul<T: Scalar, const W: usize>(a: &LaneMat<T, W>, b: &LaneMat<T, W>) -> LaneMat<T, W> {
    let mut out = [[T::zero(); W]; 8];
    for r in 0..2 {
        for c in 0..2 {
            for l in 0..W {
                let (mut sr, mut si) = (T::zero(), T::zero());
                for k in 0..2 {
                    let e = 2 * r + k;
                    let (xr, xi) = (a[2 * e][l], a[2 * e + 1][l]);
                    let (yr, yi) = (b[2 * (2 * k + c)][l], b[2 * (2 * k + c) + 1][l]);
                    sr = fma(xr, yr, fma(-xi, yi, sr));
                    si = fma(xr, yi, fma(xi, yr, si));
                }
                out[2 * (2 * r + c)][l] = sr;
                out[2 * (2 * r + c) + 1][l] = si;
            }
        }
    }
    out
}

/// Where the slots of constituent `j` start (slots are stored in constituent order; those of
/// `j` end at `s_end`).
fn slots_of(bl: &BlockLayout, j: usize, s_end: usize) -> usize {
    let mut s0 = s_end;
    while s0 > 0 && bl.slots[s0 - 1].0 == j {
        s0 -= 1;
    }
    s0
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

/// `M` on `wire` of a chunk state, run inside `pulp` dispatch. A struct with an
/// `#[inline(always)]` `with_simd` (not a closure) so that the whole pass, FMAs included, is
/// compiled with the dispatched target features.
struct ApplyPass<'a, T: Scalar, Co> {
    s: &'a mut StateBatch<T>,
    pairs: &'a [(usize, usize)],
    m: [Co; 8],
}

impl<T: Scalar, Co: Coef<T>> pulp::WithSimd for ApplyPass<'_, T, Co> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let c = self.s.batch;
        let (re, im) = (&mut self.s.re[..], &mut self.s.im[..]);
        match lane_width::<S, T>(c) {
            Some(16) => rot2_lanes::<T, Co, 16>(self.m, re, im, self.pairs, c),
            Some(8) => rot2_lanes::<T, Co, 8>(self.m, re, im, self.pairs, c),
            Some(_) => rot2_lanes::<T, Co, 4>(self.m, re, im, self.pairs, c),
            None => {
                for &(a, b) in self.pairs {
                    let (r0, r1) = two_rows(re, a, b, c);
                    let (i0, i1) = two_rows(im, a, b, c);
                    rot2(self.m, r0, i0, r1, i1);
                }
            }
        }
    }
}

/// The fused backward pass of one block over two chunk states (see [`back2`]).
struct BackPass<'a, T: Scalar, Co> {
    psi: &'a mut StateBatch<T>,
    lam: &'a mut StateBatch<T>,
    pairs: &'a [(usize, usize)],
    d: [Co; 8],
    accum: Accum,
    a: &'a mut [T],
}

/// [`back2_lanes`] with `accum` as its const code.
#[inline(always)]
fn back2_lanes_for<T: Scalar, Co: Coef<T>, const W: usize>(
    accum: Accum,
    d: [Co; 8],
    psi: [&mut [T]; 2],
    lam: [&mut [T]; 2],
    a: &mut [T],
    pairs: &[(usize, usize)],
    c: usize,
) {
    match accum_code(accum) {
        ACC_ANTI => back2_lanes::<T, Co, W, ACC_ANTI>(d, psi, lam, a, pairs, c),
        ACC_PROBE_X => back2_lanes::<T, Co, W, ACC_PROBE_X>(d, psi, lam, a, pairs, c),
        ACC_PROBE_Y => back2_lanes::<T, Co, W, ACC_PROBE_Y>(d, psi, lam, a, pairs, c),
        ACC_PROBE_Z => back2_lanes::<T, Co, W, ACC_PROBE_Z>(d, psi, lam, a, pairs, c),
        _ => back2_lanes::<T, Co, W, ACC_SKIP>(d, psi, lam, a, pairs, c),
    }
}

impl<T: Scalar, Co: Coef<T>> pulp::WithSimd for BackPass<'_, T, Co> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let c = self.psi.batch;
        let psi = [&mut self.psi.re[..], &mut self.psi.im[..]];
        let lam = [&mut self.lam.re[..], &mut self.lam.im[..]];
        match lane_width::<S, T>(c) {
            Some(16) => {
                back2_lanes_for::<T, Co, 16>(self.accum, self.d, psi, lam, self.a, self.pairs, c)
            }
            Some(8) => {
                back2_lanes_for::<T, Co, 8>(self.accum, self.d, psi, lam, self.a, self.pairs, c)
            }
            Some(_) => {
                back2_lanes_for::<T, Co, 4>(self.accum, self.d, psi, lam, self.a, self.pairs, c)
            }
            None => {
                let ([pr, pi], [lr, li]) = (psi, lam);
                for &(a, b) in self.pairs {
                    let (pr0, pr1) = two_rows(pr, a, b, c);
                    let (pi0, pi1) = two_rows(pi, a, b, c);
                    let (lr0, lr1) = two_rows(lr, a, b, c);
                    let (li0, li1) = two_rows(li, a, b, c);
                    let (d, accum) = (self.d, self.accum);
                    back2(d, [pr0, pi0, pr1, pi1], [lr0, li0, lr1, li1], accum, self.a);
                }
            }
        }
    }
}

/// A block's per-sample lanes for one chunk, inside `pulp` dispatch: its keys' lanes into
/// the cache and, for a per-sample block, its matrix into `m`.
struct LanesPass<'a, T: Scalar> {
    plan: &'a Plan<T>,
    bp: BlockRef<'a, T>,
    cache: &'a mut KeyCache<T>,
    m: &'a mut Vec<T>,
    tmp: &'a mut Vec<T>,
}

impl<'a, T: Scalar> LanesPass<'a, T> {
    fn run(
        plan: &'a Plan<T>,
        bp: BlockRef<'a, T>,
        cache: &'a mut KeyCache<T>,
        m: &'a mut Vec<T>,
        tmp: &'a mut Vec<T>,
    ) {
        pulp::Arch::new().dispatch(LanesPass {
            plan,
            bp,
            cache,
            m,
            tmp,
        })
    }
}

impl<T: Scalar> pulp::WithSimd for LanesPass<'_, T> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        if let Some(rot) = &self.bp.layout.rot {
            self.bp.rot_lanes(rot, self.cache, self.m);
            return;
        }
        self.cache.load(self.plan, &self.bp.layout.keys);
        if !self.bp.layout.shared {
            let c = self.cache.c;
            match lane_width::<S, T>(c) {
                Some(16) => self.bp.matrix_blocks::<16>(self.cache, self.m, c),
                Some(8) => self.bp.matrix_blocks::<8>(self.cache, self.m, c),
                Some(_) => self.bp.matrix_blocks::<4>(self.cache, self.m, c),
                None => self.bp.matrix_lanes(self.cache, self.m, self.tmp, c),
            }
        }
    }
}

/// One amplitude pair of a full batch (the public block primitive's apply).
struct PairPass<'a, T: Scalar> {
    m: [&'a [T]; 8],
    rows: [&'a mut [T]; 4],
}

impl<T: Scalar> pulp::WithSimd for PairPass<'_, T> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let [a, b, c, d] = self.rows;
        rot2(self.m.map(Lane), a, b, c, d);
    }
}

/// `A += anti(ψ λ^†)` on one pair of a full batch (the public block primitive's gradients).
struct AccPass<'a, T: Scalar> {
    psi: [&'a [T]; 4],
    lam: [&'a [T]; 4],
    a4: &'a mut [T],
}

impl<T: Scalar> pulp::WithSimd for AccPass<'_, T> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        acc_anti(self.psi, self.lam, self.a4);
    }
}

/// CNOT on a chunk state: swap the rows with control = 1, target = 0 and target = 1.
fn cx_swap<T: Scalar>(s: &mut StateBatch<T>, control: usize, target: usize) {
    let (n, c) = (s.n_qubits, s.batch);
    let (pc, pt) = (
        kernels::drivers::bit_of(n, control),
        kernels::drivers::bit_of(n, target),
    );
    let (lo, hi) = (pc.min(pt), pc.max(pt));
    for k in 0..(1usize << n) / 4 {
        let base = kernels::drivers::insert_zero_bit(kernels::drivers::insert_zero_bit(k, lo), hi)
            | 1 << pc;
        let (i, j) = (base, base | 1 << pt);
        for v in [&mut s.re, &mut s.im] {
            let (a, b) = v.split_at_mut(j * c);
            a[i * c..(i + 1) * c].swap_with_slice(&mut b[..c]);
        }
    }
}

#[cfg(test)]
mod tests {
    //! The fused path against the per-gate reference path, on seeded random circuits over every
    //! gate (constants, reused parameters and input angles), batch sizes that cross chunk
    //! boundaries, serial and threaded.
    use super::*;
    use crate::tests::random_circuit;
    use crate::{adjoint, simulate};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn vals(rng: &mut ChaCha8Rng, n: usize) -> Vec<f64> {
        (0..n).map(|_| rng.random_range(-2.0..2.0)).collect()
    }

    fn max_diff(a: &[f64], b: &[f64]) -> f64 {
        assert_eq!(a.len(), b.len());
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    }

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
        let want =
            simulate::forward_unfused(circ, &params, &inputs, batch, Parallelism::Serial).unwrap();
        let got = fc
            .forward(&params, &inputs, batch, Parallelism::Serial)
            .unwrap();
        // Same unitary, different rounding order: |Δ| ~ depth * ε.
        assert!(got.max_abs_diff(&want) < 1e-12, "n={n}");
        let v0 =
            adjoint::vjp_z_unfused(circ, &params, &inputs, batch, &g, Parallelism::Serial).unwrap();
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
        let reupload = crate::templates::reuploading(4, 3);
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
    fn pauli_walk_gives_the_traces_of_the_whole_r() {
        // 2 Im Tr(G U_1^† U_2^† R U_2 U_1) for Hermitian G and unitary U_1, U_2, from the
        // whole R = Σ ψ λ^† in complex 2x2 algebra, and from the 4 lanes of R's
        // anti-Hermitian part walked back in Pauli form.
        use num_complex::Complex64 as C;
        type M2 = [[C; 2]; 2];
        let mul = |a: &M2, b: &M2| -> M2 {
            std::array::from_fn(|r| std::array::from_fn(|c| a[r][0] * b[0][c] + a[r][1] * b[1][c]))
        };
        let dag =
            |a: &M2| -> M2 { std::array::from_fn(|r| std::array::from_fn(|c| a[c][r].conj())) };
        let of = |e: &[f64; 8]| -> M2 {
            [
                [C::new(e[0], e[1]), C::new(e[2], e[3])],
                [C::new(e[4], e[5]), C::new(e[6], e[7])],
            ]
        };
        let mut rng = ChaCha8Rng::seed_from_u64(75);
        let (n, pairs) = (5usize, 6usize);
        let mut r = vec![[[C::new(0.0, 0.0); 2]; 2]; n];
        let mut a4 = vec![0.0; 4 * n];
        for _ in 0..pairs {
            let (psi, lam) = (vals(&mut rng, 4 * n), vals(&mut rng, 4 * n));
            for (j, rj) in r.iter_mut().enumerate() {
                let z = |v: &[f64], a: usize| C::new(v[2 * a * n + j], v[(2 * a + 1) * n + j]);
                for a in 0..2 {
                    for b in 0..2 {
                        rj[a][b] += z(&psi, a) * z(&lam, b).conj();
                    }
                }
            }
            let pr: [&[f64]; 4] = std::array::from_fn(|k| &psi[k * n..(k + 1) * n]);
            let lr: [&[f64]; 4] = std::array::from_fn(|k| &lam[k * n..(k + 1) * n]);
            acc_anti(pr, lr, &mut a4);
        }
        for _ in 0..4 {
            let h = vals(&mut rng, 4);
            let g = [h[0], 0.0, h[1], h[2], h[1], -h[2], h[3], 0.0];
            let u1 = entries::<f64>(&Gate::U3.matrix(&vals(&mut rng, 3)));
            let u2 = entries::<f64>(&Gate::U3.matrix(&vals(&mut rng, 3)));
            let want = |x: &M2| {
                let t = mul(&of(&g), x);
                2.0 * (t[0][0] + t[1][1]).im
            };
            let got = |s: [f64; 4]| trace(&pauli_of(&g), s);
            let back = |u: &[f64; 8], x: &M2| mul(&dag(&of(u)), &mul(x, &of(u)));
            for (j, rj) in r.iter().enumerate() {
                let [s0, sx, sy, sz] = from_anti(std::array::from_fn(|k| a4[k * n + j]));
                assert!((got([s0, sx, sy, sz]) - want(rj)).abs() < 1e-12);
                let [sx, sy, sz] = turn(&rotation_of(&u2), [sx, sy, sz]);
                let r2 = back(&u2, rj);
                assert!((got([s0, sx, sy, sz]) - want(&r2)).abs() < 1e-12);
                let [sx, sy, sz] = turn(&rotation_of(&u1), [sx, sy, sz]);
                let r1 = back(&u1, &r2);
                assert!((got([s0, sx, sy, sz]) - want(&r1)).abs() < 1e-12);
                assert!(want(&r1).abs() > 1e-3);
            }
        }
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
        let mut circuits = vec![own, crate::templates::reuploading(4, 3)];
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
        let circ = crate::templates::reuploading(4, 3);
        let fc = FusedCircuit::new(&circ);
        // Every other sample, every third, only the first, or none, with a nonzero upstream row (as the
        // actor loss's min over two critics gives): the compacted sweep matches the full one.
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
        let circ = crate::templates::reuploading(n, 5);
        let params = vals(&mut rng, circ.n_params());
        let inputs = vals(&mut rng, batch * n);
        let g = vals(&mut rng, batch * n);
        let f = |x: &[f64]| x.iter().map(|&v| v as f32).collect::<Vec<f32>>();
        let v0 = adjoint::vjp_z_unfused(&circ, &params, &inputs, batch, &g, Parallelism::Serial)
            .unwrap();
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
            let plan = Plan::new(&fc, &[0.0f64; 4]);
            assert!(plan.layout.final_map.is_some(), "n={n}: relabelling in use");
            check_against_per_gate(&mut rng, &fc, batch);
        }
    }

    #[test]
    fn lane_blocked_cores_match_the_row_cores_at_every_width() {
        // Each width runs on some machine (4: f64 under AVX2, 8, 16: f32 under AVX2 and
        // AVX-512); here all three run through the same generic code, outside dispatch.
        fn check<const W: usize>(rng: &mut ChaCha8Rng) {
            let (n, c) = (3usize, 2 * W);
            let pairs: Vec<(usize, usize)> = vec![(0, 4), (1, 5), (2, 6), (3, 7)];
            let d = 1usize << n;
            let m = vals(rng, 8 * c);
            let co: [Lane<'_, f64>; 8] = std::array::from_fn(|e| Lane(&m[e * c..(e + 1) * c]));
            let (re, im) = (vals(rng, d * c), vals(rng, d * c));
            let (lr, li) = (vals(rng, d * c), vals(rng, d * c));
            // Forward: all pairs at once against one pair at a time.
            let (mut a, mut b) = (re.clone(), im.clone());
            rot2_lanes::<f64, _, W>(co, &mut a, &mut b, &pairs, c);
            let (mut x, mut y) = (re.clone(), im.clone());
            for &(p, q) in &pairs {
                let (r0, r1) = two_rows(&mut x, p, q, c);
                let (i0, i1) = two_rows(&mut y, p, q, c);
                rot2(co, r0, i0, r1, i1);
            }
            assert!(
                max_diff(&a, &x) < 1e-14 && max_diff(&b, &y) < 1e-14,
                "W={W}"
            );
            // Backward, for every accumulation: in registers against row by row.
            for accum in [
                Accum::Anti,
                Accum::Probe(Pauli::X),
                Accum::Probe(Pauli::Y),
                Accum::Probe(Pauli::Z),
                Accum::Skip,
            ] {
                let lanes = accum_lanes(accum) * c;
                let (mut pa, mut pb) = (re.clone(), im.clone());
                let (mut la, mut lb) = (lr.clone(), li.clone());
                let mut r1 = vec![0.0; lanes];
                back2_lanes_for::<f64, _, W>(
                    accum,
                    co,
                    [&mut pa, &mut pb],
                    [&mut la, &mut lb],
                    &mut r1,
                    &pairs,
                    c,
                );
                let (mut px, mut py) = (re.clone(), im.clone());
                let (mut lx, mut ly) = (lr.clone(), li.clone());
                let mut r2 = vec![0.0; lanes];
                for &(p, q) in &pairs {
                    let (pr0, pr1) = two_rows(&mut px, p, q, c);
                    let (pi0, pi1) = two_rows(&mut py, p, q, c);
                    let (lr0, lr1) = two_rows(&mut lx, p, q, c);
                    let (li0, li1) = two_rows(&mut ly, p, q, c);
                    back2(
                        co,
                        [pr0, pi0, pr1, pi1],
                        [lr0, li0, lr1, li1],
                        accum,
                        &mut r2,
                    );
                }
                assert!(max_diff(&r1, &r2) < 1e-13, "W={W}: {accum:?}");
                assert!(
                    max_diff(&pa, &px) < 1e-14 && max_diff(&lb, &ly) < 1e-14,
                    "W={W}"
                );
                assert_eq!(r1.iter().any(|v| v.abs() > 1e-3), lanes > 0);
            }
        }
        let mut rng = ChaCha8Rng::seed_from_u64(74);
        check::<4>(&mut rng);
        check::<8>(&mut rng);
        check::<16>(&mut rng);
    }

    #[test]
    fn simd_sin_cos_lanes_match_libm() {
        // Dense over the angles training meets, then spread over the polynomial's range.
        let mut rng = ChaCha8Rng::seed_from_u64(77);
        let mut x: Vec<f32> = (0..4001).map(|i| -60.0 + 0.03 * i as f32).collect();
        x.extend((0..4000).map(|_| rng.random_range(-SIN_COS_F32_MAX..SIN_COS_F32_MAX)));
        x.extend([0.0, -0.0, SIN_COS_F32_MAX, -SIN_COS_F32_MAX, 1e-30]);
        let (mut s, mut c) = (Vec::new(), Vec::new());
        sin_cos_lanes(&x, &mut s, &mut c, false);
        for ((v, s), c) in x.iter().zip(&s).zip(&c) {
            let (ws, wc) = (*v as f64).sin_cos();
            assert!(
                (*s as f64 - ws).abs() < 2.5e-7,
                "sin({v}): {s} against {ws}"
            );
            assert!(
                (*c as f64 - wc).abs() < 2.5e-7,
                "cos({v}): {c} against {wc}"
            );
        }
        // Beyond the range, and for non-finite lanes, the whole call takes libm.
        let big = vec![0.5f32, 1e6, -3e7];
        sin_cos_lanes(&big, &mut s, &mut c, false);
        for ((v, s), c) in big.iter().zip(&s).zip(&c) {
            assert_eq!((*s, *c), v.sin_cos());
        }
        let nan = vec![f32::NAN, 0.25, f32::INFINITY];
        sin_cos_lanes(&nan, &mut s, &mut c, false);
        assert!(s[0].is_nan() && c[0].is_nan() && s[2].is_nan() && c[2].is_nan());
        assert_eq!((s[1], c[1]), 0.25f32.sin_cos());
        let x64: Vec<f64> = x.iter().map(|v| *v as f64).collect();
        let (mut s64, mut c64) = (Vec::new(), Vec::new());
        sin_cos_lanes(&x64, &mut s64, &mut c64, false);
        assert_eq!(s64[7], x64[7].sin());
    }

    #[test]
    fn key_cache_holds_the_chunk_input_major_and_its_bound() {
        // 3 lanes of 2 inputs, sample-major in, input-major out; the bound that lets rotation
        // blocks skip sin_cos_lanes' range check, and none once an input is not finite.
        let cache = KeyCache::new(vec![1.0f32, -2.0, 3.0, 4.5, -5.0, 6.0], 2, 3);
        assert_eq!(cache.cin_t, [1.0, 3.0, -5.0, -2.0, 4.5, 6.0]);
        assert_eq!(cache.in_abs_max, Some(6.0));
        let cache = KeyCache::new(vec![1.0f32, f32::NAN, 0.5, 2.0], 2, 2);
        assert_eq!(cache.in_abs_max, None);
        // Told the lanes are in range, the f32 path gives what the checked call gives.
        let x: Vec<f32> = (0..64).map(|i| -40.0 + 1.3 * i as f32).collect();
        let (mut s0, mut c0, mut s1, mut c1) = (vec![], vec![], vec![], vec![]);
        sin_cos_lanes(&x, &mut s0, &mut c0, false);
        sin_cos_lanes(&x, &mut s1, &mut c1, true);
        assert_eq!((s0, c0), (s1, c1));
    }

    #[test]
    fn rotation_lanes_match_the_gate_table() {
        // The cos/sin form of rx, ry, rz that KeyCache evaluates equals Gate::matrix.
        for g in [Gate::Rx, Gate::Ry, Gate::Rz] {
            let (c, gm) = pauli_rotation::<f64>(g).expect("a Pauli rotation");
            for th in [-2.3, 0.0, 0.7, 5.9] {
                let (sn, cs) = (c * th).sin_cos();
                let want: [f64; 8] = entries(&g.matrix(&[th]));
                for e in 0..4 {
                    let diag = if e == 0 || e == 3 { cs } else { 0.0 };
                    assert!((diag + sn * gm[2 * e + 1] - want[2 * e]).abs() < 1e-15);
                    assert!((-sn * gm[2 * e] - want[2 * e + 1]).abs() < 1e-15);
                }
            }
        }
        assert!(pauli_rotation::<f64>(Gate::P).is_none());
        assert!(pauli_rotation::<f64>(Gate::U3).is_none());
    }

    #[test]
    fn fused_block_primitive_matches_its_constituents() {
        let mut rng = ChaCha8Rng::seed_from_u64(73);
        let (n, batch, ni) = (3, 5, 2);
        let one_q: Vec<Gate> = Gate::ALL.into_iter().filter(|g| g.arity() == 1).collect();
        for trial in 0..6 {
            let wire = trial % n;
            let gates: Vec<(Gate, Vec<Angle>)> = (0..2 + trial)
                .map(|_| {
                    let g = one_q[rng.random_range(0..one_q.len())];
                    let a = (0..g.n_angles())
                        .map(|_| match rng.random_range(0..3) {
                            0 => Angle::Const(rng.random_range(-3.0..3.0)),
                            1 => Angle::Param(rng.random_range(0..3)),
                            _ => Angle::Input(rng.random_range(0..ni)),
                        })
                        .collect();
                    (g, a)
                })
                .collect();
            let blk = FusedBlock::new(wire, gates.clone()).unwrap();
            let params = vals(&mut rng, 3);
            let inputs = vals(&mut rng, batch * ni);
            let psi_in = crate::tests::random_state(n, batch, &mut rng);
            // Reference: the constituents one by one.
            let mut circ = Circuit::new(n).unwrap();
            circ.reserve_params(3);
            circ.reserve_inputs(ni);
            for (g, a) in &gates {
                circ.push(*g, &[wire], a).unwrap();
            }
            let mut want = psi_in.clone();
            crate::simulate::forward_from(&circ, &mut want, &params, &inputs, Parallelism::Serial)
                .unwrap();
            let mut got = psi_in.clone();
            blk.apply(&mut got, &params, &inputs, ni, false, Parallelism::Serial);
            assert!(got.max_abs_diff(&want) < 1e-13);
            let mut back = got.clone();
            blk.apply(&mut back, &params, &inputs, ni, true, Parallelism::Serial);
            assert!(back.max_abs_diff(&psi_in) < 1e-13);
            // Gradients: λ at the output is any state; the per-gate sweep gives each slot.
            let lam = crate::tests::random_state(n, batch, &mut rng);
            let grads = blk.angle_gradients(&got, &lam, &params, &inputs, ni);
            let mut psi = got.clone();
            let mut l = lam.clone();
            let slots = blk.slots();
            for (j, op) in circ.ops().iter().enumerate().rev() {
                let a = op.resolve(&params, &inputs, ni, batch);
                kernels::apply_gate_inverse(&mut psi, op.gate, &op.wires, &a, Parallelism::Serial);
                for (s, slot) in slots.iter().enumerate().filter(|(_, s)| s.gate == j) {
                    let mut tmp = vec![0.0; batch];
                    kernels::gate_angle_derivative(
                        &l, &psi, op.gate, &op.wires, &a, slot.k, &mut tmp,
                    );
                    assert!(max_diff(&grads[s * batch..(s + 1) * batch], &tmp) < 1e-12);
                }
                kernels::apply_gate_inverse(&mut l, op.gate, &op.wires, &a, Parallelism::Serial);
            }
        }
    }
}
