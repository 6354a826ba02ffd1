//! The one scalar trait every real tensor, statevector batch and kernel is generic over.
//!
//! Gradient checks run in `f64`; training defaults to `f32` for speed. Anything numeric the
//! crates need from a float goes through this trait, so `f32` and `f64` share one code path.

use std::fmt::{Debug, Display};

/// A real floating-point scalar: implemented for `f32` and `f64` only.
pub trait Scalar:
    num_traits::Float
    + num_traits::FloatConst
    + num_traits::NumAssign
    + std::iter::Sum
    + Copy
    + Default
    + Debug
    + Display
    + Send
    + Sync
    + serde::Serialize
    + serde::de::DeserializeOwned
    + 'static
{
    /// Short name for reports and benchmark labels ("f32" or "f64").
    const NAME: &'static str;

    /// Lossy conversion from `f64` (exact for `f64`).
    fn from_f64(x: f64) -> Self;
    /// Widening conversion to `f64`.
    fn to_f64(self) -> f64;
}

impl Scalar for f32 {
    const NAME: &'static str = "f32";
    #[inline(always)]
    fn from_f64(x: f64) -> Self {
        x as f32
    }
    #[inline(always)]
    fn to_f64(self) -> f64 {
        self as f64
    }
}

impl Scalar for f64 {
    const NAME: &'static str = "f64";
    #[inline(always)]
    fn from_f64(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn to_f64(self) -> f64 {
        self
    }
}
