//! Declarative model descriptions: the serde form of a model, read from the `[actor]` and
//! `[critic]` tables of a training config and written into checkpoints with the parameters.
//!
//! A spec is a list of layers applied in order to an input of width `input`. In TOML:
//!
//! ```toml
//! [critic]
//! input = 8                       # state (6) ++ action (2)
//! layers = [
//!   { dense = { units = 8 } },    # activation defaults to identity
//!   { vqc = { qubits = 8, layers = 20 } },
//!   { dense = { units = 8, activation = "relu" } },
//!   { dense = { units = 1 } },
//! ]
//! ```
//!
//! An actor's mean and log-std heads are one dense layer of `2 * action_dim` units on the
//! shared trunk (mean in the first `action_dim` columns, log-std in the rest): the same function
//! and the same parameter count as two separate heads. `{ heads = { units = [2, 2] } }` says so
//! explicitly (an identity-activated dense layer of `2 + 2` units whose output
//! `Model::forward_heads` splits into the heads).
//!
//! A custom circuit is a `vqc` with `template = "custom"` and a `circuit` (the serde form of
//! `qsac_circuits::Circuit`); its `Input(i)` angles read feature `i` of the layer's input.

use qsac_autodiff::nn::Activation;
use serde::{Deserialize, Serialize};

/// A whole model: input width and layers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSpec {
    pub input: usize,
    pub layers: Vec<LayerSpec>,
}

/// One layer of a [`ModelSpec`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum LayerSpec {
    /// Fully connected layer with PyTorch's default initialisation.
    Dense {
        units: usize,
        #[serde(default)]
        activation: Activation,
    },
    /// A variational quantum circuit: one qubit per input feature, `<Z>` readout.
    Vqc(VqcSpec),
    /// Output heads on one trunk (actor mean and log-std): one identity dense layer of
    /// `sum(units)` units, split in order by `Model::forward_heads`.
    Heads { units: Vec<usize> },
}

/// A variational quantum circuit layer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VqcSpec {
    pub qubits: usize,
    pub layers: usize,
    #[serde(default)]
    pub template: VqcTemplate,
    #[serde(default)]
    pub entangler: Entangler,
    #[serde(default)]
    pub encoding: Encoding,
    /// Trainable input scaling: the encoding angle is `w * x` with one trainable `w` per qubit
    /// and per encoding layer (initialised to 1). With `encoding = "amplitude"` it is one `w`
    /// per input feature, applied before the normalisation.
    #[serde(default = "default_true")]
    pub input_scaling: bool,
    #[serde(default)]
    pub readout: Readout,
    /// The circuit of `template = "custom"`; giving one with another template is a build
    /// error.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub circuit: Option<qsac_circuits::Circuit>,
    /// Noise on the circuit (a config's `[noise]` table): the layer then runs on the exact
    /// density-matrix backend, with its gradient through the channels. Absent means the
    /// noiseless statevector path, unchanged.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise: Option<qsac_circuits::NoiseModel>,
    /// Sample the layer with this many shots per evaluation (of the exact density matrix
    /// with `noise`, of the statevector without): the forward value is a seeded sample and
    /// the gradient the sampled parameter-shift estimate. Absent: exact.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shots: Option<usize>,
    /// Sample the noisy layer as the mean of this many Monte Carlo trajectories per sample
    /// (needs `noise`; not with `shots`), gradient by sampled parameter shift.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trajectories: Option<usize>,
}

fn default_true() -> bool {
    true
}

/// Circuit family of a [`VqcSpec`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VqcTemplate {
    /// The paper's data re-uploading ansatz (RX encoding, RX-RY-RZ, entangler; last layer RY-RZ).
    #[default]
    Reuploading,
    /// Angle embedding (RX) once, then strongly entangling layers.
    StronglyEntangling,
    /// The circuit in [`VqcSpec::circuit`].
    Custom,
}

/// Two-qubit entangling pattern between layers: the circuits' own (`"ring"`, the default,
/// `"linear"`, `"all_to_all"`).
pub use qsac_circuits::templates::Entangler;

/// Map from an input feature to its encoding angle, applied before the input scaling.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Encoding {
    /// The feature itself, in radians.
    #[default]
    Identity,
    /// `atan(x)`, which maps any real into (-pi/2, pi/2).
    Atan,
    /// Linear map of `[lo, hi]` onto `[-pi, pi]`.
    Linear { lo: f64, hi: f64 },
    /// Amplitude encoding: the whole (scaled) input vector, zero-padded to `2^qubits` and
    /// normalised, prepared once as the state by a rotation tree
    /// ([`qsac_circuits::amplitude`]); the template's encoding gates are dropped and its
    /// trainable layers follow. Input scaling, if on, is one weight per feature applied before
    /// the normalisation (it reweights the features; their common scale is lost anyway).
    /// Needs `input ≤ 2^qubits`.
    Amplitude,
}

/// What the circuit measures.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Readout {
    /// `<Z_q>` on every qubit: output width = qubits.
    #[default]
    ZEach,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn toml_form_parses_and_rejects_unknown_keys() {
        let text = r#"
            input = 8
            layers = [
              { dense = { units = 8 } },
              { vqc = { qubits = 8, layers = 20 } },
              { dense = { units = 8, activation = "relu" } },
              { dense = { units = 1 } },
            ]
        "#;
        let spec: ModelSpec = toml::from_str(text).expect("valid spec");
        assert_eq!(spec.layers.len(), 4);
        match &spec.layers[1] {
            LayerSpec::Vqc(v) => {
                assert_eq!((v.qubits, v.layers), (8, 20));
                assert!(v.input_scaling);
                assert_eq!(v.template, VqcTemplate::Reuploading);
            }
            other => panic!("expected a vqc layer, got {other:?}"),
        }
        let bad = "input = 8\nlayers = [{ dense = { units = 8, actvation = \"relu\" } }]";
        let err = toml::from_str::<ModelSpec>(bad).expect_err("unknown key must fail");
        assert!(err.to_string().contains("actvation"), "{err}");
    }
}
