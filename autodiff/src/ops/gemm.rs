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
use std::cell::RefCell;
use std::mem::MaybeUninit;

/// Rows of `C` per register block.
const MR: usize = 6;
/// Columns of `C` per register block (two AVX2 vectors of `f32`).
const NR: usize = 16;
/// Bytes of `A` rows one group of row blocks reads across all panels (see [`rows`]). A
/// fixed number, not the machine's cache size: it orders the loops, never the sums.
const GROUP_BYTES: usize = 128 << 10;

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
    if n == 1 && m > 1 {
        // A single column of `C` (a critic's head) would fill one lane of each `W`-wide
        // panel. `C^T = B^T A^T` has the same memory (1 x m row-major is m x 1 row-major)
        // and the same bits: each output is the same chain of products, `b a = a b` exactly.
        return gemm_nr::<T, W>(dst, accumulate, b.transpose(), a.transpose(), threads);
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
    // One register block of rows reads each panel once: packing would cost as much as the
    // product. More rows read each panel many times, and then it pays to have it contiguous:
    // a row-major panel in place is `k` lines a row stride apart, and strides of 1 KiB (256
    // f32 columns) put them all in 4 of L1's 64 sets, so the panel thrashed the cache.
    let packing = Packing::of::<T, W>(b, m > MR);
    with_scratch::<T, _>(packing.count * k * W, |spare| {
        let panels = Panels {
            b,
            packed: pack_panels::<T, W>(b, packing, spare),
            first_packed: packing.first,
        };
        let ops = Operands {
            accumulate,
            a,
            i0: 0,
            panels,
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
    });
}

/// `W` columns of `B` over all of `k`: row `p` is `data[p * stride..p * stride + W]`.
#[derive(Clone, Copy, Debug)]
struct Panel<'a, T> {
    data: &'a [T],
    stride: usize,
}

/// Which panels of `B` are packed: panels `first..first + count`, the rest read in place.
#[derive(Clone, Copy, Debug)]
struct Packing {
    first: usize,
    count: usize,
}

impl Packing {
    /// One register block of rows (`many_rows` false) reads each panel once, and packing
    /// would cost as much as the product: a row-major `B` is then read in place, all but its
    /// ragged last panel. More rows read each panel many times, and then it pays to have it
    /// contiguous: a row-major panel in place is `k` lines a row stride apart, and strides of
    /// 1 KiB (256 f32 columns) put them all in 4 of L1's 64 sets. A transposed `B` is always
    /// packed (its panels' rows are not contiguous).
    fn of<T, const W: usize>(b: View<'_, T>, many_rows: bool) -> Packing {
        let panels = b.cols.div_ceil(W);
        if many_rows || b.cs != 1 {
            Packing {
                first: 0,
                count: panels,
            }
        } else {
            let ragged = usize::from(!b.cols.is_multiple_of(W));
            Packing {
                first: panels - ragged,
                count: ragged,
            }
        }
    }
}

/// Packs the panels `packing` names into `spare` (`count * k * W` elements), each `k x W`
/// row-major and zero-padded: the ragged columns then run through the same kernel, their
/// padding lanes computed and dropped. Returns the packed panels, initialised.
fn pack_panels<'s, T: Scalar, const W: usize>(
    b: View<'_, T>,
    packing: Packing,
    spare: &'s mut [MaybeUninit<T>],
) -> &'s [T] {
    let (k, n) = (b.rows, b.cols);
    let len = packing.count * k * W;
    let spare = &mut spare[..len];
    let fast = simd::avx2_fma();
    // Every element is written (the padding lanes as zeros), so the buffer is never zeroed
    // first: that memset was 4% of a `sac_270k` update.
    for slot in 0..packing.count {
        let q = packing.first + slot;
        let panel = &mut spare[slot * k * W..(slot + 1) * k * W];
        let w = W.min(n - q * W);
        if fast && w == W && b.rs == 1 && avx2::transpose_panel::<T, W>(b, q, panel) {
            continue;
        }
        for p in 0..k {
            let row = &mut panel[p * W..(p + 1) * W];
            if b.cs == 1 && w == W {
                // A full panel of a row-major `B`: a contiguous run of a row of `B`.
                let from = p * b.rs + q * W;
                let src = &b.data[from..from + W];
                // SAFETY: `src` and `row` are `W` elements each, in distinct buffers; the
                // constant length lets the copy compile to a few vector moves.
                unsafe {
                    std::ptr::copy_nonoverlapping(src.as_ptr(), row.as_mut_ptr().cast::<T>(), W)
                };
            } else {
                for (l, o) in row.iter_mut().enumerate() {
                    let j = q * W + l;
                    o.write(if l < w {
                        b.data[p * b.rs + j * b.cs]
                    } else {
                        T::zero()
                    });
                }
            }
        }
    }
    // SAFETY: the loop above initialised all `len` elements: each panel is `k` rows of `W`,
    // and every row is written whole (by the transposes, the copy or the lane loop).
    unsafe { std::slice::from_raw_parts(spare.as_ptr().cast::<T>(), len) }
}

/// Every panel of `b`: in place before `first_packed`, else from `packed`.
#[derive(Clone, Copy)]
struct Panels<'a, T> {
    b: View<'a, T>,
    packed: &'a [T],
    first_packed: usize,
}

impl<'a, T: Scalar> Panels<'a, T> {
    fn count<const W: usize>(&self) -> usize {
        self.b.cols.div_ceil(W)
    }

    fn get<const W: usize>(&self, q: usize) -> Panel<'a, T> {
        let (b, k) = (self.b, self.b.rows);
        if q < self.first_packed {
            let start = q * W;
            let end = (k - 1) * b.rs + start + W;
            Panel {
                data: &b.data[start..end],
                stride: b.rs,
            }
        } else {
            let slot = q - self.first_packed;
            Panel {
                data: &self.packed[slot * k * W..(slot + 1) * k * W],
                stride: W,
            }
        }
    }
}

thread_local! {
    /// Each thread's packing buffer, kept between products (allocating it per product was
    /// a tenth of a small network's update), as 8-byte words for either precision.
    static SCRATCH: RefCell<Vec<MaybeUninit<u64>>> = const { RefCell::new(Vec::new()) };
}

/// Runs `f` on `len` uninitialised elements of `T`: the thread's buffer, or a fresh one
/// when that is already in use (a product that rayon runs while this thread waits).
fn with_scratch<T: Scalar, R>(len: usize, f: impl FnOnce(&mut [MaybeUninit<T>]) -> R) -> R {
    const { assert!(std::mem::size_of::<T>() <= 8 && 8 % std::mem::align_of::<T>() == 0) };
    let words = (len * std::mem::size_of::<T>()).div_ceil(8);
    let run = |buf: &mut Vec<MaybeUninit<u64>>| {
        if buf.len() < words {
            buf.resize(words, MaybeUninit::uninit());
        }
        // SAFETY: the buffer holds `words * 8 >= len * size_of::<T>()` bytes, aligned to 8
        // (a multiple of `T`'s alignment, asserted above); `MaybeUninit<T>` asks nothing of
        // their contents, and the exclusive borrow of `buf` covers the slice's lifetime.
        let elems = unsafe { std::slice::from_raw_parts_mut(buf.as_mut_ptr().cast(), len) };
        f(elems)
    };
    SCRATCH.with(|cell| match cell.try_borrow_mut() {
        Ok(mut buf) => run(&mut buf),
        Err(_) => run(&mut Vec::new()),
    })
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
    panels: Panels<'a, T>,
    n: usize,
    k: usize,
}

/// A chunk of whole rows of `C` in register blocks of `MR` rows; a ragged end of `MR + r`
/// rows goes in two blocks of about half that. A block of fewer than 4 rows holds too few
/// independent accumulator chains to hide the FMA latency (1 row runs at a quarter of the
/// 6-row block's rate), and batch 32 leaves 2 rows over. Within a group of row blocks the
/// panels are the outer loop, so that one panel stays in L1 while the group's blocks read it.
/// Neither the block nor the order changes an output's bits: each is one chain, computed
/// whole where it lands.
fn rows<T: Scalar, const W: usize>(dst: &mut [T], ops: &Operands<'_, T>, fast: bool) {
    let m = dst.len() / ops.n;
    let (full, rest) = if m.is_multiple_of(MR) || m < MR {
        (m / MR, m % MR)
    } else {
        (m / MR - 1, MR + m % MR)
    };
    // `rest` rows (at most 2 MR - 1 = 11) as blocks of at most MR: 7 = 4 + 3, 8 = 4 + 4, ...
    let split = if rest > MR { rest.div_ceil(2) } else { rest };
    let tail = [(full * MR, split), (full * MR + split, rest - split)];
    let panels = ops.panels.count::<W>();
    // The full blocks go in groups whose rows of `A` fit in a quarter of a typical 512 KiB
    // L2 (the sibling hyperthread and `B` share it): a group reads every panel, and without
    // groups a 256 x 256 `A` was streamed from L3 once per panel when the cache was shared.
    let per_group = ((GROUP_BYTES / (ops.k * std::mem::size_of::<T>())) / MR).max(1);
    for first in (0..full).step_by(per_group) {
        for q in 0..panels {
            for b in first..(first + per_group).min(full) {
                block::<T, MR, W>(dst, ops, b * MR, q, fast);
            }
        }
    }
    for q in 0..panels {
        for &(i, r) in tail.iter().filter(|&&(_, r)| r > 0) {
            match r {
                1 => block::<T, 1, W>(dst, ops, i, q, fast),
                2 => block::<T, 2, W>(dst, ops, i, q, fast),
                3 => block::<T, 3, W>(dst, ops, i, q, fast),
                4 => block::<T, 4, W>(dst, ops, i, q, fast),
                5 => block::<T, 5, W>(dst, ops, i, q, fast),
                _ => block::<T, MR, W>(dst, ops, i, q, fast),
            }
        }
    }
}

/// `R` rows of `C` from chunk row `i` by panel `q`'s `W` columns.
#[inline(always)]
fn block<T: Scalar, const R: usize, const W: usize>(
    dst: &mut [T],
    ops: &Operands<'_, T>,
    i: usize,
    q: usize,
    fast: bool,
) {
    let (n, k) = (ops.n, ops.k);
    let a = ops.a;
    let rows: [usize; R] = std::array::from_fn(|r| (ops.i0 + i + r) * a.rs);
    let panel = ops.panels.get::<W>(q);
    let j = q * W;
    let w = W.min(n - j);
    if fast && w == W {
        // A full panel: the AVX2 block stores (or adds) its accumulators straight into `C`.
        let at = i * n + j;
        assert!(at + (R - 1) * n + W <= dst.len());
        let out = avx2::Out {
            ptr: dst[at..].as_mut_ptr(),
            ld: n,
            add: ops.accumulate,
        };
        if avx2::panel::<T, R, W>(a, &rows, panel, k, out) {
            return;
        }
    }
    let mut acc = [[T::zero(); W]; R];
    let scratch = avx2::Out {
        ptr: acc.as_mut_ptr().cast::<T>(),
        ld: W,
        add: false,
    };
    if !(fast && avx2::panel::<T, R, W>(a, &rows, panel, k, scratch)) {
        panel_scalar(a, &rows, panel, k, &mut acc);
    }
    for (r, acc_row) in acc.iter().enumerate() {
        let at = (i + r) * n + j;
        let out = &mut dst[at..at + w];
        if ops.accumulate {
            for (o, &v) in out.iter_mut().zip(acc_row) {
                *o += v;
            }
        } else {
            out.copy_from_slice(&acc_row[..w]);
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
    use std::mem::MaybeUninit;

    /// Where a block's `R x W` results go: row `r` at `ptr + r * ld`, stored, or added to
    /// what is there (`c + acc`, the defining order's last step).
    #[derive(Clone, Copy)]
    pub(super) struct Out<T> {
        pub(super) ptr: *mut T,
        pub(super) ld: usize,
        pub(super) add: bool,
    }

    impl<T> Out<T> {
        /// The same place, as another element type of the same layout.
        fn cast<U>(self) -> Out<U> {
            Out {
                ptr: self.ptr.cast(),
                ld: self.ld,
                add: self.add,
            }
        }
    }

    /// Runs the block for `f32` (W = 16) or `f64` (W = 8) and says whether it did. The
    /// caller guarantees `R` rows of `W` writable elements at `out` (asserted by `block`).
    #[inline(always)]
    pub(super) fn panel<T: Scalar, const R: usize, const W: usize>(
        a: View<'_, T>,
        rows: &[usize; R],
        panel: Panel<'_, T>,
        k: usize,
        out: Out<T>,
    ) -> bool {
        #[cfg(target_arch = "x86_64")]
        {
            let (pa, pb) = (a.data.as_ptr(), panel.data.as_ptr());
            let stride = panel.stride;
            assert!(panel.data.len() >= (k - 1) * stride + W);
            if TypeId::of::<T>() == TypeId::of::<f32>() && W == 16 {
                // SAFETY: `T` is `f32` (same layout), the caller checked that AVX2 + FMA are
                // present, `gemm_nr` checked every `rows[r] + p * cs` against `a.data`, the
                // panel holds rows `p * stride .. p * stride + W` for every `p < k`, and
                // `out` holds `R` rows of `W` (the caller's guarantee).
                unsafe { f32_block::<R>(pa.cast(), rows, a.cs, pb.cast(), stride, k, out.cast()) };
                return true;
            }
            if TypeId::of::<T>() == TypeId::of::<f64>() && W == 8 {
                // SAFETY: as above, for `f64`.
                unsafe { f64_block::<R>(pa.cast(), rows, a.cs, pb.cast(), stride, k, out.cast()) };
                return true;
            }
        }
        let _ = (a, rows, panel, k, out);
        false
    }

    /// Panel `q` of a transposed `b` (`rs == 1`: column `j` of `B` is contiguous at
    /// `j * cs`) in 8 x 8 AVX transposes, for `f32` with `W == 16`; says whether it did.
    /// Moves bits only, so it gives the scalar packing's panel exactly.
    pub(super) fn transpose_panel<T: Scalar, const W: usize>(
        b: View<'_, T>,
        q: usize,
        panel: &mut [MaybeUninit<T>],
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
        out: Out<f32>,
    ) {
        let Out { ptr: out, ld, add } = out;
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
                let o = out.add(r * ld);
                let (v0, v1) = if add {
                    (
                        _mm256_add_ps(_mm256_loadu_ps(o), v[0]),
                        _mm256_add_ps(_mm256_loadu_ps(o.add(8)), v[1]),
                    )
                } else {
                    (v[0], v[1])
                };
                _mm256_storeu_ps(o, v0);
                _mm256_storeu_ps(o.add(8), v1);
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
        out: Out<f64>,
    ) {
        let Out { ptr: out, ld, add } = out;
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
                let o = out.add(r * ld);
                let (v0, v1) = if add {
                    (
                        _mm256_add_pd(_mm256_loadu_pd(o), v[0]),
                        _mm256_add_pd(_mm256_loadu_pd(o.add(4)), v[1]),
                    )
                } else {
                    (v[0], v[1])
                };
                _mm256_storeu_pd(o, v0);
                _mm256_storeu_pd(o.add(4), v1);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simd::{SimdLevel, with_level};
    use rand::{RngExt, SeedableRng};

    fn random<T: Scalar>(len: usize, seed: u64) -> Vec<T> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..len)
            .map(|_| <T as Scalar>::from_f64(rng.random_range(-1.0f64..1.0)))
            .collect()
    }

    /// The defining order, element by element.
    fn reference<T: Scalar>(c: &mut [T], acc: bool, a: View<'_, T>, b: View<'_, T>) {
        let n = b.cols;
        for i in 0..a.rows {
            for j in 0..n {
                let mut s = T::zero();
                for p in 0..a.cols {
                    s = a.at(i, p).mul_add(b.at(p, j), s);
                }
                c[i * n + j] = if acc { c[i * n + j] + s } else { s };
            }
        }
    }

    fn bits<T: Scalar>(x: &[T]) -> Vec<u64> {
        x.iter().map(|&v| Scalar::to_f64(v).to_bits()).collect()
    }

    #[test]
    fn every_level_split_and_layout_gives_the_defining_bits() {
        defining_bits::<f32>();
        defining_bits::<f64>();
    }

    fn defining_bits<T: Scalar>() {
        // Every ragged row count (m mod 6 = 0..5, with and without a full block before it),
        // ragged columns, k = 0 and k = 1.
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
            (8, 16, 3),
            (9, 5, 12),
            (10, 24, 7),
            (11, 9, 2),
            (34, 64, 64),
            (35, 17, 33),
            (36, 3, 1),
            (40, 1, 9),
            (7, 1, 1),
            (200, 21, 300),
        ];
        for (s, &(m, n, k)) in shapes.iter().enumerate() {
            let seed = 10 * s as u64;
            let (a, b, c0) = (
                random::<T>(m * k, seed),
                random::<T>(k * n, seed + 1),
                random::<T>(m * n, seed + 2),
            );
            let at = random::<T>(m * k, seed + 3); // stored k x m
            let bt = random::<T>(k * n, seed + 4); // stored n x k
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
