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
//!
//! Off by default, for the sensitivity study of the paper's open choices:
//!
//! ```toml
//! # TensorFlow Quantum's readout: tanh of the scaled angles, then a trainable scale and bias
//! # per observable (initialised to 1 and 0).
//! { vqc = { qubits = 8, layers = 20, squash = "tanh", rescale = true } },
//! # The classical stand-in of that VQC: dense 8 -> 8 with tanh, where the VQC stands.
//! { standin = { qubits = 8 } },
//! ```

use qsac_autodiff::nn::Activation;
use serde::{Deserialize, Serialize};

use crate::models::error::{MAX_VQC_QUBITS, ModelError};

/// The most parameters a model may have: 2^28, 1 GiB of `f32` values (the gradients, the two
/// Adam moments and the target copies take several times that again).
pub const MAX_PARAMS: usize = 1 << 28;
/// The widest dense or heads layer (and model input): 2^20 units (a batch of 256 activations
/// of that width is already 1 GiB in `f32`).
pub const MAX_UNITS: usize = 1 << 20;
/// The deepest VQC: 10 000 layers (the paper's have 20).
pub const MAX_VQC_LAYERS: usize = 10_000;
/// The most shots per term a sampled VQC layer or evaluation may draw: 2^27 (each outcome is
/// held until counted, 8 bytes: 1 GiB).
pub const MAX_SHOTS: usize = 1 << 27;
/// The most Monte Carlo trajectories per sample a noisy VQC layer or evaluation may run:
/// 2^24 (each is a whole statevector simulation, and their inputs are held together).
pub const MAX_TRAJECTORIES: usize = 1 << 24;

/// A whole model: input width and layers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSpec {
    /// Width of the input rows (features per sample).
    pub input: usize,
    /// The layers, input side first; each reads the previous one's output.
    pub layers: Vec<LayerSpec>,
}

impl ModelSpec {
    /// Bounds every size in the spec before anything is allocated: the input width, units,
    /// qubits, VQC layers and shots, and the total parameter count ([`MAX_PARAMS`]). The
    /// error names the layer, the key, the value and the limit. (Widths that do not fit
    /// together are [`ModelSpec::build`]'s errors.)
    pub fn check_sizes(&self) -> Result<(), ModelError> {
        if self.input > MAX_UNITS {
            return Err(ModelError::InputTooWide {
                input: self.input,
                max: MAX_UNITS,
            });
        }
        // Widths are at most 2^20 here, so products of two fit a u64.
        let mut width = self.input as u64;
        let mut params = 0u64;
        for (layer, l) in self.layers.iter().enumerate() {
            let too_large = |kind, key, value, max| {
                Err(ModelError::TooLarge {
                    layer,
                    kind,
                    key,
                    value,
                    max,
                })
            };
            // (kind, the key that sets the layer's size, its value, output width, parameters)
            let (kind, key, value, out, p) = match l {
                LayerSpec::Dense { units, .. } => {
                    if *units > MAX_UNITS {
                        return too_large("dense", "units", *units, MAX_UNITS);
                    }
                    let u = *units as u64;
                    ("dense", "units", *units, u, width * u + u)
                }
                LayerSpec::Heads { units } => {
                    let total = units.iter().fold(0usize, |a, &u| a.saturating_add(u));
                    if total > MAX_UNITS {
                        return too_large("heads", "units", total, MAX_UNITS);
                    }
                    let u = total as u64;
                    ("heads", "units", total, u, width * u + u)
                }
                LayerSpec::Standin { qubits } => {
                    if *qubits > MAX_UNITS {
                        return too_large("standin", "qubits", *qubits, MAX_UNITS);
                    }
                    let q = *qubits as u64;
                    ("standin", "qubits", *qubits, q, q * q + q)
                }
                LayerSpec::Vqc(v) => {
                    if v.qubits > MAX_VQC_QUBITS {
                        return Err(ModelError::TooManyQubits {
                            layer,
                            qubits: v.qubits,
                            max: MAX_VQC_QUBITS,
                        });
                    }
                    if v.layers > MAX_VQC_LAYERS {
                        return too_large("vqc", "layers", v.layers, MAX_VQC_LAYERS);
                    }
                    if let Some(shots) = v.shots.filter(|&s| s > MAX_SHOTS) {
                        return too_large("vqc", "shots", shots, MAX_SHOTS);
                    }
                    if let Some(n) = v.trajectories.filter(|&n| n > MAX_TRAJECTORIES) {
                        return too_large("vqc", "trajectories", n, MAX_TRAJECTORIES);
                    }
                    // At most three angles and one input weight per qubit and layer, and the
                    // readout's scale and bias.
                    let (q, d) = (v.qubits as u64, v.layers as u64 + 1);
                    ("vqc", "layers", v.layers, q, 4 * q * d + 2 * q)
                }
            };
            params += p;
            if params > MAX_PARAMS as u64 {
                return Err(ModelError::TooManyParams {
                    layer,
                    kind,
                    key,
                    value,
                    params,
                    max: MAX_PARAMS,
                });
            }
            width = out;
        }
        Ok(())
    }
}

/// One layer of a [`ModelSpec`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum LayerSpec {
    /// Fully connected layer with PyTorch's default initialisation.
    Dense {
        /// Output width.
        units: usize,
        /// Applied to the output (default identity).
        #[serde(default)]
        activation: Activation,
    },
    /// A variational quantum circuit: one qubit per input feature, `<Z>` readout.
    Vqc(VqcSpec),
    /// Output heads on one trunk (actor mean and log-std): one identity dense layer of
    /// `sum(units)` units, split in order by `Model::forward_heads`.
    Heads {
        /// Width of each head, in output order.
        units: Vec<usize>,
    },
    /// The classical stand-in of a `qubits`-qubit VQC, to put where the VQC stands: dense
    /// `qubits -> qubits` with tanh, so the same width in and the same range out (`[-1, 1]`,
    /// as `<Z_q>`). A control for "does the circuit do more than any small layer would".
    /// `{ standin = { qubits = 8 } }`.
    Standin {
        /// Qubits of the VQC it stands in for: its input and output width.
        qubits: usize,
    },
}

/// A variational quantum circuit layer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VqcSpec {
    /// Register size; with angle-encoding templates, also the input width (one feature per
    /// qubit).
    pub qubits: usize,
    /// Ansatz layers of the template (encoding plus trainable block, repeated); 1 for `custom`.
    pub layers: usize,
    /// Which ansatz (default: the paper's data re-uploading).
    #[serde(default)]
    pub template: VqcTemplate,
    /// The CNOT pattern of the templates (default ring).
    #[serde(default)]
    pub entangler: Entangler,
    /// How features become angles or amplitudes (default identity).
    #[serde(default)]
    pub encoding: Encoding,
    /// Trainable input scaling: the encoding angle is `w * x` with one trainable `w` per qubit
    /// and per encoding layer (initialised to 1). With `encoding = "amplitude"` it is one `w`
    /// per input feature, applied before the normalisation.
    #[serde(default = "default_true")]
    pub input_scaling: bool,
    /// What is measured: the layer's output (default `<Z_q>` per qubit).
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
    /// Squash the (scaled) encoding angles with `tanh` or `atan` before they enter the circuit,
    /// as TensorFlow Quantum's re-uploading PQC does. Absent: no squashing.
    // Off-by-default keys are not serialised when off, so the configs and checkpoints of
    // existing runs read and compare exactly as before.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub squash: Option<Squash>,
    /// A trainable scale and bias per observable on the readout, `y_q = s_q <Z_q> + b_q`,
    /// initialised to the identity (`s = 1`, `b = 0`).
    #[serde(default, skip_serializing_if = "is_false")]
    pub rescale: bool,
}

fn is_false(b: &bool) -> bool {
    !*b
}

/// An elementwise squashing of a VQC layer's encoding angles ([`VqcSpec::squash`]); its maps
/// and derivatives are in [`crate::models::vqc_maps`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", try_from = "String")]
pub enum Squash {
    /// `tanh(a)`, into `(-1, 1)`.
    Tanh,
    /// `atan(a)`, into `(-π/2, π/2)`.
    Atan,
}

/// A `squash` value that is not one of the maps.
#[derive(Debug, thiserror::Error)]
#[error("squash = {0:?}: expected \"tanh\" or \"atan\"")]
pub struct UnknownSquash(String);

// By hand rather than serde's "unknown variant" so that the message names the key: the value
// sits deep in a `layers` array, where toml's pointer alone is easy to misread.
impl TryFrom<String> for Squash {
    type Error = UnknownSquash;
    fn try_from(name: String) -> Result<Self, Self::Error> {
        match name.as_str() {
            "tanh" => Ok(Squash::Tanh),
            "atan" => Ok(Squash::Atan),
            _ => Err(UnknownSquash(name)),
        }
    }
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
pub use qsac_circuits::ir::templates::Entangler;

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
    Linear {
        /// Feature value mapped to `-pi`.
        lo: f64,
        /// Feature value mapped to `pi`.
        hi: f64,
    },
    /// Amplitude encoding: the whole (scaled) input vector, zero-padded to `2^qubits` and
    /// normalised, prepared once as the state by a rotation tree
    /// ([`qsac_circuits::tape::amplitude`]); the template's encoding gates are dropped and its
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

    fn vqc_of(text: &str) -> VqcSpec {
        let spec: ModelSpec =
            toml::from_str(&format!("input = 8\nlayers = [{{ vqc = {{ {text} }} }}]"))
                .unwrap_or_else(|e| panic!("{text}: {e}"));
        match spec.layers.into_iter().next() {
            Some(LayerSpec::Vqc(v)) => v,
            other => panic!("expected a vqc layer, got {other:?}"),
        }
    }

    #[test]
    fn squash_and_rescale_are_off_by_default_and_parse() {
        let plain = vqc_of("qubits = 8, layers = 20");
        assert_eq!((plain.squash, plain.rescale), (None, false));
        let tfq = vqc_of(r#"qubits = 8, layers = 20, squash = "tanh", rescale = true"#);
        assert_eq!((tfq.squash, tfq.rescale), (Some(Squash::Tanh), true));
        let atan = vqc_of(r#"qubits = 8, layers = 20, squash = "atan""#);
        assert_eq!(atan.squash, Some(Squash::Atan));
        // Off, the keys are not written: a spec serialises (into checkpoints and campaign
        // cells) exactly as it did before they existed, and reads back the same.
        let json = serde_json::to_string(&plain).unwrap();
        assert!(
            !json.contains("squash") && !json.contains("rescale"),
            "{json}"
        );
        let json = serde_json::to_string(&tfq).unwrap();
        assert!(json.contains(r#""squash":"tanh""#) && json.contains(r#""rescale":true"#));
        assert_eq!(serde_json::from_str::<VqcSpec>(&json).unwrap(), tfq);
    }

    #[test]
    fn bad_squash_and_rescale_values_are_errors_naming_the_key() {
        let text = "input = 8\nlayers = [{ vqc = { qubits = 8, layers = 2, squash = \"relu\" } }]";
        let err = toml::from_str::<ModelSpec>(text).unwrap_err().to_string();
        assert!(
            err.contains(r#"squash = "relu": expected "tanh" or "atan""#),
            "{err}"
        );
        let text = "input = 8\nlayers = [{ vqc = { qubits = 8, layers = 2, rescale = \"yes\" } }]";
        let err = toml::from_str::<ModelSpec>(text).unwrap_err().to_string();
        assert!(err.contains("rescale") && err.contains("boolean"), "{err}");
    }

    fn spec(text: &str) -> ModelSpec {
        toml::from_str(text).unwrap_or_else(|e| panic!("{text}: {e}"))
    }

    #[test]
    fn sizes_beyond_the_limits_are_refused_naming_the_key_value_and_limit() {
        let cases = [
            (
                "input = 8\nlayers = [{ dense = { units = 100000000 } }]",
                "layer 0 (dense): units = 100000000 is more than the limit 1048576",
            ),
            (
                "input = 8\nlayers = [{ dense = { units = 8 } }, \
                 { vqc = { qubits = 8, layers = 100000000 } }]",
                "layer 1 (vqc): layers = 100000000 is more than the limit 10000",
            ),
            (
                "input = 8\nlayers = [{ vqc = { qubits = 21, layers = 2 } }]",
                "layer 0 (vqc): 21 qubits is more than the supported 20",
            ),
            (
                "input = 8\nlayers = [{ vqc = { qubits = 8, layers = 2, shots = 1000000000000 } }]",
                "layer 0 (vqc): shots = 1000000000000 is more than the limit 134217728",
            ),
            (
                "input = 8\nlayers = [{ heads = { units = [1000000, 1000000] } }]",
                "layer 0 (heads): units = 2000000 is more than the limit 1048576",
            ),
            (
                // 2^20 x 2^10: each layer fits, together more than 2^28 parameters.
                "input = 8\nlayers = [{ dense = { units = 1048576 } }, \
                 { dense = { units = 1024 } }]",
                "layer 1 (dense): units = 1024 brings the model to 1083180032 parameters, \
                 more than the limit 268435456 (2^28)",
            ),
            (
                "input = 2000000\nlayers = [{ dense = { units = 1 } }]",
                "input width 2000000 is more than the limit 1048576",
            ),
        ];
        for (text, message) in cases {
            let err = spec(text).check_sizes().unwrap_err().to_string();
            assert!(err.contains(message), "{err}");
            // `build` refuses it too, before allocating anything.
            let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
            let Err(err) = spec(text).build::<f32>(&mut rng) else {
                panic!("{text}: built");
            };
            assert!(err.to_string().contains(message), "{err}");
        }
        let text =
            "input = 8\nlayers = [{ vqc = { qubits = 8, layers = 2, trajectories = 16777217 } }]";
        let err = spec(text).check_sizes().unwrap_err().to_string();
        assert!(
            err.contains("trajectories = 16777217 is more than the limit 16777216"),
            "{err}"
        );
        // At the limits (and the shipped sizes) it passes.
        let ok = "input = 8\nlayers = [{ dense = { units = 256 } }, \
                  { vqc = { qubits = 8, layers = 10000, shots = 134217728 } }, \
                  { dense = { units = 1 } }]";
        spec(ok).check_sizes().unwrap();
    }

    #[test]
    fn standin_layer_parses_and_rejects_unknown_keys() {
        let spec: ModelSpec =
            toml::from_str("input = 8\nlayers = [{ standin = { qubits = 8 } }]").unwrap();
        assert_eq!(spec.layers, vec![LayerSpec::Standin { qubits: 8 }]);
        let err = toml::from_str::<ModelSpec>("input = 8\nlayers = [{ standin = { qubit = 8 } }]")
            .unwrap_err()
            .to_string();
        assert!(err.contains("qubit") && err.contains("qubits"), "{err}");
        let err = toml::from_str::<ModelSpec>(
            "input = 8\nlayers = [{ standin = { qubits = 8, layers = 20 } }]",
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("layers"), "{err}");
    }
}
