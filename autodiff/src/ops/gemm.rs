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

    /// Element `(i, j)` (the tests' defining loop).
    #[cfg(test)]
    fn at(&self, i: usize, j: usize) -> T {
        self.data[i * self.rs + j * self.cs]
    }

    pub(crate) fn rows(&self) -> usize {
        self.rows
    }

    pub(crate) fn cols(&self) -> usize {
        self.cols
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
    let packed = pack_panels::<T, W>(b);
    let panels = panels::<T, W>(b, &packed);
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

/// `W` columns of `B` over all of `k`: row `p` is `data[p * stride..p * stride + W]`.
#[derive(Clone, Copy, Debug)]
struct Panel<'a, T> {
    data: &'a [T],
    stride: usize,
}

/// Whether panel `q` of `b` can be read in place: full, with contiguous rows.
fn in_place<T, const W: usize>(b: View<'_, T>, q: usize) -> bool {
    b.cs == 1 && (q + 1) * W <= b.cols
}

/// The panels of `b` that cannot be read in place (all of a transposed `B`, the ragged last
/// one of a row-major `B`), each `k x W` row-major and zero-padded: the ragged columns then
/// run through the same kernel, their padding lanes computed and dropped.
fn pack_panels<T: Scalar, const W: usize>(b: View<'_, T>) -> Vec<T> {
    let (k, n) = (b.rows, b.cols);
    let packed: Vec<usize> = (0..n.div_ceil(W))
        .filter(|&q| !in_place::<T, W>(b, q))
        .collect();
    let mut out = vec![T::zero(); packed.len() * k * W];
    let fast = simd::avx2_fma();
    for (slot, &q) in packed.iter().enumerate() {
        let panel = &mut out[slot * k * W..(slot + 1) * k * W];
        let w = W.min(n - q * W);
        if fast && w == W && b.rs == 1 && avx2::transpose_panel::<T, W>(b, q, panel) {
            continue;
        }
        for l in 0..w {
            // One column of the panel at a time: a row of a transposed `B`, read in order.
            let j = q * W + l;
            for p in 0..k {
                panel[p * W + l] = b.data[p * b.rs + j * b.cs];
            }
        }
    }
    out
}

/// Every panel of `b`: in place where it can be read so, else from `packed`.
fn panels<'a, T: Scalar, const W: usize>(b: View<'a, T>, packed: &'a [T]) -> Vec<Panel<'a, T>> {
    let k = b.rows;
    let mut slot = 0;
    (0..b.cols.div_ceil(W))
        .map(|q| {
            if in_place::<T, W>(b, q) {
                let start = q * W;
                let end = (k - 1) * b.rs + start + W;
                Panel {
                    data: &b.data[start..end],
                    stride: b.rs,
                }
            } else {
                slot += 1;
                Panel {
                    data: &packed[(slot - 1) * k * W..slot * k * W],
                    stride: W,
                }
            }
        })
        .collect()
}

/// What every register block reads: `A`, the packed panels of `B`, and where the chunk
/// starts.
#[derive(Clone, Copy)]
struct Operands<'a, T> {
    accumulate: bool,
    a: View<'a, T>,
    /// The row of `A` of the chunk's first row.
    i0: usize,
    /// `B` by panels of `W` columns.
    panels: &'a [Panel<'a, T>],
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
    for (q, &panel) in ops.panels.iter().enumerate() {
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
    panel: Panel<'_, T>,
    k: usize,
    acc: &mut [[T; W]; R],
) {
    for p in 0..k {
        let at = p * panel.stride;
        let b: &[T; W] = panel.data[at..at + W].try_into().expect("W columns");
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
    use super::{Panel, View};
    use crate::Scalar;
    use std::any::TypeId;

    /// Runs the block for `f32` (W = 16) or `f64` (W = 8) and says whether it did.
    #[inline(always)]
    pub(super) fn panel<T: Scalar, const R: usize, const W: usize>(
        a: View<'_, T>,
        rows: &[usize; R],
        panel: Panel<'_, T>,
        k: usize,
        acc: &mut [[T; W]; R],
    ) -> bool {
        #[cfg(target_arch = "x86_64")]
        {
            let (pa, pb, out) = (a.data.as_ptr(), panel.data.as_ptr(), acc.as_mut_ptr());
            let stride = panel.stride;
            assert!(panel.data.len() >= (k - 1) * stride + W);
            if TypeId::of::<T>() == TypeId::of::<f32>() && W == 16 {
                // SAFETY: `T` is `f32` (same layout), the caller checked that AVX2 + FMA are
                // present, `gemm_nr` checked every `rows[r] + p * cs` against `a.data`, and
                // the panel holds rows `p * stride .. p * stride + W` for every `p < k`.
                unsafe { f32_block::<R>(pa.cast(), rows, a.cs, pb.cast(), stride, k, out.cast()) };
                return true;
            }
            if TypeId::of::<T>() == TypeId::of::<f64>() && W == 8 {
                // SAFETY: as above, for `f64`.
                unsafe { f64_block::<R>(pa.cast(), rows, a.cs, pb.cast(), stride, k, out.cast()) };
                return true;
            }
        }
        let _ = (a, rows, panel, k, acc);
        false
    }

    /// Panel `q` of a transposed `b` (`rs == 1`: column `j` of `B` is contiguous at
    /// `j * cs`) in 8 x 8 AVX transposes, for `f32` with `W == 16`; says whether it did.
    /// Moves bits only, so it gives the scalar packing's panel exactly.
    pub(super) fn transpose_panel<T: Scalar, const W: usize>(
        b: View<'_, T>,
        q: usize,
        panel: &mut [T],
    ) -> bool {
        #[cfg(target_arch = "x86_64")]
        if TypeId::of::<T>() == TypeId::of::<f32>() && W == 16 && b.rs == 1 {
            let k = b.rows;
            assert!((q + 1) * W <= b.cols && panel.len() == k * W);
            assert!((q * W + W - 1) * b.cs + k <= b.data.len());
            // SAFETY: `T` is `f32`; AVX2 is present (the caller's `avx2_fma`); the reads
            // `(q W + l) cs + p` for `l < 16`, `p < k` and the writes `p W + l` are in bounds
            // (asserted above).
            unsafe {
                transpose_f32(
                    b.data.as_ptr().cast(),
                    b.cs,
                    q * W,
                    k,
                    panel.as_mut_ptr().cast(),
                )
            };
            return true;
        }
        let _ = (b, q, panel);
        false
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn transpose_f32(src: *const f32, cs: usize, j0: usize, k: usize, out: *mut f32) {
        use std::arch::x86_64::*;
        let full = k / 8 * 8;
        for l0 in [0usize, 8] {
            for p0 in (0..full).step_by(8) {
                // SAFETY (whole body): the caller's bounds, see `transpose_panel`.
                let r: [__m256; 8] = std::array::from_fn(|t| unsafe {
                    _mm256_loadu_ps(src.add((j0 + l0 + t) * cs + p0))
                });
                let t0 = _mm256_unpacklo_ps(r[0], r[1]);
                let t1 = _mm256_unpackhi_ps(r[0], r[1]);
                let t2 = _mm256_unpacklo_ps(r[2], r[3]);
                let t3 = _mm256_unpackhi_ps(r[2], r[3]);
                let t4 = _mm256_unpacklo_ps(r[4], r[5]);
                let t5 = _mm256_unpackhi_ps(r[4], r[5]);
                let t6 = _mm256_unpacklo_ps(r[6], r[7]);
                let t7 = _mm256_unpackhi_ps(r[6], r[7]);
                let u0 = _mm256_shuffle_ps::<0x44>(t0, t2);
                let u1 = _mm256_shuffle_ps::<0xEE>(t0, t2);
                let u2 = _mm256_shuffle_ps::<0x44>(t1, t3);
                let u3 = _mm256_shuffle_ps::<0xEE>(t1, t3);
                let u4 = _mm256_shuffle_ps::<0x44>(t4, t6);
                let u5 = _mm256_shuffle_ps::<0xEE>(t4, t6);
                let u6 = _mm256_shuffle_ps::<0x44>(t5, t7);
                let u7 = _mm256_shuffle_ps::<0xEE>(t5, t7);
                let rows = [
                    _mm256_permute2f128_ps::<0x20>(u0, u4),
                    _mm256_permute2f128_ps::<0x20>(u1, u5),
                    _mm256_permute2f128_ps::<0x20>(u2, u6),
                    _mm256_permute2f128_ps::<0x20>(u3, u7),
                    _mm256_permute2f128_ps::<0x31>(u0, u4),
                    _mm256_permute2f128_ps::<0x31>(u1, u5),
                    _mm256_permute2f128_ps::<0x31>(u2, u6),
                    _mm256_permute2f128_ps::<0x31>(u3, u7),
                ];
                for (t, v) in rows.iter().enumerate() {
                    unsafe { _mm256_storeu_ps(out.add((p0 + t) * 16 + l0), *v) };
                }
            }
        }
        for p in full..k {
            for l in 0..16 {
                unsafe { *out.add(p * 16 + l) = *src.add((j0 + l) * cs + p) };
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn f32_block<const R: usize>(
        a: *const f32,
        rows: &[usize; R],
        cs: usize,
        panel: *const f32,
        stride: usize,
        k: usize,
        out: *mut [f32; 16],
    ) {
        use std::arch::x86_64::*;
        let mut acc = [[_mm256_setzero_ps(); 2]; R];
        for p in 0..k {
            // SAFETY (whole body): the caller's bounds, see `panel`.
            let (b0, b1) = unsafe {
                (
                    _mm256_loadu_ps(panel.add(p * stride)),
                    _mm256_loadu_ps(panel.add(p * stride + 8)),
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
        stride: usize,
        k: usize,
        out: *mut [f64; 8],
    ) {
        use std::arch::x86_64::*;
        let mut acc = [[_mm256_setzero_pd(); 2]; R];
        for p in 0..k {
            // SAFETY (whole body): the caller's bounds, see `panel`.
            let (b0, b1) = unsafe {
                (
                    _mm256_loadu_pd(panel.add(p * stride)),
                    _mm256_loadu_pd(panel.add(p * stride + 4)),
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
