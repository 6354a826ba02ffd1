//! Models: the declarative [`spec`] of a network (dense and quantum layers), and the hybrid
//! builder that turns it into a trainable model on the tape.

pub mod spec;

pub use spec::{Encoding, Entangler, LayerSpec, ModelSpec, Readout, VqcSpec, VqcTemplate};
