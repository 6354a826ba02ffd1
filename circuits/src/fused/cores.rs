//! The 2x2 kernels of the fused path: lane algebra (one 2x2 per sample, entry-major) and the
//! state cores that sweep a chunk's row pairs, row by row or one register block at a time.

use super::*;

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
pub(super) fn lm_mul<T: Scalar>(a: &[T], b: &[T], out: &mut [T], n: usize) {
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
pub(super) fn lm_dagger<T: Scalar>(a: &[T], out: &mut [T], n: usize) {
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
    let n = ar.len();
    let (ai, cr, ci) = (&mut ai[..n], &mut cr[..n], &mut ci[..n]);
    let m = each8(&m, |c| c.fit(n));
    // Blocks of `W` samples through fixed-size arrays: straight-line code that vectorises
    // without the runtime alias checks and epilogues a plain loop over 12 streams gets
    // (those cost about 40 ns per call, measured, as much as 128 samples of arithmetic).
    const W: usize = 8;
    let full = n / W * W;
    for o in (0..full).step_by(W) {
        let ld = |v: &[T]| -> [T; W] { v[o..o + W].try_into().expect("W samples") };
        let (xr, xi, yr, yi) = (ld(ar), ld(ai), ld(cr), ld(ci));
        let [m0r, m0i, m1r, m1i] = [
            m[0].block::<W>(o),
            m[1].block::<W>(o),
            m[2].block::<W>(o),
            m[3].block::<W>(o),
        ];
        let [m2r, m2i, m3r, m3i] = [
            m[4].block::<W>(o),
            m[5].block::<W>(o),
            m[6].block::<W>(o),
            m[7].block::<W>(o),
        ];
        let mut out = [[T::zero(); W]; 4];
        for l in 0..W {
            let (x, y) = ((xr[l], xi[l]), (yr[l], yi[l]));
            (out[0][l], out[1][l]) = row_dot((m0r[l], m0i[l]), (m1r[l], m1i[l]), x, y);
            (out[2][l], out[3][l]) = row_dot((m2r[l], m2i[l]), (m3r[l], m3i[l]), x, y);
        }
        ar[o..o + W].copy_from_slice(&out[0]);
        ai[o..o + W].copy_from_slice(&out[1]);
        cr[o..o + W].copy_from_slice(&out[2]);
        ci[o..o + W].copy_from_slice(&out[3]);
    }
    for b in full..n {
        let (x, y) = ((ar[b], ai[b]), (cr[b], ci[b]));
        let at = |e: usize| (m[e].at(b), m[e + 1].at(b));
        (ar[b], ai[b]) = row_dot(at(0), at(2), x, y);
        (cr[b], ci[b]) = row_dot(at(4), at(6), x, y);
    }
}

/// `p x + q y` for complex numbers as `(re, im)`: one output of a 2x2 applied to `(x, y)`.
#[inline(always)]
pub(super) fn row_dot<T: Scalar>(p: (T, T), q: (T, T), x: (T, T), y: (T, T)) -> (T, T) {
    let re = fma(p.0, x.0, fma(-p.1, x.1, fma(q.0, y.0, -(q.1 * y.1))));
    let im = fma(p.0, x.1, fma(p.1, x.0, fma(q.0, y.1, q.1 * y.0)));
    (re, im)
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
    Probe(Pauli),
    /// Nothing: no wanted gradient reads the block.
    Skip,
}

/// A Pauli generator of a probed rotation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Pauli {
    X,
    Y,
    Z,
}

impl Pauli {
    /// The Pauli whose 2x2 entries (re, im, entry-major) are `g`, if any.
    pub(super) fn of(g: &[f64; 8]) -> Option<Self> {
        let is = |e: [f64; 8]| g.iter().zip(e).all(|(a, b)| (a - b).abs() < 1e-14);
        [
            (Pauli::X, [0., 0., 1., 0., 1., 0., 0., 0.]),
            (Pauli::Y, [0., 0., 0., -1., 0., 1., 0., 0.]),
            (Pauli::Z, [1., 0., 0., 0., 0., 0., -1., 0.]),
        ]
        .into_iter()
        .find_map(|(p, e)| is(e).then_some(p))
    }
}

/// The lanes an [`Accum`] fills per sample (0, 1 or 4).
pub(super) fn accum_lanes(a: Accum) -> usize {
    match a {
        Accum::Anti => 4,
        Accum::Probe(_) => 1,
        Accum::Skip => 0,
    }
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
pub(super) fn probe_term<T: Scalar>(p: Pauli, acc: T, x: [(T, T); 2], y: [(T, T); 2]) -> T {
    let [(x0r, x0i), (x1r, x1i)] = x;
    let [(y0r, y0i), (y1r, y1i)] = y;
    match p {
        // Im(R01 + R10)
        Pauli::X => fma(x0i, y1r, fma(-x0r, y1i, fma(x1i, y0r, fma(-x1r, y0i, acc)))),
        // Re R01 - Re R10
        Pauli::Y => fma(x0r, y1r, fma(x0i, y1i, fma(-x1r, y0r, fma(-x1i, y0i, acc)))),
        // Im R00 - Im R11
        Pauli::Z => fma(x0i, y0r, fma(-x0r, y0i, fma(-x1i, y1r, fma(x1r, y1i, acc)))),
    }
}

/// `A += anti(ψ λ^†)` over the samples of one amplitude pair (rows of `ψ`, `λ`: `[re0, im0,
/// re1, im1]`; `a4`: 4 lanes).
#[inline(always)]
pub(super) fn acc_anti<T: Scalar>(psi: [&[T]; 4], lam: [&[T]; 4], a4: &mut [T]) {
    let n = psi[0].len();
    let (u, rest) = a4.split_at_mut(n);
    let (v, rest) = rest.split_at_mut(n);
    let (p, q) = rest.split_at_mut(n);
    for j in 0..n {
        let x = [(psi[0][j], psi[1][j]), (psi[2][j], psi[3][j])];
        let y = [(lam[0][j], lam[1][j]), (lam[2][j], lam[3][j])];
        anti_terms([&mut u[j], &mut v[j], &mut p[j], &mut q[j]], x, y);
    }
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
    let [pr0, pi0, pr1, pi1] = psi;
    let [lr0, li0, lr1, li1] = lam;
    if accum == Accum::Anti {
        acc_anti(
            [&*pr0, &*pi0, &*pr1, &*pi1],
            [&*lr0, &*li0, &*lr1, &*li1],
            a,
        );
    }
    rot2(d, pr0, pi0, pr1, pi1);
    rot2(d, lr0, li0, lr1, li1);
    if let Accum::Probe(p) = accum {
        for (j, aj) in a.iter_mut().enumerate().take(pr0.len()) {
            let x = [(pr0[j], pi0[j]), (pr1[j], pi1[j])];
            let y = [(lr0[j], li0[j]), (lr1[j], li1[j])];
            *aj = probe_term(p, *aj, x, y);
        }
    }
}

/// Samples per register block of the lane-blocked cores (one vector register of `T` under
/// the dispatched `S`: 8 or 16 in f32), or `None` when chunk rows of `c` samples do not
/// split into such blocks (tiny batches).
#[inline(always)]
pub(super) fn lane_width<S: pulp::Simd, T>(c: usize) -> Option<usize> {
    let w = std::mem::size_of::<S::f32s>() / std::mem::size_of::<T>();
    (w >= 4 && c.is_multiple_of(w)).then_some(w)
}

/// `[f(m[0]), .., f(m[7])]`, written out: `[T; 8]::map` over a block's coefficients was not
/// inlined, and its out-of-line call copied the 512-byte result once per register block
/// (with its `memcpy`, 2.5% of the samples in a profile of a training run).
#[inline(always)]
fn each8<A: Copy, B>(m: &[A; 8], f: impl Fn(A) -> B) -> [B; 8] {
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

/// `(x, y) ← M (x, y)` on one register block: `x`, `y` as `(re, im)`.
#[inline(always)]
pub(super) fn rot2_block<T: Scalar, const W: usize>(
    m: &[[T; W]; 8],
    x: ([T; W], [T; W]),
    y: ([T; W], [T; W]),
) -> [[T; W]; 4] {
    let mut out = [[T::zero(); W]; 4];
    for l in 0..W {
        let (p, q) = ((x.0[l], x.1[l]), (y.0[l], y.1[l]));
        (out[0][l], out[1][l]) = row_dot((m[0][l], m[1][l]), (m[2][l], m[3][l]), p, q);
        (out[2][l], out[3][l]) = row_dot((m[4][l], m[5][l]), (m[6][l], m[7][l]), p, q);
    }
    out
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
    let probe = match ACC {
        ACC_PROBE_X => Some(Pauli::X),
        ACC_PROBE_Y => Some(Pauli::Y),
        ACC_PROBE_Z => Some(Pauli::Z),
        _ => None,
    };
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
        let lanes = match ACC {
            ACC_ANTI => 4,
            ACC_SKIP => 0,
            _ => 1,
        };
        for (e, v) in acc.iter().enumerate().take(lanes) {
            for l in 0..W {
                a[e * c + o + l] += v[l];
            }
        }
    }
}

/// [`back2_lanes`]'s `ACC` codes.
pub(super) const ACC_ANTI: u8 = 0;
pub(super) const ACC_PROBE_X: u8 = 1;
pub(super) const ACC_PROBE_Y: u8 = 2;
pub(super) const ACC_PROBE_Z: u8 = 3;
pub(super) const ACC_SKIP: u8 = 4;

/// An [`Accum`] as a [`back2_lanes`] code.
pub(super) fn accum_code(a: Accum) -> u8 {
    match a {
        Accum::Anti => ACC_ANTI,
        Accum::Probe(Pauli::X) => ACC_PROBE_X,
        Accum::Probe(Pauli::Y) => ACC_PROBE_Y,
        Accum::Probe(Pauli::Z) => ACC_PROBE_Z,
        Accum::Skip => ACC_SKIP,
    }
}
