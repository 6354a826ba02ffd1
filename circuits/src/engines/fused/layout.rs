//! What the compiled engine works out once per circuit: the fusion of the ops into steps
//! ([`fuse`]: blocks, CNOTs, other ops), and from the steps' structure alone the per-sample
//! keys, each block's factors, gradient slots and row pairs, and the CNOT relabelling
//! ([`Relabel`]).

use super::block::FusedBlock;
use super::lane_passes::{Axis, entries};
use crate::ir::circuit::{Angle, Circuit};
use crate::ir::gate::{Gate, Matrix, Structure};
use crate::kernels::drivers::bit_of;
use qsac_autodiff::Scalar;

/// From this many qubits (`2^14` amplitudes per sample, 256 KiB in f64) every batch of at
/// most one register block takes the amplitude layout, whatever the [`super::AmplitudeLayout`].
pub(super) const LARGE_MIN_QUBITS: usize = 14;

/// One step of a compiled circuit.
pub(super) enum Step {
    Block(FusedBlock),
    Cx {
        control: usize,
        target: usize,
    },
    /// Any other op, by index into the circuit, through the per-gate kernels.
    Op(usize),
}

/// The steps of `circ`: every maximal run of one-qubit ops on a wire becomes one block (ops on
/// other wires may sit in between: they commute with it), identities are dropped, and every
/// two-qubit op is a step of its own.
pub(super) fn fuse(circ: &Circuit) -> Vec<Step> {
    let n = circ.n_qubits();
    let mut pending: Vec<Vec<(Gate, Vec<Angle>)>> = vec![Vec::new(); n];
    let mut steps = Vec::new();
    let flush = |w: usize, pending: &mut Vec<Vec<(Gate, Vec<Angle>)>>, steps: &mut Vec<Step>| {
        if !pending[w].is_empty() {
            let g = std::mem::take(&mut pending[w]);
            steps.push(Step::Block(FusedBlock::from_parts(w, g)));
        }
    };
    for (i, op) in circ.ops().iter().enumerate() {
        if op.gate.arity() == 1 {
            if op.gate.structure() == Structure::Identity {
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
    steps
}

/// Where a block's 2x2 comes from: this call's matrix `k` of the block (evaluated from the
/// parameters once per call, see [`CallMat`]), matrix `k` of those fixed by the circuit
/// ([`Layout::fixed`]: the one-angle gates' `c G`), the chunk's lanes of per-sample key `id`
/// (its `U`), or of key `id`'s generator `k` (`c G`, for gates whose generator depends on the
/// angles).
#[derive(Clone, Copy)]
pub(super) enum MatSource {
    PerCall(usize),
    Fixed(usize),
    Key(usize),
    KeyGenerator(usize, usize),
}

/// A matrix a block needs per call, from the parameters (the block's [`MatSource::PerCall`] entries,
/// in this order).
#[derive(Clone)]
pub(super) enum CallMat {
    /// The product of the shared constituents in the range, applied in order (the identity
    /// when empty).
    Run(std::ops::Range<usize>),
    /// Constituent `j`'s `c G` for its angle `k` (a shared u3's, which depends on the angles).
    Gen(usize, usize),
    /// `-i V G_j` for the block's call matrix `V` (`None`: the identity) and constituent
    /// `j`'s generator `G_j` (see [`RotFactor`]).
    TimesGen(Option<usize>, usize),
}

/// A block `V exp(-i c x G)` whose only per-sample constituent is its first, a Pauli rotation
/// by input `x` (the re-uploading ansatz's blocks): per sample its matrix is
/// `cos(c x) V + sin(c x) W` with `W = -i V G` evaluated once per call, so a chunk needs
/// only the sines and cosines of one input, not the key's lanes and a product.
#[derive(Clone, Copy, Debug)]
pub(super) struct RotFactor {
    pub(super) input: usize,
    pub(super) c: f64,
    /// `V`'s and `W`'s indices among the block's call matrices (`v`: `None` for the identity).
    pub(super) v: Option<usize>,
    pub(super) w: usize,
}

/// A GF(2)-linear relabelling of basis rows: row `p` holds the amplitude of logical basis
/// state `f(p)`. A CNOT permutes amplitudes by `l -> l ^ (bit_c(l) << t)`, which is linear, so
/// instead of moving rows it composes into `f`; one-qubit blocks then pair rows through `f`.
#[derive(Clone)]
pub(super) struct Relabel {
    /// `f(1 << k)` for every bit `k`.
    pub(super) col: Vec<usize>,
    /// `f^{-1}(1 << k)`.
    pub(super) inv_col: Vec<usize>,
}

/// Rows `p` with `parity(p & row) == 0` hold the wire's `|0>` half; their partner is `p ^ mask`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Pairing {
    pub(super) row: usize,
    pub(super) mask: usize,
}

impl Pairing {
    /// The plain layout: rows differing in `bit`.
    pub(super) fn bit(bit: usize) -> Self {
        Pairing {
            row: 1 << bit,
            mask: 1 << bit,
        }
    }

    /// `(|0> row, |1> row)` for every pair of an `n`-qubit state, into `out`. Branch-free:
    /// under a relabelling the parity pattern is irregular, and a filtering loop mispredicted
    /// inside the kernel's row loop.
    #[inline(always)]
    pub(super) fn fill_pairs(self, n: usize, out: &mut Vec<(usize, usize)>) {
        let half = (1usize << n) / 2;
        out.clear();
        // One spare slot: rows after the last `|0>` row are written there and dropped.
        out.resize(half + 1, (0, 0));
        let mut k = 0;
        for p in 0..1usize << n {
            out[k] = (p, p ^ self.mask);
            k += ((p & self.row).count_ones() & 1 == 0) as usize;
        }
        debug_assert_eq!(k, half);
        out.truncate(half);
    }
}

/// The relabelling in force at the end of a circuit, as the two row orders that put chunk
/// states in logical order and back ([`permute_rows`]).
pub(super) struct FinalMap {
    /// Row `p` holds logical basis state `table[p]` (the order the backward sweep restores).
    pub(super) table: Vec<usize>,
    /// Logical basis state `l` is in row `rows[l]` (the order the forward pass gathers by).
    pub(super) rows: Vec<usize>,
}

impl FinalMap {
    fn new(table: Vec<usize>) -> Self {
        let mut rows = vec![0; table.len()];
        for (p, &l) in table.iter().enumerate() {
            rows[l] = p;
        }
        FinalMap { table, rows }
    }
}

pub(super) fn apply_linear(cols: &[usize], p: usize) -> usize {
    cols.iter()
        .enumerate()
        .filter(|(k, _)| p >> k & 1 == 1)
        .fold(0, |a, (_, c)| a ^ c)
}

impl Relabel {
    pub(super) fn identity(n: usize) -> Self {
        let col: Vec<usize> = (0..n).map(|k| 1 << k).collect();
        Relabel {
            inv_col: col.clone(),
            col,
        }
    }

    /// `f <- C f` for the CNOT `C` on bit positions `pc` (control) and `pt` (target).
    pub(super) fn cnot(&mut self, pc: usize, pt: usize) {
        let c = |l: usize| l ^ ((l >> pc & 1) << pt);
        for v in &mut self.col {
            *v = c(*v);
        }
        let old = self.inv_col.clone();
        for (k, v) in self.inv_col.iter_mut().enumerate() {
            *v = apply_linear(&old, c(1 << k));
        }
    }

    pub(super) fn pairing(&self, bit: usize) -> Pairing {
        let row = self
            .col
            .iter()
            .enumerate()
            .filter(|(_, c)| *c >> bit & 1 == 1)
            .fold(0, |a, (k, _)| a | 1 << k);
        Pairing {
            row,
            mask: self.inv_col[bit],
        }
    }

    pub(super) fn table(&self) -> Vec<usize> {
        (0..1usize << self.col.len())
            .map(|p| apply_linear(&self.col, p))
            .collect()
    }
}

/// The rows that can be nonzero in a forward pass from `|0..0>`, up to the step reached;
/// `None` once that is every row, or after a step it does not follow (a general gate, a
/// CNOT that moves rows).
struct ZeroSupport(Option<Vec<bool>>);

impl ZeroSupport {
    fn new(n: usize) -> Self {
        ZeroSupport((n <= RELABEL_MAX_QUBITS).then(|| {
            let mut rows = vec![false; 1 << n];
            rows[0] = true;
            rows
        }))
    }

    fn clear(&mut self) {
        self.0 = None;
    }

    /// A block over `pairs` is applied: the pairs it must sweep (`None`: all of them), and
    /// the rows it reaches join the support.
    fn sweep(&mut self, pairs: &LazyPairs) -> Option<PairTable> {
        let rows = self.0.as_mut()?;
        let pairs = pairs.get();
        let live: Vec<(usize, usize)> = pairs
            .iter()
            .copied()
            .filter(|&(a, b)| rows[a] || rows[b])
            .collect();
        for &(a, b) in &live {
            rows[a] = true;
            rows[b] = true;
        }
        let partial = live.len() < pairs.len();
        if rows.iter().all(|&r| r) {
            self.0 = None;
        }
        partial.then(|| live.into())
    }
}

/// Up to this many qubits CNOTs are relabellings (the map is a `2^n` table).
pub(super) const RELABEL_MAX_QUBITS: usize = 16;

/// `(c, G)` of a one-qubit, one-angle gate whose generator squares to the identity.
pub(super) fn pauli_rotation<T: Scalar>(gate: Gate) -> Option<(T, [T; 8])> {
    if gate.arity() != 1 || gate.n_angles() != 1 {
        return None;
    }
    let (c, g) = gate.generator(&[0.0], 0);
    let gg = g.mul(&g);
    let id = Matrix::identity(2);
    let involutory = gg.m.iter().zip(&id.m).all(|(a, b)| (a - b).norm() < 1e-14);
    involutory.then(|| (T::from_f64(c), entries(&g)))
}

/// What a [`super::plan::Plan`] takes from the circuit's structure alone, worked out once in
/// [`super::FusedCircuit::new`]: the per-sample keys, each block's key ids and row pairs, and the
/// CNOT relabelling. (Per call, this search over 160 keys and the pair tables had cost more
/// than the batch-32 simulation itself.)
pub(super) struct Layout {
    pub(super) keys: Vec<(Gate, Vec<Angle>)>,
    /// Per key: `(c, G)` when the gate is `exp(-i c θ G)` with `G² = I` (rx, ry, rz), so its
    /// lanes are `cos(cθ) I - i sin(cθ) G`, evaluated in `T` without building matrices.
    pub(super) rotations: Vec<Option<(f64, [f64; 8])>>,
    /// Per step of the compiled circuit: for a block, its constituents' keys and its row pairs.
    pub(super) blocks: Vec<Option<BlockLayout>>,
    /// The distinct matrices fixed by the circuit (the one-angle gates' `c G`).
    pub(super) fixed: Vec<[f64; 8]>,
    /// CNOTs are relabellings (see [`Relabel`]).
    pub(super) relabel: bool,
    /// With relabelling: where each row's logical basis state is at the end, so chunk states
    /// are put back in order once per pass.
    pub(super) final_map: Option<FinalMap>,
}

/// A block's `(|0> row, |1> row)` pairs, shared between blocks with the same pairing.
pub(super) type PairTable = std::sync::Arc<[(usize, usize)]>;

/// A pairing's [`PairTable`], built on first use: the amplitude layout
/// ([`super::one_sample`]) indexes rows directly and never reads one (at 26 qubits a table is
/// 512 MiB, one per wire). Below [`LARGE_MIN_QUBITS`] qubits the layout builds
/// them at once, as before.
pub(super) struct LazyPairs {
    pairing: Pairing,
    n: usize,
    table: std::sync::OnceLock<PairTable>,
}

impl LazyPairs {
    pub(super) fn get(&self) -> &[(usize, usize)] {
        self.table.get_or_init(|| {
            let mut pairs = Vec::new();
            self.pairing.fill_pairs(self.n, &mut pairs);
            pairs.into()
        })
    }
}

pub(super) struct BlockLayout {
    /// Each constituent's key (`None`: no input angle).
    pub(super) key_of: Vec<Option<usize>>,
    /// The distinct keys the block reads.
    pub(super) keys: Vec<usize>,
    /// `(|0> row, |1> row)` of the wire, through the relabelling.
    pub(super) pairs: std::sync::Arc<LazyPairs>,
    /// In a forward pass from `|0..0>`, the pairs with a row that can be nonzero when the
    /// block is reached, where that is not all of them (the first layer's blocks): the others
    /// hold zeros, which the block maps to zeros, so the pass skips them.
    pub(super) live_pairs: Option<PairTable>,
    /// No constituent reads an input: the block is one matrix per call, `factors[0]`.
    pub(super) shared: bool,
    /// Factors in application order (consecutive shared constituents pre-multiplied).
    pub(super) factors: Vec<MatSource>,
    /// Each non-constant slot: (constituent, `c G`, where the gradient goes), in order.
    pub(super) slots: Vec<(usize, MatSource, Angle)>,
    /// The matrices a call evaluates for the block (its `MatSource::PerCall` entries).
    pub(super) call: Vec<CallMat>,
    /// Some slot's angle is an input.
    pub(super) reads_inputs: bool,
    /// The block's only input angle is its first constituent's, a Pauli rotation: the
    /// inputs' gradient needs one trace at the block's input
    /// (see [`super::lane_passes::Accum::Probe`]).
    pub(super) probe: Option<Probe>,
    /// The block's only slot is its first constituent, a Pauli rotation: every gradient it
    /// has is one probed trace at its input, where the amplitude layout takes it.
    pub(super) sole: Option<SoleSlot>,
    pub(super) rot: Option<RotFactor>,
}

/// The one slot of a block whose only slot is its first constituent `exp(-i c θ P)`, and
/// where its gradient goes.
#[derive(Clone, Copy, Debug)]
pub(super) struct SoleSlot {
    pub(super) axis: Axis,
    pub(super) c: f64,
    pub(super) angle: Angle,
}

/// The gradient of a block's first constituent `exp(-i c θ P)`, `θ` = input `input`.
#[derive(Clone, Copy, Debug)]
pub(super) struct Probe {
    pub(super) axis: Axis,
    pub(super) c: f64,
    pub(super) input: usize,
}

impl Probe {
    fn of(b: &FusedBlock, slots: &[(usize, MatSource, Angle)]) -> Option<Self> {
        let mut inputs = slots.iter().filter(|s| matches!(s.2, Angle::Input(_)));
        let (Some(&(0, _, Angle::Input(input))), None) = (inputs.next(), inputs.next()) else {
            return None;
        };
        let (axis, c) = first_pauli_rotation(b)?;
        Some(Probe { axis, c, input })
    }
}

impl SoleSlot {
    fn of(b: &FusedBlock, slots: &[(usize, MatSource, Angle)]) -> Option<Self> {
        let [(0, _, angle)] = *slots else {
            return None;
        };
        let (axis, c) = first_pauli_rotation(b)?;
        Some(SoleSlot { axis, c, angle })
    }
}

/// The axis and scale `c` of block `b`'s first constituent where it is `exp(-i c θ P)` on one
/// qubit, `P` a Pauli matrix.
fn first_pauli_rotation(b: &FusedBlock) -> Option<(Axis, f64)> {
    let gate = b.gates()[0].0;
    if gate.arity() != 1 || gate.n_angles() != 1 {
        return None;
    }
    let (c, g) = gate.generator(&[0.0], 0);
    Some((Axis::of(&entries::<f64>(&g))?, c))
}

impl BlockLayout {
    /// The pairs a forward pass from `|0..0>` sweeps (see [`BlockLayout::live_pairs`]).
    pub(super) fn forward_pairs(&self) -> &[(usize, usize)] {
        self.live_pairs.as_deref().unwrap_or(self.pairs.get())
    }

    /// The structure of block `b` whose constituents have the keys `key_of`: which of its
    /// matrices come from keys, which are fixed and which a call evaluates.
    pub(super) fn structure(
        b: &FusedBlock,
        key_of: Vec<Option<usize>>,
        keys: Vec<usize>,
        pairs: std::sync::Arc<LazyPairs>,
        fixed: &mut Vec<[f64; 8]>,
    ) -> Self {
        let (mut factors, mut slots, mut call) = (vec![], vec![], vec![]);
        let mut evaluated = |m: CallMat| {
            call.push(m);
            MatSource::PerCall(call.len() - 1)
        };
        let mut run_start: Option<usize> = None;
        for (j, (g, a)) in b.gates().iter().enumerate() {
            match key_of[j] {
                Some(id) => {
                    if let Some(s) = run_start.take() {
                        factors.push(evaluated(CallMat::Run(s..j)));
                    }
                    factors.push(MatSource::Key(id));
                }
                None => {
                    run_start.get_or_insert(j);
                }
            }
            for (k, x) in a.iter().enumerate() {
                if matches!(x, Angle::Const(_)) {
                    continue;
                }
                let src = match key_of[j] {
                    Some(id) if !g.has_constant_generator() => MatSource::KeyGenerator(id, k),
                    None if !g.has_constant_generator() => evaluated(CallMat::Gen(j, k)),
                    // A constant generator is evaluated once for the circuit.
                    _ => {
                        let (c, gm) = g.generator(&[0.0], k);
                        let e = entries(&gm.scale(num_complex::Complex64::new(c, 0.0)));
                        MatSource::Fixed(match fixed.iter().position(|f| *f == e) {
                            Some(k) => k,
                            None => {
                                fixed.push(e);
                                fixed.len() - 1
                            }
                        })
                    }
                };
                slots.push((j, src, *x));
            }
        }
        let shared = key_of.iter().all(Option::is_none);
        if shared || run_start.is_some() {
            let s = run_start.unwrap_or(0);
            factors.push(evaluated(CallMat::Run(s..b.gates().len())));
        }
        let reads_inputs = slots.iter().any(|s| matches!(s.2, Angle::Input(_)));
        let probe = Probe::of(b, &slots);
        let sole = SoleSlot::of(b, &slots);
        let rot = match (factors.as_slice(), b.gates()[0].1.as_slice()) {
            ([MatSource::Key(_)], [Angle::Input(i)])
            | ([MatSource::Key(_), MatSource::PerCall(_)], [Angle::Input(i)]) => {
                pauli_rotation::<f64>(b.gates()[0].0).map(|(c, _)| {
                    let v = match factors[..] {
                        [_, MatSource::PerCall(k)] => Some(k),
                        _ => None,
                    };
                    call.push(CallMat::TimesGen(v, 0));
                    RotFactor {
                        input: *i,
                        c,
                        v,
                        w: call.len() - 1,
                    }
                })
            }
            _ => None,
        };
        BlockLayout {
            key_of,
            keys,
            pairs,
            live_pairs: None,
            shared,
            factors,
            slots,
            call,
            reads_inputs,
            probe,
            sole,
            rot,
        }
    }
}

impl Layout {
    pub(super) fn new(n: usize, steps: &[Step]) -> Self {
        let relabel = n <= RELABEL_MAX_QUBITS
            && steps.iter().any(|s| matches!(s, Step::Cx { .. }))
            && steps.iter().all(|s| !matches!(s, Step::Op(_)));
        let mut map = relabel.then(|| Relabel::identity(n));
        let mut keys: Vec<(Gate, Vec<Angle>)> = Vec::new();
        let mut blocks = Vec::with_capacity(steps.len());
        let mut tables: Vec<(Pairing, std::sync::Arc<LazyPairs>)> = Vec::new();
        let mut fixed = Vec::new();
        let mut support = ZeroSupport::new(n);
        for st in steps {
            match st {
                Step::Cx { control, target } => {
                    // A relabelling moves no rows; a CNOT that swaps rows ends the tracking.
                    if map.is_none() {
                        support.clear();
                    }
                    if let Some(f) = &mut map {
                        f.cnot(bit_of(n, *control), bit_of(n, *target));
                    }
                    blocks.push(None);
                }
                Step::Op(_) => {
                    support.clear();
                    blocks.push(None);
                }
                Step::Block(b) => {
                    let mut key_of = Vec::with_capacity(b.gates().len());
                    let mut block_keys = Vec::new();
                    for (g, a) in b.gates() {
                        let per = a.iter().any(|x| matches!(x, Angle::Input(_)));
                        let id =
                            per.then(|| match keys.iter().position(|k| k.0 == *g && k.1 == *a) {
                                Some(id) => id,
                                None => {
                                    keys.push((*g, a.clone()));
                                    keys.len() - 1
                                }
                            });
                        if let Some(id) = id
                            && !block_keys.contains(&id)
                        {
                            block_keys.push(id);
                        }
                        key_of.push(id);
                    }
                    let bit = bit_of(n, b.wire());
                    let pairing = map.as_ref().map_or(Pairing::bit(bit), |f| f.pairing(bit));
                    // Blocks with the same pairing share one table, so that the tables do not
                    // grow with depth (the ring's relabellings repeat).
                    let pairs = match tables.iter().find(|(p, _)| *p == pairing) {
                        Some((_, t)) => std::sync::Arc::clone(t),
                        None => {
                            let t = std::sync::Arc::new(LazyPairs {
                                pairing,
                                n,
                                table: std::sync::OnceLock::new(),
                            });
                            if n < LARGE_MIN_QUBITS {
                                t.get();
                            }
                            tables.push((pairing, t.clone()));
                            t
                        }
                    };
                    let mut bl = BlockLayout::structure(b, key_of, block_keys, pairs, &mut fixed);
                    bl.live_pairs = support.sweep(&bl.pairs);
                    blocks.push(Some(bl));
                }
            }
        }
        let rotations = keys.iter().map(|(g, _)| pauli_rotation(*g)).collect();
        Layout {
            keys,
            rotations,
            blocks,
            fixed,
            relabel,
            final_map: map.map(|f| FinalMap::new(f.table())),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
