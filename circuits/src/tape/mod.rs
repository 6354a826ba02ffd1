//! Circuits on the autodiff tape: every gate its own reversible node ([`ops`]); a whole
//! circuit as one node on any engine ([`circuit_node`]: the compiled engine, the
//! density-matrix backend or a sampler); amplitude encoding's angles as a node
//! ([`amplitude`]). Above the [`crate::engines`]: each node calls an engine, through the
//! [`crate::Engine`] trait, for its forward and backward passes.

pub mod amplitude;
pub mod circuit_node;
pub mod ops;
