//! A fused circuit evaluated for one parameter vector ([`Plan`]: the blocks' matrices, once
//! per call) and for one chunk of samples ([`KeyCache`]: the per-sample keys' lanes).

use super::*;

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
    /// Each constituent's rotation for the gradient walk ([`pauli`]; zero for per-sample
    /// ones, empty unless the plan is [`Plan::with_walk`]'s).
    pub(super) rots: &'a [[T; 9]],
}

pub(super) enum PStep {
    Block(BlockPlan),
    Cx { control: usize, target: usize },
    Op(usize),
}

/// A [`FusedCircuit`] evaluated for one parameter vector: every shared matrix computed once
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
    pub(super) steps: Vec<PStep>,
    pub(super) layout: std::sync::Arc<Layout>,
}

/// `(sin x, cos x)` of every lane into `(sn, cs)` (resized to `x`): in `f32` (the training
/// precision) [`sin_cos_f32`], branch-free so that the loop vectorises inside dispatch (a libm
/// call per lane had cost a third of a full-QSAC update, `wide`'s polynomials, compiled for
/// SSE in a portable build, 5%); libm in `f64`. No allocation once the buffers have grown.
/// `in_range`: every lane is already known to lie within [`SIN_COS_F32_MAX`], which skips the
/// check that sends a call with a lane beyond it to libm.
#[allow(clippy::ptr_arg)] // `Vec`s so that `Any` can tell f32 lanes apart
#[inline(always)]
pub(super) fn sin_cos_lanes<T: Scalar>(
    x: &Vec<T>,
    sn: &mut Vec<T>,
    cs: &mut Vec<T>,
    in_range: bool,
) {
    use std::any::Any;
    sn.resize(x.len(), T::zero());
    cs.resize(x.len(), T::zero());
    let f32s = (
        (x as &dyn Any).downcast_ref::<Vec<f32>>(),
        (sn as &mut dyn Any).downcast_mut::<Vec<f32>>(),
    );
    // The largest |x| as an integer maximum of the bits (a float `max` fold, or `all` with
    // its early exit, does not vectorise); NaN and infinities compare above the range.
    let abs_bits = |v: &[f32]| v.iter().fold(0u32, |m, x| m.max(x.to_bits() & 0x7fff_ffff));
    if let (Some(x32), Some(s32)) = f32s
        && (in_range || abs_bits(x32) <= SIN_COS_F32_MAX.to_bits())
    {
        let c32 = (cs as &mut dyn Any)
            .downcast_mut::<Vec<f32>>()
            .expect("T is f32 here");
        for ((v, s), c) in x32.iter().zip(s32.iter_mut()).zip(c32.iter_mut()) {
            (*s, *c) = sin_cos_f32(*v);
        }
        return;
    }
    for ((v, s), c) in x.iter().zip(sn.iter_mut()).zip(cs.iter_mut()) {
        (*s, *c) = v.sin_cos();
    }
}

/// Where [`sin_cos_f32`]'s two-constant reduction keeps its error at an ulp of 1; larger
/// arguments (and NaN) take libm.
pub(super) const SIN_COS_F32_MAX: f32 = 65536.0;

/// `(sin x, cos x)` in `f32` for `|x| <= SIN_COS_F32_MAX`: `x = j π/2 + r` with `|r| <= π/4`
/// (Cody-Waite with FMA, two constants), Cephes' `sinf`/`cosf` minimax polynomials in `r`,
/// and `j mod 4` picks and signs them. No branches, so a loop of it vectorises.
#[inline(always)]
pub(super) fn sin_cos_f32(x: f32) -> (f32, f32) {
    // Adding and subtracting 1.5 * 2^23 rounds to the nearest integer.
    const ROUND: f32 = 12_582_912.0;
    const PIO2_HI: f32 = 1.570_796_4;
    const PIO2_LO: f32 = -4.371_139e-8;
    let t = x.mul_add(std::f32::consts::FRAC_2_PI, ROUND);
    let j = t - ROUND;
    let r = (-j).mul_add(PIO2_LO, (-j).mul_add(PIO2_HI, x));
    let z = r * r;
    let s = ((-1.951_529_6e-4f32)
        .mul_add(z, 8.332_161e-3)
        .mul_add(z, -1.666_665_5e-1)
        * z)
        .mul_add(r, r);
    let c = (2.443_315_7e-5f32
        .mul_add(z, -1.388_731_6e-3)
        .mul_add(z, 4.166_664_6e-2)
        * z)
        .mul_add(z, (-0.5f32).mul_add(z, 1.0));
    // `j mod 4` from `t`'s low mantissa bits (`j as i32` saturates, which does not vectorise).
    let q = t.to_bits();
    let (sv, cv) = if q & 1 != 0 { (c, s) } else { (s, c) };
    let sin = if q & 2 != 0 { -sv } else { sv };
    let cos = if q.wrapping_add(1) & 2 != 0 { -cv } else { cv };
    (sin, cos)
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

    /// The blocks' matrices for one call with `params` (what a forward pass reads).
    pub(super) fn new(fc: &FusedCircuit, params: &[T]) -> Self {
        Self::build(fc, params, false)
    }

    /// [`Plan::new`] with what the gradient walk reads besides ([`pauli`]): each shared
    /// constituent's rotation. Only a backward sweep needs them.
    pub(super) fn with_walk(fc: &FusedCircuit, params: &[T]) -> Self {
        Self::build(fc, params, true)
    }

    fn build(fc: &FusedCircuit, params: &[T], walk: bool) -> Self {
        let layout = &fc.layout;
        let mut steps = Vec::with_capacity(fc.steps.len());
        let mut mats = Vec::new();
        // The block's constituent matrices in f64 (`None`: per-sample), and its call
        // matrices in f64 (a `TimesGen` reads an earlier one).
        let mut us: Vec<Option<Matrix>> = Vec::new();
        let mut evald: Vec<Matrix> = Vec::new();
        // Exactly one rotation per constituent: a call's memory is what it needs.
        let n_walk = fc.steps.iter().map(|st| match st {
            Step::Block(b) if walk => b.gates.len(),
            _ => 0,
        });
        let mut rots = Vec::with_capacity(n_walk.sum());
        for (step, (st, bl)) in fc.steps.iter().zip(&layout.blocks).enumerate() {
            steps.push(match st {
                Step::Cx { .. } if layout.relabel => continue,
                Step::Cx { control, target } => PStep::Cx {
                    control: *control,
                    target: *target,
                },
                Step::Op(i) => PStep::Op(*i),
                Step::Block(b) => {
                    let bl = bl.as_ref().expect("a block has its layout");
                    let angles = |a: &[Angle]| shared_angles(a, params);
                    us.clear();
                    us.extend(
                        b.gates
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
                                let (g, a) = &b.gates[*j];
                                let (c, gm) = g.generator(&angles(a), *k);
                                gm.scale(num_complex::Complex64::new(c, 0.0))
                            }
                            CallMat::TimesGen(v, j) => {
                                let (g, a) = &b.gates[*j];
                                let (_, gm) = g.generator(&angles(a), 0);
                                let v = v.map_or_else(|| Matrix::identity(2), |k| evald[k]);
                                v.mul(&gm).scale(num_complex::Complex64::new(0.0, -1.0))
                            }
                        };
                        mats.push(entries(&e));
                        evald.push(e);
                    }
                    PStep::Block(BlockPlan {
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
            layout: layout.clone(),
        }
    }
}

/// Per-chunk lanes of every key (and of its generators where they depend on the angle).
pub(super) struct KeyCache<T> {
    pub(super) cin: Vec<T>,
    /// `cin` input-major (`[i * c + b]`), so that a rotation block's angles are one
    /// contiguous run of lanes.
    pub(super) cin_t: Vec<T>,
    /// The largest `|input|` of the chunk, `None` when one is not finite.
    pub(super) in_abs_max: Option<f64>,
    pub(super) ni: usize,
    pub(super) c: usize,
    /// The keys of the block last loaded, with their lanes (`u`) and generator lanes (`g`):
    /// only one block's keys are held at a time, so memory does not grow with depth.
    pub(super) ids: Vec<usize>,
    pub(super) u: Vec<Vec<T>>,
    pub(super) g: Vec<Vec<Vec<T>>>,
    /// Scratch for rotation keys: angles, sines, cosines.
    pub(super) trig: [Vec<T>; 3],
}

/// A lane matrix operand: shared entries or `8 n` lanes.
#[derive(Clone, Copy)]
pub(super) enum LMRef<'a, T> {
    S([T; 8]),
    L(&'a [T]),
}

impl<T: Scalar> LMRef<'_, T> {
    #[inline(always)]
    pub(super) fn at(&self, e: usize, j: usize, n: usize) -> T {
        match self {
            LMRef::S(a) => a[e],
            LMRef::L(v) => v[e * n + j],
        }
    }
}

impl<T: Scalar> KeyCache<T> {
    pub(super) fn new(cin: Vec<T>, ni: usize, c: usize) -> Self {
        let mut cin_t = vec![T::zero(); cin.len()];
        for (b, row) in cin.chunks_exact(ni.max(1)).enumerate().take(c) {
            for (i, &v) in row.iter().enumerate() {
                cin_t[i * c + b] = v;
            }
        }
        let in_abs_max = cin.iter().try_fold(0.0f64, |m, v| {
            let a = Scalar::to_f64(*v).abs();
            a.is_finite().then_some(m.max(a))
        });
        KeyCache {
            cin,
            cin_t,
            in_abs_max,
            ni,
            c,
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
    /// sines and cosines: the angles read as one contiguous run of `cin_t`, and the range
    /// check skipped when the chunk's bound already settles it.
    #[inline(always)]
    pub(super) fn input_sin_cos(&mut self, input: usize, c: f64) {
        let lanes = self.c;
        let [th, sn, cs] = &mut self.trig;
        let cc = T::from_f64(c);
        th.clear();
        th.extend(
            self.cin_t[input * lanes..(input + 1) * lanes]
                .iter()
                .map(|&x| cc * x),
        );
        // c and c x each round by at most 2^-24 in f32: a margin of 1e-6 keeps every lane of
        // fl(fl(c) x) within range when |c| max|x| is.
        let in_range = self
            .in_abs_max
            .is_some_and(|m| m * c.abs() * (1.0 + 1e-6) <= f64::from(SIN_COS_F32_MAX));
        sin_cos_lanes(th, sn, cs, in_range);
    }

    /// Key `id`'s lanes into `u[slot]` (and its generators' into `g[slot]` for u3).
    #[inline(always)]
    pub(super) fn key_lanes(&mut self, plan: &Plan<T>, id: usize, slot: usize) {
        let (c, ni) = (self.c, self.ni);
        let (gate, a) = &plan.layout.keys[id];
        let rotation = match (plan.layout.rotations[id], a.as_slice()) {
            (Some(r), [Angle::Input(i)]) => Some((r, *i)),
            _ => None,
        };
        if let Some(((cc, _), i)) = rotation {
            self.input_sin_cos(i, cc);
        }
        let cin = &self.cin;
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
                    Angle::Input(i) => cin[b * ni + i].to_f64(),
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
            Src::Call(k) => self.mats[k],
            _ => unreachable!("a shared block's factor is evaluated per call"),
        })
    }

    /// Constituent `j`'s rotation for the walk ([`pauli`]): the call's, or for a per-sample
    /// constituent its key's lanes.
    #[inline(always)]
    pub(super) fn rotation<'c>(&self, cache: &'c KeyCache<T>, j: usize) -> PRef<'c, T, 9>
    where
        'a: 'c,
    {
        match self.layout.key_of[j] {
            Some(id) => PRef::L(&cache.u[cache.slot(id)]),
            None => PRef::S(self.rots[j]),
        }
    }

    /// Generator `s`'s Pauli vector for the walk ([`pauli`]).
    #[inline(always)]
    pub(super) fn generator<'c>(&self, cache: &'c KeyCache<T>, s: &Src) -> PRef<'c, T, 4>
    where
        'a: 'c,
    {
        match self.get(cache, s) {
            LMRef::S(e) => PRef::S(pauli_of(&e)),
            LMRef::L(v) => PRef::L(v),
        }
    }

    /// The lane matrix `s` names, for the chunk whose keys `cache` holds.
    #[inline(always)]
    pub(super) fn get<'c>(&self, cache: &'c KeyCache<T>, s: &Src) -> LMRef<'c, T>
    where
        'a: 'c,
    {
        match *s {
            Src::Call(k) => LMRef::S(self.mats[k]),
            Src::Fixed(k) => LMRef::S(self.fixed[k]),
            Src::Key(id) => LMRef::L(&cache.u[cache.slot(id)]),
            Src::KeyGen(id, k) => LMRef::L(&cache.g[cache.slot(id)][k]),
        }
    }

    /// A [`RotFactor`] block's matrix for the chunk's lanes into `m`: `cos(c x) V + sin(c x)
    /// W`, entry by entry.
    #[inline(always)]
    pub(super) fn rot_lanes(&self, rot: &RotFactor, cache: &mut KeyCache<T>, m: &mut [T]) {
        cache.input_sin_cos(rot.input, rot.c);
        let c = cache.c;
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
                lm_mul_src(f, m, tmp, n);
                std::mem::swap(m, tmp);
            }
        }
    }

    /// [`BlockRef::matrix_lanes`] one register block at a time.
    #[inline(always)]
    pub(super) fn matrix_blocks<const W: usize>(&self, cache: &KeyCache<T>, m: &mut [T], c: usize) {
        for o in (0..c).step_by(W) {
            let mut acc: Option<LaneMat<T, W>> = None;
            for f in &self.layout.factors {
                let f = lane_mat(self.get(cache, f), c, o);
                acc = Some(match acc {
                    None => f,
                    Some(a) => lane_mul(&f, &a),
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
