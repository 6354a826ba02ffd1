//! A compiled circuit evaluated for one parameter vector ([`Plan`]: the blocks' matrices,
//! once per call) and for one chunk of samples ([`KeyCache`]: the per-sample keys' lanes,
//! and a block's matrix from them, [`LanesPass`]).

use super::lane_passes::{
    ChunkMat, RegMat, entries, lane_width, mul_chunk_lanes, mul_reg, reg_mat,
};
use super::layout::{BlockLayout, CallMat, Layout, MatSource, RotFactor, Step};
use super::pauli::{ChunkPauli, pauli_of, rotation_of};
use super::trig::{SIN_COS_F32_MAX, sin_cos_lanes};
use crate::ir::circuit::Angle;
use crate::ir::gate::Matrix;
use qsac_autodiff::Scalar;
use std::sync::Arc;

/// A fused block of a [`Plan`]: its step in the circuit's [`Layout`] and where this call's
/// matrices for it start in [`Plan::mats`]. The structure (factors, slots, row pairs) is the
/// layout's, so a call stores only the matrices, and its memory grows by a few of them per
/// block.
pub(super) struct BlockPlan {
    pub(super) step: usize,
    pub(super) base: usize,
    /// Where the block's constituents' rotations start in [`Plan::rots`].
    pub(super) walk: usize,
}

/// One block of a [`Plan`]: the circuit's layout of it and this call's matrices.
#[derive(Clone, Copy)]
pub(super) struct BlockRef<'a, T> {
    pub(super) layout: &'a BlockLayout,
    pub(super) mats: &'a [[T; 8]],
    pub(super) fixed: &'a [[T; 8]],
    /// Each constituent's rotation for the gradient walk ([`super::pauli`]; zero for
    /// per-sample ones, empty unless the plan is [`Plan::with_walk`]'s).
    pub(super) rots: &'a [[T; 9]],
}

/// A step of a [`Plan`]: a block with this call's matrices, a CNOT that moves rows (not one
/// composed into the relabelling), or another op.
pub(super) enum PlanStep {
    Block(BlockPlan),
    Cx { control: usize, target: usize },
    Op(usize),
}

/// A compiled circuit evaluated for one parameter vector: every shared matrix computed once
/// per call, per-sample constituents deduplicated into keys (the re-uploading ansatz has one
/// key per qubit, `RX(x_q)`, reused by every layer).
pub(super) struct Plan<T> {
    pub(super) params: Vec<T>,
    /// The blocks' per-call matrices (see [`CallMat`]), block after block.
    pub(super) mats: Vec<[T; 8]>,
    /// The shared constituents' rotations, block after block ([`Plan::with_walk`]).
    pub(super) rots: Vec<[T; 9]>,
    /// [`Layout::fixed`] in `T`.
    pub(super) fixed: Vec<[T; 8]>,
    pub(super) steps: Vec<PlanStep>,
    pub(super) layout: Arc<Layout>,
}

/// The angles of a constituent that reads no input, from the call's parameters.
fn shared_angles<T: Scalar>(a: &[Angle], params: &[T]) -> Vec<f64> {
    a.iter()
        .map(|x| match *x {
            Angle::Const(v) => v,
            Angle::Param(p) => params[p].to_f64(),
            Angle::Input(_) => 0.0,
        })
        .collect()
}

impl<T: Scalar> Plan<T> {
    /// Block `bp`: its layout and this call's matrices.
    pub(super) fn block(&self, bp: &BlockPlan) -> BlockRef<'_, T> {
        let layout = self.layout.blocks[bp.step]
            .as_ref()
            .expect("a block has its layout");
        BlockRef {
            layout,
            mats: &self.mats[bp.base..bp.base + layout.call.len()],
            fixed: &self.fixed,
            rots: self
                .rots
                .get(bp.walk..bp.walk + layout.key_of.len())
                .unwrap_or(&[]),
        }
    }

    /// The blocks' matrices of `steps` (laid out as `layout`) for one call with `params`
    /// (what a forward pass reads).
    pub(super) fn new(steps: &[Step], layout: &Arc<Layout>, params: &[T]) -> Self {
        Self::build(steps, layout, params, false)
    }

    /// [`Plan::new`] with what the gradient walk reads besides ([`super::pauli`]): each shared
    /// constituent's rotation. Only a backward sweep needs them.
    pub(super) fn with_walk(steps: &[Step], layout: &Arc<Layout>, params: &[T]) -> Self {
        Self::build(steps, layout, params, true)
    }

    fn build(circuit_steps: &[Step], layout: &Arc<Layout>, params: &[T], walk: bool) -> Self {
        let mut steps = Vec::with_capacity(circuit_steps.len());
        let mut mats = Vec::new();
        // The block's constituent matrices in f64 (`None`: per-sample), and its call
        // matrices in f64 (a `TimesGen` reads an earlier one).
        let mut us: Vec<Option<Matrix>> = Vec::new();
        let mut evald: Vec<Matrix> = Vec::new();
        // Exactly one rotation per constituent: a call's memory is what it needs.
        let n_walk = circuit_steps.iter().map(|st| match st {
            Step::Block(b) if walk => b.gates().len(),
            _ => 0,
        });
        let mut rots = Vec::with_capacity(n_walk.sum());
        for (step, (st, bl)) in circuit_steps.iter().zip(&layout.blocks).enumerate() {
            steps.push(match st {
                Step::Cx { .. } if layout.relabel => continue,
                Step::Cx { control, target } => PlanStep::Cx {
                    control: *control,
                    target: *target,
                },
                Step::Op(i) => PlanStep::Op(*i),
                Step::Block(b) => {
                    let bl = bl.as_ref().expect("a block has its layout");
                    let angles = |a: &[Angle]| shared_angles(a, params);
                    us.clear();
                    us.extend(
                        b.gates()
                            .iter()
                            .zip(&bl.key_of)
                            .map(|((g, a), key)| key.is_none().then(|| g.matrix(&angles(a)))),
                    );
                    let u = |j: usize| us[j].as_ref().expect("a shared constituent");
                    let (base, walk_base) = (mats.len(), rots.len());
                    if walk {
                        rots.extend(us.iter().map(|m| {
                            m.as_ref().map_or([T::zero(); 9], |m| {
                                rotation_of(&entries::<f64>(m)).map(T::from_f64)
                            })
                        }));
                    }
                    evald.clear();
                    for m in &bl.call {
                        let e = match m {
                            CallMat::Run(r) => {
                                let mut run: Option<Matrix> = None;
                                for j in r.clone() {
                                    run = Some(match run {
                                        Some(x) => u(j).mul(&x),
                                        None => *u(j),
                                    });
                                }
                                run.unwrap_or_else(|| Matrix::identity(2))
                            }
                            CallMat::Gen(j, k) => {
                                let (g, a) = &b.gates()[*j];
                                let (c, gm) = g.generator(&angles(a), *k);
                                gm.scale(num_complex::Complex64::new(c, 0.0))
                            }
                            CallMat::TimesGen(v, j) => {
                                let (g, a) = &b.gates()[*j];
                                let (_, gm) = g.generator(&angles(a), 0);
                                let v = v.map_or_else(|| Matrix::identity(2), |k| evald[k]);
                                v.mul(&gm).scale(num_complex::Complex64::new(0.0, -1.0))
                            }
                        };
                        mats.push(entries(&e));
                        evald.push(e);
                    }
                    PlanStep::Block(BlockPlan {
                        step,
                        base,
                        walk: walk_base,
                    })
                }
            });
        }
        Plan {
            params: params.to_vec(),
            mats,
            rots,
            fixed: layout.fixed.iter().map(|e| e.map(T::from_f64)).collect(),
            steps,
            layout: Arc::clone(layout),
        }
    }
}

/// Per-chunk lanes of every key (and of its generators where they depend on the angle).
pub(super) struct KeyCache<T> {
    /// The chunk's inputs, sample-major (`[b * n_inputs + i]`).
    pub(super) inputs: Vec<T>,
    /// `inputs` input-major (`[i * chunk + b]`), so that a rotation block's angles are one
    /// contiguous run of lanes.
    pub(super) inputs_by_feature: Vec<T>,
    /// The largest `|input|` of the chunk, `None` when one is not finite.
    pub(super) inputs_abs_max: Option<f64>,
    pub(super) n_inputs: usize,
    /// Samples in the chunk (lanes per entry).
    pub(super) chunk: usize,
    /// The keys of the block last loaded, with their lanes (`u`) and generator lanes (`g`):
    /// only one block's keys are held at a time, so memory does not grow with depth.
    pub(super) ids: Vec<usize>,
    pub(super) u: Vec<Vec<T>>,
    pub(super) g: Vec<Vec<Vec<T>>>,
    /// Scratch for rotation keys: angles, sines, cosines.
    pub(super) trig: [Vec<T>; 3],
}

impl<T: Scalar> KeyCache<T> {
    /// The cache of a chunk of `chunk` samples with `inputs` sample-major (`chunk x n_inputs`).
    pub(super) fn new(inputs: Vec<T>, n_inputs: usize, chunk: usize) -> Self {
        let mut inputs_by_feature = vec![T::zero(); inputs.len()];
        for (b, row) in inputs.chunks_exact(n_inputs.max(1)).enumerate().take(chunk) {
            for (i, &v) in row.iter().enumerate() {
                inputs_by_feature[i * chunk + b] = v;
            }
        }
        let inputs_abs_max = inputs.iter().try_fold(0.0f64, |m, v| {
            let a = Scalar::to_f64(*v).abs();
            a.is_finite().then_some(m.max(a))
        });
        KeyCache {
            inputs,
            inputs_by_feature,
            inputs_abs_max,
            n_inputs,
            chunk,
            ids: Vec::new(),
            u: Vec::new(),
            g: Vec::new(),
            trig: Default::default(),
        }
    }

    /// Evaluate the lanes of every key `bp` reads (a no-op when they are loaded already).
    #[inline(always)]
    pub(super) fn load(&mut self, plan: &Plan<T>, keys: &[usize]) {
        if keys.is_empty() || *keys == self.ids {
            return;
        }
        self.u.resize_with(keys.len(), Vec::new);
        self.g.resize_with(keys.len(), Vec::new);
        for (slot, &id) in keys.iter().enumerate() {
            self.key_lanes(plan, id, slot);
        }
        self.ids.clear();
        self.ids.extend_from_slice(keys);
    }

    /// `sin(c x)` and `cos(c x)` of input `input` over the chunk's lanes, into `trig`'s
    /// sines and cosines: the angles read as one contiguous run of `inputs_by_feature`, and
    /// the range check skipped when the chunk's bound already settles it.
    #[inline(always)]
    pub(super) fn input_sin_cos(&mut self, input: usize, c: f64) {
        let lanes = self.chunk;
        let [th, sn, cs] = &mut self.trig;
        let cc = T::from_f64(c);
        th.clear();
        th.extend(
            self.inputs_by_feature[input * lanes..(input + 1) * lanes]
                .iter()
                .map(|&x| cc * x),
        );
        // c and c x each round by at most 2^-24 in f32: a margin of 1e-6 keeps every lane of
        // fl(fl(c) x) within range when |c| max|x| is.
        let in_range = self
            .inputs_abs_max
            .is_some_and(|m| m * c.abs() * (1.0 + 1e-6) <= f64::from(SIN_COS_F32_MAX));
        sin_cos_lanes(th, sn, cs, in_range);
    }

    /// Key `id`'s lanes into `u[slot]` (and its generators' into `g[slot]` for u3).
    #[inline(always)]
    pub(super) fn key_lanes(&mut self, plan: &Plan<T>, id: usize, slot: usize) {
        let (c, ni) = (self.chunk, self.n_inputs);
        let (gate, a) = &plan.layout.keys[id];
        let rotation = match (plan.layout.rotations[id], a.as_slice()) {
            (Some(r), [Angle::Input(i)]) => Some((r, *i)),
            _ => None,
        };
        if let Some(((cc, _), i)) = rotation {
            self.input_sin_cos(i, cc);
        }
        let inputs = &self.inputs;
        let lu = &mut self.u[slot];
        lu.clear();
        lu.resize(8 * c, T::zero());
        let lg = &mut self.g[slot];
        lg.clear();
        if let Some(((_, gm), _)) = rotation {
            let gm = gm.map(T::from_f64);
            // U = cos(cθ) I - i sin(cθ) G, entry by entry (re, im interleaved).
            let [_, sn, cs] = &self.trig;
            for e in 0..4 {
                let diag = if e == 0 || e == 3 {
                    T::one()
                } else {
                    T::zero()
                };
                let (gr, gi) = (gm[2 * e], gm[2 * e + 1]);
                let (re, im) = lu[2 * e * c..(2 * e + 2) * c].split_at_mut(c);
                // Zipped slices: no bounds checks, no reloads through `self`, so it vectorises.
                for (((r, i), &s), &co) in re.iter_mut().zip(im.iter_mut()).zip(sn).zip(cs) {
                    *r = diag * co + s * gi;
                    *i = -s * gr;
                }
            }
            return;
        }
        if !gate.has_constant_generator() {
            lg.resize(a.len(), vec![T::zero(); 8 * c]);
        }
        for b in 0..c {
            let ang: Vec<f64> = a
                .iter()
                .map(|x| match *x {
                    Angle::Const(v) => v,
                    Angle::Param(p) => plan.params[p].to_f64(),
                    Angle::Input(i) => inputs[b * ni + i].to_f64(),
                })
                .collect();
            let m: [T; 8] = entries(&gate.matrix(&ang));
            for e in 0..8 {
                lu[e * c + b] = m[e];
            }
            for (k, lane) in lg.iter_mut().enumerate() {
                let (cc, gm) = gate.generator(&ang, k);
                let ge: [T; 8] = entries(&gm.scale(num_complex::Complex64::new(cc, 0.0)));
                for e in 0..8 {
                    lane[e * c + b] = ge[e];
                }
            }
        }
    }

    pub(super) fn slot(&self, id: usize) -> usize {
        self.ids
            .iter()
            .position(|&k| k == id)
            .expect("the block's keys were loaded")
    }
}

impl<'a, T: Scalar> BlockRef<'a, T> {
    /// The whole block's matrix when it is one for the batch.
    pub(super) fn shared(&self) -> Option<[T; 8]> {
        self.layout.shared.then(|| match self.layout.factors[0] {
            MatSource::PerCall(k) => self.mats[k],
            _ => unreachable!("a shared block's factor is evaluated per call"),
        })
    }

    /// Constituent `j`'s rotation for the walk ([`super::pauli`]): the call's, or for a
    /// per-sample constituent its key's lanes.
    #[inline(always)]
    pub(super) fn rotation<'c>(&self, cache: &'c KeyCache<T>, j: usize) -> ChunkPauli<'c, T, 9>
    where
        'a: 'c,
    {
        match self.layout.key_of[j] {
            Some(id) => ChunkPauli::Lanes(&cache.u[cache.slot(id)]),
            None => ChunkPauli::Uniform(self.rots[j]),
        }
    }

    /// Generator `s`'s Pauli vector for the walk ([`super::pauli`]).
    #[inline(always)]
    pub(super) fn generator<'c>(
        &self,
        cache: &'c KeyCache<T>,
        s: &MatSource,
    ) -> ChunkPauli<'c, T, 4>
    where
        'a: 'c,
    {
        match self.get(cache, s) {
            ChunkMat::Uniform(e) => ChunkPauli::Uniform(pauli_of(&e)),
            ChunkMat::Lanes(v) => ChunkPauli::Lanes(v),
        }
    }

    /// The lane matrix `s` names, for the chunk whose keys `cache` holds.
    #[inline(always)]
    pub(super) fn get<'c>(&self, cache: &'c KeyCache<T>, s: &MatSource) -> ChunkMat<'c, T>
    where
        'a: 'c,
    {
        match *s {
            MatSource::PerCall(k) => ChunkMat::Uniform(self.mats[k]),
            MatSource::Fixed(k) => ChunkMat::Uniform(self.fixed[k]),
            MatSource::Key(id) => ChunkMat::Lanes(&cache.u[cache.slot(id)]),
            MatSource::KeyGenerator(id, k) => ChunkMat::Lanes(&cache.g[cache.slot(id)][k]),
        }
    }

    /// A [`RotFactor`] block's matrix for the chunk's lanes into `m`: `cos(c x) V + sin(c x)
    /// W`, entry by entry.
    #[inline(always)]
    pub(super) fn rot_lanes(&self, rot: &RotFactor, cache: &mut KeyCache<T>, m: &mut [T]) {
        cache.input_sin_cos(rot.input, rot.c);
        let c = cache.chunk;
        let [_, sn, cs] = &cache.trig;
        let one: [T; 8] = std::array::from_fn(|e| {
            if e == 0 || e == 6 {
                T::one()
            } else {
                T::zero()
            }
        });
        let v = rot.v.map_or(one, |k| self.mats[k]);
        let w = self.mats[rot.w];
        for e in 0..8 {
            let (ve, we) = (v[e], w[e]);
            let row = m[e * c..(e + 1) * c]
                .iter_mut()
                .zip(sn.iter())
                .zip(cs.iter());
            for ((o, &s), &co) in row {
                *o = co * ve + s * we;
            }
        }
    }

    /// The block's matrix for the chunk's lanes into `m` (`tmp`: scratch).
    #[inline(always)]
    pub(super) fn matrix_lanes(
        &self,
        cache: &KeyCache<T>,
        m: &mut Vec<T>,
        tmp: &mut Vec<T>,
        n: usize,
    ) {
        for (idx, f) in self.layout.factors.iter().enumerate() {
            let f = self.get(cache, f);
            if idx == 0 {
                for e in 0..8 {
                    for j in 0..n {
                        m[e * n + j] = f.at(e, j, n);
                    }
                }
            } else {
                mul_chunk_lanes(f, m, tmp, n);
                std::mem::swap(m, tmp);
            }
        }
    }

    /// [`BlockRef::matrix_lanes`] one register block at a time.
    #[inline(always)]
    pub(super) fn matrix_blocks<const W: usize>(&self, cache: &KeyCache<T>, m: &mut [T], c: usize) {
        for o in (0..c).step_by(W) {
            let mut acc: Option<RegMat<T, W>> = None;
            for f in &self.layout.factors {
                let f = reg_mat(self.get(cache, f), c, o);
                acc = Some(match acc {
                    None => f,
                    Some(a) => mul_reg(&f, &a),
                });
            }
            if let Some(a) = acc {
                for (e, v) in a.iter().enumerate() {
                    m[e * c + o..e * c + o + W].copy_from_slice(v);
                }
            }
        }
    }
}

/// A block's per-sample lanes for one chunk, inside `pulp` dispatch: its keys' lanes into
/// the cache and, for a per-sample block, its matrix into `m`.
pub(super) struct LanesPass<'a, T: Scalar> {
    plan: &'a Plan<T>,
    bp: BlockRef<'a, T>,
    cache: &'a mut KeyCache<T>,
    m: &'a mut Vec<T>,
    tmp: &'a mut Vec<T>,
}

impl<'a, T: Scalar> LanesPass<'a, T> {
    pub(super) fn run(
        plan: &'a Plan<T>,
        bp: BlockRef<'a, T>,
        cache: &'a mut KeyCache<T>,
        m: &'a mut Vec<T>,
        tmp: &'a mut Vec<T>,
    ) {
        qsac_autodiff::simd::dispatch(LanesPass {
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
            let c = self.cache.chunk;
            match lane_width::<T>(c) {
                Some(8) => self.bp.matrix_blocks::<8>(self.cache, self.m, c),
                Some(_) => self.bp.matrix_blocks::<4>(self.cache, self.m, c),
                None => self.bp.matrix_lanes(self.cache, self.m, self.tmp, c),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn key_cache_holds_the_chunk_input_major_and_its_bound() {
        // 3 lanes of 2 inputs, sample-major in, input-major out; the bound that lets rotation
        // blocks skip sin_cos_lanes' range check, and none once an input is not finite.
        let cache = KeyCache::new(vec![1.0f32, -2.0, 3.0, 4.5, -5.0, 6.0], 2, 3);
        assert_eq!(cache.inputs_by_feature, [1.0, 3.0, -5.0, -2.0, 4.5, 6.0]);
        assert_eq!(cache.inputs_abs_max, Some(6.0));
        let cache = KeyCache::new(vec![1.0f32, f32::NAN, 0.5, 2.0], 2, 2);
        assert_eq!(cache.inputs_abs_max, None);
        // Told the lanes are in range, the f32 path gives what the checked call gives.
        let x: Vec<f32> = (0..64).map(|i| -40.0 + 1.3 * i as f32).collect();
        let (mut s0, mut c0, mut s1, mut c1) = (vec![], vec![], vec![], vec![]);
        sin_cos_lanes(&x, &mut s0, &mut c0, false);
        sin_cos_lanes(&x, &mut s1, &mut c1, true);
        assert_eq!((s0, c0), (s1, c1));
    }
}
