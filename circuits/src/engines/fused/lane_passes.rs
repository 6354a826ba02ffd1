//! The 2x2 kernels of the compiled engine: lane algebra (one 2x2 per sample, entry-major, and
//! its register blocks), the state cores that sweep a chunk's row pairs (row by row or one
//! register block at a time), the `pulp`-dispatched passes that run them ([`ApplyPass`],
//! [`BackPass`], [`PairPass`], [`AccPass`]), and the row moves of CNOTs and relabellings.

use crate::ir::gate::Matrix;
use crate::kernels::drivers::{bit_of, insert_zero_bit};
use crate::kernels::structure_loops::{Coef, Lane, Shared};
use qsac_autodiff::{Scalar, StateBatch};

// ---------------------------------------------------------------------------------------------
// Lane algebra: 2x2 complex matrices with one value per sample ("lanes").
// A lane matrix is 8 entries `[m00r, m00i, m01r, m01i, m10r, m10i, m11r, m11i]`, entry-major:
// entry `e` of sample `b` at `[e * n + b]`.

/// Fused multiply-add, for the state passes only: they run inside `pulp` dispatch where
/// this is one instruction (outside a target-feature function `f32::mul_add` is a slow
/// library call, see NOTES-crates).
#[inline(always)]
pub(super) fn fma<T: Scalar>(a: T, b: T, c: T) -> T {
    a.mul_add(b, c)
}

/// Plain multiply-add for the per-sample 2x2 algebra (runs outside dispatch).
#[inline(always)]
pub(super) fn mad<T: Scalar>(a: T, b: T, c: T) -> T {
    a * b + c
}

/// `[re, im]` pairs of a 2x2 from an `f64` [`Matrix`], rounded to `T`.
pub(super) fn entries<T: Scalar>(m: &Matrix) -> [T; 8] {
    std::array::from_fn(|e| {
        let z = m.m[e / 2];
        T::from_f64(if e % 2 == 0 { z.re } else { z.im })
    })
}

pub(super) fn broadcast<T: Scalar>(m: &[T; 8], n: usize, out: &mut [T]) {
    for e in 0..8 {
        out[e * n..(e + 1) * n].fill(m[e]);
    }
}

/// `out = a · b` lane-wise.
#[inline(always)]
pub(super) fn mul_lanes<T: Scalar>(a: &[T], b: &[T], out: &mut [T], n: usize) {
    let a: [&[T]; 8] = std::array::from_fn(|e| &a[e * n..(e + 1) * n]);
    let b: [&[T]; 8] = std::array::from_fn(|e| &b[e * n..(e + 1) * n]);
    let (o0, rest) = out.split_at_mut(2 * n);
    let (o1, rest) = rest.split_at_mut(2 * n);
    let (o2, o3) = rest.split_at_mut(2 * n);
    let outs = [o0, o1, o2, o3];
    for (idx, o) in outs.into_iter().enumerate() {
        let (r, c) = (idx / 2, idx % 2);
        // (a_r0 b_0c + a_r1 b_1c)
        let (xr, xi, yr, yi) = (a[4 * r], a[4 * r + 1], a[4 * r + 2], a[4 * r + 3]);
        let (ur, ui, vr, vi) = (b[2 * c], b[2 * c + 1], b[4 + 2 * c], b[4 + 2 * c + 1]);
        let (or, oi) = o.split_at_mut(n);
        for j in 0..n {
            or[j] = mad(
                xr[j],
                ur[j],
                mad(-xi[j], ui[j], mad(yr[j], vr[j], -yi[j] * vi[j])),
            );
            oi[j] = mad(
                xr[j],
                ui[j],
                mad(xi[j], ur[j], mad(yr[j], vi[j], yi[j] * vr[j])),
            );
        }
    }
}

/// `out = a^†` lane-wise.
#[inline(always)]
pub(super) fn dagger_lanes<T: Scalar>(a: &[T], out: &mut [T], n: usize) {
    // (a^†)_{rc} = conj(a_{cr})
    for (dst, src) in [(0usize, 0usize), (1, 2), (2, 1), (3, 3)] {
        for j in 0..n {
            out[2 * dst * n + j] = a[2 * src * n + j];
            out[(2 * dst + 1) * n + j] = -a[(2 * src + 1) * n + j];
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Cores over amplitude rows (one row = the samples of one basis index).

/// `(a, c) ← M (a, c)` for a 2x2 `M` given as 8 coefficients: 28 flops per sample.
#[inline(always)]
pub(super) fn rot2<T: Scalar, Co: Coef<T>>(
    m: [Co; 8],
    ar: &mut [T],
    ai: &mut [T],
    cr: &mut [T],
    ci: &mut [T],
) {
    rot2_form::<T, Co, FULL_ROW, FULL_ROW, 8>(m, ar, ai, cr, ci)
}

/// A row of a 2x2 with every coefficient possibly nonzero (see [`row_dot_form`]).
pub(super) const FULL_ROW: u8 = 0b1111;

/// [`rot2`] for a 2x2 whose rows have the zero patterns `R0` and `R1` ([`row_dot_form`]):
/// the terms of coefficients known to be zero are left out, the others summed in
/// [`row_dot`]'s order, so the result is [`rot2`]'s up to the sign of a zero.
#[inline(always)]
pub(super) fn rot2_form<T: Scalar, Co: Coef<T>, const R0: u8, const R1: u8, const W: usize>(
    m: [Co; 8],
    ar: &mut [T],
    ai: &mut [T],
    cr: &mut [T],
    ci: &mut [T],
) {
    let n = ar.len();
    let (ai, cr, ci) = (&mut ai[..n], &mut cr[..n], &mut ci[..n]);
    let m = each8(&m, |c| c.fit(n));
    // Blocks of `W` samples through fixed-size arrays: straight-line code that vectorises
    // without the runtime alias checks and epilogues a plain loop over 12 streams gets
    // (those cost about 40 ns per call, measured, as much as 128 samples of arithmetic).
    // `W` is 8, 16 (the amplitude layout's forward in f32 under AVX-512), whose remainder
    // then goes in blocks of 8, or 1 (its scalar level; see
    // [`super::amplitude_passes::block_width`]): every sample takes the same operations at
    // every width, so the width changes no bit.
    let (full, full8) = (n / W * W, (n / 8 * 8).max(n / W * W));
    rot2_blocks::<T, Co, R0, R1, W>(&m, [&mut *ar, &mut *ai, &mut *cr, &mut *ci], 0..full);
    if const { W > 8 } {
        rot2_blocks::<T, Co, R0, R1, 8>(&m, [&mut *ar, &mut *ai, &mut *cr, &mut *ci], full..full8);
    }
    for b in full8..n {
        let (x, y) = ((ar[b], ai[b]), (cr[b], ci[b]));
        let at = |e: usize| (m[e].at(b), m[e + 1].at(b));
        (ar[b], ai[b]) = row_dot_form::<T, R0>(at(0), at(2), x, y);
        (cr[b], ci[b]) = row_dot_form::<T, R1>(at(4), at(6), x, y);
    }
}

/// [`rot2_form`]'s blocks of `W` samples over `range` (a multiple of `W` long) of the rows
/// `[ar, ai, cr, ci]`.
#[inline(always)]
fn rot2_blocks<T: Scalar, Co: Coef<T>, const R0: u8, const R1: u8, const W: usize>(
    m: &[Co; 8],
    rows: [&mut [T]; 4],
    range: std::ops::Range<usize>,
) {
    let [ar, ai, cr, ci] = rows;
    for o in range.step_by(W) {
        let ld = |v: &[T]| -> [T; W] { v[o..o + W].try_into().expect("W samples") };
        let (xr, xi, yr, yi) = (ld(ar), ld(ai), ld(cr), ld(ci));
        let mb = each8(m, |c| c.block::<W>(o));
        let out = rot2_form_block::<T, R0, R1, W>(&mb, [xr, xi, yr, yi]);
        ar[o..o + W].copy_from_slice(&out[0]);
        ai[o..o + W].copy_from_slice(&out[1]);
        cr[o..o + W].copy_from_slice(&out[2]);
        ci[o..o + W].copy_from_slice(&out[3]);
    }
}

/// `(x, y) ← M (x, y)` on one register block of `W` samples (`[xr, xi, yr, yi]`), `M`'s
/// rows of the zero patterns `R0`, `R1` ([`row_dot_form`]), its coefficients `mb` as blocks.
#[inline(always)]
pub(super) fn rot2_form_block<T: Scalar, const R0: u8, const R1: u8, const W: usize>(
    mb: &[[T; W]; 8],
    xy: [[T; W]; 4],
) -> [[T; W]; 4] {
    let [xr, xi, yr, yi] = xy;
    let mut out = [[T::zero(); W]; 4];
    for l in 0..W {
        let (x, y) = ((xr[l], xi[l]), (yr[l], yi[l]));
        (out[0][l], out[1][l]) =
            row_dot_form::<T, R0>((mb[0][l], mb[1][l]), (mb[2][l], mb[3][l]), x, y);
        (out[2][l], out[3][l]) =
            row_dot_form::<T, R1>((mb[4][l], mb[5][l]), (mb[6][l], mb[7][l]), x, y);
    }
    out
}

/// `p x + q y` for complex numbers as `(re, im)`: one output of a 2x2 applied to `(x, y)`.
#[inline(always)]
pub(super) fn row_dot<T: Scalar>(p: (T, T), q: (T, T), x: (T, T), y: (T, T)) -> (T, T) {
    let re = fma(p.0, x.0, fma(-p.1, x.1, fma(q.0, y.0, -(q.1 * y.1))));
    let im = fma(p.0, x.1, fma(p.1, x.0, fma(q.0, y.1, q.1 * y.0)));
    (re, im)
}

/// [`row_dot`] with the coefficients whose bit in `R` is clear known to be zero (bits 0-3:
/// `p.0`, `p.1`, `q.0`, `q.1`): their terms are left out and the others added in
/// [`row_dot`]'s order, innermost first. A term left out would have added an exact zero, so
/// the result is [`row_dot`]'s up to the sign of a zero. `R` is a constant: the branches
/// fold away.
#[inline(always)]
pub(super) fn row_dot_form<T: Scalar, const R: u8>(
    p: (T, T),
    q: (T, T),
    x: (T, T),
    y: (T, T),
) -> (T, T) {
    if R == FULL_ROW {
        return row_dot(p, q, x, y);
    }
    let term = |acc: Option<T>, bit: u8, a: T, b: T| -> Option<T> {
        if R >> bit & 1 == 0 {
            return acc;
        }
        Some(acc.map_or(a * b, |t| fma(a, b, t)))
    };
    let re = term(None, 3, -q.1, y.1);
    let re = term(term(term(re, 2, q.0, y.0), 1, -p.1, x.1), 0, p.0, x.0);
    let im = term(None, 3, q.1, y.0);
    let im = term(term(term(im, 2, q.0, y.1), 1, p.1, x.0), 0, p.0, x.1);
    (re.unwrap_or(T::zero()), im.unwrap_or(T::zero()))
}

/// Which entries of a 2x2 may be nonzero, as the row patterns of [`row_dot_form`]: the
/// forms the rotation gates and their products with `X` take.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Form {
    /// Any entries.
    Full,
    /// Real entries (`RY`, and `X RY`, `RY X`).
    Real,
    /// Real diagonal, imaginary off-diagonal (`RX`).
    RealDiagonal,
    /// Imaginary diagonal, real off-diagonal (`X RX`, `RX X`).
    RealOffDiagonal,
    /// Diagonal (`RZ`, phases).
    Diagonal,
    /// Off-diagonal (`X RZ`, `RZ X`).
    OffDiagonal,
}

impl Form {
    /// The forms in the order [`Form::of`] tries them, with their `(R0, R1)` row patterns.
    const PATTERNS: [(Form, u8, u8); 5] = [
        (Form::Diagonal, 0b0011, 0b1100),
        (Form::OffDiagonal, 0b1100, 0b0011),
        (Form::Real, 0b0101, 0b0101),
        (Form::RealDiagonal, 0b1001, 0b0110),
        (Form::RealOffDiagonal, 0b0110, 0b1001),
    ];

    /// The sparsest form that holds every nonzero entry of `m` (`[re, im]` of `m00, m01,
    /// m10, m11`).
    pub(super) fn of<T: Scalar>(m: &[T; 8]) -> Form {
        Self::PATTERNS
            .iter()
            .map(|&(f, _, _)| f)
            .find(|f| f.holds(m))
            .unwrap_or(Form::Full)
    }

    /// Whether this form's row patterns hold every nonzero entry of `m`.
    pub(super) fn holds<T: Scalar>(self, m: &[T; 8]) -> bool {
        let rows = self.rows();
        (0..8).all(|e| m[e] == T::zero() || rows[e / 4] >> (e % 4) & 1 == 1)
    }

    /// The `(R0, R1)` row patterns ([`Form::PATTERNS`]; full rows for [`Form::Full`]).
    const fn rows(self) -> [u8; 2] {
        let mut i = 0;
        while i < Self::PATTERNS.len() {
            let (f, r0, r1) = Self::PATTERNS[i];
            if f as u8 == self as u8 {
                return [r0, r1];
            }
            i += 1;
        }
        [FULL_ROW, FULL_ROW]
    }

    /// The axis of the one-qubit Pauli rotation whose 2x2 (alone, or with an `X` before or
    /// after it) takes this form: the one axis a probed block of this form may have
    /// ([`back2_shared`] instantiates a probe's core only for its axis's forms). `None` for
    /// [`Form::Full`].
    pub(super) const fn probe_axis(self) -> Option<Axis> {
        match self {
            Form::Full => None,
            Form::Diagonal | Form::OffDiagonal => Some(Axis::Z),
            Form::Real => Some(Axis::Y),
            Form::RealDiagonal | Form::RealOffDiagonal => Some(Axis::X),
        }
    }

    /// The first of `axis`'s forms ([`Form::probe_axis`]) that holds `m`, if one does: the
    /// form a probed block's sweep takes, whatever extra zeros its angle gives `m`.
    pub(super) fn of_probe<T: Scalar>(axis: Axis, m: &[T; 8]) -> Option<Form> {
        Self::PATTERNS
            .iter()
            .map(|&(f, _, _)| f)
            .find(|f| f.probe_axis() == Some(axis) && f.holds(m))
    }
}

/// Whether the code `acc` runs on the row patterns `(r0, r1)`: the sums and the step on any,
/// a probe only on a form of its axis ([`Form::probe_axis`]).
const fn code_runs_on(acc: u8, r0: u8, r1: u8) -> bool {
    let Some(axis) = code_axis(acc) else {
        return true;
    };
    let mut i = 0;
    while i < Form::PATTERNS.len() {
        let (f, p0, p1) = Form::PATTERNS[i];
        if p0 == r0 && p1 == r1 {
            return matches!(f.probe_axis(), Some(a) if a as u8 == axis as u8);
        }
        i += 1;
    }
    false
}

/// A core generic over a 2x2's row patterns (`R0`, `R1` as in [`row_dot_form`]), run by
/// [`Form::run`] with the patterns of a form: the one place that maps forms to patterns.
pub(super) trait FormCore {
    type Out;
    fn run<const R0: u8, const R1: u8>(self) -> Self::Out;
}

impl Form {
    /// `core` with this form's row patterns (those of [`Form::PATTERNS`]).
    #[inline(always)]
    pub(super) fn run<C: FormCore>(self, core: C) -> C::Out {
        match self {
            Form::Full => core.run::<0b1111, 0b1111>(),
            Form::Diagonal => core.run::<0b0011, 0b1100>(),
            Form::OffDiagonal => core.run::<0b1100, 0b0011>(),
            Form::Real => core.run::<0b0101, 0b0101>(),
            Form::RealDiagonal => core.run::<0b1001, 0b0110>(),
            Form::RealOffDiagonal => core.run::<0b0110, 0b1001>(),
        }
    }
}

/// [`back2_code`] with `form`'s row patterns, one shared 2x2 `d`, accumulating what the code
/// `ACC` asks for, in register blocks of `W` (8, or 16:
/// [`super::amplitude_passes::block_width`]). A probe's `form` is one of its axis's
/// ([`Form::probe_axis`]); it panics on another.
#[inline(always)]
pub(super) fn back2_shared<T: Scalar, const W: usize, const ACC: u8>(
    form: Form,
    d: [T; 8],
    psi: [&mut [T]; 4],
    lam: [&mut [T]; 4],
    a: &mut [T],
) {
    struct Core<'a, 'b, T, const W: usize, const ACC: u8> {
        d: [T; 8],
        psi: [&'a mut [T]; 4],
        lam: [&'a mut [T]; 4],
        a: &'b mut [T],
    }
    impl<T: Scalar, const W: usize, const ACC: u8> FormCore for Core<'_, '_, T, W, ACC> {
        type Out = ();
        #[inline(always)]
        fn run<const R0: u8, const R1: u8>(self) {
            // A probe's core for its axis's forms only: the others would be compiled for
            // every scalar, SIMD level and width, and never run.
            if !const { code_runs_on(ACC, R0, R1) } {
                unreachable!("a probe of code {ACC} on rows {R0:#06b}, {R1:#06b}");
            }
            let d = self.d.map(Shared);
            back2_code::<T, _, R0, R1, W, ACC>(d, self.psi, self.lam, self.a)
        }
    }
    form.run(Core::<T, W, ACC> { d, psi, lam, a })
}

/// [`rot2_form`] with `form`'s row patterns, one shared 2x2 `m`.
#[inline(always)]
pub(super) fn rot2_shared<T: Scalar, const W: usize>(
    form: Form,
    m: [T; 8],
    ar: &mut [T],
    ai: &mut [T],
    cr: &mut [T],
    ci: &mut [T],
) {
    struct Core<'a, T, const W: usize> {
        m: [T; 8],
        rows: [&'a mut [T]; 4],
    }
    impl<T: Scalar, const W: usize> FormCore for Core<'_, T, W> {
        type Out = ();
        #[inline(always)]
        fn run<const R0: u8, const R1: u8>(self) {
            let [ar, ai, cr, ci] = self.rows;
            rot2_form::<T, _, R0, R1, W>(self.m.map(Shared), ar, ai, cr, ci)
        }
    }
    form.run(Core::<T, W> {
        m,
        rows: [ar, ai, cr, ci],
    })
}

// ---------------------------------------------------------------------------------------------
// What the backward cores accumulate.
//
// The gradients read `R = Σ ψ λ^†` only through `Im Tr(G R)` with Hermitian `G`, and for
// Hermitian `H` `Tr(G H)` is real, so only `R`'s anti-Hermitian part `A = (R - R^†) / 2`
// matters: 4 reals per sample, `[Im R00, Im R11, Re R01 - Re R10, Im R01 + Im R10]`
// (`A00 = i Im R00`, `A11 = i Im R11`, `A01 = -conj(A10) = (Re R01 - Re R10 + i (Im R01 +
// Im R10)) / 2`). Accumulating those is 12 FMAs per pair where the whole `R` is 16.

/// What a backward core accumulates from each pair besides uncomputing it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Accum {
    /// `A` at the block's output, 4 lanes (for the walk over every constituent).
    Anti,
    /// `Im Tr(P R)` at the block's input, one lane: the gradient of a first constituent
    /// `exp(-i c θ P)` (it commutes with `P`, so its output and input give the same trace).
    Probe(Axis),
    /// Nothing: no wanted gradient reads the block.
    Skip,
}

/// The Pauli axis (`X`, `Y` or `Z`) of a probed rotation's generator.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Axis {
    X,
    Y,
    Z,
}

impl Axis {
    /// The Pauli matrix whose 2x2 entries (re, im, entry-major) are `g`, if any.
    pub(super) fn of(g: &[f64; 8]) -> Option<Self> {
        let is = |e: [f64; 8]| g.iter().zip(e).all(|(a, b)| (a - b).abs() < 1e-14);
        [
            (Axis::X, [0., 0., 1., 0., 1., 0., 0., 0.]),
            (Axis::Y, [0., 0., 0., -1., 0., 1., 0., 0.]),
            (Axis::Z, [1., 0., 0., 0., 0., 0., -1., 0.]),
        ]
        .into_iter()
        .find_map(|(p, e)| is(e).then_some(p))
    }
}

/// The lanes an [`Accum`] fills per sample (0, 1 or 4).
pub(super) fn accum_lanes(a: Accum) -> usize {
    code_lanes(accum_code(a))
}

/// A pair's contribution to `A` (`acc`: 4 values) from `ψ = (x0, x1)` and `λ = (y0, y1)`
/// as `(re, im)`: 12 FMAs.
#[inline(always)]
pub(super) fn anti_terms<T: Scalar>(acc: [&mut T; 4], x: [(T, T); 2], y: [(T, T); 2]) {
    let [(x0r, x0i), (x1r, x1i)] = x;
    let [(y0r, y0i), (y1r, y1i)] = y;
    let [u, v, p, q] = acc;
    *u = fma(x0i, y0r, fma(-x0r, y0i, *u));
    *v = fma(x1i, y1r, fma(-x1r, y1i, *v));
    *p = fma(x0r, y1r, fma(x0i, y1i, fma(-x1r, y0r, fma(-x1i, y0i, *p))));
    *q = fma(x0i, y1r, fma(-x0r, y1i, fma(x1i, y0r, fma(-x1r, y0i, *q))));
}

/// A pair's `Im Tr(P ψ λ^†)`: 4 FMAs.
#[inline(always)]
pub(super) fn probe_term<T: Scalar>(p: Axis, acc: T, x: [(T, T); 2], y: [(T, T); 2]) -> T {
    let [(x0r, x0i), (x1r, x1i)] = x;
    let [(y0r, y0i), (y1r, y1i)] = y;
    match p {
        // Im(R01 + R10)
        Axis::X => fma(x0i, y1r, fma(-x0r, y1i, fma(x1i, y0r, fma(-x1r, y0i, acc)))),
        // Re R01 - Re R10
        Axis::Y => fma(x0r, y1r, fma(x0i, y1i, fma(-x1r, y0r, fma(-x1i, y0i, acc)))),
        // Im R00 - Im R11
        Axis::Z => fma(x0i, y0r, fma(-x0r, y0i, fma(-x1i, y1r, fma(x1r, y1i, acc)))),
    }
}

/// `A += anti(ψ λ^†)` over the samples of one amplitude pair (rows of `ψ`, `λ`: `[re0, im0,
/// re1, im1]`; `a4`: 4 lanes).
#[inline(always)]
pub(super) fn acc_anti<T: Scalar>(psi: [&[T]; 4], lam: [&[T]; 4], a4: &mut [T]) {
    let n = psi[0].len();
    let (psi, lam) = (psi.map(|s| &s[..n]), lam.map(|s| &s[..n]));
    let (u, rest) = a4.split_at_mut(n);
    let (v, rest) = rest.split_at_mut(n);
    let (p, q) = rest.split_at_mut(n);
    let q = &mut q[..n];
    // Blocks of `W` samples through fixed-size arrays, as in [`rot2_form`]: a plain loop over
    // the 12 streams stayed scalar (measured with `perf`, 2026-12-24). Lane by lane the same
    // FMAs, so the same bits.
    const W: usize = 8;
    let full = n / W * W;
    for o in (0..full).step_by(W) {
        let ld = |v: &[T]| -> [T; W] { v[o..o + W].try_into().expect("W samples") };
        let (x, y) = (psi.map(ld), lam.map(ld));
        let [bu, bv, bp, bq] = anti_block([ld(u), ld(v), ld(p), ld(q)], &x, &y);
        u[o..o + W].copy_from_slice(&bu);
        v[o..o + W].copy_from_slice(&bv);
        p[o..o + W].copy_from_slice(&bp);
        q[o..o + W].copy_from_slice(&bq);
    }
    for j in full..n {
        let x = [(psi[0][j], psi[1][j]), (psi[2][j], psi[3][j])];
        let y = [(lam[0][j], lam[1][j]), (lam[2][j], lam[3][j])];
        anti_terms([&mut u[j], &mut v[j], &mut p[j], &mut q[j]], x, y);
    }
}

/// [`anti_terms`] lane by lane over one register block: `acc` the 4 sums' lanes, `x`, `y`
/// ψ's and λ's `[re0, im0, re1, im1]`.
#[inline(always)]
fn anti_block<T: Scalar, const W: usize>(
    mut acc: [[T; W]; 4],
    x: &[[T; W]; 4],
    y: &[[T; W]; 4],
) -> [[T; W]; 4] {
    let [u, v, p, q] = &mut acc;
    for l in 0..W {
        anti_terms(
            [&mut u[l], &mut v[l], &mut p[l], &mut q[l]],
            [(x[0][l], x[1][l]), (x[2][l], x[3][l])],
            [(y[0][l], y[1][l]), (y[2][l], y[3][l])],
        );
    }
    acc
}

/// The fused backward step on one amplitude pair, row by row: `ψ ← D ψ`, `λ ← D λ` with
/// `D = M^†` (2 x 28 flops per sample), and what `accum` asks for into `a` (before the step
/// for `A`, 24 flops; after it for a probe, 8).
#[inline(always)]
pub(super) fn back2<T: Scalar, Co: Coef<T>>(
    d: [Co; 8],
    psi: [&mut [T]; 4],
    lam: [&mut [T]; 4],
    accum: Accum,
    a: &mut [T],
) {
    back2_form::<T, Co, FULL_ROW, FULL_ROW, 8>(d, psi, lam, accum, a)
}

/// [`back2`] with `D`'s rows of the zero patterns `R0`, `R1` ([`rot2_form`]); `A` in one
/// sweep with the step ([`back2_code`]), a probe in a sweep after it (the batch layout's
/// rows of few samples; the amplitude layout takes [`back2_code`]'s one sweep).
#[inline(always)]
pub(super) fn back2_form<T: Scalar, Co: Coef<T>, const R0: u8, const R1: u8, const W: usize>(
    d: [Co; 8],
    psi: [&mut [T]; 4],
    lam: [&mut [T]; 4],
    accum: Accum,
    a: &mut [T],
) {
    match accum {
        Accum::Anti => back2_code::<T, Co, R0, R1, W, ACC_ANTI>(d, psi, lam, a),
        _ => {
            let [pr0, pi0, pr1, pi1] = psi;
            let [lr0, li0, lr1, li1] = lam;
            rot2_form::<T, Co, R0, R1, 8>(d, pr0, pi0, pr1, pi1);
            rot2_form::<T, Co, R0, R1, 8>(d, lr0, li0, lr1, li1);
            if let Accum::Probe(p) = accum {
                for (j, aj) in a.iter_mut().enumerate().take(pr0.len()) {
                    let x = [(pr0[j], pi0[j]), (pr1[j], pi1[j])];
                    let y = [(lr0[j], li0[j]), (lr1[j], li1[j])];
                    *aj = probe_term(p, *aj, x, y);
                }
            }
        }
    }
}

/// [`back2_form`] accumulating what the code `ACC` asks for ([`accum_code`]), one body per
/// code: `A` ([`back2_anti`]) or a probe ([`back2_probe`]) in one sweep with the step, in
/// register blocks of `W` where they fill the row, else of 8 (the same bits either way).
#[inline(always)]
pub(super) fn back2_code<
    T: Scalar,
    Co: Coef<T>,
    const R0: u8,
    const R1: u8,
    const W: usize,
    const ACC: u8,
>(
    d: [Co; 8],
    psi: [&mut [T]; 4],
    lam: [&mut [T]; 4],
    a: &mut [T],
) {
    // A `const` test, so that a width of 8 or less (1: the scalar level,
    // [`super::amplitude_passes::block_width`]) instantiates no cores of 8 besides its own.
    if const { W > 8 } && !psi[0].len().is_multiple_of(W) {
        return back2_code::<T, Co, R0, R1, 8, ACC>(d, psi, lam, a);
    }
    match ACC {
        ACC_ANTI => back2_anti::<T, Co, R0, R1, W>(d, psi, lam, a),
        ACC_SKIP => {
            let [pr0, pi0, pr1, pi1] = psi;
            let [lr0, li0, lr1, li1] = lam;
            rot2_form::<T, Co, R0, R1, W>(d, pr0, pi0, pr1, pi1);
            rot2_form::<T, Co, R0, R1, W>(d, lr0, li0, lr1, li1);
        }
        _ => back2_probe::<T, Co, R0, R1, W, ACC>(d, psi, lam, a),
    }
}

/// [`back2_code`] with the probe of code `ACC`, in one sweep: each register block of `W`
/// samples takes `D` on ψ and λ ([`rot2_form`]'s) and adds its pairs' probe terms
/// ([`probe_term`], after the step: at the block's input) to `a` while they are in
/// registers. Every sample takes the operations of the step's two sweeps and a probe sweep
/// after them, in their order, so the same bits, whatever `W`.
#[inline(always)]
fn back2_probe<
    T: Scalar,
    Co: Coef<T>,
    const R0: u8,
    const R1: u8,
    const W: usize,
    const ACC: u8,
>(
    d: [Co; 8],
    psi: [&mut [T]; 4],
    lam: [&mut [T]; 4],
    a: &mut [T],
) {
    let Some(axis) = code_axis(ACC) else {
        unreachable!("back2_code runs a probe's code only here");
    };
    let n = psi[0].len();
    let [pr0, pi0, pr1, pi1] = psi;
    let [lr0, li0, lr1, li1] = lam;
    let (pi0, pr1, pi1) = (&mut pi0[..n], &mut pr1[..n], &mut pi1[..n]);
    let (lr0, li0, lr1, li1) = (&mut lr0[..n], &mut li0[..n], &mut lr1[..n], &mut li1[..n]);
    let a = &mut a[..n];
    let d = each8(&d, |c| c.fit(n));
    let full = n / W * W;
    for o in (0..full).step_by(W) {
        let ld = |v: &[T]| -> [T; W] { v[o..o + W].try_into().expect("W samples") };
        let db = each8(&d, |c| c.block::<W>(o));
        let x = rot2_form_block::<T, R0, R1, W>(&db, [ld(pr0), ld(pi0), ld(pr1), ld(pi1)]);
        let y = rot2_form_block::<T, R0, R1, W>(&db, [ld(lr0), ld(li0), ld(lr1), ld(li1)]);
        let mut s = ld(a);
        for l in 0..W {
            let (xl, yl) = (
                [(x[0][l], x[1][l]), (x[2][l], x[3][l])],
                [(y[0][l], y[1][l]), (y[2][l], y[3][l])],
            );
            s[l] = probe_term(axis, s[l], xl, yl);
        }
        a[o..o + W].copy_from_slice(&s);
        pr0[o..o + W].copy_from_slice(&x[0]);
        pi0[o..o + W].copy_from_slice(&x[1]);
        pr1[o..o + W].copy_from_slice(&x[2]);
        pi1[o..o + W].copy_from_slice(&x[3]);
        lr0[o..o + W].copy_from_slice(&y[0]);
        li0[o..o + W].copy_from_slice(&y[1]);
        lr1[o..o + W].copy_from_slice(&y[2]);
        li1[o..o + W].copy_from_slice(&y[3]);
    }
    for j in full..n {
        let at = |e: usize| (d[e].at(j), d[e + 1].at(j));
        let (x, y) = (
            [(pr0[j], pi0[j]), (pr1[j], pi1[j])],
            [(lr0[j], li0[j]), (lr1[j], li1[j])],
        );
        (pr0[j], pi0[j]) = row_dot_form::<T, R0>(at(0), at(2), x[0], x[1]);
        (pr1[j], pi1[j]) = row_dot_form::<T, R1>(at(4), at(6), x[0], x[1]);
        (lr0[j], li0[j]) = row_dot_form::<T, R0>(at(0), at(2), y[0], y[1]);
        (lr1[j], li1[j]) = row_dot_form::<T, R1>(at(4), at(6), y[0], y[1]);
        let x = [(pr0[j], pi0[j]), (pr1[j], pi1[j])];
        let y = [(lr0[j], li0[j]), (lr1[j], li1[j])];
        a[j] = probe_term(axis, a[j], x, y);
    }
}

/// [`back2_form`] accumulating `A`, in one sweep: each register block of `W` samples adds its
/// pairs' terms to `a` ([`acc_anti`]'s) and takes `D` on ψ and λ ([`rot2_form`]'s) while it
/// is in registers, where three sweeps loaded ψ and λ twice. Every sample takes the same
/// operations in the same order as in the three sweeps, so the same bits, whatever `W`.
#[inline(always)]
fn back2_anti<T: Scalar, Co: Coef<T>, const R0: u8, const R1: u8, const W: usize>(
    d: [Co; 8],
    psi: [&mut [T]; 4],
    lam: [&mut [T]; 4],
    a4: &mut [T],
) {
    let n = psi[0].len();
    let [pr0, pi0, pr1, pi1] = psi;
    let [lr0, li0, lr1, li1] = lam;
    let (pi0, pr1, pi1) = (&mut pi0[..n], &mut pr1[..n], &mut pi1[..n]);
    let (lr0, li0, lr1, li1) = (&mut lr0[..n], &mut li0[..n], &mut lr1[..n], &mut li1[..n]);
    let (u, rest) = a4.split_at_mut(n);
    let (v, rest) = rest.split_at_mut(n);
    let (p, q) = rest.split_at_mut(n);
    let q = &mut q[..n];
    let d = each8(&d, |c| c.fit(n));
    let full = n / W * W;
    for o in (0..full).step_by(W) {
        let ld = |v: &[T]| -> [T; W] { v[o..o + W].try_into().expect("W samples") };
        let x = [ld(pr0), ld(pi0), ld(pr1), ld(pi1)];
        let y = [ld(lr0), ld(li0), ld(lr1), ld(li1)];
        let [bu, bv, bp, bq] = anti_block([ld(u), ld(v), ld(p), ld(q)], &x, &y);
        let db = each8(&d, |c| c.block::<W>(o));
        let [xr0, xi0, xr1, xi1] = rot2_form_block::<T, R0, R1, W>(&db, x);
        let [yr0, yi0, yr1, yi1] = rot2_form_block::<T, R0, R1, W>(&db, y);
        // Stored one by one: a loop over an array of (row, block) pairs took the
        // forward+gradient to 1.9x (190 against 100 ms, random 20 x 5 f32, same run).
        u[o..o + W].copy_from_slice(&bu);
        v[o..o + W].copy_from_slice(&bv);
        p[o..o + W].copy_from_slice(&bp);
        q[o..o + W].copy_from_slice(&bq);
        pr0[o..o + W].copy_from_slice(&xr0);
        pi0[o..o + W].copy_from_slice(&xi0);
        pr1[o..o + W].copy_from_slice(&xr1);
        pi1[o..o + W].copy_from_slice(&xi1);
        lr0[o..o + W].copy_from_slice(&yr0);
        li0[o..o + W].copy_from_slice(&yi0);
        lr1[o..o + W].copy_from_slice(&yr1);
        li1[o..o + W].copy_from_slice(&yi1);
    }
    for j in full..n {
        let x = [(pr0[j], pi0[j]), (pr1[j], pi1[j])];
        let y = [(lr0[j], li0[j]), (lr1[j], li1[j])];
        anti_terms([&mut u[j], &mut v[j], &mut p[j], &mut q[j]], x, y);
        let at = |e: usize| (d[e].at(j), d[e + 1].at(j));
        (pr0[j], pi0[j]) = row_dot_form::<T, R0>(at(0), at(2), x[0], x[1]);
        (pr1[j], pi1[j]) = row_dot_form::<T, R1>(at(4), at(6), x[0], x[1]);
        (lr0[j], li0[j]) = row_dot_form::<T, R0>(at(0), at(2), y[0], y[1]);
        (lr1[j], li1[j]) = row_dot_form::<T, R1>(at(4), at(6), y[0], y[1]);
    }
}

/// Samples per register block of the lane-blocked cores: one AVX2 register of `T` (8 in f32,
/// 4 in f64), or `None` when chunk rows of `c` samples do not split into such blocks (tiny
/// batches). Fixed, not the dispatched level's width: the register blocks and the row cores
/// sum in other orders, so a width that followed the CPU (16 f32 under AVX-512, 1 in scalar
/// code) would pick other cores, and other bits, on other machines.
#[inline(always)]
pub(super) fn lane_width<T>(c: usize) -> Option<usize> {
    let w = 32 / std::mem::size_of::<T>();
    c.is_multiple_of(w).then_some(w)
}

/// `[f(m[0]), .., f(m[7])]`, written out: `[T; 8]::map` over a block's coefficients was not
/// inlined, and its out-of-line call copied the 512-byte result once per register block
/// (with its `memcpy`, 2.5% of the samples in a profile of a training run).
#[inline(always)]
pub(super) fn each8<A: Copy, B>(m: &[A; 8], f: impl Fn(A) -> B) -> [B; 8] {
    [
        f(m[0]),
        f(m[1]),
        f(m[2]),
        f(m[3]),
        f(m[4]),
        f(m[5]),
        f(m[6]),
        f(m[7]),
    ]
}

/// `W` samples of row `r` (rows of `c`) starting at sample `o`.
#[inline(always)]
pub(super) fn ld<T: Scalar, const W: usize>(v: &[T], r: usize, c: usize, o: usize) -> [T; W] {
    v[r * c + o..r * c + o + W].try_into().expect("W samples")
}

#[inline(always)]
pub(super) fn st<T: Scalar, const W: usize>(v: &mut [T], r: usize, c: usize, o: usize, x: [T; W]) {
    v[r * c + o..r * c + o + W].copy_from_slice(&x);
}

/// `(x, y) ← M (x, y)` on one register block: `x`, `y` as `(re, im)`, every entry of `M`
/// taken ([`rot2_form_block`] with full rows, so [`row_dot`]'s bits).
#[inline(always)]
pub(super) fn rot2_block<T: Scalar, const W: usize>(
    m: &[[T; W]; 8],
    x: ([T; W], [T; W]),
    y: ([T; W], [T; W]),
) -> [[T; W]; 4] {
    rot2_form_block::<T, FULL_ROW, FULL_ROW, W>(m, [x.0, x.1, y.0, y.1])
}

/// [`rot2`] over every row pair of a chunk, one register block of `W` samples at a time:
/// the block's coefficients are loaded once and stay in registers through all pairs, so a
/// pair costs 4 loads and 4 stores for its 16 vector FMAs (row by row it also reloaded the 8
/// coefficient vectors).
#[inline(always)]
pub(super) fn rot2_lanes<T: Scalar, Co: Coef<T>, const W: usize>(
    m: [Co; 8],
    re: &mut [T],
    im: &mut [T],
    pairs: &[(usize, usize)],
    c: usize,
) {
    let m = each8(&m, |x| x.fit(c));
    for o in (0..c).step_by(W) {
        let mb = each8(&m, |x| x.block::<W>(o));
        for &(a, b) in pairs {
            let x = (ld::<T, W>(re, a, c, o), ld::<T, W>(im, a, c, o));
            let y = (ld::<T, W>(re, b, c, o), ld::<T, W>(im, b, c, o));
            let [xr, xi, yr, yi] = rot2_block(&mb, x, y);
            st(re, a, c, o, xr);
            st(im, a, c, o, xi);
            st(re, b, c, o, yr);
            st(im, b, c, o, yi);
        }
    }
}

/// [`back2`] over every row pair of a chunk, one register block at a time: what `ACC` asks
/// for (an [`Accum`] as [`accum_code`]) accumulates in registers across all pairs and is
/// added to `a` once per block.
#[inline(always)]
pub(super) fn back2_lanes<T: Scalar, Co: Coef<T>, const W: usize, const ACC: u8>(
    d: [Co; 8],
    psi: [&mut [T]; 2],
    lam: [&mut [T]; 2],
    a: &mut [T],
    pairs: &[(usize, usize)],
    c: usize,
) {
    let ([pr, pi], [lr, li]) = (psi, lam);
    let d = each8(&d, |x| x.fit(c));
    let probe = code_axis(ACC);
    for o in (0..c).step_by(W) {
        let db = each8(&d, |x| x.block::<W>(o));
        let mut acc = [[T::zero(); W]; 4];
        for &(ra, rb) in pairs {
            let p = [
                (ld(pr, ra, c, o), ld(pi, ra, c, o)),
                (ld(pr, rb, c, o), ld(pi, rb, c, o)),
            ];
            let q = [
                (ld(lr, ra, c, o), ld(li, ra, c, o)),
                (ld(lr, rb, c, o), ld(li, rb, c, o)),
            ];
            if ACC == ACC_ANTI {
                let [u, v, s, t] = &mut acc;
                for l in 0..W {
                    let x = [(p[0].0[l], p[0].1[l]), (p[1].0[l], p[1].1[l])];
                    let y = [(q[0].0[l], q[0].1[l]), (q[1].0[l], q[1].1[l])];
                    anti_terms([&mut u[l], &mut v[l], &mut s[l], &mut t[l]], x, y);
                }
            }
            let [p0r, p0i, p1r, p1i] = rot2_block(&db, p[0], p[1]);
            let [l0r, l0i, l1r, l1i] = rot2_block(&db, q[0], q[1]);
            if let Some(pauli) = probe {
                for l in 0..W {
                    let x = [(p0r[l], p0i[l]), (p1r[l], p1i[l])];
                    let y = [(l0r[l], l0i[l]), (l1r[l], l1i[l])];
                    acc[0][l] = probe_term(pauli, acc[0][l], x, y);
                }
            }
            st(pr, ra, c, o, p0r);
            st(pi, ra, c, o, p0i);
            st(pr, rb, c, o, p1r);
            st(pi, rb, c, o, p1i);
            st(lr, ra, c, o, l0r);
            st(li, ra, c, o, l0i);
            st(lr, rb, c, o, l1r);
            st(li, rb, c, o, l1i);
        }
        for (e, v) in acc.iter().enumerate().take(code_lanes(ACC)) {
            for l in 0..W {
                a[e * c + o + l] += v[l];
            }
        }
    }
}

/// [`back2_lanes`]'s and [`back2_code`]'s `ACC` codes.
pub(super) const ACC_ANTI: u8 = 0;
pub(super) const ACC_PROBE_X: u8 = 1;
pub(super) const ACC_PROBE_Y: u8 = 2;
pub(super) const ACC_PROBE_Z: u8 = 3;
pub(super) const ACC_SKIP: u8 = 4;

/// The axis of a probe's code `acc`, `None` for the others.
pub(super) const fn code_axis(acc: u8) -> Option<Axis> {
    match acc {
        ACC_PROBE_X => Some(Axis::X),
        ACC_PROBE_Y => Some(Axis::Y),
        ACC_PROBE_Z => Some(Axis::Z),
        _ => None,
    }
}

/// The lanes the code `acc` fills per sample ([`accum_lanes`] of its [`Accum`]).
pub(super) const fn code_lanes(acc: u8) -> usize {
    match acc {
        ACC_ANTI => 4,
        ACC_SKIP => 0,
        _ => 1,
    }
}

/// An [`Accum`] as a [`back2_lanes`] code.
pub(super) fn accum_code(a: Accum) -> u8 {
    match a {
        Accum::Anti => ACC_ANTI,
        Accum::Probe(Axis::X) => ACC_PROBE_X,
        Accum::Probe(Axis::Y) => ACC_PROBE_Y,
        Accum::Probe(Axis::Z) => ACC_PROBE_Z,
        Accum::Skip => ACC_SKIP,
    }
}

// ---------------------------------------------------------------------------------------------
// Chunk matrices: one 2x2 for the chunk, or its lanes, and register blocks of lanes.

/// A 2x2 operand over a chunk: one matrix for every sample, or one per sample as `8 n` lanes
/// (entry-major).
#[derive(Clone, Copy)]
pub(super) enum ChunkMat<'a, T> {
    Uniform([T; 8]),
    Lanes(&'a [T]),
}

impl<T: Scalar> ChunkMat<'_, T> {
    /// Entry `e` of sample `j` (of `n`).
    #[inline(always)]
    pub(super) fn at(&self, e: usize, j: usize, n: usize) -> T {
        match self {
            ChunkMat::Uniform(a) => a[e],
            ChunkMat::Lanes(v) => v[e * n + j],
        }
    }
}

/// Sample `b`'s entries of a lane matrix (`8 c` lanes).
#[inline(always)]
pub(super) fn entries_at<T: Scalar>(m: &[T], c: usize, b: usize) -> [T; 8] {
    std::array::from_fn(|e| m[e * c + b])
}

/// `m^†` of one matrix's entries.
pub(super) fn dagger8<T: Scalar>(e: [T; 8]) -> [T; 8] {
    [e[0], -e[1], e[4], -e[5], e[2], -e[3], e[6], -e[7]]
}

/// Run `$body` with `$co` bound to the entries of a [`ChunkMat`] as `[Shared; 8]` or
/// `[Lane; 8]` coefficients, so the lane loops are monomorphised per operand kind.
macro_rules! with_coefs {
    ($r:expr, $n:expr, |$co:ident| $body:expr) => {
        match $r {
            ChunkMat::Uniform(e) => {
                let $co = e.map(Shared);
                $body
            }
            ChunkMat::Lanes(v) => {
                let $co: [Lane<'_, T>; 8] = std::array::from_fn(|e| Lane(&v[e * $n..(e + 1) * $n]));
                $body
            }
        }
    };
}

/// `out = a · b` lane-wise, `a` as 8 coefficients.
#[inline(always)]
pub(super) fn mul_coefs_lanes<T: Scalar, C: Coef<T>>(a: [C; 8], b: &[T], out: &mut [T], n: usize) {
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

/// `out = a · b` lane-wise, for either kind of `a`.
#[inline(always)]
pub(super) fn mul_chunk_lanes<T: Scalar>(a: ChunkMat<'_, T>, b: &[T], out: &mut [T], n: usize) {
    with_coefs!(a, n, |co| mul_coefs_lanes(co, b, out, n))
}

/// A 2x2 lane matrix held in registers: entries `[re, im]` row-major, `W` samples each.
pub(super) type RegMat<T, const W: usize> = [[T; W]; 8];

/// `W` samples of `m` from sample `o` (chunk of `c`) as a register block.
#[inline(always)]
pub(super) fn reg_mat<T: Scalar, const W: usize>(
    m: ChunkMat<'_, T>,
    c: usize,
    o: usize,
) -> RegMat<T, W> {
    match m {
        ChunkMat::Uniform(e) => e.map(|v| [v; W]),
        ChunkMat::Lanes(v) => {
            std::array::from_fn(|e| v[e * c + o..e * c + o + W].try_into().expect("W samples"))
        }
    }
}

/// `a b` on register blocks: per sample the arithmetic of [`mul_coefs_lanes`] (plain
/// products and sums, in its order), so a block's matrix has the same bits whether its chunk
/// splits into register blocks or not, and in the amplitude layout (they had differed: fused
/// multiply-adds here, in the last bits of a 10-qubit forward at batch 4).
#[inline(always)]
pub(super) fn mul_reg<T: Scalar, const W: usize>(
    a: &RegMat<T, W>,
    b: &RegMat<T, W>,
) -> RegMat<T, W> {
    let mut out = [[T::zero(); W]; 8];
    for r in 0..2 {
        for c in 0..2 {
            let (x, y) = (4 * r, 4 * r + 2);
            let (u, v) = (2 * c, 4 + 2 * c);
            for l in 0..W {
                let (xr, xi, yr, yi) = (a[x][l], a[x + 1][l], a[y][l], a[y + 1][l]);
                let (ur, ui, vr, vi) = (b[u][l], b[u + 1][l], b[v][l], b[v + 1][l]);
                out[2 * (2 * r + c)][l] = xr * ur - xi * ui + yr * vr - yi * vi;
                out[2 * (2 * r + c) + 1][l] = xr * ui + xi * ur + yr * vi + yi * vr;
            }
        }
    }
    out
}

// ---------------------------------------------------------------------------------------------
// The passes: the cores inside `pulp` dispatch.

/// `M` on `wire` of a chunk state, run inside `pulp` dispatch. A struct with an
/// `#[inline(always)]` `with_simd` (not a closure) so that the whole pass, FMAs included, is
/// compiled with the dispatched target features.
pub(super) struct ApplyPass<'a, T: Scalar, Co> {
    pub(super) s: &'a mut StateBatch<T>,
    pub(super) pairs: &'a [(usize, usize)],
    pub(super) m: [Co; 8],
}

impl<T: Scalar, Co: Coef<T>> pulp::WithSimd for ApplyPass<'_, T, Co> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let c = self.s.batch;
        let (re, im) = (&mut self.s.re[..], &mut self.s.im[..]);
        match lane_width::<T>(c) {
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
pub(super) struct BackPass<'a, T: Scalar, Co> {
    pub(super) psi: &'a mut StateBatch<T>,
    pub(super) lam: &'a mut StateBatch<T>,
    pub(super) pairs: &'a [(usize, usize)],
    pub(super) d: [Co; 8],
    pub(super) accum: Accum,
    pub(super) a: &'a mut [T],
}

/// [`back2_lanes`] with `accum` as its const code.
#[inline(always)]
pub(super) fn back2_lanes_for<T: Scalar, Co: Coef<T>, const W: usize>(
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
        match lane_width::<T>(c) {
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

/// One amplitude pair of a full batch (the public block primitive's apply).
pub(super) struct PairPass<'a, T: Scalar> {
    pub(super) m: [&'a [T]; 8],
    pub(super) rows: [&'a mut [T]; 4],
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
pub(super) struct AccPass<'a, T: Scalar> {
    pub(super) psi: [&'a [T]; 4],
    pub(super) lam: [&'a [T]; 4],
    pub(super) a4: &'a mut [T],
}

impl<T: Scalar> pulp::WithSimd for AccPass<'_, T> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        acc_anti(self.psi, self.lam, self.a4);
    }
}

// ---------------------------------------------------------------------------------------------
// Row moves.

/// Rows `a != b` of a row-major buffer with rows of `c`, both mutable.
#[inline(always)]
pub(super) fn two_rows<T>(v: &mut [T], a: usize, b: usize, c: usize) -> (&mut [T], &mut [T]) {
    if a < b {
        let (x, y) = v.split_at_mut(b * c);
        (&mut x[a * c..(a + 1) * c], &mut y[..c])
    } else {
        let (x, y) = v.split_at_mut(a * c);
        (&mut y[..c], &mut x[b * c..(b + 1) * c])
    }
}

/// Gather the rows of `s`: row `t` of the result is row `from[t]` (one pass over the state).
pub(super) fn permute_rows<T: Scalar>(s: &mut StateBatch<T>, from: &[usize]) {
    let c = s.batch;
    for v in [&mut s.re, &mut s.im] {
        let mut out = Vec::with_capacity(v.len());
        for &f in from {
            out.extend_from_slice(&v[f * c..(f + 1) * c]);
        }
        *v = out;
    }
}

/// CNOT on a chunk state: swap the rows with control = 1, target = 0 and target = 1.
pub(super) fn cx_swap<T: Scalar>(s: &mut StateBatch<T>, control: usize, target: usize) {
    let (n, c) = (s.n_qubits, s.batch);
    let (pc, pt) = (bit_of(n, control), bit_of(n, target));
    let (lo, hi) = (pc.min(pt), pc.max(pt));
    for k in 0..(1usize << n) / 4 {
        let base = insert_zero_bit(insert_zero_bit(k, lo), hi) | 1 << pc;
        let (i, j) = (base, base | 1 << pt);
        for v in [&mut s.re, &mut s.im] {
            let (a, b) = v.split_at_mut(j * c);
            a[i * c..(i + 1) * c].swap_with_slice(&mut b[..c]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tests::{max_diff, vals};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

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
                Accum::Probe(Axis::X),
                Accum::Probe(Axis::Y),
                Accum::Probe(Axis::Z),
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
    fn the_backward_step_with_its_sums_in_one_sweep_gives_the_bits_of_three_sweeps() {
        // back2_anti against what it replaced: the sums (acc_anti), then D on ψ and on λ
        // (rot2_form), and back2_probe against D on both then the probe terms, bit for bit,
        // for a full and a sparse form, shared and per-sample coefficients, blocks of 8 and
        // 16, lengths with and without a remainder.
        fn rows(v: &mut [f64], n: usize) -> [&mut [f64]; 4] {
            let (a, rest) = v.split_at_mut(n);
            let (b, rest) = rest.split_at_mut(n);
            let (c, d) = rest.split_at_mut(n);
            [a, b, c, d]
        }
        fn check<const R0: u8, const R1: u8, const W: usize>(
            rng: &mut ChaCha8Rng,
            n: usize,
            shared: bool,
        ) {
            let m = vals(rng, 8 * n);
            let lane: [Lane<'_, f64>; 8] = std::array::from_fn(|e| Lane(&m[e * n..(e + 1) * n]));
            let one: [Shared<f64>; 8] = std::array::from_fn(|e| Shared(m[e * n]));
            let (psi, lam, a) = (vals(rng, 4 * n), vals(rng, 4 * n), vals(rng, 4 * n));
            let what = format!("n={n} shared={shared} R0={R0:#06b} W={W}");
            let a1 = &a[..n];
            if shared {
                probe_against_sweeps::<_, R0, R1, W, ACC_PROBE_X>(one, &psi, &lam, a1, &what);
                probe_against_sweeps::<_, R0, R1, W, ACC_PROBE_Y>(one, &psi, &lam, a1, &what);
                probe_against_sweeps::<_, R0, R1, W, ACC_PROBE_Z>(one, &psi, &lam, a1, &what);
            } else {
                probe_against_sweeps::<_, R0, R1, W, ACC_PROBE_X>(lane, &psi, &lam, a1, &what);
                probe_against_sweeps::<_, R0, R1, W, ACC_PROBE_Y>(lane, &psi, &lam, a1, &what);
                probe_against_sweeps::<_, R0, R1, W, ACC_PROBE_Z>(lane, &psi, &lam, a1, &what);
            }
            let (mut p1, mut l1, mut a1) = (psi.clone(), lam.clone(), a.clone());
            let (mut p2, mut l2, mut a2) = (psi, lam, a);
            if shared {
                back2_anti::<f64, _, R0, R1, W>(one, rows(&mut p1, n), rows(&mut l1, n), &mut a1);
            } else {
                back2_anti::<f64, _, R0, R1, W>(lane, rows(&mut p1, n), rows(&mut l1, n), &mut a1);
            }
            {
                let ([pr0, pi0, pr1, pi1], [lr0, li0, lr1, li1]) =
                    (rows(&mut p2, n), rows(&mut l2, n));
                acc_anti(
                    [&*pr0, &*pi0, &*pr1, &*pi1],
                    [&*lr0, &*li0, &*lr1, &*li1],
                    &mut a2,
                );
                if shared {
                    rot2_form::<f64, _, R0, R1, 8>(one, pr0, pi0, pr1, pi1);
                    rot2_form::<f64, _, R0, R1, 8>(one, lr0, li0, lr1, li1);
                } else {
                    rot2_form::<f64, _, R0, R1, 8>(lane, pr0, pi0, pr1, pi1);
                    rot2_form::<f64, _, R0, R1, 8>(lane, lr0, li0, lr1, li1);
                }
            }
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            let what = format!("n={n} shared={shared} R0={R0:#06b} W={W}");
            assert_eq!(bits(&p1), bits(&p2), "ψ, {what}");
            assert_eq!(bits(&l1), bits(&l2), "λ, {what}");
            assert_eq!(bits(&a1), bits(&a2), "A, {what}");
        }
        /// back2_code's probe against D on ψ and on λ (rot2_form), then the probe terms.
        fn probe_against_sweeps<
            Co: Coef<f64>,
            const R0: u8,
            const R1: u8,
            const W: usize,
            const ACC: u8,
        >(
            d: [Co; 8],
            psi: &[f64],
            lam: &[f64],
            a: &[f64],
            what: &str,
        ) {
            let axis = code_axis(ACC).expect("a probe's code");
            let what = format!("probe {axis:?}, {what}");
            let n = a.len();
            let (mut p1, mut l1, mut a1) = (psi.to_vec(), lam.to_vec(), a.to_vec());
            let (p, l) = (rows(&mut p1, n), rows(&mut l1, n));
            back2_code::<f64, _, R0, R1, W, ACC>(d, p, l, &mut a1);
            let (mut p2, mut l2, mut a2) = (psi.to_vec(), lam.to_vec(), a.to_vec());
            let ([pr0, pi0, pr1, pi1], [lr0, li0, lr1, li1]) = (rows(&mut p2, n), rows(&mut l2, n));
            rot2_form::<f64, _, R0, R1, 8>(d, pr0, pi0, pr1, pi1);
            rot2_form::<f64, _, R0, R1, 8>(d, lr0, li0, lr1, li1);
            for (j, aj) in a2.iter_mut().enumerate() {
                let x = [(pr0[j], pi0[j]), (pr1[j], pi1[j])];
                let y = [(lr0[j], li0[j]), (lr1[j], li1[j])];
                *aj = probe_term(axis, *aj, x, y);
            }
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&p1), bits(&p2), "ψ, {what}");
            assert_eq!(bits(&l1), bits(&l2), "λ, {what}");
            assert_eq!(bits(&a1), bits(&a2), "the probe, {what}");
        }
        let mut rng = ChaCha8Rng::seed_from_u64(75);
        for n in [1, 7, 8, 13, 16, 24, 64] {
            for shared in [true, false] {
                check::<FULL_ROW, FULL_ROW, 8>(&mut rng, n, shared);
                check::<0b1001, 0b0110, 8>(&mut rng, n, shared);
                check::<FULL_ROW, FULL_ROW, 16>(&mut rng, n, shared);
                check::<0b1001, 0b0110, 16>(&mut rng, n, shared);
            }
        }
    }
}
