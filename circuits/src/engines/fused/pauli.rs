//! The algebra of a block's gradient walk in Pauli form.
//!
//! The backward sweep leaves, per sample, the anti-Hermitian part `A = iH` of `R` at the
//! block's output (4 lanes, [`super::lane_passes::acc_anti`]). Every gradient the block returns is
//! `2 Im Tr(G R_j) = 2 Tr(G H_j)` for a constituent's Hermitian generator `G` (the Hermitian
//! part of `R` adds only a real trace), and a step back through constituent `U` maps `H` to
//! `U^† H U`. Written in the Pauli basis, `H = h0 I + h·σ` (stored doubled, `s = 2 (h0, h)`)
//! and `G = g0 I + g·σ`, a gradient is `2 (g0 s0 + g·s)` and a step back keeps `s0` and
//! turns `(sx, sy, sz)` by `U`'s 3x3 rotation. With the shared constituents' rotations
//! worked out once per backward call ([`super::plan::Plan::with_walk`]) and a generator's
//! Pauli vector read off its entries (a few adds, per chunk), a constituent costs a sample
//! 4 + 9 FMAs; as 2x2 complex products the walk had cost 8 + 64.

use super::lane_passes::fma;
use qsac_autodiff::Scalar;

/// A constituent's rotation (`N = 9`) or a generator's Pauli vector (`N = 4`): one for the
/// chunk, or, for a per-sample matrix, its lanes (`8 c`, see [`super::plan::KeyCache`]) to
/// compute it from per sample.
#[derive(Clone, Copy)]
pub(super) enum ChunkPauli<'a, T, const N: usize> {
    Uniform([T; N]),
    Lanes(&'a [T]),
}

/// `s` from the sweep's lanes `[Im R00, Im R11, Re R01 - Re R10, Im R01 + Im R10]`:
/// `H = (R - R^†) / 2i` has `H00 = Im R00`, `H11 = Im R11`, `H01 = (q - i p) / 2`.
#[inline(always)]
pub(super) fn from_anti<T: Scalar>([u, v, p, q]: [T; 4]) -> [T; 4] {
    [u + v, q, p, u - v]
}

/// `(g0, gx, gy, gz)` of a Hermitian 2x2 (entries `[re, im]`, row-major).
#[inline(always)]
pub(super) fn pauli_of<T: Scalar>(g: &[T; 8]) -> [T; 4] {
    let h = T::from_f64(0.5);
    [
        h * (g[0] + g[6]),
        h * (g[2] + g[4]),
        h * (g[5] - g[3]),
        h * (g[0] - g[6]),
    ]
}

/// The rotation `M` (row-major) with `U^† (h·σ) U = (M h)·σ`, for a unitary `U` (entries
/// `[re, im]`, row-major): column `k` is the Pauli vector of `U^† σ_k U`.
pub(super) fn rotation_of<T: Scalar>(u: &[T; 8]) -> [T; 9] {
    type C<T> = (T, T);
    let (a, b, c, d) = ((u[0], u[1]), (u[2], u[3]), (u[4], u[5]), (u[6], u[7]));
    let times_i = |z: C<T>| (-z.1, z.0);
    let neg = |z: C<T>| (-z.0, -z.1);
    // conj(x) y
    let cm = |x: C<T>, y: C<T>| (x.0 * y.0 + x.1 * y.1, x.0 * y.1 - x.1 * y.0);
    // The rows of σ_k U for U = [[a, b], [c, d]].
    let su: [[[C<T>; 2]; 2]; 3] = [
        [[c, d], [a, b]],
        [[neg(times_i(c)), neg(times_i(d))], [times_i(a), times_i(b)]],
        [[a, b], [neg(c), neg(d)]],
    ];
    let half = T::from_f64(0.5);
    let mut m = [T::zero(); 9];
    for (k, v) in su.iter().enumerate() {
        // K = U^† σ_k U: K_xy = conj(U_0x) (σ_k U)_0y + conj(U_1x) (σ_k U)_1y.
        let k00 = cm(a, v[0][0]).0 + cm(c, v[1][0]).0;
        let k11 = cm(b, v[0][1]).0 + cm(d, v[1][1]).0;
        let (x, y) = (cm(a, v[0][1]), cm(c, v[1][1]));
        // K = k0 I + kx X + ky Y + kz Z: K01 = kx - i ky, K00 - K11 = 2 kz.
        m[k] = x.0 + y.0;
        m[3 + k] = -(x.1 + y.1);
        m[6 + k] = half * (k00 - k11);
    }
    m
}

/// `2 (g0 s0 + g·s)`: `2 Im Tr(G R)`.
#[inline(always)]
pub(super) fn trace<T: Scalar>(g: &[T; 4], s: [T; 4]) -> T {
    T::from_f64(2.0) * fma(g[0], s[0], fma(g[1], s[1], fma(g[2], s[2], g[3] * s[3])))
}

/// One step back through `U`: `(sx, sy, sz) ← M (sx, sy, sz)` (`s0` stays).
#[inline(always)]
pub(super) fn turn<T: Scalar>(m: &[T; 9], [x, y, z]: [T; 3]) -> [T; 3] {
    std::array::from_fn(|i| fma(m[3 * i], x, fma(m[3 * i + 1], y, m[3 * i + 2] * z)))
}

#[cfg(test)]
mod tests {
    use super::super::lane_passes::{acc_anti, entries};
    use super::*;
    use crate::ir::gate::Gate;
    use crate::tests::vals;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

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
}
