//! The builder API: a few readable lines that produce a [`ModelSpec`] (the serde form configs
//! use) and build it through [`ModelSpec::build`], the one construction path.
//!
//! ```
//! use qsac::models::{Entangler, Model, Readout, Vqc};
//! use qsac_autodiff::nn::{Activation, Module};
//! use rand::SeedableRng;
//! let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
//! // The paper's hybrid critic: state (6) ++ action (2).
//! let critic = Model::<f32>::builder(8)
//!     .dense(8, Activation::Identity)
//!     .vqc(Vqc::reuploading(8, 20).entangle(Entangler::Ring).readout(Readout::ZEach))
//!     .dense(8, Activation::Relu)
//!     .dense(1, Activation::Identity)
//!     .build(&mut rng)?;
//! assert_eq!(critic.num_params(), 72 + (3 * 8 * 19 + 2 * 8 + 20 * 8) + 72 + 9);
//!
//! // The sensitivity study's variants of its middle layer: TensorFlow Quantum's readout
//! // (tanh-squashed angles, a scale and a bias per observable), and a classical stand-in.
//! use qsac::models::Squash;
//! let tfq = Vqc::reuploading(8, 20).squash(Squash::Tanh).rescale(true);
//! let tfq_critic = Model::<f32>::builder(8).dense(8, Activation::Identity).vqc(tfq)
//!     .dense(8, Activation::Relu).dense(1, Activation::Identity).build(&mut rng)?;
//! assert_eq!(tfq_critic.num_params(), critic.num_params() + 2 * 8);
//! let standin = Model::<f32>::builder(8).dense(8, Activation::Identity).standin(8)
//!     .dense(8, Activation::Relu).dense(1, Activation::Identity).build(&mut rng)?;
//! assert_eq!(standin.num_params(), 72 + 72 + 72 + 9);
//! # Ok::<(), qsac::models::ModelError>(())
//! ```

use crate::models::error::ModelError;
use crate::models::model::Model;
use crate::models::spec::{
    Encoding, Entangler, LayerSpec, ModelSpec, Readout, Squash, VqcSpec, VqcTemplate,
};
use qsac_autodiff::Scalar;
use qsac_autodiff::nn::Activation;
use qsac_circuits::{Circuit, NoiseModel};

/// A VQC layer description (the spec type itself, with builder methods).
pub type Vqc = VqcSpec;

impl VqcSpec {
    fn template(qubits: usize, layers: usize, template: VqcTemplate) -> Self {
        VqcSpec {
            qubits,
            layers,
            template,
            entangler: Entangler::default(),
            encoding: Encoding::default(),
            input_scaling: true,
            readout: Readout::default(),
            circuit: None,
            noise: None,
            shots: None,
            trajectories: None,
            squash: None,
            rescale: false,
        }
    }

    /// The paper's data re-uploading ansatz (ring entangler, trainable input scaling, `<Z_q>`
    /// readout by default).
    pub fn reuploading(qubits: usize, layers: usize) -> Self {
        Self::template(qubits, layers, VqcTemplate::Reuploading)
    }

    /// RX angle embedding, then PennyLane's strongly entangling layers.
    pub fn strongly_entangling(qubits: usize, layers: usize) -> Self {
        Self::template(qubits, layers, VqcTemplate::StronglyEntangling)
    }

    /// Any circuit from `qsac_circuits`' builder; `Input(i)` reads feature `i`. Input scaling
    /// is off by default here (the circuit's angles are used as written); turn it on for one
    /// trainable weight per use of each feature.
    pub fn custom(circuit: Circuit) -> Self {
        let mut v = Self::template(circuit.n_qubits(), 1, VqcTemplate::Custom);
        v.input_scaling = false;
        v.circuit = Some(circuit);
        v
    }

    /// The CNOT pattern between the templates' layers (default [`Entangler::Ring`]; ignored by
    /// `custom`).
    pub fn entangle(mut self, entangler: Entangler) -> Self {
        self.entangler = entangler;
        self
    }

    /// Run the circuit under `noise` on the density-matrix backend.
    pub fn noise(mut self, noise: NoiseModel) -> Self {
        self.noise = Some(noise);
        self
    }

    /// Sample the layer with `shots` shots per evaluation (forward and gradient).
    pub fn shots(mut self, shots: usize) -> Self {
        self.shots = Some(shots);
        self
    }

    /// Sample the noisy layer with `n` Monte Carlo trajectories per sample.
    pub fn trajectories(mut self, n: usize) -> Self {
        self.trajectories = Some(n);
        self
    }

    /// What is measured and handed to the next layer (default [`Readout::ZEach`]: `<Z_q>` per
    /// qubit).
    pub fn readout(mut self, readout: Readout) -> Self {
        self.readout = readout;
        self
    }

    /// How each input feature becomes an angle, or amplitude encoding (default
    /// [`Encoding::Identity`]: the feature in radians).
    pub fn encoding(mut self, encoding: Encoding) -> Self {
        self.encoding = encoding;
        self
    }

    /// One trainable weight per use of each feature in the encoding (`w * x`, starting at 1); on
    /// by default for the templates, off for `custom`.
    pub fn input_scaling(mut self, on: bool) -> Self {
        self.input_scaling = on;
        self
    }

    /// Squash the scaled encoding angles with `squash` before the circuit (off by default).
    pub fn squash(mut self, squash: Squash) -> Self {
        self.squash = Some(squash);
        self
    }

    /// A trainable scale and bias per observable on the readout, starting as the identity
    /// (off by default).
    pub fn rescale(mut self, on: bool) -> Self {
        self.rescale = on;
        self
    }
}

/// Layers in order on an input of fixed width; see the module example. `T` is the scalar of
/// the model [`ModelBuilder::build`] makes (the spec itself has none).
#[derive(Clone, Debug, PartialEq)]
pub struct ModelBuilder<T = f32> {
    spec: ModelSpec,
    scalar: std::marker::PhantomData<T>,
}

// The builder's entry point lives with the builder, so `model` (which it builds) never
// imports `builder` back.
impl<T: Scalar> Model<T> {
    /// Start a [`ModelBuilder`] for inputs of width `input_dim`.
    pub fn builder(input_dim: usize) -> ModelBuilder<T> {
        ModelBuilder::new(input_dim)
    }
}

impl<T: Scalar> ModelBuilder<T> {
    /// An empty spec on inputs of width `input_dim` (same as [`Model::builder`]).
    pub fn new(input_dim: usize) -> Self {
        ModelBuilder {
            spec: ModelSpec {
                input: input_dim,
                layers: Vec::new(),
            },
            scalar: std::marker::PhantomData,
        }
    }

    /// A dense layer of `units` with `activation`.
    pub fn dense(self, units: usize, activation: Activation) -> Self {
        self.layer(LayerSpec::Dense { units, activation })
    }

    /// A variational-circuit layer ([`Vqc`]); its output width follows from its readout.
    pub fn vqc(self, vqc: Vqc) -> Self {
        self.layer(LayerSpec::Vqc(vqc))
    }

    /// The classical stand-in of a `qubits`-qubit VQC: dense `qubits -> qubits` with tanh.
    pub fn standin(self, qubits: usize) -> Self {
        self.layer(LayerSpec::Standin { qubits })
    }

    /// Output heads from one trunk (e.g. `&[action_dim, action_dim]` for mean and log-std):
    /// one identity dense layer of `sum(units)` units, same function and parameter count as
    /// separate heads; `Model::forward_heads` splits it.
    pub fn heads(self, units: &[usize]) -> Self {
        self.layer(LayerSpec::Heads {
            units: units.to_vec(),
        })
    }

    /// Any layer given as a spec (what the config files hold).
    pub fn layer(mut self, layer: LayerSpec) -> Self {
        self.spec.layers.push(layer);
        self
    }

    /// The spec built so far.
    pub fn spec(&self) -> &ModelSpec {
        &self.spec
    }

    /// The spec built so far, by value (to save, or build later with [`ModelSpec::build`]).
    pub fn into_spec(self) -> ModelSpec {
        self.spec
    }

    /// [`ModelSpec::build`] of the spec so far.
    pub fn build<R: rand::Rng + ?Sized>(&self, rng: &mut R) -> Result<Model<T>, ModelError> {
        self.spec.build(rng)
    }
}
