//! The large-state path of [`super::FusedCircuit`]: from [`LARGE_MIN_QUBITS`] qubits, a batch
//! that fills at most one register block of samples (8 in f64, 16 in f32: [`is_large`]) runs
//! one sample at a time, its state split into cache-sized tiles ([`super::tiles`]) instead of
//! into batch chunks. The batch chunks of the small-state path cannot feed two threads here,
//! and past the cache every step would stream the whole state from memory.
//!
//! **Passes.** The compiled steps in circuit order (blocks, CNOTs as row swaps, other ops;
//! the CNOT relabelling of the small-state path is not used) are grouped into passes
//! ([`super::tiles::group_steps`]); a pass loads each tile ([`Blocking`]: `2^14` amplitudes in
//! f64, `2^15` in f32, 256 KiB of re + im, so that ψ's and λ's tiles sit in L2 together) into
//! a scratch buffer, applies every step of its group there and writes it back. Tiles are
//! disjoint, so a pass runs them on rayon threads (amplitude parallelism) when
//! [`Parallelism`] allows and the state has at least `min_elems` amplitudes, and the states
//! are bit-identical whatever the thread count.
//!
//! **Gradients.** The backward sweep runs the groups last first, each tile uncomputing ψ and
//! λ step by step in reverse; a block accumulates the anti-Hermitian part of `Σ ψ λ^†` over
//! its tile (summed over the tile's amplitudes in index order), and an unfused op's adjoint
//! step ([`adjoint::step`]) contracts over the tile. **Summation order**: every tile's
//! partial sums are kept, then added in tile order (tile 0 first, the order of
//! [`super::tiles::split`]), and each block's gradient walk ([`walk_block`]) runs once on the
//! sum, the group's blocks last first. No sum depends on which thread ran which tile, so the
//! gradients are the same bits for any thread count, serial included, and from run to run.
//!
//! **Readout.** `<Z_q>` ([`expect_z`]) and the adjoint's start `λ = Σ_q g_q Z_q ψ`
//! ([`weighted_z`]) are one pass each over chunks of the state, on threads like the passes,
//! with chunk partial sums added in chunk order.
//!
//! **Memory.** A sample holds ψ and, backward, λ: two state vectors, plus per thread two
//! scratch tiles and the passes' lists of tile segments (a few MiB at 26 qubits). No pair
//! tables are built (the cores index tile rows directly) and nothing is kept per step.

use super::cores::{Accum, back2, dagger8, entries_at, rot2};
use super::layout::Step;
use super::plan::{BlockPlan, KeyCache, LanesPass, Plan, PlanStep};
use super::sweep::{ChunkGrads, walk_block};
use super::tiles::{Group, Tile, gather, group_steps, scatter, split};
use crate::circuit::{Angle, Circuit};
use crate::kernels::cores::Shared;
use crate::kernels::drivers::{bit_of, insert_zero_bit};
use crate::kernels::{self, GateAngles, Parallelism};
use crate::reference::adjoint;
use qsac_autodiff::{Scalar, StateBatch};
use rayon::prelude::*;

/// From this many qubits (`2^14` amplitudes per sample, 256 KiB in f64) a small batch takes the
/// large-state path; it is never taken at the paper's 6 to 8 qubits.
pub(super) const LARGE_MIN_QUBITS: usize = 14;

/// Whether `batch` samples of `n` qubits take the large-state path: a large state and a batch
/// of at most one register block (the small-state path's smallest chunk, which would run the
/// whole batch on one thread).
pub(super) fn is_large<T: Scalar>(n: usize, batch: usize) -> bool {
    n >= LARGE_MIN_QUBITS && batch <= 64 / std::mem::size_of::<T>()
}

/// Bytes of one state tile (re + im): ψ's and λ's tiles together take half of this
/// machine's 2 MiB L2 per core.
const TILE_BYTES: usize = 256 * 1024;

/// Segments of a tile are at least `2^8` amplitudes (2 KiB in f64), long enough that a
/// strided gather streams.
const MIN_SEGMENT_BITS: usize = 8;

/// The tile shape of the passes.
#[derive(Clone, Copy, Debug)]
pub(super) struct Blocking {
    /// Bits per tile.
    pub(super) tile_bits: usize,
    /// High (strided) bits per tile at most.
    pub(super) max_high: usize,
}

impl Blocking {
    /// [`TILE_BYTES`] of `T`; `QSAC_TILE_BITS` overrides the tile bits for tuning.
    pub(super) fn for_type<T>() -> Self {
        let amps = TILE_BYTES / (2 * std::mem::size_of::<T>());
        let tile_bits = std::env::var("QSAC_TILE_BITS")
            .ok()
            .and_then(|v| v.parse::<usize>().ok())
            .unwrap_or(amps.ilog2() as usize)
            .max(2);
        Blocking {
            tile_bits,
            max_high: tile_bits.saturating_sub(MIN_SEGMENT_BITS).max(2),
        }
    }
}

/// A compiled step in circuit order, by physical bits.
enum LStep<'a> {
    Block(&'a BlockPlan, usize),
    Cx(usize, usize),
    Op(usize),
}

/// A step of one pass, on tile bits.
enum TileStep<T> {
    /// A block's 2x2 `m` on tile bit `q`; `k`: the block's place among the group's blocks.
    Block {
        q: usize,
        m: [T; 8],
        k: usize,
    },
    Cx {
        qc: usize,
        qt: usize,
    },
    /// Circuit op `op` (compiled step `step`) on the tile's wires `wires`.
    Op {
        op: usize,
        step: usize,
        wires: Vec<usize>,
    },
}

/// One call's passes over a compiled circuit: the steps with their blocks' plans, grouped.
pub(super) struct Passes<'a, T> {
    circ: &'a Circuit,
    plan: &'a Plan<T>,
    steps: Vec<LStep<'a>>,
    pub(super) groups: Vec<Group>,
    pub(super) threads: bool,
}

/// What one sample evaluates once: its key cache, every block's 2x2 (by step), every op's
/// angles (by step).
struct Sample<T> {
    cache: KeyCache<T>,
    mats: Vec<[T; 8]>,
    angles: Vec<Option<GateAngles>>,
}

/// One tile's partial sums of a backward pass: per block of the group the anti-Hermitian
/// lanes, and (only when the group holds an op) the ops' parameter and input gradients.
struct Partial<T> {
    anti: Vec<[T; 4]>,
    dp: Vec<T>,
    di: Vec<T>,
}

/// A backward pass's per-thread scratch: ψ's and λ's tile, a block's accumulator lanes, an
/// op's gradient lane.
struct BackScratch<T: Scalar> {
    psi: StateBatch<T>,
    lam: StateBatch<T>,
    acc: Vec<T>,
    lane: Vec<T>,
}

impl<'a, T: Scalar> Passes<'a, T> {
    pub(super) fn new(
        circ: &'a Circuit,
        steps: &[Step],
        plan: &'a Plan<T>,
        blocking: Blocking,
        par: Parallelism,
    ) -> Self {
        let n = circ.n_qubits();
        let mut blocks: Vec<Option<&BlockPlan>> = vec![None; steps.len()];
        for ps in &plan.steps {
            if let PlanStep::Block(bp) = ps {
                blocks[bp.step] = Some(bp);
            }
        }
        let steps: Vec<LStep<'a>> = steps
            .iter()
            .enumerate()
            .map(|(i, s)| match s {
                Step::Block(b) => {
                    LStep::Block(blocks[i].expect("a planned block"), bit_of(n, b.wire()))
                }
                Step::Cx { control, target } => LStep::Cx(bit_of(n, *control), bit_of(n, *target)),
                Step::Op(i) => LStep::Op(*i),
            })
            .collect();
        let masks: Vec<u64> = steps
            .iter()
            .map(|s| match s {
                LStep::Block(_, p) => 1u64 << p,
                LStep::Cx(c, t) => 1u64 << c | 1u64 << t,
                LStep::Op(i) => circ.ops()[*i]
                    .wires
                    .iter()
                    .fold(0, |m, &w| m | 1u64 << bit_of(n, w)),
            })
            .collect();
        let groups = group_steps(n, &masks, blocking.tile_bits, blocking.max_high);
        let threads = matches!(par, Parallelism::Rayon { min_elems } if (1usize << n) >= min_elems);
        Passes {
            circ,
            plan,
            steps,
            groups,
            threads,
        }
    }

    fn sample(&self, inputs: &[T]) -> Sample<T> {
        let ni = self.circ.n_inputs();
        let mut cache = KeyCache::new(inputs.to_vec(), ni, 1);
        let (mut m, mut tmp) = (vec![T::zero(); 8], vec![T::zero(); 8]);
        let mut mats = vec![[T::zero(); 8]; self.steps.len()];
        let mut angles = Vec::with_capacity(self.steps.len());
        for (i, st) in self.steps.iter().enumerate() {
            angles.push(None);
            match st {
                LStep::Block(bp, _) => {
                    let br = self.plan.block(bp);
                    mats[i] = br.shared().unwrap_or_else(|| {
                        LanesPass::run(self.plan, br, &mut cache, &mut m, &mut tmp);
                        entries_at(&m, 1, 0)
                    });
                }
                LStep::Op(k) => {
                    let op = &self.circ.ops()[*k];
                    angles[i] = Some(op.resolve(&self.plan.params, &cache.inputs, ni, 1));
                }
                LStep::Cx(..) => {}
            }
        }
        Sample {
            cache,
            mats,
            angles,
        }
    }

    /// The group's steps on its tile bits.
    fn tile_steps(&self, g: &Group, mats: &[[T; 8]]) -> Vec<TileStep<T>> {
        let (t, tb) = (&g.tiling, g.tiling.bits());
        let mut k = 0;
        g.steps
            .clone()
            .map(|i| match &self.steps[i] {
                LStep::Block(_, p) => {
                    k += 1;
                    TileStep::Block {
                        q: t.local(*p),
                        m: mats[i],
                        k: k - 1,
                    }
                }
                LStep::Cx(c, tt) => TileStep::Cx {
                    qc: t.local(*c),
                    qt: t.local(*tt),
                },
                LStep::Op(o) => {
                    let n = self.circ.n_qubits();
                    let wires = self.circ.ops()[*o]
                        .wires
                        .iter()
                        .map(|&w| tb - 1 - t.local(bit_of(n, w)))
                        .collect();
                    TileStep::Op {
                        op: *o,
                        step: i,
                        wires,
                    }
                }
            })
            .collect()
    }

    /// One sample's final state from `|0..0>` (`inputs`: its row).
    pub(super) fn forward(&self, inputs: &[T]) -> StateBatch<T> {
        let n = self.circ.n_qubits();
        let smp = self.sample(inputs);
        let mut psi = StateBatch::zeros(n, 1);
        psi.re[0] = T::one();
        for g in &self.groups {
            let steps = self.tile_steps(g, &smp.mats);
            let tb = g.tiling.bits();
            let tiles = split(vec![&mut psi.re[..], &mut psi.im[..]], n, &g.tiling);
            let run = |s: &mut StateBatch<T>, mut tile: Tile<'_, T>| {
                gather(&tile[0], &mut s.re);
                gather(&tile[1], &mut s.im);
                pulp::Arch::new().dispatch(TileForward {
                    circ: self.circ,
                    steps: &steps,
                    angles: &smp.angles,
                    s,
                });
                scatter(&s.re, &mut tile[0]);
                scatter(&s.im, &mut tile[1]);
            };
            if self.threads && tiles.len() > 1 {
                tiles
                    .into_par_iter()
                    .for_each_init(|| StateBatch::zeros(tb, 1), run);
            } else {
                let mut s = StateBatch::zeros(tb, 1);
                tiles.into_iter().for_each(|t| run(&mut s, t));
            }
        }
        psi
    }

    /// One sample's backward sweep from its final state `psi` and the adjoint `lam` at the
    /// output (both uncomputed in place to `|0..0>`'s side), adding `∂/∂params` into `dp`
    /// and the sample's input gradients into `di`.
    pub(super) fn backward(
        &self,
        inputs: &[T],
        psi: &mut StateBatch<T>,
        lam: &mut StateBatch<T>,
        dp: &mut [T],
        di: &mut [T],
    ) {
        let (n, ni, np) = (
            self.circ.n_qubits(),
            self.circ.n_inputs(),
            self.circ.n_params(),
        );
        let mut smp = self.sample(inputs);
        let (mut m, mut tmp) = (vec![T::zero(); 8], vec![T::zero(); 8]);
        for g in self.groups.iter().rev() {
            let steps = self.tile_steps(g, &smp.mats);
            let nb = steps
                .iter()
                .filter(|s| matches!(s, TileStep::Block { .. }))
                .count();
            let has_op = steps.iter().any(|s| matches!(s, TileStep::Op { .. }));
            let tb = g.tiling.bits();
            let bufs = vec![
                &mut psi.re[..],
                &mut psi.im[..],
                &mut lam.re[..],
                &mut lam.im[..],
            ];
            let tiles = split(bufs, n, &g.tiling);
            let angles = &smp.angles;
            let run = |sc: &mut BackScratch<T>, mut tile: Tile<'_, T>| -> Partial<T> {
                gather(&tile[0], &mut sc.psi.re);
                gather(&tile[1], &mut sc.psi.im);
                gather(&tile[2], &mut sc.lam.re);
                gather(&tile[3], &mut sc.lam.im);
                let mut part = Partial {
                    anti: vec![[T::zero(); 4]; nb],
                    dp: vec![T::zero(); if has_op { np } else { 0 }],
                    di: vec![T::zero(); if has_op { ni } else { 0 }],
                };
                pulp::Arch::new().dispatch(TileBackward {
                    circ: self.circ,
                    steps: &steps,
                    angles,
                    sc,
                    part: &mut part,
                });
                scatter(&sc.psi.re, &mut tile[0]);
                scatter(&sc.psi.im, &mut tile[1]);
                scatter(&sc.lam.re, &mut tile[2]);
                scatter(&sc.lam.im, &mut tile[3]);
                part
            };
            let scratch = || BackScratch {
                psi: StateBatch::zeros(tb, 1),
                lam: StateBatch::zeros(tb, 1),
                acc: vec![T::zero(); 2 << tb],
                lane: vec![T::zero(); 1],
            };
            let parts: Vec<Partial<T>> = if self.threads && tiles.len() > 1 {
                tiles.into_par_iter().map_init(scratch, run).collect()
            } else {
                let mut sc = scratch();
                tiles.into_iter().map(|t| run(&mut sc, t)).collect()
            };
            // The tiles' partial sums in tile order (see the module docs).
            let mut anti = vec![[T::zero(); 4]; nb];
            for p in &parts {
                for (a, v) in anti.iter_mut().zip(&p.anti) {
                    for e in 0..4 {
                        a[e] += v[e];
                    }
                }
                for (a, v) in dp.iter_mut().zip(&p.dp) {
                    *a += *v;
                }
                for (a, v) in di.iter_mut().zip(&p.di) {
                    *a += *v;
                }
            }
            let mut k = nb;
            for st in self.steps[g.steps.clone()].iter().rev() {
                if let LStep::Block(bp, _) = st {
                    k -= 1;
                    let br = self.plan.block(bp);
                    LanesPass::run(self.plan, br, &mut smp.cache, &mut m, &mut tmp);
                    let mut s = anti[k];
                    let mut acc = [T::zero()];
                    let mut grads = ChunkGrads {
                        params: &mut *dp,
                        inputs: &mut *di,
                        n_inputs: ni,
                    };
                    walk_block(br, &smp.cache, &mut s, &mut acc, &mut grads);
                }
            }
        }
    }
}

/// Amplitudes per chunk of the readout passes ([`expect_z`], [`weighted_z`]).
const READOUT_BITS: usize = 12;

/// `<Z_q>` of one sample's state (`[q]`), in one pass over chunks of `2^12` amplitudes (on
/// rayon threads when `threads`): each chunk's probability mass and mass with bit `p` set
/// (for its own bits by halving the chunk's probabilities, for the bits above from the chunk
/// index), added up in chunk order, so the result does not depend on the thread count.
pub(super) fn expect_z<T: Scalar>(psi: &StateBatch<T>, threads: bool) -> Vec<T> {
    let n = psi.n_qubits;
    let l = READOUT_BITS.min(n);
    let part = |(j, (re, im)): (usize, (&[T], &[T]))| -> Vec<T> {
        // [total, mass with bit p set for p in 0..n]
        let mut out = vec![T::zero(); n + 1];
        let mut p: Vec<T> = re.iter().zip(im).map(|(&r, &i)| r * r + i * i).collect();
        let mut len = p.len();
        for b in (0..l).rev() {
            let half = len / 2;
            let (lo, hi) = p[..len].split_at_mut(half);
            for (a, &v) in lo.iter_mut().zip(hi.iter()) {
                out[1 + b] += v;
                *a += v;
            }
            len = half;
        }
        out[0] = p[0];
        for b in l..n {
            if j >> (b - l) & 1 == 1 {
                out[1 + b] = out[0];
            }
        }
        out
    };
    let chunks = psi.re.chunks(1 << l).zip(psi.im.chunks(1 << l)).enumerate();
    let parts: Vec<Vec<T>> = if threads {
        chunks
            .collect::<Vec<_>>()
            .into_par_iter()
            .map(part)
            .collect()
    } else {
        chunks.map(part).collect()
    };
    let mut tot = vec![T::zero(); n + 1];
    for p in &parts {
        for (a, &v) in tot.iter_mut().zip(p) {
            *a += v;
        }
    }
    let two = T::from_f64(2.0);
    (0..n)
        .map(|q| tot[0] - two * tot[1 + bit_of(n, q)])
        .collect()
}

/// `λ = Σ_q g_q Z_q ψ` for one sample, in one pass (on rayon threads when `threads`): the
/// weight of row `k`, `Σ_q ±g_q`, is a table entry for `k`'s low 12 bits plus one for the
/// bits above, so no weight vector of the state's size is built.
pub(super) fn weighted_z<T: Scalar>(psi: &StateBatch<T>, g: &[T], threads: bool) -> StateBatch<T> {
    let n = psi.n_qubits;
    let l = READOUT_BITS.min(n);
    // Weights over the bits `bits` (a table indexed by those bits, lowest first).
    let table = |bits: std::ops::Range<usize>| -> Vec<T> {
        let mut w = vec![T::zero()];
        for p in bits {
            let gq = g[n - 1 - p];
            let lo: Vec<T> = w.iter().map(|&v| v + gq).collect();
            let hi: Vec<T> = w.iter().map(|&v| v - gq).collect();
            w = lo;
            w.extend(hi);
        }
        w
    };
    let (w_lo, w_hi) = (table(0..l), table(l..n));
    let mut lam = StateBatch::zeros(n, 1);
    // (chunk index, ((λ re, λ im), (ψ re, ψ im)))
    type Rows<'r, T> = (usize, ((&'r mut [T], &'r mut [T]), (&'r [T], &'r [T])));
    let run = |(j, ((lr, li), (pr, pi))): Rows<'_, T>| {
        let h = w_hi[j];
        for k in 0..lr.len() {
            let w = h + w_lo[k];
            lr[k] = w * pr[k];
            li[k] = w * pi[k];
        }
    };
    let c = 1usize << l;
    let out = lam.re.chunks_mut(c).zip(lam.im.chunks_mut(c));
    let inp = psi.re.chunks(c).zip(psi.im.chunks(c));
    if threads {
        out.zip(inp)
            .enumerate()
            .collect::<Vec<_>>()
            .into_par_iter()
            .for_each(run);
    } else {
        out.zip(inp).enumerate().for_each(run);
    }
    lam
}

/// A pass's steps on one tile (`s`: the tile, `2^tb` amplitudes of one sample), inside `pulp`
/// dispatch.
struct TileForward<'a, T: Scalar> {
    circ: &'a Circuit,
    steps: &'a [TileStep<T>],
    angles: &'a [Option<GateAngles>],
    s: &'a mut StateBatch<T>,
}

impl<T: Scalar> pulp::WithSimd for TileForward<'_, T> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let s = self.s;
        for st in self.steps {
            match st {
                TileStep::Block { q, m, .. } => rot_bit(&mut s.re, &mut s.im, *q, *m),
                TileStep::Cx { qc, qt } => {
                    swap_bits(&mut s.re, *qc, *qt);
                    swap_bits(&mut s.im, *qc, *qt);
                }
                TileStep::Op { op, step, wires } => {
                    let op = &self.circ.ops()[*op];
                    let a = self.angles[*step].as_ref().expect("an op's angles");
                    kernels::apply_gate(s, op.gate, wires, a, Parallelism::Serial);
                }
            }
        }
    }
}

/// A pass's steps backward on one tile of ψ and λ, inside `pulp` dispatch.
struct TileBackward<'a, T: Scalar> {
    circ: &'a Circuit,
    steps: &'a [TileStep<T>],
    angles: &'a [Option<GateAngles>],
    sc: &'a mut BackScratch<T>,
    part: &'a mut Partial<T>,
}

impl<T: Scalar> pulp::WithSimd for TileBackward<'_, T> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let (sc, part) = (self.sc, self.part);
        for st in self.steps.iter().rev() {
            match st {
                TileStep::Block { q, m, k } => {
                    part.anti[*k] = back_bit(sc, *q, dagger8(*m));
                }
                TileStep::Cx { qc, qt } => {
                    for v in [
                        &mut sc.psi.re,
                        &mut sc.psi.im,
                        &mut sc.lam.re,
                        &mut sc.lam.im,
                    ] {
                        swap_bits(v, *qc, *qt);
                    }
                }
                TileStep::Op { op, step, .. } => {
                    let op = &self.circ.ops()[*op];
                    let a = self.angles[*step].as_ref().expect("an op's angles");
                    let (dp, di) = (&mut part.dp, &mut part.di);
                    // The op's wires on the tile: a copy of the op with them.
                    let local = crate::circuit::Op {
                        gate: op.gate,
                        wires: wires_of(st).to_vec(),
                        angles: op.angles.clone(),
                    };
                    adjoint::step(
                        &local,
                        a,
                        &mut sc.psi,
                        &mut sc.lam,
                        &mut sc.lane,
                        Parallelism::Serial,
                        |angle, g| match angle {
                            Angle::Param(p) => dp[p] += g[0],
                            Angle::Input(i) => di[i] += g[0],
                            Angle::Const(_) => {}
                        },
                    );
                }
            }
        }
    }
}

fn wires_of<T>(st: &TileStep<T>) -> &[usize] {
    match st {
        TileStep::Op { wires, .. } => wires,
        _ => &[],
    }
}

/// `(a, c) ← M (a, c)` on every pair of tile bit `q` (one sample: a pair's rows are single
/// amplitudes, and the `2^q` pairs of a run are contiguous, which the cores vectorise).
#[inline(always)]
fn rot_bit<T: Scalar>(re: &mut [T], im: &mut [T], q: usize, m: [T; 8]) {
    let h = 1usize << q;
    let co = m.map(Shared);
    for (r, i) in re.chunks_exact_mut(2 * h).zip(im.chunks_exact_mut(2 * h)) {
        let (r0, r1) = r.split_at_mut(h);
        let (i0, i1) = i.split_at_mut(h);
        rot2(co, r0, i0, r1, i1);
    }
}

/// The backward step of a block on tile bit `q`: `ψ ← D ψ`, `λ ← D λ` (`D = M^†`), returning
/// the anti-Hermitian lanes of `Σ ψ λ^†` before the step, summed over the tile in index order.
#[inline(always)]
fn back_bit<T: Scalar>(sc: &mut BackScratch<T>, q: usize, d: [T; 8]) -> [T; 4] {
    let h = 1usize << q;
    let co = d.map(Shared);
    let acc = &mut sc.acc[..4 * h];
    acc.fill(T::zero());
    let runs = sc
        .psi
        .re
        .chunks_exact_mut(2 * h)
        .zip(sc.psi.im.chunks_exact_mut(2 * h))
        .zip(sc.lam.re.chunks_exact_mut(2 * h))
        .zip(sc.lam.im.chunks_exact_mut(2 * h));
    for (((pr, pi), lr), li) in runs {
        let (pr0, pr1) = pr.split_at_mut(h);
        let (pi0, pi1) = pi.split_at_mut(h);
        let (lr0, lr1) = lr.split_at_mut(h);
        let (li0, li1) = li.split_at_mut(h);
        back2(
            co,
            [pr0, pi0, pr1, pi1],
            [lr0, li0, lr1, li1],
            Accum::Anti,
            acc,
        );
    }
    std::array::from_fn(|e| {
        let mut t = T::zero();
        for &v in &acc[e * h..(e + 1) * h] {
            t += v;
        }
        t
    })
}

/// CNOT on tile bits: swap the amplitudes with control bit `qc` set and target bit `qt`
/// clear with their partners.
#[inline(always)]
fn swap_bits<T: Scalar>(v: &mut [T], qc: usize, qt: usize) {
    let (lo, hi) = (qc.min(qt), qc.max(qt));
    for k in 0..v.len() / 4 {
        let i = insert_zero_bit(insert_zero_bit(k, lo), hi) | 1 << qc;
        v.swap(i, i | 1 << qt);
    }
}

#[cfg(test)]
mod tests {
    //! The large-state path against the per-gate reference, on random circuits with tiles
    //! small enough that a few qubits cross many tile and group boundaries.
    use super::*;
    use crate::reference::{adjoint as ref_adjoint, simulate};
    use crate::tests::{max_diff, random_circuit, vals};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn check(circ: &Circuit, blocking: Blocking, rng: &mut ChaCha8Rng) {
        let fc = super::super::FusedCircuit::new(circ);
        let (n, np, ni) = (circ.n_qubits(), circ.n_params(), circ.n_inputs());
        let params = vals(rng, np);
        let inputs = vals(rng, ni);
        let g = vals(rng, n);
        let want = simulate::forward(circ, &params, &inputs, 1, Parallelism::Serial).unwrap();
        let v0 = ref_adjoint::vjp_z(circ, &params, &inputs, 1, &g, Parallelism::Serial).unwrap();
        let mut results = Vec::new();
        for par in [Parallelism::Serial, Parallelism::Rayon { min_elems: 0 }] {
            let plan = Plan::with_walk(&fc.steps, &fc.layout, &params);
            let passes = Passes::new(circ, &fc.steps, &plan, blocking, par);
            let mut psi = passes.forward(&inputs);
            assert!(psi.max_abs_diff(&want) < 1e-12, "n={n} {blocking:?}");
            let mut lam = weighted_z(&psi, &g, false);
            let (mut dp, mut di) = (vec![0.0; np], vec![0.0; ni]);
            passes.backward(&inputs, &mut psi, &mut lam, &mut dp, &mut di);
            assert!(max_diff(&dp, &v0.d_params) < 1e-12, "n={n} {blocking:?}");
            assert!(max_diff(&di, &v0.d_inputs) < 1e-12, "n={n} {blocking:?}");
            // Uncomputed back to the start.
            assert!((psi.re[0].abs() - 1.0).abs() < 1e-12);
            results.push((dp, di));
        }
        // Threads change no bit.
        assert_eq!(results[0], results[1]);
    }

    #[test]
    fn tiled_passes_match_the_per_gate_path() {
        let mut rng = ChaCha8Rng::seed_from_u64(81);
        for (n, tile_bits, max_high) in [
            (3, 2, 2),
            (5, 3, 2),
            (6, 4, 2),
            (7, 4, 3),
            (8, 5, 2),
            (9, 6, 4),
        ] {
            let blocking = Blocking {
                tile_bits,
                max_high,
            };
            check(
                &random_circuit(&mut rng, n, 20 * n, 4, 3),
                blocking,
                &mut rng,
            );
            check(&crate::templates::reuploading(n, 2), blocking, &mut rng);
        }
        // A tile as large as the state: one pass.
        check(
            &random_circuit(&mut rng, 5, 60, 4, 3),
            Blocking {
                tile_bits: 8,
                max_high: 2,
            },
            &mut rng,
        );
    }

    #[test]
    fn readout_passes_match_the_batched_readout() {
        let mut rng = ChaCha8Rng::seed_from_u64(83);
        for n in [1, 5, 12, 13, 15] {
            let psi = crate::tests::random_state(n, 1, &mut rng);
            let g = vals(&mut rng, n);
            let z0 = crate::observable::expect_z(&psi);
            let l0 = crate::observable::apply_weighted_z(&psi, &g);
            for threads in [false, true] {
                assert!(max_diff(&expect_z(&psi, threads), &z0) < 1e-13, "n={n}");
                assert!(
                    weighted_z(&psi, &g, threads).max_abs_diff(&l0) < 1e-13,
                    "n={n}"
                );
            }
            assert_eq!(expect_z(&psi, false), expect_z(&psi, true));
        }
    }

    #[test]
    fn large_states_take_the_tiled_path_through_the_public_calls() {
        // Around the threshold (13 qubits: chunks; 14, 15: tiles of 2^14 in f64, so one and
        // two tiles) and the batch limit (8 in f64 tiled, 9 chunked): forward, the kept
        // states' VJP and the VJP from scratch against the per-gate path.
        use super::super::{FusedCircuit, Wanted};
        let mut rng = ChaCha8Rng::seed_from_u64(82);
        for (n, batch) in [(13, 1), (14, 1), (14, 8), (14, 9), (15, 1), (15, 3)] {
            assert_eq!(is_large::<f64>(n, batch), n >= 14 && batch <= 8);
            let circ = if n == 15 {
                random_circuit(&mut rng, n, 60, 4, 3)
            } else {
                crate::templates::reuploading(n, 2)
            };
            let fc = FusedCircuit::new(&circ);
            let (np, ni) = (circ.n_params(), circ.n_inputs());
            let params = vals(&mut rng, np);
            let inputs = vals(&mut rng, batch * ni);
            let mut g = vals(&mut rng, batch * n);
            if batch == 3 {
                g[n..2 * n].fill(0.0);
            }
            let ser = Parallelism::Serial;
            let want = simulate::forward(&circ, &params, &inputs, batch, ser).unwrap();
            let v0 = ref_adjoint::vjp_z(&circ, &params, &inputs, batch, &g, ser).unwrap();
            for par in [ser, Parallelism::AUTO] {
                let got = fc.forward(&params, &inputs, batch, par).unwrap();
                assert!(got.max_abs_diff(&want) < 1e-12, "n={n} batch={batch}");
                let (z, kept) = fc
                    .z_expectations_keep(&params, &inputs, batch, par)
                    .unwrap();
                let v1 = fc
                    .vjp_z_from(&params, &inputs, &g, kept, par, Wanted::All)
                    .unwrap();
                assert_eq!(z, v1.z);
                assert!(max_diff(&v1.z, &v0.z) < 1e-12);
                assert!(
                    max_diff(&v1.d_params, &v0.d_params) < 1e-12,
                    "n={n} batch={batch}"
                );
                assert!(
                    max_diff(&v1.d_inputs, &v0.d_inputs) < 1e-12,
                    "n={n} batch={batch}"
                );
                let v2 = fc.vjp_z(&params, &inputs, batch, &g, par).unwrap();
                assert_eq!(v1, v2);
            }
        }
        // f32 near the f64 reference.
        let circ = crate::templates::reuploading(15, 2);
        let fc = FusedCircuit::new(&circ);
        let params = vals(&mut rng, circ.n_params());
        let inputs = vals(&mut rng, 15);
        let g = vals(&mut rng, 15);
        let f = |x: &[f64]| x.iter().map(|&v| v as f32).collect::<Vec<f32>>();
        let v0 = ref_adjoint::vjp_z(&circ, &params, &inputs, 1, &g, Parallelism::Serial).unwrap();
        let v1 = fc
            .vjp_z(&f(&params), &f(&inputs), 1, &f(&g), Parallelism::AUTO)
            .unwrap();
        let up = |x: &[f32]| x.iter().map(|&v| v as f64).collect::<Vec<f64>>();
        assert!(max_diff(&up(&v1.d_params), &v0.d_params) < 1e-4);
        assert!(max_diff(&up(&v1.z), &v0.z) < 1e-5);
    }

    #[test]
    fn the_20_qubit_ansatz_makes_few_full_passes() {
        // 20 qubits x 5 layers: 100 blocks and 100 CNOTs, one full pass each on the chunked
        // path; tiles of 2^14 (f64) or 2^15 (f32) amplitudes group them.
        let fc = super::super::FusedCircuit::new(&crate::templates::reuploading(20, 5));
        assert_eq!(fc.steps.len(), 200);
        let (p64, p32) = (
            fc.large_state_passes::<f64>(),
            fc.large_state_passes::<f32>(),
        );
        println!("20x5 passes: f64 {p64}, f32 {p32}");
        assert!(p64 <= 20 && p32 <= 20, "{p64} {p32}");
    }
}
