//! PROVISIONAL, to be replaced by `qsac::models::ModelSpec::build`: a dense-only builder for
//! [`ModelSpec`]s, so SAC, training and the classical configs run before the hybrid builder
//! lands. It accepts `dense` layers only and rejects a `vqc` layer with a clear error.
//!
//! The integrator swaps [`DefaultModel`] for `qsac::models::Model<f32>` and implements
//! [`FromSpec`] for it with `ModelSpec::build`; nothing else in `rl/` names this type.

use qsac_autodiff::nn::{Activation, Dense, Module};
use qsac_autodiff::{ParamError, ParamStore, Scalar, Tape, Var};
use rand_chacha::ChaCha8Rng;

use crate::models::{LayerSpec, ModelSpec};

/// The model type the CLI, training and experiments use (provisional; see the module docs).
pub type DefaultModel = DenseModel<f32>;

/// Build a model from its spec (what `ModelSpec::build` will provide).
pub trait FromSpec: Sized {
    type Error: std::error::Error + Send + Sync + 'static;
    fn from_spec(spec: &ModelSpec, rng: &mut ChaCha8Rng) -> Result<Self, Self::Error>;
}

/// Errors of the provisional builder.
#[derive(Debug, thiserror::Error)]
pub enum ProvisionalModelError {
    #[error(
        "layer {index} is a vqc layer: the provisional dense-only builder cannot build it \
         (quantum layers need the hybrid model builder, qsac::models::ModelSpec::build)"
    )]
    QuantumLayerUnsupported { index: usize },
    #[error("layer {index} has 0 units")]
    ZeroUnits { index: usize },
    #[error("model input width is 0")]
    ZeroInput,
    #[error(transparent)]
    Param(#[from] ParamError),
}

/// Dense layers with activations, owning its parameters (`layer{i}.weight` / `.bias`).
#[derive(Clone, Debug)]
pub struct DenseModel<T: Scalar> {
    store: ParamStore<T>,
    layers: Vec<(Dense, Activation)>,
}

impl<T: Scalar> DenseModel<T> {
    /// Builds `spec` with PyTorch's default initialisation drawn from `rng`.
    pub fn build<R: rand::Rng + ?Sized>(
        spec: &ModelSpec,
        rng: &mut R,
    ) -> Result<Self, ProvisionalModelError> {
        if spec.input == 0 {
            return Err(ProvisionalModelError::ZeroInput);
        }
        let mut store = ParamStore::new();
        let mut layers = Vec::new();
        let mut width = spec.input;
        for (index, layer) in spec.layers.iter().enumerate() {
            match layer {
                LayerSpec::Dense { units, activation } => {
                    if *units == 0 {
                        return Err(ProvisionalModelError::ZeroUnits { index });
                    }
                    let d = Dense::new(&mut store, &format!("layer{index}"), width, *units, rng)?;
                    layers.push((d, *activation));
                    width = *units;
                }
                LayerSpec::Vqc(_) => {
                    return Err(ProvisionalModelError::QuantumLayerUnsupported { index });
                }
            }
        }
        Ok(Self { store, layers })
    }
}

impl<T: Scalar> Module<T> for DenseModel<T> {
    fn params(&self) -> &ParamStore<T> {
        &self.store
    }
    fn params_mut(&mut self) -> &mut ParamStore<T> {
        &mut self.store
    }
    fn forward(&self, tape: &mut Tape<T>, x: Var) -> Var {
        let mut h = x;
        for (d, act) in &self.layers {
            h = d.forward(tape, &self.store, h);
            h = act.apply(tape, h);
        }
        h
    }
}

impl<T: Scalar> FromSpec for DenseModel<T> {
    type Error = ProvisionalModelError;
    fn from_spec(spec: &ModelSpec, rng: &mut ChaCha8Rng) -> Result<Self, Self::Error> {
        Self::build(spec, rng)
    }
}
