//! Gradients, independent of any backend: the result types every method returns
//! ([`ExpectationGradient`], [`ZVjp`]), the parameter-shift rule over every angle slot
//! ([`shift`]) and central finite differences ([`finite_diff`]), each written once over an
//! evaluator that an engine supplies. Depends only on the [`crate::ir`].

pub mod finite_diff;
mod result;
pub mod shift;

pub(crate) use result::sum_rows;
pub use result::{ExpectationGradient, Wanted, ZVjp};
