//! One chunk of samples through a compiled circuit: the forward pass from `|0..0>` and the
//! backward sweep, step by step. A block's step is one pass of the [`super::lane_passes`] over the
//! chunk's row pairs (forward: apply `M`; backward: uncompute `ψ` and `λ` by `M^†` while
//! accumulating what the block's gradients read), then, backward, the block's gradient walk
//! ([`WalkPass`]). A CNOT moves rows (unless the layout composes it into the relabelling), and
//! any other op runs through the per-gate kernels, backward through the reference sweep's own
//! step ([`adjoint::step`]).

use super::lane_passes::{
    Accum, ApplyPass, BackPass, accum_lanes, cx_swap, dagger_lanes, dagger8, entries_at,
    permute_rows,
};
use super::layout::BlockLayout;
use super::pauli::{ChunkPauli, from_anti, pauli_of, rotation_of, trace, turn};
use super::plan::{BlockRef, KeyCache, LanesPass, Plan, PlanStep};
use crate::engines::reference::adjoint;
use crate::grad::Wanted;
use crate::ir::circuit::{Angle, Circuit};
use crate::kernels::structure_loops::{Lane, Shared};
use crate::kernels::{self, Parallelism};
use qsac_autodiff::{Scalar, StateBatch};

/// Run one chunk forward from `|0..0>` (`s.batch` = chunk size; `cache` holds the chunk's
/// inputs).
pub(super) fn forward_chunk<T: Scalar>(
    circ: &Circuit,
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
            PlanStep::Block(bp) => match plan.block(bp).shared() {
                Some(e) => qsac_autodiff::simd::dispatch(ApplyPass {
                    s,
                    pairs: plan.block(bp).layout.forward_pairs(),
                    m: e.map(Shared),
                }),
                None => {
                    LanesPass::run(plan, plan.block(bp), cache, &mut m, &mut tmp);
                    let co: [&[T]; 8] = std::array::from_fn(|e| &m[e * c..(e + 1) * c]);
                    qsac_autodiff::simd::dispatch(ApplyPass {
                        s,
                        pairs: plan.block(bp).layout.forward_pairs(),
                        m: co.map(Lane),
                    });
                }
            },
            PlanStep::Cx { control, target } => cx_swap(s, *control, *target),
            PlanStep::Op(i) => {
                let op = &circ.ops()[*i];
                let a = op.resolve(&plan.params, &cache.inputs, circ.n_inputs(), c);
                kernels::apply_gate(s, op.gate, &op.wires, &a, Parallelism::Serial);
            }
        }
    }
    if let Some(map) = &plan.layout.final_map {
        permute_rows(s, &map.rows);
    }
}

/// Where a chunk's gradients go: `Σ_lanes ∂/∂params` into `params` (when wanted), per-lane
/// input gradients into `inputs` (`[b * n_inputs + i]`).
pub(super) struct ChunkGrads<'a, T> {
    pub(super) params: &'a mut [T],
    pub(super) inputs: &'a mut [T],
    pub(super) n_inputs: usize,
}

/// The scratch lanes of one chunk's backward sweep (chunk of `c`): what a block accumulates
/// (`acc4`, up to 4 lanes), its matrix and inverse (`m`, `d`), a product's scratch (`tmp`), one
/// gradient lane (`lane`).
struct Scratch<T> {
    acc4: Vec<T>,
    m: Vec<T>,
    d: Vec<T>,
    tmp: Vec<T>,
    lane: Vec<T>,
}

/// The backward sweep over one chunk (`psi` final state, `lam` adjoint at the output), step
/// by step from the last.
pub(super) fn backward_chunk<T: Scalar>(
    circ: &Circuit,
    plan: &Plan<T>,
    cache: &mut KeyCache<T>,
    mut psi: StateBatch<T>,
    mut lam: StateBatch<T>,
    wanted: Wanted,
    grads: &mut ChunkGrads<'_, T>,
) {
    let c = psi.batch;
    let ni = circ.n_inputs();
    let mut scratch = Scratch {
        acc4: vec![T::zero(); 4 * c],
        m: vec![T::zero(); 8 * c],
        d: vec![T::zero(); 8 * c],
        tmp: vec![T::zero(); 8 * c],
        lane: vec![T::zero(); c],
    };
    if let Some(map) = &plan.layout.final_map {
        permute_rows(&mut psi, &map.table);
        permute_rows(&mut lam, &map.table);
    }
    for step in plan.steps.iter().rev() {
        match step {
            PlanStep::Block(bp) => {
                let bp = plan.block(bp);
                block_backward(
                    plan,
                    bp,
                    cache,
                    [&mut psi, &mut lam],
                    wanted,
                    &mut scratch,
                    grads,
                );
            }
            PlanStep::Cx { control, target } => {
                cx_swap(&mut psi, *control, *target);
                cx_swap(&mut lam, *control, *target);
            }
            PlanStep::Op(i) => {
                let op = &circ.ops()[*i];
                let a = op.resolve(&plan.params, &cache.inputs, ni, c);
                let (dp, di) = (&mut *grads.params, &mut *grads.inputs);
                let par = Parallelism::Serial;
                adjoint::step(
                    op,
                    &a,
                    &mut psi,
                    &mut lam,
                    &mut scratch.lane,
                    par,
                    |angle, g| match angle {
                        Angle::Param(p) => {
                            for &v in g {
                                dp[p] += v;
                            }
                        }
                        Angle::Input(ii) => {
                            for (b, &v) in g.iter().enumerate() {
                                di[b * ni + ii] += v;
                            }
                        }
                        Angle::Const(_) => {}
                    },
                );
            }
        }
    }
}

/// One block's backward step: `ψ ← M^†ψ`, `λ ← M^†λ` in one pass, accumulating what the wanted
/// gradients read ([`Accum`]), then those gradients: the walk over every constituent, one
/// probed trace, or nothing.
fn block_backward<T: Scalar>(
    plan: &Plan<T>,
    bp: BlockRef<'_, T>,
    cache: &mut KeyCache<T>,
    [psi, lam]: [&mut StateBatch<T>; 2],
    wanted: Wanted,
    scratch: &mut Scratch<T>,
    grads: &mut ChunkGrads<'_, T>,
) {
    let c = psi.batch;
    let ni = grads.n_inputs;
    let accum = match (wanted, bp.layout.probe) {
        (Wanted::All, _) => Accum::Anti,
        (Wanted::InputsOnly, _) if !bp.layout.reads_inputs => Accum::Skip,
        (Wanted::InputsOnly, Some(pr)) => Accum::Probe(pr.axis),
        (Wanted::InputsOnly, None) => Accum::Anti,
    };
    let a = &mut scratch.acc4[..accum_lanes(accum) * c];
    a.fill(T::zero());
    LanesPass::run(plan, bp, cache, &mut scratch.m, &mut scratch.tmp);
    match bp.shared() {
        Some(e) => {
            let dg = dagger8(e);
            qsac_autodiff::simd::dispatch(BackPass {
                psi,
                lam,
                pairs: bp.layout.pairs.get(),
                d: dg.map(Shared),
                accum,
                a,
            });
        }
        None => {
            dagger_lanes(&scratch.m, &mut scratch.d, c);
            let d = &scratch.d;
            let co: [&[T]; 8] = std::array::from_fn(|e| &d[e * c..(e + 1) * c]);
            qsac_autodiff::simd::dispatch(BackPass {
                psi,
                lam,
                pairs: bp.layout.pairs.get(),
                d: co.map(Lane),
                accum,
                a,
            });
        }
    }
    match accum {
        Accum::Anti => {
            qsac_autodiff::simd::dispatch(WalkPass {
                bp,
                cache,
                s: a,
                acc: &mut scratch.lane,
                grads,
            });
        }
        Accum::Probe(_) => {
            let pr = bp.layout.probe.expect("a probed block has its probe");
            let two_c = T::from_f64(2.0 * pr.c);
            for (b, &v) in a.iter().enumerate() {
                grads.inputs[b * ni + pr.input] += two_c * v;
            }
        }
        Accum::Skip => {}
    }
}

/// Every slot's gradient of block `bp` from `s`, the anti-Hermitian part of `R` at the
/// block's output (`4 c` lanes, turned into Pauli lanes in place; `acc`: `c` lanes of
/// scratch): the walk of [`block_backward`], for a caller that accumulated `s` itself (the
/// amplitude layout sums it over tiles). `cache` must hold the block's keys
/// ([`LanesPass::run`]).
pub(super) fn walk_block<T: Scalar>(
    bp: BlockRef<'_, T>,
    cache: &KeyCache<T>,
    s: &mut [T],
    acc: &mut [T],
    grads: &mut ChunkGrads<'_, T>,
) {
    qsac_autodiff::simd::dispatch(WalkPass {
        bp,
        cache,
        s,
        acc,
        grads,
    });
}

/// The per-slot part of a block's backward step, inside `pulp` dispatch: from the sweep's
/// anti-Hermitian lanes (`s`, `4 c`, turned into the walk's Pauli lanes in place), every
/// slot's gradient, walking the constituents back in Pauli form ([`super::pauli`]). The walk's
/// state is 4 lanes per sample, so it runs one constituent at a time over the chunk's samples
/// (loops that vectorise at any chunk size, compacted chunks included).
struct WalkPass<'a, 'g, T: Scalar> {
    bp: BlockRef<'a, T>,
    cache: &'a KeyCache<T>,
    s: &'a mut [T],
    acc: &'a mut [T],
    grads: &'a mut ChunkGrads<'g, T>,
}

impl<T: Scalar> pulp::WithSimd for WalkPass<'_, '_, T> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let WalkPass {
            bp,
            cache,
            s,
            acc,
            grads,
        } = self;
        let (dp, di, ni) = (&mut *grads.params, &mut *grads.inputs, grads.n_inputs);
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
                    ChunkPauli::Uniform(g) => {
                        for ((((a, &w), &x), &y), &z) in lanes {
                            *a = trace(&g, [w, x, y, z]);
                        }
                    }
                    ChunkPauli::Lanes(m) => {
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
                ChunkPauli::Uniform(m) => {
                    for ((x, y), z) in lanes {
                        [*x, *y, *z] = turn(&m, [*x, *y, *z]);
                    }
                }
                ChunkPauli::Lanes(u) => {
                    for (b, ((x, y), z)) in lanes.enumerate() {
                        [*x, *y, *z] = turn(&rotation_of(&entries_at(u, c, b)), [*x, *y, *z]);
                    }
                }
            }
        }
    }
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
