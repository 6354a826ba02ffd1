//! The one place that decides which SIMD level the dispatched kernels run at: the dense
//! products, Adam and every `pulp` pass of the circuits crate call [`dispatch`], the
//! circuits' passes over large states [`dispatch_wide`].
//!
//! Portable numerics: every kernel computes each output with the same operations in the same
//! order at every level (fused multiply-adds are `mul_add`, which rounds once on every level,
//! and no sum is split across lanes), so a result does not depend on the lane width. On top
//! of that, [`dispatch`] goes no wider than AVX2 + FMA (`pulp::x86::V3`), also on AVX-512
//! machines: an Intel Xeon with AVX-512 and an AMD EPYC with only AVX2 run the same
//! instructions, so the same bits follow by construction, not only by the tests. Without
//! AVX2 + FMA the scalar code runs (same bits again, much slower: `mul_add` is then a library
//! call).
//!
//! [`dispatch_wide`] also takes AVX-512 (`pulp::x86::V4`) where present. Only code whose
//! arithmetic cannot depend on the level may run under it: plain Rust (Rust neither contracts
//! nor reorders floating-point operations, whatever the target features), intrinsics of a
//! fixed level, and nested [`dispatch`] calls; no `pulp` lane op of the outer level, and no
//! lane width read from it except to pick a block size that every element goes through
//! alike. The instruction set then changes its speed and not its bits. The tests compare such
//! code at [`SimdLevel::Best`], [`SimdLevel::Avx2`] and [`SimdLevel::Scalar`] bit for bit.
//!
//! [`set_level`] forces the whole process down to AVX2 or scalar code (the CLI's
//! `QSAC_SIMD=avx2`, `QSAC_SIMD=scalar`) and [`with_level`] one thread for one call (the
//! bit-equality tests). Forcing is for proof and debugging; it never changes a result.

use pulp::Simd;
use std::cell::Cell;
use std::sync::atomic::{AtomicU8, Ordering};

/// A SIMD level a kernel may be forced down to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum SimdLevel {
    /// AVX2 + FMA where the CPU has them ([`dispatch_wide`]: AVX-512 where present), scalar
    /// code elsewhere.
    #[default]
    Best,
    /// Scalar code on every CPU.
    Scalar,
    /// AVX2 + FMA at most, also in [`dispatch_wide`] (scalar code without them).
    Avx2,
}

impl SimdLevel {
    /// The level named by `s` (`best`, `avx2` or `scalar`, as in `QSAC_SIMD`).
    pub fn parse(s: &str) -> Option<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "best" | "" => Some(SimdLevel::Best),
            "avx2" | "v3" => Some(SimdLevel::Avx2),
            "scalar" | "none" => Some(SimdLevel::Scalar),
            _ => None,
        }
    }

    /// The level this process runs at on this CPU, for logs and provenance.
    pub fn effective_name() -> &'static str {
        let v3 = pulp::x86::V3::try_new().is_some();
        match current() {
            SimdLevel::Scalar => "scalar (forced)",
            SimdLevel::Best if pulp::x86::V4::try_new().is_some() => {
                "avx2+fma (large-state passes avx512)"
            }
            SimdLevel::Best | SimdLevel::Avx2 if v3 => "avx2+fma",
            SimdLevel::Best | SimdLevel::Avx2 => "scalar (no avx2+fma)",
        }
    }
}

static PROCESS_LEVEL: AtomicU8 = AtomicU8::new(0);

thread_local! {
    static THREAD_LEVEL: Cell<Option<SimdLevel>> = const { Cell::new(None) };
}

/// Force the level of every thread of this process (also rayon's workers).
pub fn set_level(level: SimdLevel) {
    PROCESS_LEVEL.store(level as u8, Ordering::Relaxed);
}

/// `f` with this thread's kernels at `level` (other threads, rayon's workers included, keep
/// the process level: call it with serial parallelism).
pub fn with_level<R>(level: SimdLevel, f: impl FnOnce() -> R) -> R {
    let before = THREAD_LEVEL.with(|l| l.replace(Some(level)));
    struct Restore(Option<SimdLevel>);
    impl Drop for Restore {
        fn drop(&mut self) {
            THREAD_LEVEL.with(|l| l.set(self.0));
        }
    }
    let _restore = Restore(before);
    f()
}

/// The level the calling thread's kernels run at.
pub fn current() -> SimdLevel {
    THREAD_LEVEL.with(|l| l.get()).unwrap_or({
        match PROCESS_LEVEL.load(Ordering::Relaxed) {
            0 => SimdLevel::Best,
            2 => SimdLevel::Avx2,
            _ => SimdLevel::Scalar,
        }
    })
}

/// Whether the calling thread's kernels may use AVX2 + FMA (allowed and present): the test
/// of the hand-written `std::arch` kernels, which [`dispatch`] does for `pulp`'s.
#[inline]
pub fn avx2_fma() -> bool {
    current() != SimdLevel::Scalar && pulp::x86::V3::try_new().is_some()
}

/// Run `op` at the calling thread's level: AVX2 + FMA where allowed and present, else scalar.
#[inline(always)]
pub fn dispatch<Op: pulp::WithSimd>(op: Op) -> Op::Output {
    if current() != SimdLevel::Scalar
        && let Some(v3) = pulp::x86::V3::try_new()
    {
        return Simd::vectorize(v3, op);
    }
    Simd::vectorize(pulp::Scalar::new(), op)
}

/// Run `op` at the calling thread's level with AVX-512 allowed: `pulp::x86::V4` where the
/// CPU has it and the level is [`SimdLevel::Best`], else as [`dispatch`]. Only for kernels
/// whose bits the instruction set cannot change (see the module doc).
#[inline(always)]
pub fn dispatch_wide<Op: pulp::WithSimd>(op: Op) -> Op::Output {
    if current() == SimdLevel::Best
        && let Some(v4) = pulp::x86::V4::try_new()
    {
        return Simd::vectorize(v4, op);
    }
    dispatch(op)
}

#[cfg(test)]
mod tests {
    use super::*;

    struct LaneBytes;
    impl pulp::WithSimd for LaneBytes {
        type Output = usize;
        fn with_simd<S: pulp::Simd>(self, _simd: S) -> usize {
            std::mem::size_of::<S::f32s>()
        }
    }

    #[test]
    fn never_wider_than_avx2_and_forcing_reaches_scalar() {
        let best = dispatch(LaneBytes);
        assert!(best == 32 || best == 4, "lane bytes {best}");
        assert_eq!(with_level(SimdLevel::Scalar, || dispatch(LaneBytes)), 4);
        assert_eq!(with_level(SimdLevel::Avx2, || dispatch(LaneBytes)), best);
        assert_eq!(dispatch(LaneBytes), best, "the thread's level is restored");
        assert_eq!(SimdLevel::parse("Scalar"), Some(SimdLevel::Scalar));
        assert_eq!(SimdLevel::parse("avx2"), Some(SimdLevel::Avx2));
        assert_eq!(SimdLevel::parse("avx512"), None);
    }

    #[test]
    fn wide_dispatch_takes_avx512_only_where_present_and_allowed() {
        let wide = dispatch_wide(LaneBytes);
        let v4 = pulp::x86::V4::try_new().is_some();
        assert_eq!(wide == 64, v4, "lane bytes {wide}");
        assert_eq!(
            with_level(SimdLevel::Avx2, || dispatch_wide(LaneBytes)),
            dispatch(LaneBytes)
        );
        assert_eq!(
            with_level(SimdLevel::Scalar, || dispatch_wide(LaneBytes)),
            4
        );
    }
}
