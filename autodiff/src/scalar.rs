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

    /// `x`, a value built on `Self` ([`OverScalar`]), as the concrete scalar's: how generic
    /// code hands its arguments to a function compiled once for `f32` and once for `f64` in
    /// the crate that defines it. (An optimised build compiles a generic function again in
    /// every crate that instantiates it, a non-generic one only in its own.)
    fn concrete<W: OverScalar>(x: W::Of<Self>) -> Concrete<W>;

    /// [`Scalar::concrete`]'s inverse: the value back at `Self`. Panics on the other
    /// scalar's value.
    fn from_concrete<W: OverScalar>(x: Concrete<W>) -> W::Of<Self>;
}

/// A type built on a scalar (a slice of it, a state batch, a tuple or struct of them), named
/// for each scalar `T` as `Of<T>`: what [`Scalar::concrete`] moves between a generic `T` and
/// `f32` or `f64`.
pub trait OverScalar {
    /// The type at the scalar `T`.
    type Of<T: Scalar>;
}

/// A value of the [`OverScalar`] type `W` at the scalar it was built on.
pub enum Concrete<W: OverScalar> {
    /// At `f32`.
    F32(W::Of<f32>),
    /// At `f64`.
    F64(W::Of<f64>),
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
    #[inline(always)]
    fn concrete<W: OverScalar>(x: W::Of<f32>) -> Concrete<W> {
        Concrete::F32(x)
    }
    #[inline(always)]
    fn from_concrete<W: OverScalar>(x: Concrete<W>) -> W::Of<f32> {
        match x {
            Concrete::F32(x) => x,
            Concrete::F64(_) => panic!("an f64 value where f32 was given"),
        }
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
    #[inline(always)]
    fn concrete<W: OverScalar>(x: W::Of<f64>) -> Concrete<W> {
        Concrete::F64(x)
    }
    #[inline(always)]
    fn from_concrete<W: OverScalar>(x: Concrete<W>) -> W::Of<f64> {
        match x {
            Concrete::F64(x) => x,
            Concrete::F32(_) => panic!("an f32 value where f64 was given"),
        }
    }
}
