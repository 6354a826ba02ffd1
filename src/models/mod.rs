//! Models: the declarative [`spec`] of a network (dense and quantum layers), the [`builder`]
//! that writes one in a few lines, and the [`model`] that builds it into a trainable hybrid
//! network on the tape ([`Model`]), with its [`error`]s. [`vqc_maps`] holds the optional maps
//! around a VQC's circuit (input squashing, readout rescaling).

pub mod builder;
pub mod error;
pub mod model;
pub mod spec;
pub mod vqc_maps;

pub use builder::{ModelBuilder, Vqc};
pub use error::{MAX_VQC_QUBITS, ModelError};
pub use model::{GatePath, Model};
pub use spec::{
    Encoding, Entangler, LayerSpec, MAX_PARAMS, MAX_SHOTS, MAX_TRAJECTORIES, MAX_UNITS,
    MAX_VQC_LAYERS, ModelSpec, Readout, Squash, VqcSpec, VqcTemplate,
};
pub use vqc_maps::Rescale;
