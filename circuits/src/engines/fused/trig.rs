//! `(sin x, cos x)` over lanes: in `f32` a branch-free polynomial ([`sin_cos_f32`]) that
//! vectorises inside `pulp` dispatch, elsewhere libm. The per-sample rotation blocks take
//! their matrices from it.

use qsac_autodiff::Scalar;

/// `(sin x, cos x)` of every lane into `(sn, cs)` (resized to `x`): in `f32` [`sin_cos_f32`],
/// branch-free so that the loop vectorises inside dispatch (measured: a libm call per lane had
/// cost a third of a training update with per-sample rotations at batch 256, `wide`'s
/// polynomials, compiled for SSE in a portable build, 5%); libm in `f64`. No allocation once the buffers have grown.
/// `in_range`: every lane is already known to lie within [`SIN_COS_F32_MAX`], which skips the
/// check that sends a call with a lane beyond it to libm.
#[allow(clippy::ptr_arg)] // `Vec`s so that `Any` can tell f32 lanes apart
#[inline(always)]
pub(super) fn sin_cos_lanes<T: Scalar>(
    x: &Vec<T>,
    sn: &mut Vec<T>,
    cs: &mut Vec<T>,
    in_range: bool,
) {
    use std::any::Any;
    sn.resize(x.len(), T::zero());
    cs.resize(x.len(), T::zero());
    let f32s = (
        (x as &dyn Any).downcast_ref::<Vec<f32>>(),
        (sn as &mut dyn Any).downcast_mut::<Vec<f32>>(),
    );
    // The largest |x| as an integer maximum of the bits (a float `max` fold, or `all` with
    // its early exit, does not vectorise); NaN and infinities compare above the range.
    let abs_bits = |v: &[f32]| v.iter().fold(0u32, |m, x| m.max(x.to_bits() & 0x7fff_ffff));
    if let (Some(x32), Some(s32)) = f32s
        && (in_range || abs_bits(x32) <= SIN_COS_F32_MAX.to_bits())
    {
        let c32 = (cs as &mut dyn Any)
            .downcast_mut::<Vec<f32>>()
            .expect("T is f32 here");
        for ((v, s), c) in x32.iter().zip(s32.iter_mut()).zip(c32.iter_mut()) {
            (*s, *c) = sin_cos_f32(*v);
        }
        return;
    }
    for ((v, s), c) in x.iter().zip(sn.iter_mut()).zip(cs.iter_mut()) {
        (*s, *c) = v.sin_cos();
    }
}

/// Where [`sin_cos_f32`]'s two-constant reduction keeps its error at an ulp of 1; larger
/// arguments (and NaN) take libm.
pub(super) const SIN_COS_F32_MAX: f32 = 65536.0;

/// `(sin x, cos x)` in `f32` for `|x| <= SIN_COS_F32_MAX`: `x = j π/2 + r` with `|r| <= π/4`
/// (Cody-Waite with FMA, two constants), Cephes' `sinf`/`cosf` minimax polynomials in `r`,
/// and `j mod 4` picks and signs them. No branches, so a loop of it vectorises.
#[inline(always)]
pub(super) fn sin_cos_f32(x: f32) -> (f32, f32) {
    // Adding and subtracting 1.5 * 2^23 rounds to the nearest integer.
    const ROUND: f32 = 12_582_912.0;
    const PIO2_HI: f32 = 1.570_796_4;
    const PIO2_LO: f32 = -4.371_139e-8;
    let t = x.mul_add(std::f32::consts::FRAC_2_PI, ROUND);
    let j = t - ROUND;
    let r = (-j).mul_add(PIO2_LO, (-j).mul_add(PIO2_HI, x));
    let z = r * r;
    let s = ((-1.951_529_6e-4f32)
        .mul_add(z, 8.332_161e-3)
        .mul_add(z, -1.666_665_5e-1)
        * z)
        .mul_add(r, r);
    let c = (2.443_315_7e-5f32
        .mul_add(z, -1.388_731_6e-3)
        .mul_add(z, 4.166_664_6e-2)
        * z)
        .mul_add(z, (-0.5f32).mul_add(z, 1.0));
    // `j mod 4` from `t`'s low mantissa bits (`j as i32` saturates, which does not vectorise).
    let q = t.to_bits();
    let (sv, cv) = if q & 1 != 0 { (c, s) } else { (s, c) };
    let sin = if q & 2 != 0 { -sv } else { sv };
    let cos = if q.wrapping_add(1) & 2 != 0 { -cv } else { cv };
    (sin, cos)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn simd_sin_cos_lanes_match_libm() {
        // Dense over the angles encodings meet in practice, then spread over the polynomial's
        // range.
        let mut rng = ChaCha8Rng::seed_from_u64(77);
        let mut x: Vec<f32> = (0..4001).map(|i| -60.0 + 0.03 * i as f32).collect();
        x.extend((0..4000).map(|_| rng.random_range(-SIN_COS_F32_MAX..SIN_COS_F32_MAX)));
        x.extend([0.0, -0.0, SIN_COS_F32_MAX, -SIN_COS_F32_MAX, 1e-30]);
        let (mut s, mut c) = (Vec::new(), Vec::new());
        sin_cos_lanes(&x, &mut s, &mut c, false);
        for ((v, s), c) in x.iter().zip(&s).zip(&c) {
            let (ws, wc) = (*v as f64).sin_cos();
            assert!(
                (*s as f64 - ws).abs() < 2.5e-7,
                "sin({v}): {s} against {ws}"
            );
            assert!(
                (*c as f64 - wc).abs() < 2.5e-7,
                "cos({v}): {c} against {wc}"
            );
        }
        // Beyond the range, and for non-finite lanes, the whole call takes libm.
        let big = vec![0.5f32, 1e6, -3e7];
        sin_cos_lanes(&big, &mut s, &mut c, false);
        for ((v, s), c) in big.iter().zip(&s).zip(&c) {
            assert_eq!((*s, *c), v.sin_cos());
        }
        let nan = vec![f32::NAN, 0.25, f32::INFINITY];
        sin_cos_lanes(&nan, &mut s, &mut c, false);
        assert!(s[0].is_nan() && c[0].is_nan() && s[2].is_nan() && c[2].is_nan());
        assert_eq!((s[1], c[1]), 0.25f32.sin_cos());
        let x64: Vec<f64> = x.iter().map(|v| *v as f64).collect();
        let (mut s64, mut c64) = (Vec::new(), Vec::new());
        sin_cos_lanes(&x64, &mut s64, &mut c64, false);
        assert_eq!(s64[7], x64[7].sin());
    }
}
