//! The backends that run circuits, above the [`crate::ir`], the [`crate::kernels`] and the
//! [`crate::grad`] rules, each behind the one [`Engine`] trait ([`engine`]): the per-gate
//! [`reference`](mod@reference) simulator (the tests' oracle), the compiled [`fused`] engine
//! ([`crate::FusedCircuit`]), the density-matrix [`density`] backend for noisy circuits,
//! Monte Carlo [`trajectories`], shot [`sampling`], the sampled [`estimator`] behind one
//! `Sampler`, and [`batched_shift`] (parameter shift and finite differences with every shifted
//! circuit a row of one batch on the compiled engine).

pub mod batched_shift;
pub mod density;
pub mod engine;
pub mod estimator;
pub mod fused;
pub mod reference;
pub mod sampling;
pub mod trajectories;

pub use engine::{Engine, ForwardMemory};
