//! The amplitude layout of [`super::FusedCircuit`]: a batch of a few samples runs one sample
//! at a time, its amplitudes contiguous, so that the SIMD lanes run across amplitudes (the
//! qulacs / Lightning layout) where the batch layout would leave them empty. It is taken
//! ([`takes_amplitude_layout`]) for a large state (from [`LARGE_MIN_QUBITS`] qubits) at a
//! batch of at most one register block of samples (8 in f64, 16 in f32), where the batch
//! chunks could not feed two threads and every step would stream the whole state from
//! memory; and, under [`AmplitudeLayout::Measured`] (the default), for the small batches at
//! which it was measured faster: one sample from 6 qubits, up to 4 from 8 qubits.
//!
//! **Passes.** The compiled steps (blocks, CNOTs as row swaps, other ops; the CNOT
//! relabelling of the batch layout is not used) are grouped into passes, in circuit order
//! ([`super::tiles::group_steps`]) or, from [`LARGE_MIN_QUBITS`] qubits, with later steps
//! taken ahead of steps they commute with ([`super::tiles::schedule_steps`]) where
//! [`Passes::cost`], the forward's sweeps plus a few for each pass, says that is cheaper
//! (the random 20 x 5 circuit: 4 passes instead of 9; the re-uploading ansatz, a chain of
//! CNOTs, keeps circuit order); a pass loads each tile ([`Blocking`]: `2^14` amplitudes in
//! f64, `2^15` in f32, 256 KiB of re + im, so that ψ's and λ's tiles sit in L2 together) into
//! a scratch buffer, applies every step of its group there ([`super::amplitude_passes`]) and
//! writes it back. A state of at most one tile is one pass. From [`LARGE_MIN_QUBITS`] qubits a
//! CNOT folds into the block on its target next to it in its pass (`fold_cnots`): the pairs
//! of the target bit whose control reads 1 take `X M` (the CNOT after the block) or `M X`
//! (before), so block and CNOT are one sweep of the tile; and a block whose 2x2 has a
//! rotation's zeros sweeps without their terms (`sparse_forms`, the same values up to the sign
//! of a zero). Together measured 1.16-1.25x on the forward and 1.11-1.24x on the gradient of
//! 16- and 20-qubit random circuits, 1.05x on the re-uploading ansatz's forward
//! (`examples/folding.rs`, docs/performance.md). The forward then sweeps two consecutive
//! gates on tile bits from 3 up as one (`pair_gates`): each quad of amplitudes is loaded and
//! stored once for both, the same operations in the same order, so the same bits. Below 14
//! qubits none of this applies, so the forward stays the batch layout's bits. Tiles are
//! disjoint, so a pass
//! runs them on rayon threads (amplitude parallelism) when [`Parallelism`] allows and the
//! state has at least `min_elems` amplitudes, and the states are bit-identical whatever the
//! thread count.
//!
//! **Gradients.** The backward sweep runs the groups last first, each tile uncomputing ψ and
//! λ step by step in reverse; a block accumulates the anti-Hermitian part of `Σ ψ λ^†` over
//! its tile (in the lane order of [`super::amplitude_passes`]; a folded block the pairs of
//! each control value apart, those read in swapped slots turned back, `X A X`, before they
//! are added), and an unfused op's adjoint step
//! ([`adjoint::step`]) contracts over the tile. From [`LARGE_MIN_QUBITS`] qubits a block
//! whose one slot is its first constituent, a Pauli rotation `exp(-i c θ P)` (most blocks of
//! a random circuit), on tile bit 3 or up, sums one lane instead, the probe `Im Tr(P ψ λ^†)`
//! at its input, its gradient `2 c` times the sum, with no walk ([`Passes::probe`]), in a
//! form of its axis (`settle_probes`).
//! **Summation order**: every tile's partial sums are kept, then added in tile order (tile 0
//! first, the order of [`super::tiles::split`]), and each block's gradient walk
//! ([`walk_block`]) or probe runs once on the sum, the group's blocks last first. No sum
//! depends on which thread ran which tile, so the gradients are the same bits for any thread
//! count, serial included, and from run to run.
//! The batch layout sums in other orders, so the two layouts' gradients agree to rounding
//! (1e-12 in f64 in the tests), not bit for bit. Their forward states and `<Z_q>` below 13
//! qubits are the same bits (tested): every amplitude goes through the same arithmetic, and
//! both read `<Z_q>` out in index order. So the hybrid layers' batch-1 forward, which picks
//! the actions in training, is unchanged, and training batches (32, 256) stay in batch
//! chunks: the paper campaign's numerics fingerprints are the same before and after.
//!
//! **SIMD level.** From [`LARGE_MIN_QUBITS`] qubits a pass's tiles run at the widest level
//! present ([`qsac_autodiff::simd::dispatch_wide`]: AVX-512 where the CPU has it), below at
//! AVX2 + FMA as everything else. The cores are plain Rust over fixed-size arrays, whose
//! floating-point results the instruction set does not change; the forward and the backward
//! take register blocks of 16 f32 under AVX-512 ([`super::amplitude_passes::block_width`]),
//! 8 elsewhere, every amplitude through the same operations at either width. So an AVX-512
//! Xeon and an AVX2 EPYC give the same bits (tested: `simd_level_tests`). Measured against
//! AVX2 only (2026-12-24, AMD EPYC Zen 5 VM, `qsac bench gradients`, 5 interleaved runs,
//! medians): the forward of random 20 x 5 14.3 against 17.3 ms in f32 and 31.9 against 39.0
//! in f64, of random 24 x 5 in f32 302 against 357 ms. The backward's 16-wide blocks came
//! with its single sweep (docs/performance.md, 2026-12-25).
//!
//! **Readout.** `<Z_q>` ([`expect_z`]) and the adjoint's start `λ = Σ_q g_q Z_q ψ`
//! ([`weighted_z`]) are one pass each over chunks of the state, on threads like the passes,
//! with chunk partial sums added in chunk order.
//!
//! **Memory.** A sample holds ψ and, backward, λ: two state vectors, plus per thread two
//! scratch tiles and the passes' lists of tile segments (a few MiB at 26 qubits). No pair
//! tables are built for large states (the cores index tile rows directly) and nothing is kept
//! per step.

use super::amplitude_passes::{
    ACC_LEN, OCTET, QuadGate, anti_swapped, back_bit_ctrl, back_bit_form, back_bit_probe,
    block_width, rot_bit_ctrl, rot_bit_form, rot_pair, swap_bits,
};
use super::lane_passes::{
    ACC_ANTI, ACC_PROBE_X, ACC_PROBE_Y, ACC_PROBE_Z, Axis, Form, dagger8, entries_at,
};
use super::layout::{LARGE_MIN_QUBITS, Step};
use super::plan::{BlockPlan, KeyCache, LanesPass, Plan, PlanStep};
use super::sweep::{ChunkGrads, walk_block};
use super::tiles::{Group, PassBits, Tile, gather, group_steps, scatter, schedule_steps, split};
use crate::engines::reference::adjoint;
use crate::ir::circuit::{Angle, Circuit};
use crate::kernels::drivers::bit_of;
use crate::kernels::{self, GateAngles, Parallelism};
use qsac_autodiff::{Scalar, StateBatch};
use rayon::prelude::*;
use std::sync::Mutex;

/// Where small states take the amplitude layout ([`super::EngineOptions::amplitude_layout`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum AmplitudeLayout {
    /// Wherever it was measured faster than the batch layout: batch 1 from 6 qubits, batches
    /// 2 to 4 from 8, any batch of one register block from 14.
    #[default]
    Measured,
    /// For large states only (from 14 qubits), as before the small-state rule: small states
    /// always in batch chunks, for comparing the two layouts.
    LargeStatesOnly,
}

/// Whether `batch` samples of `n` qubits take the amplitude layout under `rule`.
///
/// Small states, measured on the re-uploading ansatz (6 to 12 qubits, 5 and 20 layers, one
/// thread, 2026-12-18, f32 and f64 alike): at batch 1 the amplitude layout was 10-20% faster
/// from 6 qubits and 1.4-3x from 8, slower at 4; at batches 2 to 4 faster from 8 qubits, not
/// at 6; at a full register block (8 in f64) 2-4x slower everywhere below 14 qubits.
pub(super) fn takes_amplitude_layout<T: Scalar>(
    n: usize,
    batch: usize,
    rule: AmplitudeLayout,
) -> bool {
    if n >= LARGE_MIN_QUBITS {
        return batch <= 64 / std::mem::size_of::<T>();
    }
    rule == AmplitudeLayout::Measured && ((batch == 1 && n >= 6) || (batch <= 4 && n >= 8))
}

/// Bytes of one state tile (re + im): ψ's and λ's tiles together take half of this
/// machine's 2 MiB L2 per core.
const TILE_BYTES: usize = 256 * 1024;

/// Segments of a tile are at least `2^8` amplitudes (2 KiB in f64), long enough that a
/// strided gather streams.
const MIN_SEGMENT_BITS: usize = 8;

/// How the steps become passes: the tile shape, and whether a pass may take steps out of
/// circuit order.
#[derive(Clone, Copy, Debug)]
pub(super) struct Blocking {
    /// Bits per tile.
    pub(super) tile_bits: usize,
    /// High (strided) bits per tile at most.
    pub(super) max_high: usize,
    /// Whether a pass also takes later steps that commute with the ones it leaves
    /// ([`super::tiles::schedule_steps`]), where that makes fewer passes than circuit order.
    pub(super) commute: bool,
}

impl Blocking {
    /// [`TILE_BYTES`] of `T`; `tile_bits` ([`super::EngineOptions::tile_bits`]) overrides
    /// the tile bits for tuning. Steps move past commuting ones from [`LARGE_MIN_QUBITS`]
    /// qubits (`n`): below, the passes keep circuit order and with it the batch layout's bits.
    pub(super) fn for_type<T>(tile_bits: Option<usize>, n: usize) -> Self {
        let amps = TILE_BYTES / (2 * std::mem::size_of::<T>());
        let tile_bits = tile_bits.unwrap_or(amps.ilog2() as usize).max(2);
        Blocking {
            tile_bits,
            max_high: tile_bits.saturating_sub(MIN_SEGMENT_BITS).max(2),
            commute: n >= LARGE_MIN_QUBITS,
        }
    }
}

/// A compiled step, by physical bits.
#[derive(Clone, Copy)]
enum LStep<'a> {
    Block(&'a BlockPlan, usize),
    Cx(usize, usize),
    Op(usize),
}

/// A step of one pass, on tile bits.
enum TileStep<T> {
    /// A block's 2x2 `m` on tile bit `q`; `k`: the block's place among the group's blocks;
    /// `probe`: the axis whose trace the backward takes for the block's one slot
    /// ([`Passes::probe`]), else it takes the anti-Hermitian sums.
    Block {
        q: usize,
        m: [T; 8],
        k: usize,
        form: Form,
        probe: Option<Axis>,
    },
    /// A block on tile bit `q` with a CNOT from tile bit `c` onto `q` folded into it
    /// ([`fold_cnots`]): `m[0] = M` on the pairs whose bit `c` is clear and `m[1]` on the
    /// others, `X M` when the CNOT came after the block (`after`), `M X` when before.
    Ctrl {
        q: usize,
        c: usize,
        m: [[T; 8]; 2],
        k: usize,
        after: bool,
        forms: [Form; 2],
        probe: Option<Axis>,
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
    /// Two consecutive gates swept as one ([`pair_gates`]), in circuit order.
    Pair(Box<[TileStep<T>; 2]>),
}

/// Which CNOTs of a pass fold into a block on their target ([`fold_cnots`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(super) enum Fold {
    /// None: every CNOT is a row swap of its own (below [`LARGE_MIN_QUBITS`] qubits, where
    /// the amplitude layout's forward must stay the batch layout's bits).
    Never,
    /// Those whose runs of one control value fill a register (control bit from 3 below the
    /// target, from 4 above it); the others would leave the cores on short runs.
    Fast,
    /// Every one that has a block to fold into (the tests, on small tiles).
    #[cfg(test)]
    Always,
}

impl Fold {
    fn allows(self, q: usize, c: usize) -> bool {
        match self {
            Fold::Never => false,
            Fold::Fast => (c < q && c >= 3) || (c > q && c >= 4),
            #[cfg(test)]
            Fold::Always => true,
        }
    }
}

/// A group's steps with each CNOT folded, where `fold` allows, into the nearest block on its
/// target on either side that no step between touches the CNOT's bits: the CNOT commutes
/// with those steps, so it moves next to the block, and block and CNOT are one 2x2 per
/// control value ([`TileStep::Ctrl`], the same arithmetic as the block then the swap, or the
/// swap then the block). A block takes one CNOT at most. `tb`: the tile's bits (an op's
/// `wires` count from the top).
fn fold_cnots<T: Scalar>(steps: Vec<TileStep<T>>, tb: usize, fold: Fold) -> Vec<TileStep<T>> {
    if fold == Fold::Never {
        return steps;
    }
    let touches = |st: &TileStep<T>, bits: u64| tile_bits_of(st, tb) & bits != 0;
    let mut steps: Vec<Option<TileStep<T>>> = steps.into_iter().map(Some).collect();
    for i in 0..steps.len() {
        let Some(TileStep::Cx { qc, qt }) = steps[i] else {
            continue;
        };
        if !fold.allows(qt, qc) {
            continue;
        }
        let bits = 1u64 << qc | 1u64 << qt;
        // The nearest live step on the CNOT's bits before it, else after it.
        let before = (0..i)
            .rev()
            .find(|&j| steps[j].as_ref().is_some_and(|s| touches(s, bits)));
        let after =
            (i + 1..steps.len()).find(|&j| steps[j].as_ref().is_some_and(|s| touches(s, bits)));
        let target = [(before, true), (after, false)]
            .into_iter()
            .find_map(|(j, cx_after)| match j.map(|j| (j, &steps[j])) {
                Some((j, Some(TileStep::Block { q, .. }))) if *q == qt => Some((j, cx_after)),
                _ => None,
            });
        let Some((j, cx_after)) = target else {
            continue;
        };
        let Some(TileStep::Block { q, m, k, probe, .. }) = steps[j].take() else {
            unreachable!("the target is a block");
        };
        let swapped = if cx_after {
            // X M: the rows swapped.
            [m[4], m[5], m[6], m[7], m[0], m[1], m[2], m[3]]
        } else {
            // M X: the columns swapped.
            [m[2], m[3], m[0], m[1], m[6], m[7], m[4], m[5]]
        };
        steps[j] = Some(TileStep::Ctrl {
            q,
            c: qc,
            m: [m, swapped],
            k,
            after: cx_after,
            forms: [Form::Full; 2],
            probe,
        });
        steps[i] = None;
    }
    steps.into_iter().flatten().collect()
}

/// A pass's read and write of the whole state, in sweeps of a tile ([`Passes::cost`]): from
/// `perf` on the random 20 x 5 circuit in f32 (2026-12-24), whose 9 passes took about 21% of
/// the forward's time (the gathers and scatters) and its 77 sweeps the rest, a pass costs
/// about 2.3 sweeps with the state in L3; more where it streams from memory.
const PASS_SWEEPS: usize = 3;

/// The steps cut into units that [`schedule_steps`] moves whole: each CNOT with the steps
/// just before it that touch only its bits (a random circuit's rotations on its two qubits),
/// so that a pass that takes the CNOT also takes the blocks it folds into and pairs with.
fn fold_units(steps: &[LStep<'_>], masks: &[u64]) -> Vec<std::ops::Range<usize>> {
    let mut units: Vec<std::ops::Range<usize>> = Vec::with_capacity(steps.len());
    for (i, st) in steps.iter().enumerate() {
        let mut start = i;
        if let LStep::Cx(..) = st {
            while let Some(last) = units.last() {
                let bits = masks[last.clone()].iter().fold(0, |m, &b| m | b);
                if bits & !masks[i] != 0 {
                    break;
                }
                start = last.start;
                units.pop();
            }
        }
        units.push(start..i + 1);
    }
    units
}

/// The tile bits step `st` touches (`tb`: the tile's bits).
fn tile_bits_of<T>(st: &TileStep<T>, tb: usize) -> u64 {
    match st {
        TileStep::Block { q, .. } => 1u64 << q,
        TileStep::Ctrl { q, c, .. } | TileStep::Cx { qc: c, qt: q } => 1u64 << q | 1u64 << c,
        TileStep::Op { wires, .. } => wires.iter().fold(0, |m, &w| m | 1u64 << (tb - 1 - w)),
        TileStep::Pair(p) => tile_bits_of(&p[0], tb) | tile_bits_of(&p[1], tb),
    }
}

/// The forward's steps with each two consecutive gates that [`quad_gates`] pairs swept as
/// one ([`TileStep::Pair`], [`rot_pair`]), greedily in order: a random circuit's pass is
/// mostly a rotation on each of a CNOT's two qubits followed by the CNOT folded into one of
/// them, so many of its gates pair (68 of the 100 blocks of the random 20 x 5 circuit, on 34
/// sweeps) and its passes sweep their tiles a third fewer times, with the same values bit for
/// bit.
fn pair_gates<T: Scalar>(steps: Vec<TileStep<T>>) -> Vec<TileStep<T>> {
    let mut out = Vec::with_capacity(steps.len());
    let mut steps = steps.into_iter().peekable();
    while let Some(st) = steps.next() {
        match steps.next_if(|next| quad_gates(&st, next).is_some()) {
            Some(next) => out.push(TileStep::Pair(Box::new([st, next]))),
            None => out.push(st),
        }
    }
    out
}

/// Steps `a` then `b` as the gates of one [`rot_pair`], where they pair: each a block or a
/// folded CNOT whose control is the other's bit, on two different tile bits from 3 up (runs
/// that fill a register).
fn quad_gates<T: Scalar>(a: &TileStep<T>, b: &TileStep<T>) -> Option<[QuadGate<T>; 2]> {
    let target = |st: &TileStep<T>| match st {
        TileStep::Block { q, .. } | TileStep::Ctrl { q, .. } => Some(*q),
        _ => None,
    };
    let (qa, qb) = (target(a)?, target(b)?);
    if qa == qb || 1usize << qa.min(qb) < OCTET {
        return None;
    }
    let gate = |st: &TileStep<T>, other: usize| match *st {
        TileStep::Block { q, m, form, .. } => Some(QuadGate {
            q,
            m: [m, m],
            forms: [form, form],
        }),
        TileStep::Ctrl { q, c, m, forms, .. } if c == other => Some(QuadGate { q, m, forms }),
        _ => None,
    };
    Some([gate(a, qb)?, gate(b, qa)?])
}

/// The steps with each probed block ([`Passes::probe`]) in a form of its axis
/// ([`Form::of_probe`]: the probe's cores exist for those alone; a rotation's 2x2, with or
/// without a CNOT folded in, always has one), its probe dropped where none holds its 2x2
/// (fixed gates after its rotation): there the backward takes the sums.
fn settle_probes<T: Scalar>(mut steps: Vec<TileStep<T>>) -> Vec<TileStep<T>> {
    for st in &mut steps {
        match st {
            TileStep::Block {
                m,
                form,
                probe: probe @ Some(_),
                ..
            } => match Form::of_probe(probe.expect("a probe"), m) {
                Some(f) => *form = f,
                None => *probe = None,
            },
            TileStep::Ctrl {
                m,
                forms,
                probe: probe @ Some(_),
                ..
            } => {
                let axis = probe.expect("a probe");
                match (Form::of_probe(axis, &m[0]), Form::of_probe(axis, &m[1])) {
                    (Some(f0), Some(f1)) => *forms = [f0, f1],
                    _ => *probe = None,
                }
            }
            _ => {}
        }
    }
    steps
}

/// The steps with each block's zero pattern ([`Form::of`]): a rotation's 2x2 (a random
/// circuit's blocks are single `RX`, `RY`, `RZ`) has half its entries zero, and its sweep
/// then leaves their terms out, the same values up to the sign of a zero.
fn sparse_forms<T: Scalar>(mut steps: Vec<TileStep<T>>) -> Vec<TileStep<T>> {
    for st in &mut steps {
        match st {
            TileStep::Block { m, form, .. } => *form = Form::of(m),
            TileStep::Ctrl { m, forms, .. } => *forms = [Form::of(&m[0]), Form::of(&m[1])],
            _ => {}
        }
    }
    steps
}

/// One call's passes over a compiled circuit: the steps with their blocks' plans, grouped.
pub(super) struct Passes<'a, T> {
    circ: &'a Circuit,
    plan: &'a Plan<T>,
    /// The steps in the order the passes apply them.
    steps: Vec<LStep<'a>>,
    /// `order[k]`: the compiled step (circuit order) that `steps[k]` is.
    pub(super) order: Vec<usize>,
    /// The passes, as ranges of `steps`.
    pub(super) groups: Vec<Group>,
    pub(super) threads: bool,
    /// Which CNOTs fold into blocks (from [`LARGE_MIN_QUBITS`] qubits: [`Fold::Fast`]).
    pub(super) fold: Fold,
    /// Whether the forward sweeps pairs of gates as one ([`pair_gates`]) where CNOTs fold.
    pub(super) pair: bool,
    /// Whether the backward takes the gradient of a block with one slot, its first
    /// constituent a Pauli rotation on tile bit 3 or up ([`super::layout::SoleSlot`]), from
    /// one probed trace (4 FMAs a pair) instead of the anti-Hermitian sums (12) and the walk
    /// (from [`LARGE_MIN_QUBITS`] qubits: most blocks of a random circuit are one rotation).
    pub(super) probe: bool,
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

/// One scratch per rayon worker (and one for a caller outside the pool), kept through a
/// call's passes. A fresh tile buffer per tile and pass cost more than a tenth of a 16-qubit
/// gradient: at 256 KiB each came from `mmap` and was faulted in and zeroed every time.
struct Scratches<S>(Vec<Mutex<Option<S>>>);

impl<S> Scratches<S> {
    fn new() -> Self {
        Scratches(
            (0..=rayon::current_num_threads())
                .map(|_| Mutex::new(None))
                .collect(),
        )
    }

    /// `f` on this thread's scratch, made by `make` when there is none or it does not `fit`.
    fn with<R>(
        &self,
        make: impl FnOnce() -> S,
        fit: impl FnOnce(&S) -> bool,
        f: impl FnOnce(&mut S) -> R,
    ) -> R {
        let slot = rayon::current_thread_index().map_or(0, |i| i + 1);
        // A thread runs one tile at a time, so its slot is never contended.
        let mut held = self.0[slot].lock().expect("a scratch slot");
        if !held.as_ref().is_some_and(fit) {
            *held = Some(make());
        }
        f(held.as_mut().expect("a scratch"))
    }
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
        let (tb, mh) = (blocking.tile_bits, blocking.max_high);
        let mut schedules = vec![((0..steps.len()).collect(), group_steps(n, &masks, tb, mh))];
        if blocking.commute {
            let units = fold_units(&steps, &masks);
            for pick in [PassBits::AsTheyCome, PassBits::MostSteps] {
                schedules.push(schedule_steps(n, &masks, &units, tb, mh, pick));
            }
        }
        let threads = matches!(par, Parallelism::Rayon { min_elems } if (1usize << n) >= min_elems);
        let fold = if n >= LARGE_MIN_QUBITS {
            Fold::Fast
        } else {
            Fold::Never
        };
        let passes = |(order, groups): (Vec<usize>, Vec<Group>)| Passes {
            circ,
            plan,
            steps: order.iter().map(|&i| steps[i]).collect(),
            order,
            groups,
            threads,
            fold,
            pair: true,
            probe: n >= LARGE_MIN_QUBITS,
        };
        // Circuit order unless a schedule that moves steps costs less (the first on a tie);
        // below LARGE_MIN_QUBITS circuit order is the only schedule, and not costed.
        let mut schedules = schedules.into_iter().map(passes);
        let in_order = schedules.next().expect("circuit order is a schedule");
        schedules.fold(in_order, |best, next| {
            if next.cost() < best.cost() {
                next
            } else {
                best
            }
        })
    }

    /// What a schedule costs, in sweeps of a tile: the forward's sweeps (after folding and
    /// pairing) and [`PASS_SWEEPS`] for each pass's read and write of the state.
    pub(super) fn cost(&self) -> usize {
        let sweeps: usize = self
            .count_per_pass(Self::forward_steps, |_| true)
            .iter()
            .sum();
        sweeps + PASS_SWEEPS * self.groups.len()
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
        let steps = g
            .steps
            .clone()
            .map(|i| match &self.steps[i] {
                LStep::Block(bp, p) => {
                    k += 1;
                    let q = t.local(*p);
                    let sole = self.plan.block(bp).layout.sole;
                    let probe = sole.filter(|_| self.probe && 1usize << q >= OCTET);
                    TileStep::Block {
                        q,
                        m: mats[i],
                        k: k - 1,
                        form: Form::Full,
                        probe: probe.map(|s| s.axis),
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
            .collect();
        settle_probes(match self.fold {
            Fold::Never => steps,
            _ => sparse_forms(fold_cnots(steps, tb, self.fold)),
        })
    }

    /// The group's steps for the forward: [`Passes::tile_steps`], paired where CNOTs fold and
    /// [`Passes::pair`] allows.
    fn forward_steps(&self, g: &Group, mats: &[[T; 8]]) -> Vec<TileStep<T>> {
        let steps = self.tile_steps(g, mats);
        if self.fold == Fold::Never || !self.pair {
            return steps;
        }
        pair_gates(steps)
    }

    /// Per pass, the sweeps the forward makes of each tile that take two gates at once
    /// ([`pair_gates`]).
    pub(super) fn paired_sweeps(&self) -> Vec<usize> {
        self.count_per_pass(Self::forward_steps, |s| matches!(s, TileStep::Pair(_)))
    }

    /// Per pass, the blocks whose gradient the backward probes ([`Passes::probe`]).
    pub(super) fn probed_blocks(&self) -> Vec<usize> {
        let probed = |s: &TileStep<T>| {
            matches!(
                s,
                TileStep::Block { probe: Some(_), .. } | TileStep::Ctrl { probe: Some(_), .. }
            )
        };
        self.count_per_pass(Self::tile_steps, probed)
    }

    /// Per pass, the CNOTs folded into blocks ([`fold_cnots`]).
    pub(super) fn folded_cnots(&self) -> Vec<usize> {
        self.count_per_pass(Self::tile_steps, |s| matches!(s, TileStep::Ctrl { .. }))
    }

    /// Per pass, the steps that `steps_of` makes of it (with placeholder matrices) and `is`
    /// picks: what [`super::FusedCircuit::explain`] counts.
    fn count_per_pass(
        &self,
        steps_of: impl Fn(&Self, &Group, &[[T; 8]]) -> Vec<TileStep<T>>,
        is: impl Fn(&TileStep<T>) -> bool,
    ) -> Vec<usize> {
        let mats = vec![[T::zero(); 8]; self.steps.len()];
        let count = |g: &Group| steps_of(self, g, &mats).iter().filter(|s| is(s)).count();
        self.groups.iter().map(count).collect()
    }

    /// One sample's final state from `|0..0>` (`inputs`: its row), written over `psi` (one
    /// sample of the circuit's qubits, whatever it holds): the first pass starts each tile
    /// from `|0..0>`'s amplitudes instead of reading them, and writes every amplitude.
    pub(super) fn forward_into(&self, inputs: &[T], psi: &mut StateBatch<T>) {
        let n = self.circ.n_qubits();
        debug_assert!(psi.n_qubits == n && psi.batch == 1);
        let smp = self.sample(inputs);
        if self.groups.is_empty() {
            psi.re.fill(T::zero());
            psi.im.fill(T::zero());
            psi.re[0] = T::one();
        }
        let pool = Scratches::new();
        for (gi, g) in self.groups.iter().enumerate() {
            let steps = self.forward_steps(g, &smp.mats);
            let tb = g.tiling.bits();
            let tiles = split(vec![&mut psi.re[..], &mut psi.im[..]], n, &g.tiling);
            let run = |s: &mut StateBatch<T>, (k, mut tile): (usize, Tile<'_, T>)| {
                if gi == 0 {
                    // |0..0>: amplitude 0 is the first of tile 0 (see `split`).
                    s.re.fill(T::zero());
                    s.im.fill(T::zero());
                    if k == 0 {
                        s.re[0] = T::one();
                    }
                } else {
                    gather(&tile[0], &mut s.re);
                    gather(&tile[1], &mut s.im);
                }
                dispatch_tiles(
                    n,
                    TileForward {
                        circ: self.circ,
                        steps: &steps,
                        angles: &smp.angles,
                        s,
                    },
                );
                scatter(&s.re, &mut tile[0]);
                scatter(&s.im, &mut tile[1]);
            };
            if self.threads && tiles.len() > 1 {
                tiles.into_par_iter().enumerate().for_each(|t| {
                    pool.with(
                        || StateBatch::zeros(tb, 1),
                        |s| s.n_qubits == tb,
                        |s| run(s, t),
                    )
                });
            } else {
                pool.with(
                    || StateBatch::zeros(tb, 1),
                    |s| s.n_qubits == tb,
                    |s| tiles.into_iter().enumerate().for_each(|t| run(s, t)),
                );
            }
        }
    }

    /// One sample's final state from `|0..0>` in a fresh buffer ([`Passes::forward_into`]).
    pub(super) fn forward(&self, inputs: &[T]) -> StateBatch<T> {
        let mut psi = StateBatch::zeros(self.circ.n_qubits(), 1);
        self.forward_into(inputs, &mut psi);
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
        let pool = Scratches::new();
        for g in self.groups.iter().rev() {
            let steps = self.tile_steps(g, &smp.mats);
            let nb = steps
                .iter()
                .filter(|s| matches!(s, TileStep::Block { .. } | TileStep::Ctrl { .. }))
                .count();
            let has_op = steps.iter().any(|s| matches!(s, TileStep::Op { .. }));
            // Which blocks the tiles probed (their sums' first lane is the trace).
            let mut probed = vec![false; nb];
            for st in &steps {
                if let TileStep::Block { k, probe, .. } | TileStep::Ctrl { k, probe, .. } = st {
                    probed[*k] = probe.is_some();
                }
            }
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
                dispatch_tiles(
                    n,
                    TileBackward {
                        circ: self.circ,
                        steps: &steps,
                        angles,
                        sc,
                        part: &mut part,
                    },
                );
                scatter(&sc.psi.re, &mut tile[0]);
                scatter(&sc.psi.im, &mut tile[1]);
                scatter(&sc.lam.re, &mut tile[2]);
                scatter(&sc.lam.im, &mut tile[3]);
                part
            };
            let scratch = || BackScratch {
                psi: StateBatch::zeros(tb, 1),
                lam: StateBatch::zeros(tb, 1),
                acc: vec![T::zero(); ACC_LEN],
                lane: vec![T::zero(); 1],
            };
            let fits = |sc: &BackScratch<T>| sc.psi.n_qubits == tb;
            let parts: Vec<Partial<T>> = if self.threads && tiles.len() > 1 {
                tiles
                    .into_par_iter()
                    .map(|t| pool.with(scratch, fits, |sc| run(sc, t)))
                    .collect()
            } else {
                pool.with(scratch, fits, |sc| {
                    tiles.into_iter().map(|t| run(sc, t)).collect()
                })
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
                    if probed[k] {
                        let sole = br.layout.sole.expect("a probed block has one slot");
                        let g = T::from_f64(2.0 * sole.c) * anti[k][0];
                        match sole.angle {
                            Angle::Param(p) => dp[p] += g,
                            Angle::Input(i) => di[i] += g,
                            Angle::Const(_) => unreachable!("a slot's angle is not constant"),
                        }
                        continue;
                    }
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

/// `op` (a pass on one tile of an `n`-qubit state) at the widest SIMD level present from
/// [`LARGE_MIN_QUBITS`] qubits, at the level of every other kernel below (see the module
/// doc: the same bits either way; below, the paths training uses stay as they were).
#[inline(always)]
fn dispatch_tiles<Op: pulp::WithSimd>(n: usize, op: Op) -> Op::Output {
    if n >= LARGE_MIN_QUBITS {
        qsac_autodiff::simd::dispatch_wide(op)
    } else {
        qsac_autodiff::simd::dispatch(op)
    }
}

/// Amplitudes per chunk of the readout passes ([`expect_z`], [`weighted_z`]).
const READOUT_BITS: usize = 12;

/// Lanes of a large state's readout sums ([`expect_z`]).
const READOUT_LANES: usize = 16;

/// `<Z_q>` of one sample's state (`[q]`), in one pass over chunks of `2^12` amplitudes (on
/// rayon threads when `threads`): each chunk's probability mass and mass with bit `p` set
/// (for its own bits by halving the chunk's probabilities, for the bits above from the chunk
/// index), added up in chunk order, so the result does not depend on the thread count.
///
/// Below [`LARGE_MIN_QUBITS`] qubits each halving's mass is one sum in index order, the
/// batch layout's bits. From there it is kept in [`READOUT_LANES`] lanes (element `i` of the
/// half in lane `i % 16`, the lanes added in lane order): one sum was a chain of dependent
/// scalar adds, 2^13 a chunk, which took about 6% of a 20-qubit gradient bench's time
/// (`perf`, 2026-12-24).
pub(super) fn expect_z<T: Scalar>(psi: &StateBatch<T>, threads: bool) -> Vec<T> {
    let n = psi.n_qubits;
    let l = READOUT_BITS.min(n);
    let lanes = if n >= LARGE_MIN_QUBITS {
        READOUT_LANES
    } else {
        1
    };
    let part = |(j, (re, im)): (usize, (&[T], &[T]))| -> Vec<T> {
        // [total, mass with bit p set for p in 0..n]
        let mut out = vec![T::zero(); n + 1];
        let mut p: Vec<T> = re.iter().zip(im).map(|(&r, &i)| r * r + i * i).collect();
        let mut len = p.len();
        for b in (0..l).rev() {
            let half = len / 2;
            let (lo, hi) = p[..len].split_at_mut(half);
            if lanes == 1 || half < READOUT_LANES {
                for (a, &v) in lo.iter_mut().zip(hi.iter()) {
                    out[1 + b] += v;
                    *a += v;
                }
            } else {
                let mut acc = [T::zero(); READOUT_LANES];
                let blocks = lo
                    .chunks_exact_mut(READOUT_LANES)
                    .zip(hi.chunks_exact(READOUT_LANES));
                for (a, v) in blocks {
                    for k in 0..READOUT_LANES {
                        acc[k] += v[k];
                        a[k] += v[k];
                    }
                }
                for v in acc {
                    out[1 + b] += v;
                }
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
/// bits above, so no weight vector of the state's size is built. Written over `lam` (one
/// sample of ψ's qubits, whatever it holds: every amplitude is written).
pub(super) fn weighted_z<T: Scalar>(
    psi: &StateBatch<T>,
    g: &[T],
    threads: bool,
    lam: &mut StateBatch<T>,
) {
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
    debug_assert!(lam.n_qubits == n && lam.batch == 1);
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
        if const { block_width::<S, T>() == 16 } {
            self.run::<16>()
        } else if const { block_width::<S, T>() == OCTET } {
            self.run::<OCTET>()
        } else {
            self.run::<1>()
        }
    }
}

impl<T: Scalar> TileForward<'_, T> {
    /// The steps, the cores' register blocks `W` wide ([`block_width`]).
    #[inline(always)]
    fn run<const W: usize>(self) {
        let s = self.s;
        for st in self.steps {
            match st {
                TileStep::Block { q, m, form, .. } => {
                    rot_bit_form::<T, W>(&mut s.re, &mut s.im, *q, *m, *form)
                }
                TileStep::Ctrl { q, c, m, forms, .. } => {
                    rot_bit_ctrl::<T, W>(&mut s.re, &mut s.im, *q, *c, *m, *forms)
                }
                TileStep::Cx { qc, qt } => {
                    swap_bits(&mut s.re, *qc, *qt);
                    swap_bits(&mut s.im, *qc, *qt);
                }
                TileStep::Pair(p) => {
                    let [a, b] = quad_gates(&p[0], &p[1]).expect("pair_gates pairs quad gates");
                    rot_pair::<T, W>(&mut s.re, &mut s.im, &a, &b)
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
        if const { block_width::<S, T>() == 16 } {
            self.run::<16>()
        } else if const { block_width::<S, T>() == OCTET } {
            self.run::<OCTET>()
        } else {
            self.run::<1>()
        }
    }
}

impl<T: Scalar> TileBackward<'_, T> {
    /// The steps last first, the block cores' register blocks `W` wide ([`block_width`]).
    #[inline(always)]
    fn run<const W: usize>(self) {
        let (sc, part) = (self.sc, self.part);
        for st in self.steps.iter().rev() {
            match st {
                TileStep::Block {
                    q,
                    m,
                    k,
                    form,
                    probe,
                } => {
                    let (psi, lam, acc, d) = (&mut sc.psi, &mut sc.lam, &mut sc.acc, dagger8(*m));
                    part.anti[*k] = match *probe {
                        Some(axis) => {
                            let t = back_bit_probe::<T, W>(psi, lam, acc, *q, d, *form, axis);
                            [t, T::zero(), T::zero(), T::zero()]
                        }
                        None => back_bit_form::<T, W>(psi, lam, acc, *q, d, *form),
                    };
                }
                TileStep::Ctrl {
                    q,
                    c,
                    m,
                    k,
                    after,
                    forms,
                    probe,
                } => {
                    let d = m.map(dagger8);
                    let (psi, lam) = (&mut sc.psi, &mut sc.lam);
                    let acc = &mut sc.acc;
                    let [a0, a1] = match probe {
                        None => back_bit_ctrl::<T, W, ACC_ANTI>(psi, lam, acc, *q, *c, d, *forms),
                        Some(Axis::X) => {
                            back_bit_ctrl::<T, W, ACC_PROBE_X>(psi, lam, acc, *q, *c, d, *forms)
                        }
                        Some(Axis::Y) => {
                            back_bit_ctrl::<T, W, ACC_PROBE_Y>(psi, lam, acc, *q, *c, d, *forms)
                        }
                        Some(Axis::Z) => {
                            back_bit_ctrl::<T, W, ACC_PROBE_Z>(psi, lam, acc, *q, *c, d, *forms)
                        }
                    };
                    part.anti[*k] = match *probe {
                        // The traces at the block's input: the slots' input, or (the CNOT
                        // first) on the pairs with the control set the CNOT's, where the
                        // slots' trace of `P` is that of `X P X` (`-P` for `Y`, `Z`).
                        Some(axis) => {
                            let t1 = if *after || axis == Axis::X {
                                a1[0]
                            } else {
                                -a1[0]
                            };
                            [a0[0] + t1, T::zero(), T::zero(), T::zero()]
                        }
                        // The block's output: the slots (the CNOT came first) or, on the
                        // pairs with the control set, the slots swapped back.
                        None => {
                            let a1 = if *after { anti_swapped(a1) } else { a1 };
                            std::array::from_fn(|e| a0[e] + a1[e])
                        }
                    };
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
                TileStep::Pair(_) => {
                    unreachable!("the backward takes its steps unpaired (Passes::tile_steps)")
                }
                TileStep::Op { op, step, .. } => {
                    let op = &self.circ.ops()[*op];
                    let a = self.angles[*step].as_ref().expect("an op's angles");
                    let (dp, di) = (&mut part.dp, &mut part.di);
                    // The op's wires on the tile: a copy of the op with them.
                    let local = crate::ir::circuit::Op {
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

#[cfg(test)]
mod tests {
    //! The amplitude layout against the per-gate reference, on random circuits with tiles
    //! small enough that a few qubits cross many tile and group boundaries.
    use super::*;
    use crate::engines::reference::{adjoint as ref_adjoint, simulate};
    use crate::tests::{max_diff, random_circuit, rotation_layers, vals};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// A one-sample state of NaNs: a buffer whose contents must not reach a result.
    fn nans(n: usize) -> StateBatch<f64> {
        let mut s = StateBatch::zeros(n, 1);
        s.re.fill(f64::NAN);
        s.im.fill(f64::NAN);
        s
    }

    /// The passes' states and gradients, CNOTs folded or not, on 1 and 2 threads, against the
    /// per-gate path, and the forward's bits with and without paired sweeps, the backward with
    /// and without probed blocks; returns how many CNOTs [`Fold::Always`] folded, how many
    /// sweeps it paired, how many blocks' gradients the runs probed, and whether a pass took
    /// a step out of circuit order.
    fn check(circ: &Circuit, blocking: Blocking, rng: &mut ChaCha8Rng) -> Checked {
        let fc = super::super::FusedCircuit::new(circ);
        let (n, np, ni) = (circ.n_qubits(), circ.n_params(), circ.n_inputs());
        let params = vals(rng, np);
        let inputs = vals(rng, ni);
        let g = vals(rng, n);
        let want = simulate::forward(circ, &params, &inputs, 1, Parallelism::Serial).unwrap();
        let v0 = ref_adjoint::vjp_z(circ, &params, &inputs, 1, &g, Parallelism::Serial).unwrap();
        let mut results = Vec::new();
        let mut fold_counts = std::collections::HashMap::<Fold, usize>::new();
        let mut pair_counts = std::collections::HashMap::<Fold, usize>::new();
        let mut moved = false;
        let runs = [Fold::Never, Fold::Always, Fold::Fast]
            .into_iter()
            .flat_map(|f| [(f, false), (f, true)])
            .flat_map(|(f, probe)| {
                [
                    (f, probe, Parallelism::Serial),
                    (f, probe, Parallelism::Rayon { min_elems: 0 }),
                ]
            });
        let (mut probed, mut probed_folded) = (0, 0);
        for (fold, probe, par) in runs {
            let plan = Plan::with_walk(&fc.steps, &fc.layout, &params);
            let mut passes = Passes::new(circ, &fc.steps, &plan, blocking, par);
            passes.fold = fold;
            passes.probe = probe;
            probed += passes.probed_blocks().iter().sum::<usize>();
            let folded_probe =
                |s: &TileStep<f64>| matches!(s, TileStep::Ctrl { probe: Some(_), .. });
            probed_folded += passes
                .count_per_pass(Passes::tile_steps, folded_probe)
                .iter()
                .sum::<usize>();
            moved |= passes.order.iter().enumerate().any(|(k, &i)| k != i);
            assert!(blocking.commute || !moved, "circuit order without commute");
            let folded: usize = passes.folded_cnots().iter().sum();
            *fold_counts.entry(fold).or_default() += folded;
            *pair_counts.entry(fold).or_default() += passes.paired_sweeps().iter().sum::<usize>();
            let mut psi = passes.forward(&inputs);
            assert!(
                psi.max_abs_diff(&want) < 1e-12,
                "n={n} {blocking:?} {fold:?}"
            );
            passes.pair = false;
            // Over a state of NaNs: the forward reads none of what its buffer held.
            let mut unpaired = nans(n);
            passes.forward_into(&inputs, &mut unpaired);
            passes.pair = true;
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert!(
                bits(&unpaired.re) == bits(&psi.re) && bits(&unpaired.im) == bits(&psi.im),
                "paired sweeps change no bit: n={n} {blocking:?} {fold:?}"
            );
            let mut lam = nans(n);
            weighted_z(&psi, &g, false, &mut lam);
            let (mut dp, mut di) = (vec![0.0; np], vec![0.0; ni]);
            passes.backward(&inputs, &mut psi, &mut lam, &mut dp, &mut di);
            assert!(
                max_diff(&dp, &v0.d_params) < 1e-12,
                "n={n} {blocking:?} {fold:?}"
            );
            assert!(
                max_diff(&di, &v0.d_inputs) < 1e-12,
                "n={n} {blocking:?} {fold:?}"
            );
            // Uncomputed back to the start.
            assert!((psi.re[0].abs() - 1.0).abs() < 1e-12);
            results.push((dp, di));
        }
        assert_eq!(fold_counts[&Fold::Never], 0);
        assert_eq!(pair_counts[&Fold::Never], 0);
        // Threads change no bit, folded or not.
        for pair in results.chunks(2) {
            assert_eq!(pair[0], pair[1]);
        }
        Checked {
            folded: fold_counts[&Fold::Always],
            paired: pair_counts[&Fold::Always],
            probed,
            probed_folded,
            moved,
        }
    }

    /// What [`check`] counted.
    struct Checked {
        folded: usize,
        paired: usize,
        probed: usize,
        /// Of those, blocks with a CNOT folded in.
        probed_folded: usize,
        moved: bool,
    }

    #[test]
    fn tiled_passes_match_the_per_gate_path() {
        let mut rng = ChaCha8Rng::seed_from_u64(81);
        let (mut moved_any, mut probed, mut probed_folded) = (false, 0, 0);
        for (n, tile_bits, max_high) in [
            (3, 2, 2),
            (5, 3, 2),
            (6, 4, 2),
            (7, 4, 3),
            (8, 5, 2),
            (9, 6, 4),
        ] {
            let random = random_circuit(&mut rng, n, 20 * n, 4, 3);
            let ansatz = crate::ir::templates::reuploading(n, 2);
            for commute in [false, true] {
                let blocking = Blocking {
                    tile_bits,
                    max_high,
                    commute,
                };
                let random_checked = check(&random, blocking, &mut rng);
                let ansatz_folded = check(&ansatz, blocking, &mut rng).folded;
                let (random_folded, random_pairs) = (random_checked.folded, random_checked.paired);
                moved_any |= random_checked.moved;
                // Both kinds fold CNOTs: the ring's run downwards (control above the target,
                // after the target's block) and its closing one (control below, before the
                // next layer's).
                assert!(
                    random_folded > 0 && ansatz_folded >= n,
                    "n={n} {blocking:?}: {random_folded} and {ansatz_folded} folded"
                );
                // Tiles of 5 bits and more have two bits from 3 up, where gates pair.
                if tile_bits >= 5 {
                    assert!(random_pairs > 0, "n={n} {blocking:?}: no paired sweep");
                }
                let layers_checked = check(&rotation_layers(&mut rng, n, 3), blocking, &mut rng);
                for c in [&random_checked, &layers_checked] {
                    probed += c.probed;
                    probed_folded += c.probed_folded;
                }
            }
        }
        // A tile as large as the state: one pass.
        check(
            &random_circuit(&mut rng, 5, 60, 4, 3),
            Blocking {
                tile_bits: 8,
                max_high: 2,
                commute: true,
            },
            &mut rng,
        );
        assert!(moved_any, "no pass took a step out of circuit order");
        // Blocks of one slot on tile bits from 3 up took their gradient from a probe.
        assert!(probed > 0, "no block probed");
        assert!(probed_folded > 0, "no block with a CNOT folded in probed");
        println!("blocks probed: {probed}, {probed_folded} with a CNOT folded in");
    }

    #[test]
    fn a_random_20_qubit_circuit_takes_fewer_passes_with_commuting_steps_moved() {
        // The compiled steps' passes (f32 tiles), in circuit order and with later steps taken
        // past those they commute with; no simulation.
        let mut rng = ChaCha8Rng::seed_from_u64(87);
        let circ = random_circuit(&mut rng, 20, 150, 4, 3);
        let fc = super::super::FusedCircuit::new(&circ);
        let plan = Plan::new(&fc.steps, &fc.layout, &vec![0.0f32; circ.n_params()]);
        let passes = |commute| {
            let blocking = Blocking {
                commute,
                ..Blocking::for_type::<f32>(None, 20)
            };
            Passes::new(&circ, &fc.steps, &plan, blocking, Parallelism::Serial)
        };
        let (in_order, moved) = (passes(false), passes(true));
        assert!(Blocking::for_type::<f32>(None, 20).commute);
        assert!(!Blocking::for_type::<f32>(None, 13).commute);
        assert_eq!(in_order.order, (0..fc.steps.len()).collect::<Vec<_>>());
        println!(
            "passes (cost): {} ({}) in order, {} ({}) moved",
            in_order.groups.len(),
            in_order.cost(),
            moved.groups.len(),
            moved.cost()
        );
        assert!(moved.groups.len() < in_order.groups.len());
        assert!(moved.cost() < in_order.cost());
    }

    #[test]
    fn readout_passes_match_the_batched_readout() {
        let mut rng = ChaCha8Rng::seed_from_u64(83);
        for n in [1, 5, 12, 13, 15] {
            let psi = crate::tests::random_state(n, 1, &mut rng);
            let g = vals(&mut rng, n);
            let z0 = crate::ir::observable::expect_z(&psi);
            let l0 = crate::ir::observable::apply_weighted_z(&psi, &g);
            for threads in [false, true] {
                assert!(max_diff(&expect_z(&psi, threads), &z0) < 1e-13, "n={n}");
                let mut lam = nans(n);
                weighted_z(&psi, &g, threads, &mut lam);
                assert!(lam.max_abs_diff(&l0) < 1e-13, "n={n}");
            }
            assert_eq!(expect_z(&psi, false), expect_z(&psi, true));
        }
    }

    #[test]
    fn large_states_take_the_tiled_path_through_the_public_calls() {
        // Around the threshold (13 qubits: chunks; 14, 15: tiles of 2^14 in f64, so one and
        // two tiles) and the batch limit (8 in f64 tiled, 9 chunked): forward, the kept
        // states' VJP and the VJP from scratch against the per-gate path.
        use super::super::FusedCircuit;
        let mut rng = ChaCha8Rng::seed_from_u64(82);
        for (n, batch) in [(13, 1), (14, 1), (14, 8), (14, 9), (15, 1), (15, 3)] {
            assert_eq!(
                takes_amplitude_layout::<f64>(n, batch, AmplitudeLayout::LargeStatesOnly),
                n >= 14 && batch <= 8
            );
            let circ = if n == 15 {
                random_circuit(&mut rng, n, 60, 4, 3)
            } else {
                crate::ir::templates::reuploading(n, 2)
            };
            let fc = FusedCircuit::new(&circ);
            let (np, ni) = (circ.n_params(), circ.n_inputs());
            let params = vals(&mut rng, np);
            let inputs = vals(&mut rng, batch * ni);
            let mut g = vals(&mut rng, batch * n);
            if batch == 3 {
                g[n..2 * n].fill(0.0);
            }
            let args = Args {
                params: &params,
                inputs: &inputs,
                g: &g,
                batch,
            };
            check_public_calls(&circ, &fc, &args, Parallelism::AUTO, None);
        }
        // f32 near the f64 reference.
        let circ = crate::ir::templates::reuploading(15, 2);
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
    fn calls_that_reuse_kept_states_give_the_bits_of_a_fresh_circuit() {
        // A large circuit keeps its states for the next call; what they held must not reach
        // a result: every call on one circuit gives the bits of the same call on a fresh one.
        use super::super::FusedCircuit;
        let mut rng = ChaCha8Rng::seed_from_u64(84);
        let n = 15;
        let circ = random_circuit(&mut rng, n, 60, 4, 3);
        let params = vals(&mut rng, circ.n_params());
        let (batch, par) = (2, Parallelism::AUTO);
        let inputs = vals(&mut rng, batch * circ.n_inputs());
        let g = vals(&mut rng, batch * n);
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let mut used = FusedCircuit::new(&circ);
        // Keep states of this size (by default only from 32 MiB a buffer).
        used.states = super::super::state_pool::StatePool::keeping_from(8 << n);
        assert_eq!(used.kept_state_bytes(), 0);
        for _ in 0..2 {
            let fresh = FusedCircuit::new(&circ);
            let (a, b) = (
                used.vjp_z(&params, &inputs, batch, &g, par).unwrap(),
                fresh.vjp_z(&params, &inputs, batch, &g, par).unwrap(),
            );
            assert_eq!(bits(&a.d_params), bits(&b.d_params));
            assert_eq!(bits(&a.d_inputs), bits(&b.d_inputs));
            assert_eq!(bits(&a.z), bits(&b.z));
            let fresh = FusedCircuit::new(&circ);
            let (a, b) = (
                used.forward(&params, &inputs, batch, par).unwrap(),
                fresh.forward(&params, &inputs, batch, par).unwrap(),
            );
            assert_eq!(bits(&a.re), bits(&b.re));
            assert_eq!(bits(&a.im), bits(&b.im));
        }
        // A gradient's state and adjoint, 2 x 2^15 amplitudes of 16 bytes.
        assert_eq!(used.kept_state_bytes(), (2 * 16) << n);
        used.release_states();
        assert_eq!(used.kept_state_bytes(), 0);
    }

    /// One call's arguments.
    struct Args<'a> {
        params: &'a [f64],
        inputs: &'a [f64],
        g: &'a [f64],
        batch: usize,
    }

    /// `fc`'s forward, kept-state VJP and VJP from scratch, serial and on `par`, against the
    /// per-gate path (and `other`, another engine's VJP, where given) to 1e-12.
    fn check_public_calls(
        circ: &Circuit,
        fc: &super::super::FusedCircuit,
        a: &Args<'_>,
        par: Parallelism,
        other: Option<&crate::grad::ZVjp<f64>>,
    ) {
        use super::super::Wanted;
        let (n, batch) = (circ.n_qubits(), a.batch);
        let ser = Parallelism::Serial;
        let want = simulate::forward(circ, a.params, a.inputs, batch, ser).unwrap();
        let v0 = ref_adjoint::vjp_z(circ, a.params, a.inputs, batch, a.g, ser).unwrap();
        for par in [ser, par] {
            let got = fc.forward(a.params, a.inputs, batch, par).unwrap();
            assert!(got.max_abs_diff(&want) < 1e-12, "n={n} batch={batch}");
            let (z, kept) = fc
                .z_expectations_keep(a.params, a.inputs, batch, par)
                .unwrap();
            let v1 = fc
                .vjp_z_from(a.params, a.inputs, a.g, kept, par, Wanted::All)
                .unwrap();
            assert_eq!(z, v1.z);
            for b in std::iter::once(&v0).chain(other) {
                assert!(max_diff(&v1.z, &b.z) < 1e-12, "n={n} batch={batch}");
                assert!(
                    max_diff(&v1.d_params, &b.d_params) < 1e-12,
                    "n={n} batch={batch}"
                );
                assert!(
                    max_diff(&v1.d_inputs, &b.d_inputs) < 1e-12,
                    "n={n} batch={batch}"
                );
            }
            assert_eq!(v1, fc.vjp_z(a.params, a.inputs, batch, a.g, par).unwrap());
        }
    }

    /// Case `i`'s circuit on `n` qubits (even cases random, with unfused two-qubit ops and
    /// blocks on every low tile bit; odd ones the ansatz with `layers` layers), compiled under
    /// the measured rule and kept off it.
    fn both_layouts(
        rng: &mut ChaCha8Rng,
        i: usize,
        n: usize,
        layers: usize,
    ) -> (
        Circuit,
        super::super::FusedCircuit,
        super::super::FusedCircuit,
    ) {
        let circ = if i.is_multiple_of(2) {
            random_circuit(rng, n, 40, 3, 2)
        } else {
            crate::ir::templates::reuploading(n, layers)
        };
        let fc = super::super::FusedCircuit::new(&circ);
        let lanes =
            super::super::FusedCircuit::new(&circ).with_options(super::super::EngineOptions {
                amplitude_layout: AmplitudeLayout::LargeStatesOnly,
                ..Default::default()
            });
        (circ, fc, lanes)
    }

    #[test]
    fn small_batches_of_small_states_take_the_amplitude_layout_where_measured() {
        // Both sides of every switch of the rule (batch 1: from 6 qubits; batches 2-4: from
        // 8; batch 5 and up: chunks below 14), forward, the kept states' VJP and the VJP from
        // scratch against the per-gate path, serial and threaded, and the two rules (one of
        // which keeps these calls on the batch layout) agreeing to rounding.
        let mut rng = ChaCha8Rng::seed_from_u64(83);
        let cases = [
            (4, 1, false),
            (5, 1, false),
            (6, 1, true),
            (6, 2, false),
            (7, 4, false),
            (8, 1, true),
            (8, 4, true),
            (8, 5, false),
            (10, 2, true),
            (12, 3, true),
            (13, 8, false),
        ];
        for (i, (n, batch, amplitudes)) in cases.into_iter().enumerate() {
            let m = AmplitudeLayout::Measured;
            assert_eq!(
                takes_amplitude_layout::<f64>(n, batch, m),
                amplitudes,
                "n={n} b={batch}"
            );
            assert!(!takes_amplitude_layout::<f64>(
                n,
                batch,
                AmplitudeLayout::LargeStatesOnly
            ));
            let (circ, fc, lanes) = both_layouts(&mut rng, i, n, 3);
            let (np, ni) = (circ.n_params(), circ.n_inputs());
            let params = vals(&mut rng, np);
            let inputs = vals(&mut rng, batch * ni);
            let g = vals(&mut rng, batch * n);
            let args = Args {
                params: &params,
                inputs: &inputs,
                g: &g,
                batch,
            };
            let v_lanes = lanes
                .vjp_z(&params, &inputs, batch, &g, Parallelism::Serial)
                .unwrap();
            let rayon = Parallelism::Rayon { min_elems: 0 };
            check_public_calls(&circ, &fc, &args, rayon, Some(&v_lanes));
        }
    }

    #[test]
    fn below_13_qubits_both_layouts_give_the_same_forward_bits() {
        // Every amplitude goes through the same arithmetic in either layout and `<Z_q>` is
        // summed in index order in both (one readout chunk up to 2^12 amplitudes), so the
        // hybrid layers' batch-1 forward (action selection) is the same bits as before the
        // small-state rule. The gradients sum in other orders and agree to rounding only.
        let mut rng = ChaCha8Rng::seed_from_u64(84);
        for (i, (n, batch)) in [(6, 1), (7, 1), (8, 1), (8, 3), (10, 4), (12, 1)]
            .into_iter()
            .enumerate()
        {
            assert!(takes_amplitude_layout::<f32>(
                n,
                batch,
                AmplitudeLayout::Measured
            ));
            let (circ, fc, lanes) = both_layouts(&mut rng, i, n, 4);
            let params = vals(&mut rng, circ.n_params());
            let inputs = vals(&mut rng, batch * circ.n_inputs());
            let ser = Parallelism::Serial;
            assert_eq!(
                fc.z_expectations(&params, &inputs, batch, ser).unwrap(),
                lanes.z_expectations(&params, &inputs, batch, ser).unwrap(),
                "f64 n={n} batch={batch}"
            );
            let f = |x: &[f64]| x.iter().map(|&v| v as f32).collect::<Vec<f32>>();
            assert_eq!(
                fc.z_expectations(&f(&params), &f(&inputs), batch, ser)
                    .unwrap(),
                lanes
                    .z_expectations(&f(&params), &f(&inputs), batch, ser)
                    .unwrap(),
                "f32 n={n} batch={batch}"
            );
        }
    }

    #[test]
    fn the_20_qubit_ansatz_makes_few_full_passes() {
        // 20 qubits x 5 layers: 100 blocks and 100 CNOTs, one full pass each on the chunked
        // path; tiles of 2^14 (f64) or 2^15 (f32) amplitudes group them.
        let fc = super::super::FusedCircuit::new(&crate::ir::templates::reuploading(20, 5));
        assert_eq!(fc.steps.len(), 200);
        let (p64, p32) = (
            fc.large_state_passes::<f64>(),
            fc.large_state_passes::<f32>(),
        );
        println!("20x5 passes: f64 {p64}, f32 {p32}");
        assert!(p64 <= 20 && p32 <= 20, "{p64} {p32}");
    }
}
