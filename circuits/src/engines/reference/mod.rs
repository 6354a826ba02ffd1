//! The per-gate reference layer: every op of a [`crate::Circuit`] applied on its own through
//! the [`crate::kernels`] primitives, and every gradient method built on that: the forward
//! simulator ([`simulate`]), the adjoint sweep ([`adjoint`]), parameter shift with shots
//! ([`shift`]), and all of it behind the [`crate::Engine`] trait as [`Reference`] ([`engine`]:
//! exact parameter shift and central differences are the trait's).
//!
//! It depends only on the kernels, the circuit IR and the observables, never on the compiled
//! [`crate::engines::fused`] engine: it is the oracle the tests hold that engine (and the tape) to.
//! Nothing here compiles or caches anything; each call walks the circuit's ops.

pub mod adjoint;
pub mod engine;
pub mod shift;
pub mod simulate;

pub use engine::Reference;
