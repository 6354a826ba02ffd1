//! The cores of the amplitude layout ([`super::one_sample`]): one sample's state with its
//! amplitudes contiguous, so the SIMD lanes run across amplitudes instead of across samples.
//! A block's 2x2 on a tile bit, its backward step, and a CNOT.
//!
//! On tile bit `q` the pairs `(i, i + 2^q)` come in runs of `2^q` contiguous amplitudes. From
//! `q = 3` a run fills a register block of [`OCTET`] lanes and the lane cores of
//! [`super::lane_passes`] run on it directly. Below, a run is shorter than a register, so the low
//! cores take [`OCTET`] pairs at a time out of `2 * OCTET` consecutive amplitudes (a fixed
//! shuffle for each `q`, `Q` being a const generic), apply the same straight-line lane
//! arithmetic, and put them back.
//!
//! **Summation order** of a backward step's anti-Hermitian sums: each lane keeps its own
//! partial sum over the runs (or octets) in index order, and the lanes are added in lane
//! order at the end; lane `l` holds the pairs at offset `l` of a run (from `q = 3`, where a
//! run may hold several register blocks, offset `l` counts across the whole run), or pair `l`
//! of each octet (below).

use super::lane_passes::{Accum, anti_terms, back2, rot2, rot2_block};
use crate::kernels::drivers::insert_zero_bit;
use crate::kernels::structure_loops::Shared;
use qsac_autodiff::{Scalar, StateBatch};

/// Pairs per step of the low cores: the lane width of [`rot2`]'s register blocks.
pub(super) const OCTET: usize = 8;

/// `(a, c) ← M (a, c)` on every pair of tile bit `q` of one sample (`re`, `im`: its
/// amplitudes).
#[inline(always)]
pub(super) fn rot_bit<T: Scalar>(re: &mut [T], im: &mut [T], q: usize, m: [T; 8]) {
    let h = 1usize << q;
    if h < OCTET && re.len() >= 2 * OCTET {
        match q {
            0 => return rot_low::<T, 0>(re, im, m),
            1 => return rot_low::<T, 1>(re, im, m),
            2 => return rot_low::<T, 2>(re, im, m),
            _ => {}
        }
    }
    let co = m.map(Shared);
    for (r, i) in re.chunks_exact_mut(2 * h).zip(im.chunks_exact_mut(2 * h)) {
        let (r0, r1) = r.split_at_mut(h);
        let (i0, i1) = i.split_at_mut(h);
        rot2(co, r0, i0, r1, i1);
    }
}

/// Index of pair `j`'s first amplitude inside an octet of bit `Q`.
#[inline(always)]
const fn low_index<const Q: usize>(j: usize) -> usize {
    ((j >> Q) << (Q + 1)) | (j & ((1 << Q) - 1))
}

/// One octet's pairs as lanes: `[x re, x im, y re, y im]`.
#[inline(always)]
fn load_octet<T: Scalar, const Q: usize>(re: &[T], im: &[T]) -> [[T; OCTET]; 4] {
    let mut v = [[T::zero(); OCTET]; 4];
    for j in 0..OCTET {
        let i = low_index::<Q>(j);
        v[0][j] = re[i];
        v[1][j] = im[i];
        v[2][j] = re[i + (1 << Q)];
        v[3][j] = im[i + (1 << Q)];
    }
    v
}

#[inline(always)]
fn store_octet<T: Scalar, const Q: usize>(re: &mut [T], im: &mut [T], v: [[T; OCTET]; 4]) {
    for j in 0..OCTET {
        let i = low_index::<Q>(j);
        re[i] = v[0][j];
        im[i] = v[1][j];
        re[i + (1 << Q)] = v[2][j];
        im[i + (1 << Q)] = v[3][j];
    }
}

/// `M` on one octet's lanes: [`rot2_block`], `m` holding the one matrix in every lane.
#[inline(always)]
fn rot_octet<T: Scalar>(m: &[[T; OCTET]; 8], v: [[T; OCTET]; 4]) -> [[T; OCTET]; 4] {
    rot2_block(m, (v[0], v[1]), (v[2], v[3]))
}

/// [`rot_bit`] for `2^Q < OCTET`, an octet (`2 * OCTET` amplitudes) at a time.
#[inline(always)]
fn rot_low<T: Scalar, const Q: usize>(re: &mut [T], im: &mut [T], m: [T; 8]) {
    let lanes = m.map(|c| [c; OCTET]);
    for (r, i) in re
        .chunks_exact_mut(2 * OCTET)
        .zip(im.chunks_exact_mut(2 * OCTET))
    {
        let v = load_octet::<T, Q>(r, i);
        store_octet::<T, Q>(r, i, rot_octet(&lanes, v));
    }
}

/// The lanes a backward step accumulates in: 4 entries of `max(2^q, OCTET)` lanes.
pub(super) fn acc_len(tile_bits: usize) -> usize {
    4 * (1usize << tile_bits.saturating_sub(1)).max(OCTET)
}

/// The backward step of a block on tile bit `q`: `ψ ← D ψ`, `λ ← D λ` (`D = M^†`), returning
/// the anti-Hermitian lanes of `Σ ψ λ^†` before the step (in the order the module doc
/// gives). `acc`: at least [`acc_len`] lanes of scratch.
#[inline(always)]
pub(super) fn back_bit<T: Scalar>(
    psi: &mut StateBatch<T>,
    lam: &mut StateBatch<T>,
    acc: &mut [T],
    q: usize,
    d: [T; 8],
) -> [T; 4] {
    let h = 1usize << q;
    if h < OCTET && psi.re.len() >= 2 * OCTET {
        match q {
            0 => return back_low::<T, 0>(psi, lam, d),
            1 => return back_low::<T, 1>(psi, lam, d),
            2 => return back_low::<T, 2>(psi, lam, d),
            _ => {}
        }
    }
    let co = d.map(Shared);
    let acc = &mut acc[..4 * h];
    acc.fill(T::zero());
    let runs = psi
        .re
        .chunks_exact_mut(2 * h)
        .zip(psi.im.chunks_exact_mut(2 * h))
        .zip(lam.re.chunks_exact_mut(2 * h))
        .zip(lam.im.chunks_exact_mut(2 * h));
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
    std::array::from_fn(|e| lane_sum(&acc[e * h..(e + 1) * h]))
}

fn lane_sum<T: Scalar>(lanes: &[T]) -> T {
    let mut t = T::zero();
    for &v in lanes {
        t += v;
    }
    t
}

/// [`back_bit`] for `2^Q < OCTET`: per octet, the pairs' anti-Hermitian terms
/// ([`anti_terms`]) into per-lane sums, then `D` on ψ's and λ's lanes.
#[inline(always)]
fn back_low<T: Scalar, const Q: usize>(
    psi: &mut StateBatch<T>,
    lam: &mut StateBatch<T>,
    d: [T; 8],
) -> [T; 4] {
    let lanes = d.map(|c| [c; OCTET]);
    let mut acc = [[T::zero(); OCTET]; 4];
    let octets = psi
        .re
        .chunks_exact_mut(2 * OCTET)
        .zip(psi.im.chunks_exact_mut(2 * OCTET))
        .zip(lam.re.chunks_exact_mut(2 * OCTET))
        .zip(lam.im.chunks_exact_mut(2 * OCTET));
    for (((pr, pi), lr), li) in octets {
        let x = load_octet::<T, Q>(pr, pi);
        let y = load_octet::<T, Q>(lr, li);
        for l in 0..OCTET {
            let [u, v, p, q] = &mut acc;
            anti_terms(
                [&mut u[l], &mut v[l], &mut p[l], &mut q[l]],
                [(x[0][l], x[1][l]), (x[2][l], x[3][l])],
                [(y[0][l], y[1][l]), (y[2][l], y[3][l])],
            );
        }
        store_octet::<T, Q>(pr, pi, rot_octet(&lanes, x));
        store_octet::<T, Q>(lr, li, rot_octet(&lanes, y));
    }
    std::array::from_fn(|e| lane_sum(&acc[e]))
}

/// CNOT on tile bits: swap the amplitudes with control bit `qc` set and target bit `qt`
/// clear with their partners. From bit 3 up the swapped amplitudes come in contiguous runs
/// of `2^min(qc, qt)`, swapped slice by slice.
#[inline(always)]
pub(super) fn swap_bits<T: Scalar>(v: &mut [T], qc: usize, qt: usize) {
    let (lo, hi) = (qc.min(qt), qc.max(qt));
    let run = 1usize << lo;
    if run < OCTET {
        for k in 0..v.len() / 4 {
            let i = insert_zero_bit(insert_zero_bit(k, lo), hi) | 1 << qc;
            v.swap(i, i | 1 << qt);
        }
        return;
    }
    let step = 1usize << qt;
    for r in 0..v.len() / 4 / run {
        let i = insert_zero_bit(insert_zero_bit(r * run, lo), hi) | 1 << qc;
        let (a, b) = v.split_at_mut(i + step);
        a[i..i + run].swap_with_slice(&mut b[..run]);
    }
}

#[cfg(test)]
mod tests {
    //! The low cores against the run cores they stand in for, at every low bit, and the
    //! slice-swapping CNOT against the element-wise one.
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_state(rng: &mut ChaCha8Rng, bits: usize) -> StateBatch<f64> {
        let mut s = StateBatch::zeros(bits, 1);
        for v in s.re.iter_mut().chain(s.im.iter_mut()) {
            *v = rng.random_range(-1.0..1.0);
        }
        s
    }

    /// The run cores' result for bit `q`, however short the runs.
    fn rot_runs(s: &mut StateBatch<f64>, q: usize, m: [f64; 8]) {
        let h = 1 << q;
        for (r, i) in
            s.re.chunks_exact_mut(2 * h)
                .zip(s.im.chunks_exact_mut(2 * h))
        {
            let (r0, r1) = r.split_at_mut(h);
            let (i0, i1) = i.split_at_mut(h);
            rot2(m.map(Shared), r0, i0, r1, i1);
        }
    }

    #[test]
    fn low_cores_match_the_run_cores() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let m: [f64; 8] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
        for bits in [4, 5, 7] {
            for q in 0..3 {
                let s0 = random_state(&mut rng, bits);
                let (mut a, mut b) = (s0.clone(), s0.clone());
                rot_bit(&mut a.re, &mut a.im, q, m);
                rot_runs(&mut b, q, m);
                // Same arithmetic per pair: the same bits.
                assert_eq!(a.re, b.re, "bits {bits} q {q}");
                assert_eq!(a.im, b.im, "bits {bits} q {q}");

                let (mut p, mut l) = (s0.clone(), random_state(&mut rng, bits));
                let (mut p2, mut l2) = (p.clone(), l.clone());
                let mut acc = vec![0.0; acc_len(bits)];
                let got = back_bit(&mut p, &mut l, &mut acc, q, m);
                // The reference: the anti-Hermitian sums pair by pair, then `D` by runs.
                let mut want = [0.0; 4];
                let h = 1 << q;
                for k in 0..(1 << (bits - 1)) {
                    let i = insert_zero_bit(k, q);
                    let x = [(p2.re[i], p2.im[i]), (p2.re[i + h], p2.im[i + h])];
                    let y = [(l2.re[i], l2.im[i]), (l2.re[i + h], l2.im[i + h])];
                    let [u, v, pp, qq] = &mut want;
                    anti_terms([u, v, pp, qq], x, y);
                }
                for e in 0..4 {
                    assert!((got[e] - want[e]).abs() < 1e-12, "bits {bits} q {q} e {e}");
                }
                rot_runs(&mut p2, q, m);
                rot_runs(&mut l2, q, m);
                assert_eq!((p.re, p.im, l.re, l.im), (p2.re, p2.im, l2.re, l2.im));
            }
        }
    }

    #[test]
    fn slice_swaps_match_element_swaps() {
        let bits = 7;
        let v0: Vec<f64> = (0..1 << bits).map(|i| i as f64).collect();
        for qc in 0..bits {
            for qt in (0..bits).filter(|&t| t != qc) {
                let mut a = v0.clone();
                swap_bits(&mut a, qc, qt);
                let want: Vec<f64> = (0..1usize << bits)
                    .map(|i| {
                        if i >> qc & 1 == 1 {
                            (i ^ 1 << qt) as f64
                        } else {
                            i as f64
                        }
                    })
                    .collect();
                assert_eq!(a, want, "qc {qc} qt {qt}");
            }
        }
    }
}
