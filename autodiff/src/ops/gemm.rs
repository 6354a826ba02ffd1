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
//! Speed comes from register blocking: [`MR`] rows of `A` by [`NR`] columns of `B` (half as
//! many in `f64`) accumulate in registers over the whole of `k` (6 x 16 in `f32` is BLIS's
//! Haswell shape), with SIMD across the output columns. `B` is packed into zero-padded
//! panels of those columns, so every block streams contiguous rows and the ragged columns
//! take the same kernel.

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
    // Two f64 vectors of 4 per block row keep the 6 x NR accumulators in the 16 registers.
    if std::mem::size_of::<T>() == 4 {
        gemm_nr::<T, NR>(dst, accumulate, a, b, threads)
    } else {
        gemm_nr::<T, { NR / 2 }>(dst, accumulate, a, b, threads)
    }
}

fn gemm_nr<T: Scalar, const W: usize>(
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
    if k == 0 {
        // An empty sum: zero (the defining loop's `acc` never moves).
        if !accumulate {
            dst.fill(T::zero());
        }
        return;
    }
    // Every element of `a` the kernels read is inside its slice (checked once here, so the
    // inner loops read without bounds checks).
    assert!(
        (m - 1) * a.rs + (k - 1) * a.cs < a.data.len(),
        "gemm: view outside its data"
    );
    let panels = pack_panels::<T, W>(b);
    let ops = Operands {
        accumulate,
        a,
        i0: 0,
        panels: &panels,
        n,
        k,
    };
    let fast = simd::avx2_fma();
    if threads > 1 && m >= 2 * MR {
        use rayon::prelude::*;
        let rows_per = m.div_ceil(threads).next_multiple_of(MR);
        dst.par_chunks_mut(rows_per * n)
            .enumerate()
            .for_each(|(t, chunk)| {
                let ops = Operands {
                    i0: t * rows_per,
                    ..ops
                };
                rows::<T, W>(chunk, &ops, fast);
            });
    } else {
        rows::<T, W>(dst, &ops, fast);
    }
}

/// `b` as `ceil(n / W)` panels of `k x W`, row-major inside each, the last one padded with
/// zeros: every register block then reads `W` contiguous values per `k`, and the ragged
/// columns run through the same kernel (their padding lanes are computed and dropped).
fn pack_panels<T: Scalar, const W: usize>(b: View<'_, T>) -> Vec<T> {
    let (k, n) = (b.rows, b.cols);
    let np = n.div_ceil(W);
    let mut out = vec![T::zero(); np * k * W];
    for q in 0..np {
        let panel = &mut out[q * k * W..(q + 1) * k * W];
        let w = W.min(n - q * W);
        for p in 0..k {
            for l in 0..w {
                panel[p * W + l] = b.at(p, q * W + l);
            }
        }
    }
    out
}

/// What every register block reads: `A`, the packed panels of `B`, and where the chunk
/// starts.
#[derive(Clone, Copy)]
struct Operands<'a, T> {
    accumulate: bool,
    a: View<'a, T>,
    /// The row of `A` of the chunk's first row.
    i0: usize,
    /// `B` as [`pack_panels`] lays it out.
    panels: &'a [T],
    n: usize,
    k: usize,
}

/// A chunk of whole rows of `C`, `MR` rows at a time, then one at a time.
fn rows<T: Scalar, const W: usize>(dst: &mut [T], ops: &Operands<'_, T>, fast: bool) {
    let n = ops.n;
    let mut blocks = dst.chunks_exact_mut(MR * n);
    let mut i = 0;
    for block in &mut blocks {
        row_block::<T, MR, W>(block, ops, i, fast);
        i += MR;
    }
    for row in blocks.into_remainder().chunks_exact_mut(n) {
        row_block::<T, 1, W>(row, ops, i, fast);
        i += 1;
    }
}

/// `R` rows of `C` (`dst`, starting at chunk row `i`), one `W`-column panel at a time.
#[inline(always)]
fn row_block<T: Scalar, const R: usize, const W: usize>(
    dst: &mut [T],
    ops: &Operands<'_, T>,
    i: usize,
    fast: bool,
) {
    let (n, k) = (ops.n, ops.k);
    let a = ops.a;
    let rows: [usize; R] = std::array::from_fn(|r| (ops.i0 + i + r) * a.rs);
    for (q, panel) in ops.panels.chunks_exact(k * W).enumerate() {
        let mut acc = [[T::zero(); W]; R];
        if !(fast && avx2::panel::<T, R, W>(a, &rows, panel, k, &mut acc)) {
            panel_scalar(a, &rows, panel, k, &mut acc);
        }
        let j = q * W;
        let w = W.min(n - j);
        for (r, acc_row) in acc.iter().enumerate() {
            let out = &mut dst[r * n + j..r * n + j + w];
            if ops.accumulate {
                for (o, &v) in out.iter_mut().zip(acc_row) {
                    *o += v;
                }
            } else {
                out.copy_from_slice(&acc_row[..w]);
            }
        }
    }
}

/// The scalar twin of [`avx2::panel`]: the defining loop, one `mul_add` per step.
#[inline(always)]
fn panel_scalar<T: Scalar, const R: usize, const W: usize>(
    a: View<'_, T>,
    rows: &[usize; R],
    panel: &[T],
    k: usize,
    acc: &mut [[T; W]; R],
) {
    for p in 0..k {
        let b: &[T; W] = panel[p * W..p * W + W].try_into().expect("W columns");
        for r in 0..R {
            let ar = a.data[rows[r] + p * a.cs];
            for l in 0..W {
                acc[r][l] = ar.mul_add(b[l], acc[r][l]);
            }
        }
    }
}

/// The AVX2 + FMA register blocks, by hand: LLVM kept the generic loop's accumulators in
/// registers but did not vectorise it (scalar `vfmadd231sd`, a tenth of the machine's
/// rate). `_mm256_fmadd` rounds once per lane, as `mul_add` does: the same bits.
mod avx2 {
    use super::View;
    use crate::Scalar;
    use std::any::TypeId;

    /// Runs the block for `f32` (W = 16) or `f64` (W = 8) and says whether it did.
    #[inline(always)]
    pub(super) fn panel<T: Scalar, const R: usize, const W: usize>(
        a: View<'_, T>,
        rows: &[usize; R],
        panel: &[T],
        k: usize,
        acc: &mut [[T; W]; R],
    ) -> bool {
        #[cfg(target_arch = "x86_64")]
        {
            let (pa, pb, out) = (a.data.as_ptr(), panel.as_ptr(), acc.as_mut_ptr());
            assert!(panel.len() >= k * W);
            if TypeId::of::<T>() == TypeId::of::<f32>() && W == 16 {
                // SAFETY: `T` is `f32` (same layout), the caller checked that AVX2 + FMA are
                // present, `gemm_nr` checked every `rows[r] + p * cs` against `a.data`, and
                // the panel holds `k * W` values.
                unsafe { f32_block::<R>(pa.cast(), rows, a.cs, pb.cast(), k, out.cast()) };
                return true;
            }
            if TypeId::of::<T>() == TypeId::of::<f64>() && W == 8 {
                // SAFETY: as above, for `f64`.
                unsafe { f64_block::<R>(pa.cast(), rows, a.cs, pb.cast(), k, out.cast()) };
                return true;
            }
        }
        let _ = (a, rows, panel, k, acc);
        false
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn f32_block<const R: usize>(
        a: *const f32,
        rows: &[usize; R],
        cs: usize,
        panel: *const f32,
        k: usize,
        out: *mut [f32; 16],
    ) {
        use std::arch::x86_64::*;
        let mut acc = [[_mm256_setzero_ps(); 2]; R];
        for p in 0..k {
            // SAFETY (whole body): the caller's bounds, see `panel`.
            let (b0, b1) = unsafe {
                (
                    _mm256_loadu_ps(panel.add(p * 16)),
                    _mm256_loadu_ps(panel.add(p * 16 + 8)),
                )
            };
            for r in 0..R {
                let x = _mm256_set1_ps(unsafe { *a.add(rows[r] + p * cs) });
                acc[r][0] = _mm256_fmadd_ps(x, b0, acc[r][0]);
                acc[r][1] = _mm256_fmadd_ps(x, b1, acc[r][1]);
            }
        }
        for (r, v) in acc.iter().enumerate() {
            unsafe {
                let o = out.add(r).cast::<f32>();
                _mm256_storeu_ps(o, v[0]);
                _mm256_storeu_ps(o.add(8), v[1]);
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn f64_block<const R: usize>(
        a: *const f64,
        rows: &[usize; R],
        cs: usize,
        panel: *const f64,
        k: usize,
        out: *mut [f64; 8],
    ) {
        use std::arch::x86_64::*;
        let mut acc = [[_mm256_setzero_pd(); 2]; R];
        for p in 0..k {
            // SAFETY (whole body): the caller's bounds, see `panel`.
            let (b0, b1) = unsafe {
                (
                    _mm256_loadu_pd(panel.add(p * 8)),
                    _mm256_loadu_pd(panel.add(p * 8 + 4)),
                )
            };
            for r in 0..R {
                let x = _mm256_set1_pd(unsafe { *a.add(rows[r] + p * cs) });
                acc[r][0] = _mm256_fmadd_pd(x, b0, acc[r][0]);
                acc[r][1] = _mm256_fmadd_pd(x, b1, acc[r][1]);
            }
        }
        for (r, v) in acc.iter().enumerate() {
            unsafe {
                let o = out.add(r).cast::<f64>();
                _mm256_storeu_pd(o, v[0]);
                _mm256_storeu_pd(o.add(4), v[1]);
            }
        }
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
