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

/// `out = u^† r u` lane-wise (`tmp`: scratch of `8 n`).
#[inline(always)]
pub(super) fn lm_conj_by<T: Scalar>(r: &[T], u: &[T], tmp: &mut [T], out: &mut [T], n: usize) {
    lm_mul(r, u, tmp, n);
    lm_dagger(u, out, n);
    let ud = out.to_vec();
    lm_mul(&ud, tmp, out, n);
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

/// `acc[b] += c · 2 Im Tr(G_b R_b)` (`Tr(G R) = Σ_ab G_ba R_ab`).
#[inline(always)]
pub(super) fn lm_add_grad<T: Scalar>(g: &[T], r: &[T], acc: &mut [T], n: usize) {
    let g: [&[T]; 8] = std::array::from_fn(|e| &g[e * n..(e + 1) * n]);
    let r: [&[T]; 8] = std::array::from_fn(|e| &r[e * n..(e + 1) * n]);
    let two = T::from_f64(2.0);
    let acc = &mut acc[..n];
    for j in 0..n {
        let mut im = T::zero();
        for a in 0..2 {
            for b in 0..2 {
                let (gr, gi) = (g[2 * (2 * b + a)][j], g[2 * (2 * b + a) + 1][j]);
                let (rr, ri) = (r[2 * (2 * a + b)][j], r[2 * (2 * a + b) + 1][j]);
                im = mad(gr, ri, mad(gi, rr, im));
            }
        }
        acc[j] = mad(two, im, acc[j]);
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
    let m = m.map(|c| c.fit(n));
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

/// `R += ψ λ^†` on one amplitude pair (4 complex multiply-adds: 32 flops per sample);
/// `racc` holds the 2x2 lanes `[R00, R01, R10, R11]` (re, im each).
#[inline(always)]
pub(super) fn acc_r<T: Scalar>(psi: [&[T]; 4], lam: [&[T]; 4], racc: &mut [T]) {
    let n = psi[0].len();
    let ps = [(&psi[0][..n], &psi[1][..n]), (&psi[2][..n], &psi[3][..n])];
    let ls = [(&lam[0][..n], &lam[1][..n]), (&lam[2][..n], &lam[3][..n])];
    for (idx, r) in racc.chunks_exact_mut(2 * n).enumerate() {
        let (a, b) = (idx / 2, idx % 2);
        let (rr, ri) = r.split_at_mut(n);
        let ((xr, xi), (yr, yi)) = (ps[a], ls[b]);
        // ψ_a conj(λ_b) = (xr yr + xi yi) + i (xi yr - xr yi)
        for j in 0..n {
            rr[j] = fma(xr[j], yr[j], fma(xi[j], yi[j], rr[j]));
            ri[j] = fma(xi[j], yr[j], fma(-xr[j], yi[j], ri[j]));
        }
    }
}

/// The fused backward step on one amplitude pair: `R += ψ λ^†`, then `ψ ← D ψ`, `λ ← D λ`
/// with `D = M^†`: 32 + 2 x 28 = 88 flops per sample.
#[inline(always)]
pub(super) fn back2<T: Scalar, Co: Coef<T>>(
    d: [Co; 8],
    psi: [&mut [T]; 4],
    lam: [&mut [T]; 4],
    racc: &mut [T],
) {
    let [pr0, pi0, pr1, pi1] = psi;
    let [lr0, li0, lr1, li1] = lam;
    acc_r(
        [&*pr0, &*pi0, &*pr1, &*pi1],
        [&*lr0, &*li0, &*lr1, &*li1],
        racc,
    );
    rot2(d, pr0, pi0, pr1, pi1);
    rot2(d, lr0, li0, lr1, li1);
}

/// Samples per register block of the lane-blocked cores (one vector register of `T` under
/// the dispatched `S`: 8 or 16 in f32), or `None` when chunk rows of `c` samples do not
/// split into such blocks (tiny batches).
#[inline(always)]
pub(super) fn lane_width<S: pulp::Simd, T>(c: usize) -> Option<usize> {
    let w = std::mem::size_of::<S::f32s>() / std::mem::size_of::<T>();
    (w >= 4 && c.is_multiple_of(w)).then_some(w)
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
    let m = m.map(|x| x.fit(c));
    for o in (0..c).step_by(W) {
        let mb = m.map(|x| x.block::<W>(o));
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

/// [`back2`] over every row pair of a chunk, one register block at a time: `R`'s 8 lane
/// vectors accumulate in registers across all pairs and are added to `r` once per block.
#[inline(always)]
pub(super) fn back2_lanes<T: Scalar, Co: Coef<T>, const W: usize>(
    d: [Co; 8],
    psi: [&mut [T]; 2],
    lam: [&mut [T]; 2],
    r: &mut [T],
    pairs: &[(usize, usize)],
    c: usize,
) {
    let ([pr, pi], [lr, li]) = (psi, lam);
    let d = d.map(|x| x.fit(c));
    for o in (0..c).step_by(W) {
        let db = d.map(|x| x.block::<W>(o));
        let mut acc = [[T::zero(); W]; 8];
        for &(a, b) in pairs {
            let p = [
                (ld(pr, a, c, o), ld(pi, a, c, o)),
                (ld(pr, b, c, o), ld(pi, b, c, o)),
            ];
            let q = [
                (ld(lr, a, c, o), ld(li, a, c, o)),
                (ld(lr, b, c, o), ld(li, b, c, o)),
            ];
            // R_ab += ψ_a conj(λ_b) = (xr yr + xi yi) + i (xi yr - xr yi)
            for (idx, ra) in acc.chunks_exact_mut(2).enumerate() {
                let ((xr, xi), (yr, yi)) = (p[idx / 2], q[idx % 2]);
                for l in 0..W {
                    ra[0][l] = fma(xr[l], yr[l], fma(xi[l], yi[l], ra[0][l]));
                    ra[1][l] = fma(xi[l], yr[l], fma(-xr[l], yi[l], ra[1][l]));
                }
            }
            let [p0r, p0i, p1r, p1i] = rot2_block(&db, p[0], p[1]);
            let [l0r, l0i, l1r, l1i] = rot2_block(&db, q[0], q[1]);
            st(pr, a, c, o, p0r);
            st(pi, a, c, o, p0i);
            st(pr, b, c, o, p1r);
            st(pi, b, c, o, p1i);
            st(lr, a, c, o, l0r);
            st(li, a, c, o, l0i);
            st(lr, b, c, o, l1r);
            st(li, b, c, o, l1i);
        }
        for (e, v) in acc.iter().enumerate() {
            for l in 0..W {
                r[e * c + o + l] += v[l];
            }
        }
    }
}
