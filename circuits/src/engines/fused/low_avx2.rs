//! AVX2 + FMA forms of the amplitude layout's low cores ([`super::amplitude_passes`]'s
//! `rot_low` and `back_low`: a 2x2 on tile bit 0, 1 or 2, and its backward step), in `f32`
//! and `f64`, with the portable cores' operations in their order and their lanes, so both
//! give the same bits.
//!
//! Why by hand: the portable core picks each lane's pair out of an octet with fixed index
//! patterns (`l & !2^Q`, `l | 2^Q`), which LLVM built element by element (`vinsertps`)
//! instead of as one shuffle, and the low sweeps stayed about 5x slower per pair than those on
//! bit 3 and up (measured 2026-12-24, AMD EPYC, f32 on a 2^15-amplitude tile: 1.07-1.13
//! against 0.16-0.24 ns a pair). Here each pick is one `vmovsldup`/`vpermilps`/`vperm2f128`
//! -class shuffle (0.32-0.35 ns a pair; docs/performance.md, "The low cores").

use qsac_autodiff::Scalar;
use std::any::TypeId;
use std::arch::x86_64::*;

/// Lanes per octet, as [`super::amplitude_passes::OCTET`].
const OCTET: usize = 8;

/// The element type of the AVX2 forms below.
enum Elem {
    F32,
    F64,
}

/// Which AVX2 form runs for `T`: `None` where AVX2 + FMA may not run on this thread (or are
/// absent) or `T` is neither `f32` nor `f64`, and the caller takes the portable core.
#[inline(always)]
fn avx2_elem<T: Scalar>() -> Option<Elem> {
    if !qsac_autodiff::simd::avx2_fma() {
        return None;
    }
    if TypeId::of::<T>() == TypeId::of::<f32>() {
        Some(Elem::F32)
    } else if TypeId::of::<T>() == TypeId::of::<f64>() {
        Some(Elem::F64)
    } else {
        None
    }
}

/// `M` on the pairs of tile bit `Q < 3` of `re`, `im` (lengths a multiple of [`OCTET`]), with
/// `c` the lanes' coefficients `[first re, first im, second re, second im]` (the portable
/// core's `low_coefs`); `false` (nothing done) where AVX2 + FMA may not run or `T` is neither
/// `f32` nor `f64`.
#[inline(always)]
pub(super) fn rot_low<T: Scalar, const Q: usize>(
    re: &mut [T],
    im: &mut [T],
    c: &[[T; OCTET]; 4],
) -> bool {
    let Some(elem) = avx2_elem::<T>() else {
        return false;
    };
    let n = re.len();
    assert!(im.len() == n && n.is_multiple_of(OCTET), "whole octets");
    let (re, im, c) = (re.as_mut_ptr(), im.as_mut_ptr(), c.as_ptr());
    // SAFETY: `T` is the element type `elem` names (same layout), AVX2 + FMA are present
    // (`avx2_elem`), and both buffers hold `n` elements, a multiple of 8.
    match elem {
        Elem::F32 => unsafe { rot_low_f32::<Q>(re.cast(), im.cast(), n, c.cast()) },
        Elem::F64 => unsafe { rot_low_f64::<Q>(re.cast(), im.cast(), n, c.cast()) },
    }
    true
}

/// One lane row of the 2x2: `row_dot((p0, p1), (q0, q1), (fr, fi), (sr, si))` in its order,
/// `fma(p0, x.0, fma(-p1, x.1, fma(q0, y.0, -(q1 * y.1))))` and `fma(p0, x.1, fma(p1, x.0,
/// fma(q0, y.1, q1 * y.0)))`; negating an operand or a product is exact, so `fmsub` and
/// `fnmadd` give the same bits.
macro_rules! row {
    ($mul:ident, $fmadd:ident, $fmsub:ident, $fnmadd:ident, $c:expr, $f:expr, $s:expr) => {{
        let ([p0, p1, q0, q1], (fr, fi), (sr, si)) = ($c, $f, $s);
        let re = $fmadd(p0, fr, $fnmadd(p1, fi, $fmsub(q0, sr, $mul(q1, si))));
        let im = $fmadd(p0, fi, $fmadd(p1, fr, $fmadd(q0, si, $mul(q1, sr))));
        (re, im)
    }};
}

/// Each lane's pair in an `f32` octet on bit `Q`: (first amplitude, second).
#[inline]
#[target_feature(enable = "avx2,fma")]
fn pick_f32<const Q: usize>(x: __m256) -> (__m256, __m256) {
    match Q {
        0 => (_mm256_moveldup_ps(x), _mm256_movehdup_ps(x)),
        1 => (_mm256_permute_ps::<0x44>(x), _mm256_permute_ps::<0xEE>(x)),
        _ => (
            _mm256_permute2f128_ps::<0x00>(x, x),
            _mm256_permute2f128_ps::<0x11>(x, x),
        ),
    }
}

#[target_feature(enable = "avx2,fma")]
unsafe fn rot_low_f32<const Q: usize>(re: *mut f32, im: *mut f32, n: usize, c: *const f32) {
    let c = [0, 1, 2, 3].map(|k| unsafe { _mm256_loadu_ps(c.add(k * OCTET)) });
    for o in (0..n).step_by(OCTET) {
        unsafe {
            let (xr, xi) = (_mm256_loadu_ps(re.add(o)), _mm256_loadu_ps(im.add(o)));
            let ((fr, sr), (fi, si)) = (pick_f32::<Q>(xr), pick_f32::<Q>(xi));
            let (yr, yi) = row!(
                _mm256_mul_ps,
                _mm256_fmadd_ps,
                _mm256_fmsub_ps,
                _mm256_fnmadd_ps,
                c,
                (fr, fi),
                (sr, si)
            );
            _mm256_storeu_ps(re.add(o), yr);
            _mm256_storeu_ps(im.add(o), yi);
        }
    }
}

/// Each lane's pair in the halves `(a, b)` of an `f64` octet on bit `Q`: per half, (first
/// amplitude, second).
#[inline]
#[target_feature(enable = "avx2,fma")]
fn pick_f64<const Q: usize>(a: __m256d, b: __m256d) -> [(__m256d, __m256d); 2] {
    match Q {
        0 => [a, b].map(|x| (_mm256_movedup_pd(x), _mm256_unpackhi_pd(x, x))),
        1 => [a, b].map(|x| {
            (
                _mm256_permute2f128_pd::<0x00>(x, x),
                _mm256_permute2f128_pd::<0x11>(x, x),
            )
        }),
        // Bit 2 is the half: every lane's pair is (a, b) at its place.
        _ => [(a, b), (a, b)],
    }
}

#[target_feature(enable = "avx2,fma")]
unsafe fn rot_low_f64<const Q: usize>(re: *mut f64, im: *mut f64, n: usize, c: *const f64) {
    let half = |k: usize, h: usize| unsafe { _mm256_loadu_pd(c.add(k * OCTET + 4 * h)) };
    let c = [0, 1].map(|h| [0, 1, 2, 3].map(|k| half(k, h)));
    for o in (0..n).step_by(OCTET) {
        unsafe {
            let (ra, rb) = (_mm256_loadu_pd(re.add(o)), _mm256_loadu_pd(re.add(o + 4)));
            let (ia, ib) = (_mm256_loadu_pd(im.add(o)), _mm256_loadu_pd(im.add(o + 4)));
            let (r, i) = (pick_f64::<Q>(ra, rb), pick_f64::<Q>(ia, ib));
            for h in 0..2 {
                let (yr, yi) = row!(
                    _mm256_mul_pd,
                    _mm256_fmadd_pd,
                    _mm256_fmsub_pd,
                    _mm256_fnmadd_pd,
                    c[h],
                    (r[h].0, i[h].0),
                    (r[h].1, i[h].1)
                );
                _mm256_storeu_pd(re.add(o + 4 * h), yr);
                _mm256_storeu_pd(im.add(o + 4 * h), yi);
            }
        }
    }
}

/// One lane's anti-Hermitian terms ([`super::lane_passes::anti_terms`] in its order) from ψ's
/// pair `(x0, x1)` and λ's `(y0, y1)`, each `(re, im)`, added to `a = [u, v, p, q]`.
macro_rules! anti {
    ($fmadd:ident, $fnmadd:ident, $a:expr, $x0:expr, $x1:expr, $y0:expr, $y1:expr) => {{
        let [u, v, p, q] = $a;
        let ((x0r, x0i), (x1r, x1i), (y0r, y0i), (y1r, y1i)) = ($x0, $x1, $y0, $y1);
        [
            $fmadd(x0i, y0r, $fnmadd(x0r, y0i, u)),
            $fmadd(x1i, y1r, $fnmadd(x1r, y1i, v)),
            $fmadd(
                x0r,
                y1r,
                $fmadd(x0i, y1i, $fnmadd(x1r, y0r, $fnmadd(x1i, y0i, p))),
            ),
            $fmadd(
                x0i,
                y1r,
                $fnmadd(x0r, y1i, $fmadd(x1i, y0r, $fnmadd(x1r, y0i, q))),
            ),
        ]
    }};
}

/// The backward step of [`rot_low`] (`c`: `D`'s lane coefficients) on `[ψ re, ψ im, λ re,
/// λ im]`, each lane's anti-Hermitian terms added to `acc` (`[u, v, p, q]` by lane) before
/// `D` runs; `false` (nothing done) as for [`rot_low`].
#[inline(always)]
pub(super) fn back_low<T: Scalar, const Q: usize>(
    bufs: [&mut [T]; 4],
    c: &[[T; OCTET]; 4],
    acc: &mut [[T; OCTET]; 4],
) -> bool {
    let Some(elem) = avx2_elem::<T>() else {
        return false;
    };
    let n = bufs[0].len();
    assert!(
        bufs.iter().all(|b| b.len() == n) && n.is_multiple_of(OCTET),
        "whole octets"
    );
    let b = bufs.map(|b| b.as_mut_ptr());
    let (c, acc) = (c.as_ptr(), acc.as_mut_ptr());
    // SAFETY: `T` is the element type `elem` names (same layout), AVX2 + FMA are present
    // (`avx2_elem`), the four buffers hold `n` elements, a multiple of 8, and `c`, `acc` 4 x 8.
    match elem {
        Elem::F32 => unsafe { back_low_f32::<Q>(b.map(|p| p.cast()), n, c.cast(), acc.cast()) },
        Elem::F64 => unsafe { back_low_f64::<Q>(b.map(|p| p.cast()), n, c.cast(), acc.cast()) },
    }
    true
}

#[target_feature(enable = "avx2,fma")]
unsafe fn back_low_f32<const Q: usize>(b: [*mut f32; 4], n: usize, c: *const f32, acc: *mut f32) {
    let c = [0, 1, 2, 3].map(|k| unsafe { _mm256_loadu_ps(c.add(k * OCTET)) });
    let mut a = [0, 1, 2, 3].map(|k| unsafe { _mm256_loadu_ps(acc.add(k * OCTET)) });
    let [pr, pi, lr, li] = b;
    for o in (0..n).step_by(OCTET) {
        unsafe {
            let (xr, xi) = (
                pick_f32::<Q>(_mm256_loadu_ps(pr.add(o))),
                pick_f32::<Q>(_mm256_loadu_ps(pi.add(o))),
            );
            let (yr, yi) = (
                pick_f32::<Q>(_mm256_loadu_ps(lr.add(o))),
                pick_f32::<Q>(_mm256_loadu_ps(li.add(o))),
            );
            a = anti!(
                _mm256_fmadd_ps,
                _mm256_fnmadd_ps,
                a,
                (xr.0, xi.0),
                (xr.1, xi.1),
                (yr.0, yi.0),
                (yr.1, yi.1)
            );
            for (pair, (re, im)) in [((xr, xi), (pr, pi)), ((yr, yi), (lr, li))] {
                let ((r, i), (re, im)) = (pair, (re, im));
                let (zr, zi) = row!(
                    _mm256_mul_ps,
                    _mm256_fmadd_ps,
                    _mm256_fmsub_ps,
                    _mm256_fnmadd_ps,
                    c,
                    (r.0, i.0),
                    (r.1, i.1)
                );
                _mm256_storeu_ps(re.add(o), zr);
                _mm256_storeu_ps(im.add(o), zi);
            }
        }
    }
    for (k, v) in a.into_iter().enumerate() {
        unsafe { _mm256_storeu_ps(acc.add(k * OCTET), v) };
    }
}

#[target_feature(enable = "avx2,fma")]
unsafe fn back_low_f64<const Q: usize>(b: [*mut f64; 4], n: usize, c: *const f64, acc: *mut f64) {
    let half =
        |p: *const f64, k: usize, h: usize| unsafe { _mm256_loadu_pd(p.add(k * OCTET + 4 * h)) };
    let c = [0, 1].map(|h| [0, 1, 2, 3].map(|k| half(c, k, h)));
    let mut a = [0, 1].map(|h| [0, 1, 2, 3].map(|k| half(acc, k, h)));
    let [pr, pi, lr, li] = b;
    for o in (0..n).step_by(OCTET) {
        unsafe {
            let ld = |p: *mut f64| (_mm256_loadu_pd(p.add(o)), _mm256_loadu_pd(p.add(o + 4)));
            let [xr, xi, yr, yi] = [pr, pi, lr, li].map(|p| {
                let (lo, hi) = ld(p);
                pick_f64::<Q>(lo, hi)
            });
            for h in 0..2 {
                a[h] = anti!(
                    _mm256_fmadd_pd,
                    _mm256_fnmadd_pd,
                    a[h],
                    (xr[h].0, xi[h].0),
                    (xr[h].1, xi[h].1),
                    (yr[h].0, yi[h].0),
                    (yr[h].1, yi[h].1)
                );
            }
            for ((r, i), (re, im)) in [((xr, xi), (pr, pi)), ((yr, yi), (lr, li))] {
                for h in 0..2 {
                    let (zr, zi) = row!(
                        _mm256_mul_pd,
                        _mm256_fmadd_pd,
                        _mm256_fmsub_pd,
                        _mm256_fnmadd_pd,
                        c[h],
                        (r[h].0, i[h].0),
                        (r[h].1, i[h].1)
                    );
                    _mm256_storeu_pd(re.add(o + 4 * h), zr);
                    _mm256_storeu_pd(im.add(o + 4 * h), zi);
                }
            }
        }
    }
    for (h, ah) in a.into_iter().enumerate() {
        for (k, v) in ah.into_iter().enumerate() {
            unsafe { _mm256_storeu_pd(acc.add(k * OCTET + 4 * h), v) };
        }
    }
}

/// A CNOT with control bit `QC < 3` and target bit `qt >= 3` on `v` (amplitudes of one
/// buffer): the octets `2^qt` apart exchange the amplitudes whose bit `QC` is set, one
/// `vblendps`/`vblendpd` each way; `false` (nothing done) as for [`rot_low`]. A swap moves
/// values without arithmetic, so any form gives the same bits. The portable form's
/// per-element selects were the slowest CNOTs of a pass (0.33-0.45 ns a pair for bit 0
/// against about 0.1, measured 2026-12-24, AMD EPYC, f32).
#[inline(always)]
pub(super) fn blend_octets<T: Scalar, const QC: usize>(v: &mut [T], qt: usize) -> bool {
    let Some(elem) = avx2_elem::<T>() else {
        return false;
    };
    let half = 1usize << qt;
    assert!(
        half >= OCTET && v.len().is_multiple_of(2 * half),
        "whole runs of octets"
    );
    let (n, v) = (v.len(), v.as_mut_ptr());
    // SAFETY: `T` is the element type `elem` names (same layout), AVX2 is present
    // (`avx2_elem`), and every index below is under `n` (runs of `2 half` elements, `half` a
    // multiple of 8).
    match elem {
        Elem::F32 => unsafe { blend_f32::<QC>(v.cast(), n, half) },
        Elem::F64 => unsafe { blend_f64::<QC>(v.cast(), n, half) },
    }
    true
}

#[target_feature(enable = "avx2,fma")]
unsafe fn blend_f32<const QC: usize>(v: *mut f32, n: usize, half: usize) {
    for run in (0..n).step_by(2 * half) {
        for o in (run..run + half).step_by(OCTET) {
            unsafe {
                let (a, b) = (_mm256_loadu_ps(v.add(o)), _mm256_loadu_ps(v.add(o + half)));
                let (a2, b2) = match QC {
                    0 => (_mm256_blend_ps::<0xAA>(a, b), _mm256_blend_ps::<0xAA>(b, a)),
                    1 => (_mm256_blend_ps::<0xCC>(a, b), _mm256_blend_ps::<0xCC>(b, a)),
                    _ => (_mm256_blend_ps::<0xF0>(a, b), _mm256_blend_ps::<0xF0>(b, a)),
                };
                _mm256_storeu_ps(v.add(o), a2);
                _mm256_storeu_ps(v.add(o + half), b2);
            }
        }
    }
}

#[target_feature(enable = "avx2,fma")]
unsafe fn blend_f64<const QC: usize>(v: *mut f64, n: usize, half: usize) {
    for run in (0..n).step_by(2 * half) {
        for o in (run..run + half).step_by(4) {
            unsafe {
                let (a, b) = (_mm256_loadu_pd(v.add(o)), _mm256_loadu_pd(v.add(o + half)));
                let (a2, b2) = match QC {
                    0 => (_mm256_blend_pd::<0xA>(a, b), _mm256_blend_pd::<0xA>(b, a)),
                    1 => (_mm256_blend_pd::<0xC>(a, b), _mm256_blend_pd::<0xC>(b, a)),
                    // Bit 2 is the upper half of each octet: those halves change places.
                    _ if (o - run) & 4 == 4 => (b, a),
                    _ => (a, b),
                };
                _mm256_storeu_pd(v.add(o), a2);
                _mm256_storeu_pd(v.add(o + half), b2);
            }
        }
    }
}
