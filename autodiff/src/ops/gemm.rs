//! The dense matrix product kernel under every tape product: `C (+)= A B`, with one summation
//! order on every CPU.
//!
//! Each output is `acc = 0; for p in 0..k { acc = fma(a[i][p], b[p][j], acc) }`, then
//! `c = acc` or `c + acc`: k in order, one rounding per step, from zero. Nothing in that
//! depends on the lane width, the register blocking, a cache size or the thread count, so
//! the AVX2 + FMA code, the scalar twin and any split over threads give the same bits (the
//! tests assert it on random shapes with ragged tails). BLAS-style kernels (faer, which this
//! replaces) split `k` into cache-sized blocks and pick microkernels by ISA, so their sums
//! came out in other orders on AVX-512 and AVX2 machines, and on machines with other caches.
//!
//! Speed comes from register blocking: [`MR`] rows of `A` by [`NR`] columns of `B` accumulate
//! in registers over the whole of `k` (the AVX2 kernel of 6 x 16 for `f32` is BLIS's
//! Haswell shape), with SIMD across the output columns. `B` is packed row-major when it
//! arrives transposed (`G Wᵀ` in backward), so its rows stream contiguously.

use crate::Scalar;
use crate::simd;

/// Rows of `C` per register block.
const MR: usize = 6;
/// Columns of `C` per register block (two AVX2 vectors of `f32`).
const NR: usize = 16;

/// A read-only strided matrix: element `(i, j)` at `data[i * rs + j * cs]`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct View<'a, T> {
    data: &'a [T],
    rows: usize,
    cols: usize,
    rs: usize,
    cs: usize,
}

impl<'a, T: Scalar> View<'a, T> {
    pub(crate) fn row_major(data: &'a [T], rows: usize, cols: usize) -> Self {
        assert_eq!(data.len(), rows * cols, "view of {rows}x{cols}");
        View {
            data,
            rows,
            cols,
            rs: cols,
            cs: 1,
        }
    }

    pub(crate) fn transpose(self) -> Self {
        View {
            data: self.data,
            rows: self.cols,
            cols: self.rows,
            rs: self.cs,
            cs: self.rs,
        }
    }

    pub(crate) fn rows(&self) -> usize {
        self.rows
    }

    pub(crate) fn cols(&self) -> usize {
        self.cols
    }

    #[inline(always)]
    fn at(&self, i: usize, j: usize) -> T {
        self.data[i * self.rs + j * self.cs]
    }

    fn is_row_major(&self) -> bool {
        self.cs == 1 && (self.rs == self.cols || self.rows <= 1)
    }
}

/// `dst (+)= a b` for row-major `dst` of `a.rows() x b.cols()`; `threads > 1` splits the rows
/// of `dst` over rayon's pool (the same bits: each output is computed whole by one thread).
pub(crate) fn gemm<T: Scalar>(
    dst: &mut [T],
    accumulate: bool,
    a: View<'_, T>,
    b: View<'_, T>,
    threads: usize,
) {
    let (m, n, k) = (a.rows, b.cols, a.cols);
    assert_eq!(b.rows, k, "gemm: {m}x{k} times {}x{n}", b.rows);
    assert_eq!(dst.len(), m * n, "gemm: dst of {} for {m}x{n}", dst.len());
    if m == 0 || n == 0 {
        return;
    }
    let packed: Vec<T>;
    let b_rows: &[T] = if b.is_row_major() {
        b.data
    } else {
        packed = (0..k)
            .flat_map(|p| (0..n).map(move |j| b.at(p, j)))
            .collect();
        &packed
    };
    let ops = Operands {
        accumulate,
        a,
        i0: 0,
        b: b_rows,
        n,
        k,
    };
    if threads > 1 && m >= 2 * MR {
        use rayon::prelude::*;
        let rows_per = m.div_ceil(threads).next_multiple_of(MR);
        dst.par_chunks_mut(rows_per * n)
            .enumerate()
            .for_each(|(t, chunk)| {
                let i0 = t * rows_per;
                let ops = Operands { i0, ..ops };
                simd::dispatch(Rows { dst: chunk, ops });
            });
    } else {
        simd::dispatch(Rows { dst, ops });
    }
}

/// What every row block reads: `A`, the packed rows of `B`, and where the chunk starts.
#[derive(Clone, Copy)]
struct Operands<'a, T> {
    accumulate: bool,
    a: View<'a, T>,
    /// The row of `A` of the chunk's first row.
    i0: usize,
    /// `B` as `k` contiguous rows of `n`.
    b: &'a [T],
    n: usize,
    k: usize,
}

/// A chunk of whole rows of `C` inside `pulp` dispatch.
struct Rows<'a, T> {
    dst: &'a mut [T],
    ops: Operands<'a, T>,
}

impl<T: Scalar> pulp::WithSimd for Rows<'_, T> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let n = self.ops.n;
        let mut blocks = self.dst.chunks_exact_mut(MR * n);
        let mut i = 0;
        for block in &mut blocks {
            row_block::<T, MR>(block, &self.ops, i);
            i += MR;
        }
        for row in blocks.into_remainder().chunks_exact_mut(n) {
            row_block::<T, 1>(row, &self.ops, i);
            i += 1;
        }
    }
}

/// `R` rows of `C` (`dst`, starting at chunk row `i`): full `NR`-column register blocks,
/// then the ragged columns with the same per-output operations.
#[inline(always)]
fn row_block<T: Scalar, const R: usize>(dst: &mut [T], ops: &Operands<'_, T>, i: usize) {
    let (n, k) = (ops.n, ops.k);
    let mut j = 0;
    while j < n {
        let w = NR.min(n - j);
        let mut acc = [[T::zero(); NR]; R];
        if w == NR {
            for p in 0..k {
                let b: &[T; NR] = ops.b[p * n + j..p * n + j + NR]
                    .try_into()
                    .expect("NR columns");
                for (row, acc_row) in acc.iter_mut().enumerate() {
                    let a = ops.a.at(ops.i0 + i + row, p);
                    for l in 0..NR {
                        acc_row[l] = a.mul_add(b[l], acc_row[l]);
                    }
                }
            }
        } else {
            for p in 0..k {
                let b = &ops.b[p * n + j..p * n + n];
                for (row, acc_row) in acc.iter_mut().enumerate() {
                    let a = ops.a.at(ops.i0 + i + row, p);
                    for (l, &bl) in b.iter().enumerate() {
                        acc_row[l] = a.mul_add(bl, acc_row[l]);
                    }
                }
            }
        }
        for (row, acc_row) in acc.iter().enumerate() {
            let out = &mut dst[row * n + j..row * n + j + w];
            for (o, &v) in out.iter_mut().zip(&acc_row[..w]) {
                *o = if ops.accumulate { *o + v } else { v };
            }
        }
        j += w;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simd::{SimdLevel, with_level};
    use rand::{RngExt, SeedableRng};

    fn random(len: usize, seed: u64) -> Vec<f32> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..len).map(|_| rng.random_range(-1.0f32..1.0)).collect()
    }

    /// The defining order, element by element.
    fn reference(c: &mut [f32], acc: bool, a: View<'_, f32>, b: View<'_, f32>) {
        let n = b.cols;
        for i in 0..a.rows {
            for j in 0..n {
                let mut s = 0.0f32;
                for p in 0..a.cols {
                    s = a.at(i, p).mul_add(b.at(p, j), s);
                }
                c[i * n + j] = if acc { c[i * n + j] + s } else { s };
            }
        }
    }

    fn bits(x: &[f32]) -> Vec<u32> {
        x.iter().map(|v| v.to_bits()).collect()
    }

    #[test]
    fn every_level_split_and_layout_gives_the_defining_bits() {
        let shapes = [
            (1, 1, 1),
            (1, 8, 6),
            (32, 8, 8),
            (7, 17, 5),
            (13, 33, 64),
            (256, 64, 8),
            (31, 1, 64),
            (6, 16, 0),
            (45, 70, 19),
        ];
        for (s, &(m, n, k)) in shapes.iter().enumerate() {
            let seed = 10 * s as u64;
            let (a, b, c0) = (
                random(m * k, seed),
                random(k * n, seed + 1),
                random(m * n, seed + 2),
            );
            let at = random(m * k, seed + 3); // stored k x m
            let bt = random(k * n, seed + 4); // stored n x k
            let cases = [
                (View::row_major(&a, m, k), View::row_major(&b, k, n), "a b"),
                (
                    View::row_major(&at, k, m).transpose(),
                    View::row_major(&b, k, n),
                    "aᵀ b",
                ),
                (
                    View::row_major(&a, m, k),
                    View::row_major(&bt, n, k).transpose(),
                    "a bᵀ",
                ),
            ];
            for (va, vb, what) in cases {
                for accumulate in [false, true] {
                    let mut want = c0.clone();
                    reference(&mut want, accumulate, va, vb);
                    for level in [SimdLevel::Best, SimdLevel::Scalar] {
                        for threads in [1, 3] {
                            let mut got = c0.clone();
                            with_level(level, || gemm(&mut got, accumulate, va, vb, threads));
                            assert_eq!(
                                bits(&got),
                                bits(&want),
                                "{what} {m}x{k}x{n} acc={accumulate} {level:?} threads={threads}"
                            );
                        }
                    }
                }
            }
        }
    }
}
