//! Models: the declarative [`spec`] of a network (dense and quantum layers), the [`builder`]
//! that writes one in a few lines, and the [`model`] that builds it into a trainable hybrid
//! network on the tape ([`Model`]), with its [`error`]s.

pub mod builder;
pub mod error;
pub mod model;
pub mod spec;

pub use builder::{ModelBuilder, Vqc};
pub use error::{MAX_VQC_QUBITS, ModelError};
pub use model::{GatePath, Model};
pub use spec::{Encoding, Entangler, LayerSpec, ModelSpec, Readout, VqcSpec, VqcTemplate};
