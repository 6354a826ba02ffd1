//! The hybrid model: a [`ModelSpec`] built into dense and quantum layers whose parameters live
//! in one [`ParamStore`], recorded on the tape as ordinary nodes ([`Module`]). This is the only
//! construction path ([`ModelSpec::build`]); it checks every width, so running a built model
//! can only fail on the caller's input width.
//!
//! # A VQC layer on the tape
//! For input `x` (`batch x m`): `e = enc(x)` (identity, `atan`, or the linear map of
//! `[lo, hi]` onto `[-π, π]`); with input scaling, upload round `r` reads `a_r = e ⊙ w_r`
//! (`w_r` a `1 x m` slice of the trainable `layer{i}.input_scaling`, initialised to 1); then
//! the circuit's gates from `|0…0>`, one tape node each, and `<Z_q>` on every qubit.
//! Upload round `r` is the `r`-th use of each feature by the circuit's `Input` angles: for the
//! re-uploading template round `r` is encoding layer `r`, so there is one weight per qubit and
//! per encoding layer. Rotation angles `layer{i}.theta` (`1 x n_params`) are drawn uniformly
//! from `[0, 2π)`, as PennyLane's `TorchLayer` / `KerasLayer` default initialise weights.
//!
//! Two optional maps ([`crate::models::vqc_maps`]), both off by default: `squash` replaces
//! `a_r` by `tanh(a_r)` or `atan(a_r)` (TensorFlow Quantum's `activation(λ ⊙ x)`; with amplitude
//! encoding it squashes the scaled features before the rotation tree), and `rescale` returns
//! `<Z_q> s_q + b_q` with trainable `layer{i}.readout_scale` (ones) and `layer{i}.readout_bias`
//! (zeros), added to the store after the layer's other parameters and drawing nothing from the
//! rng, so every other parameter of a model is the same with or without them. Both apply on
//! every gate path (fused, per-gate, noisy, sampled).
//!
//! # The classical stand-in
//! A `standin` layer of `qubits` is a dense `qubits -> qubits` layer with tanh (PyTorch's
//! initialisation, like any dense layer), built only where a VQC of that many qubits could
//! stand (its input width must be `qubits`): the control that asks whether the circuit does
//! more than any layer of its shape.
//!
//! # Templates
//! - `reuploading`: [`qsac_circuits::ir::templates::reuploading_with`], the paper's reading of
//!   [`qsac_circuits::ir::templates::reuploading`] (an encoding before every rotation block, the
//!   last one included) with the chosen entangler.
//! - `strongly_entangling`: RX angle embedding once, then PennyLane's strongly entangling
//!   layers (their CNOT ranges are part of the template; the entangler option is unused).
//! - `custom`: any [`Circuit`]; its `Input(i)` reads feature `i` of the layer input.
//!
//! # Amplitude encoding
//! With `encoding = "amplitude"` the layer input (times `layer{i}.input_scaling`, one weight
//! per feature, if on) is prepared once as the state `x / ‖x‖` on `qubits` wires
//! (`2^qubits ≥ m`): the circuit is [`amplitude::circuit`] followed by the template's trainable
//! part without its encoding gates (`custom`: the given circuit, which reads no inputs), and its
//! `Input(j)` angles are column `j` of [`amplitude::tape_angles`] of the scaled input, one
//! round. The fused, per-gate and noisy paths run that circuit as they run any other
//! (docs/encodings.md).

use crate::integrity::JsonKind;
use crate::models::error::{MAX_VQC_QUBITS, ModelError};
use crate::models::spec::{Encoding, LayerSpec, ModelSpec, Readout, VqcSpec, VqcTemplate};
use crate::models::vqc_maps::{self, Rescale, Squash};
use qsac_autodiff::nn::{Activation, Dense, Module};
use qsac_autodiff::{ParamId, ParamStore, Scalar, Tape, Tensor, Value, Var};
use qsac_circuits::engines::density;
use qsac_circuits::engines::estimator::Sampler;
use qsac_circuits::engines::fused::FusedCircuit;
use qsac_circuits::ir::circuit::{Angle, Circuit};
use qsac_circuits::ir::noise::NoisyCircuit;
use qsac_circuits::tape::ops::{self as tape_ops, TapeAngle, TapeOpError};
use qsac_circuits::{
    CircuitError, Gate, Parallelism, ir::templates, tape::amplitude, tape::circuit_node,
};
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// A built layer.
#[derive(Clone, Debug)]
enum Layer {
    Dense {
        dense: Dense,
        activation: Activation,
    },
    Vqc(VqcLayer),
}

/// The circuit compiled for the fused fast path (shared by clones: it holds no parameters).
#[derive(Clone)]
struct Compiled(Arc<FusedCircuit>);

impl std::fmt::Debug for Compiled {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("FusedCircuit")
    }
}

#[derive(Clone, Debug)]
struct VqcLayer {
    /// With input scaling, `Input(r * m + i)` is upload round `r` of feature `i`.
    circuit: Circuit,
    fused: Compiled,
    /// Width of the layer input.
    m: usize,
    rounds: usize,
    theta: Option<ParamId>,
    scaling: Option<ParamId>,
    encoding: Encoding,
    /// Squashing of the scaled encoding angles (after `w ⊙ enc(x)`, before the circuit).
    squash: Option<Squash>,
    /// Trainable scale and bias on the readout (after the circuit, on every path).
    rescale: Option<Rescale>,
    /// The circuit with the spec's noise model, run on the density-matrix backend instead
    /// of `fused` (whatever the gate path: it is the one noisy path).
    noisy: Option<Arc<NoisyCircuit>>,
    /// `shots` / `trajectories` of the spec: the layer runs on the sampled node
    /// (`circuit_node::sampled_expect_z`) on `noisy`, or on the channel-free circuit, seeded
    /// per layer (see [`layer_seed`]).
    sampled: Option<(Sampler, Arc<NoisyCircuit>)>,
}

/// A hybrid network built from a [`ModelSpec`]. `Clone` copies the parameters into a store of
/// its own (a target network).
#[derive(Clone, Debug)]
pub struct Model<T: Scalar> {
    spec: ModelSpec,
    store: ParamStore<T>,
    layers: Vec<Layer>,
    widths: Vec<usize>,
    par: Parallelism,
    gates: GatePath,
}

/// How a VQC layer is recorded on the tape. Both give the same values and gradients (tested to
/// 1e-10 in f64); [`GatePath::PerGate`] is the reference, [`GatePath::Fused`] the fast path.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum GatePath {
    /// The whole circuit as one node ([`circuit_node::fused_expect_z`]): fused one-qubit blocks,
    /// cache-resident batch chunks, one fused adjoint sweep in backward.
    #[default]
    Fused,
    /// One reversible node per gate ([`tape_ops::gate`]), then [`tape_ops::expect_z`].
    PerGate,
}

/// The seed of a sampled VQC layer's streams: its layer index, which the node mixes with the
/// bits of its angles and inputs (`circuit_node::sampled_expect_z`). So the samples are a
/// function of the model's parameters and inputs: the same config seed gives the same run,
/// and a run resumed from a checkpoint draws what the uninterrupted run would have drawn,
/// with no counter to save.
fn layer_seed(layer: usize) -> u64 {
    0x7173_6163_5f76_7163 ^ layer as u64
}

fn template_name(t: VqcTemplate) -> &'static str {
    match t {
        VqcTemplate::Reuploading => "reuploading",
        VqcTemplate::StronglyEntangling => "strongly_entangling",
        VqcTemplate::Custom => "custom",
    }
}

/// The circuit without its input-reading (encoding) gates; parameter indices unchanged.
fn without_inputs(c: &Circuit) -> Result<Circuit, qsac_circuits::CircuitError> {
    let mut out = Circuit::new(c.n_qubits())?;
    out.reserve_params(c.n_params());
    for op in c.ops().iter().filter(|op| !op.is_per_sample()) {
        out.push(op.gate, &op.wires, &op.angles)?;
    }
    Ok(out)
}

/// Give the `r`-th use of feature `i` its own input column `r * m + i`; returns the rounds.
pub fn split_rounds(
    c: &Circuit,
    m: usize,
) -> Result<(Circuit, usize), qsac_circuits::CircuitError> {
    let mut uses = vec![0usize; m];
    let mut out = Circuit::new(c.n_qubits())?;
    out.reserve_params(c.n_params());
    for op in c.ops() {
        let angles: Vec<Angle> = op
            .angles
            .iter()
            .map(|a| match *a {
                Angle::Input(i) => {
                    uses[i] += 1;
                    Angle::Input((uses[i] - 1) * m + i)
                }
                other => other,
            })
            .collect();
        out.push(op.gate, &op.wires, &angles)?;
    }
    let rounds = uses.iter().copied().max().unwrap_or(0).max(1);
    out.reserve_inputs(rounds * m);
    Ok((out, rounds))
}

impl ModelSpec {
    /// Check the spec and build the model, drawing initial parameters from `rng` (dense layers
    /// like `torch.nn.Linear`, rotation angles uniform in `[0, 2π)`, input scaling 1).
    pub fn build<T: Scalar>(
        &self,
        rng: &mut (impl rand::Rng + ?Sized),
    ) -> Result<Model<T>, ModelError> {
        if self.input == 0 {
            return Err(ModelError::ZeroInput);
        }
        if self.layers.is_empty() {
            return Err(ModelError::NoLayers);
        }
        self.check_sizes()?;
        let mut store = ParamStore::new();
        let mut layers = Vec::new();
        let mut widths = Vec::new();
        let mut width = self.input;
        for (i, l) in self.layers.iter().enumerate() {
            let name = format!("layer{i}");
            let (layer, out) = match l {
                LayerSpec::Dense { units, activation } => {
                    if *units == 0 {
                        return Err(ModelError::ZeroUnits {
                            layer: i,
                            kind: "dense",
                        });
                    }
                    let dense = Dense::new(&mut store, &name, width, *units, rng)?;
                    (
                        Layer::Dense {
                            dense,
                            activation: *activation,
                        },
                        *units,
                    )
                }
                LayerSpec::Heads { units } => {
                    if units.is_empty() {
                        return Err(ModelError::NoHeads { layer: i });
                    }
                    if units.contains(&0) {
                        return Err(ModelError::ZeroUnits {
                            layer: i,
                            kind: "heads",
                        });
                    }
                    let total = units.iter().sum();
                    let dense = Dense::new(&mut store, &name, width, total, rng)?;
                    (
                        Layer::Dense {
                            dense,
                            activation: Activation::Identity,
                        },
                        total,
                    )
                }
                LayerSpec::Standin { qubits } => {
                    // The VQC's shape: it reads as many features as the circuit would have
                    // qubits, and returns one value in [-1, 1] per qubit.
                    if width != *qubits {
                        return Err(ModelError::StandinWidth {
                            layer: i,
                            qubits: *qubits,
                            width,
                        });
                    }
                    let dense = Dense::new(&mut store, &name, width, *qubits, rng)?;
                    (
                        Layer::Dense {
                            dense,
                            activation: Activation::Tanh,
                        },
                        *qubits,
                    )
                }
                LayerSpec::Vqc(v) => {
                    let vl = build_vqc(v, i, width, &name, &mut store, rng)?;
                    let out = vl.circuit.n_qubits();
                    (Layer::Vqc(vl), out)
                }
            };
            layers.push(layer);
            widths.push(out);
            width = out;
        }
        Ok(Model {
            spec: self.clone(),
            store,
            layers,
            widths,
            par: Parallelism::AUTO,
            gates: GatePath::default(),
        })
    }
}

/// Builds VQC layer `layer` (input `width`, parameters named `name.*`) in five steps: the spec
/// checks, the trainable circuit, the encoding, the parameters (`theta` is the one draw from
/// `rng`), and the sampling and noise the layer's evaluations use. The checks run in this
/// order, so the first broken rule of a spec is the one reported.
fn build_vqc<T: Scalar, R: rand::Rng + ?Sized>(
    v: &VqcSpec,
    layer: usize,
    width: usize,
    name: &str,
    store: &mut ParamStore<T>,
    rng: &mut R,
) -> Result<VqcLayer, ModelError> {
    check_vqc_options(v, layer)?;
    let amplitude = v.encoding == Encoding::Amplitude;
    let trainable = match v.template {
        VqcTemplate::Custom => custom_circuit(v, layer, width, amplitude)?,
        template => template_circuit(v, template, layer, width, amplitude)?,
    };
    let m = width;
    let (circuit, rounds) = encoded_circuit(v, layer, width, trainable, amplitude)?;
    let theta = if circuit.n_params() > 0 {
        let two_pi = std::f64::consts::TAU;
        let t = Tensor::from_fn(1, circuit.n_params(), |_, _| {
            T::from_f64(rng.random_range(0.0..two_pi))
        });
        Some(store.add(format!("{name}.theta"), t)?)
    } else {
        None
    };
    let scaling = if v.input_scaling {
        Some(store.add(
            format!("{name}.input_scaling"),
            Tensor::full(1, rounds * m, T::one()),
        )?)
    } else {
        None
    };
    let rescale = match v.readout {
        Readout::ZEach if v.rescale => Some(Rescale::new(store, name, circuit.n_qubits())?),
        Readout::ZEach => None,
    };
    let sampler = vqc_sampler(v, layer)?;
    let noisy = noisy_circuit(v, layer, &circuit, sampler)?;
    let sampled = sampler.map(|s| {
        let c = match &noisy {
            Some(n) => n.clone(),
            None => Arc::new(NoisyCircuit::new(circuit.clone())),
        };
        (s, c)
    });
    Ok(VqcLayer {
        sampled,
        noisy,
        fused: Compiled(Arc::new(FusedCircuit::new(&circuit))),
        circuit,
        m,
        rounds,
        theta,
        scaling,
        encoding: v.encoding,
        squash: v.squash,
        rescale,
    })
}

/// The checks of a VQC spec that need no circuit: a linear encoding's range, and a circuit
/// given only with the custom template.
fn check_vqc_options(v: &VqcSpec, layer: usize) -> Result<(), ModelError> {
    if let Encoding::Linear { lo, hi } = v.encoding
        && !(lo.is_finite() && hi.is_finite() && lo < hi)
    {
        return Err(ModelError::BadEncoding { layer, lo, hi });
    }
    if v.template != VqcTemplate::Custom && v.circuit.is_some() {
        return Err(ModelError::UnexpectedCircuit {
            layer,
            template: template_name(v.template),
        });
    }
    Ok(())
}

/// The custom template's circuit, checked against the spec's qubits and the layer's input
/// `width` (with amplitude encoding it is the trainable part and reads no inputs).
fn custom_circuit(
    v: &VqcSpec,
    layer: usize,
    width: usize,
    amplitude: bool,
) -> Result<Circuit, ModelError> {
    let c = v
        .circuit
        .clone()
        .ok_or(ModelError::MissingCircuit { layer })?;
    if c.n_qubits() != v.qubits {
        return Err(ModelError::CircuitQubits {
            layer,
            circuit: c.n_qubits(),
            qubits: v.qubits,
        });
    }
    if c.n_qubits() > MAX_VQC_QUBITS {
        return Err(ModelError::TooManyQubits {
            layer,
            qubits: c.n_qubits(),
            max: MAX_VQC_QUBITS,
        });
    }
    if amplitude {
        // The trainable part after the encoding prefix (added by `encoded_circuit`).
        if c.n_inputs() != 0 {
            return Err(ModelError::AmplitudeCustomInputs {
                layer,
                n_inputs: c.n_inputs(),
            });
        }
    } else {
        if c.n_inputs() == 0 {
            return Err(ModelError::CustomNoInputs { layer });
        }
        if c.n_inputs() != width {
            return Err(ModelError::CustomWidth {
                layer,
                n_inputs: c.n_inputs(),
                width,
            });
        }
    }
    Ok(c)
}

/// A built-in template's circuit (`reuploading` or `strongly_entangling`) at the spec's
/// qubits and layers; with amplitude encoding, the template without its encoding gates.
fn template_circuit(
    v: &VqcSpec,
    template: VqcTemplate,
    layer: usize,
    width: usize,
    amplitude: bool,
) -> Result<Circuit, ModelError> {
    let circ_err = |source| ModelError::Circuit { layer, source };
    if v.qubits == 0 {
        return Err(ModelError::ZeroQubits { layer });
    }
    if v.qubits > MAX_VQC_QUBITS {
        return Err(ModelError::TooManyQubits {
            layer,
            qubits: v.qubits,
            max: MAX_VQC_QUBITS,
        });
    }
    if v.layers == 0 {
        return Err(ModelError::ZeroLayers { layer });
    }
    if amplitude {
        // The trainable part after the encoding prefix (added by `encoded_circuit`): the
        // template without its encoding gates.
        return Ok(if template == VqcTemplate::Reuploading {
            let full = templates::reuploading_with(v.qubits, v.layers, v.entangler, true);
            without_inputs(&full).map_err(circ_err)?
        } else {
            templates::strongly_entangling_layers(v.qubits, v.layers)
        });
    }
    if width != v.qubits {
        return Err(ModelError::VqcWidth {
            layer,
            qubits: v.qubits,
            width,
        });
    }
    Ok(if template == VqcTemplate::Reuploading {
        templates::reuploading_with(v.qubits, v.layers, v.entangler, true)
    } else {
        let mut c = Circuit::new(v.qubits).map_err(circ_err)?;
        templates::angle_embedding(&mut c, Gate::Rx, 0);
        c.extend(&templates::strongly_entangling_layers(v.qubits, v.layers))
            .map_err(circ_err)?;
        c
    })
}

/// The circuit the layer runs and its number of upload rounds: with amplitude encoding the
/// encoding prefix, then `trainable`, one round; with input scaling, `trainable`'s inputs
/// split into rounds ([`split_rounds`]); otherwise `trainable` as it is, one round.
fn encoded_circuit(
    v: &VqcSpec,
    layer: usize,
    width: usize,
    trainable: Circuit,
    amplitude: bool,
) -> Result<(Circuit, usize), ModelError> {
    let circ_err = |source| ModelError::Circuit { layer, source };
    if amplitude {
        // The encoding once, then the trainable part; its inputs are the tree's angles, one
        // round (input scaling, if on, weighs the m features before the angles are taken).
        let needed = amplitude::min_qubits(width);
        if needed > v.qubits {
            return Err(ModelError::AmplitudeWidth {
                layer,
                width,
                qubits: v.qubits,
                needed,
            });
        }
        let mut c = amplitude::circuit(v.qubits).map_err(circ_err)?;
        c.extend(&trainable).map_err(circ_err)?;
        Ok((c, 1))
    } else if v.input_scaling {
        split_rounds(&trainable, width).map_err(circ_err)
    } else {
        Ok((trainable, 1))
    }
}

/// How the layer samples, if it does: shots or trajectories, never both, at least one, and
/// trajectories only under a noise model.
fn vqc_sampler(v: &VqcSpec, layer: usize) -> Result<Option<Sampler>, ModelError> {
    let reason = match (v.shots, v.trajectories) {
        (None, None) => return Ok(None),
        (Some(_), Some(_)) => "shots and trajectories are two ways to sample; give one",
        (Some(0), _) => "shots must be at least 1",
        (_, Some(0)) => "trajectories must be at least 1",
        (_, Some(_)) if v.noise.is_none() => {
            "trajectories need a noise model (a noiseless circuit has one trajectory)"
        }
        (Some(n), None) => return Ok(Some(Sampler::Shots(n))),
        (None, Some(n)) => return Ok(Some(Sampler::Trajectories(n))),
    };
    Err(ModelError::Sampling { layer, reason })
}

/// The spec's noise model applied to `circuit`, if it has one. The density backend's qubit
/// limit applies unless the layer samples trajectories (which keep statevectors).
fn noisy_circuit(
    v: &VqcSpec,
    layer: usize,
    circuit: &Circuit,
    sampler: Option<Sampler>,
) -> Result<Option<Arc<NoisyCircuit>>, ModelError> {
    let Some(model) = &v.noise else {
        return Ok(None);
    };
    if circuit.n_qubits() > density::MAX_DENSITY_QUBITS
        && !matches!(sampler, Some(Sampler::Trajectories(_)))
    {
        return Err(ModelError::Circuit {
            layer,
            source: CircuitError::DensityTooManyQubits {
                n_qubits: circuit.n_qubits(),
                max: density::MAX_DENSITY_QUBITS,
            },
        });
    }
    let noisy = model
        .apply(circuit)
        .map_err(|source| ModelError::Noise { layer, source })?;
    Ok(Some(Arc::new(noisy)))
}

impl Encoding {
    /// Record the encoding map on `x` (identity records nothing). Amplitude encoding is not
    /// elementwise: it returns `x`, and the layer takes the tree angles of `x` (scaled) with
    /// [`amplitude::tape_angles`].
    pub fn apply<T: Scalar>(self, tape: &mut Tape<T>, x: Var) -> Var {
        match self {
            Encoding::Identity | Encoding::Amplitude => x,
            Encoding::Atan => vqc_maps::atan(tape, x),
            Encoding::Linear { lo, hi } => {
                // -π + 2π (x - lo) / (hi - lo) = s x + c.
                let pi = std::f64::consts::PI;
                let s = 2.0 * pi / (hi - lo);
                let y = tape.mul_scalar(x, T::from_f64(s));
                tape.add_scalar(y, T::from_f64(-pi - s * lo))
            }
        }
    }
}

impl VqcLayer {
    /// The fast path: the encoded, scaled angles of every upload round as one
    /// `batch x (rounds * m)` tensor (`Input(r * m + i)` is column `r * m + i`), then the whole
    /// circuit as one fused node.
    fn forward_fused<T: Scalar>(
        &self,
        tape: &mut Tape<T>,
        store: &ParamStore<T>,
        x: Var,
        layer: usize,
        par: Parallelism,
    ) -> Result<Var, ModelError> {
        let op_err = |source| ModelError::TapeOp { layer, source };
        let batch = tape.shape(x).0;
        let theta = self.theta.map(|id| tape.param(store, id));
        let n_inputs = self.circuit.n_inputs();
        let inputs = if n_inputs == 0 {
            None
        } else if self.encoding == Encoding::Amplitude {
            Some(self.amplitude_angles(tape, store, x).map_err(op_err)?)
        } else {
            let e = self.encoding.apply(tape, x);
            let angles = match self.scaling {
                Some(id) => {
                    let w = tape.param(store, id);
                    let tiled = if self.rounds == 1 {
                        e
                    } else {
                        tape.concat_cols(&vec![e; self.rounds])
                    };
                    tape.mul(tiled, w)
                }
                None if n_inputs == self.m => e,
                None => tape.slice_cols(e, 0, n_inputs),
            };
            Some(self.squashed(tape, angles))
        };
        match (&self.sampled, &self.noisy) {
            (Some((s, c)), _) => {
                let seed = layer_seed(layer);
                circuit_node::sampled_expect_z(
                    tape,
                    c,
                    circuit_node::SeededSampler { sampler: *s, seed },
                    theta,
                    inputs,
                    batch,
                    par,
                )
            }
            (None, Some(noisy)) => {
                circuit_node::density_expect_z(tape, noisy, theta, inputs, batch, par)
            }
            (None, None) => {
                circuit_node::fused_expect_z(tape, &self.fused.0, theta, inputs, batch, par)
            }
        }
        .map_err(op_err)
    }

    /// `squash(angles)`, or `angles` without squashing (recording nothing).
    fn squashed<T: Scalar>(&self, tape: &mut Tape<T>, angles: Var) -> Var {
        match self.squash {
            Some(squash) => squash.apply(tape, angles),
            None => angles,
        }
    }

    /// The readout `<Z_q>` rescaled, if the layer has a rescaling.
    fn rescaled<T: Scalar>(&self, tape: &mut Tape<T>, store: &ParamStore<T>, z: Var) -> Var {
        match &self.rescale {
            Some(rescale) => rescale.apply(tape, store, z),
            None => z,
        }
    }

    /// Trainable scalars: rotation angles, input scalings, readout scales and biases.
    fn num_params(&self) -> usize {
        self.circuit.n_params()
            + self.scaling.map_or(0, |_| self.rounds * self.m)
            + self.rescale.as_ref().map_or(0, Rescale::num_params)
    }

    /// Amplitude encoding's circuit inputs: the tree angles of `x` (times the per-feature
    /// scaling, if any, then squashed, if asked), `batch x (2^qubits - 1)`.
    fn amplitude_angles<T: Scalar>(
        &self,
        tape: &mut Tape<T>,
        store: &ParamStore<T>,
        x: Var,
    ) -> Result<Var, TapeOpError> {
        let v = match self.scaling {
            Some(id) => {
                let w = tape.param(store, id);
                tape.mul(x, w)
            }
            None => x,
        };
        let v = self.squashed(tape, v);
        amplitude::tape_angles(tape, v, self.circuit.n_qubits())
    }

    fn forward<T: Scalar>(
        &self,
        tape: &mut Tape<T>,
        store: &ParamStore<T>,
        x: Var,
        layer: usize,
        par: Parallelism,
    ) -> Result<Var, ModelError> {
        let op_err = |source| ModelError::TapeOp { layer, source };
        let batch = tape.shape(x).0;
        let amplitude = match self.encoding {
            Encoding::Amplitude => Some(self.amplitude_angles(tape, store, x).map_err(op_err)?),
            _ => None,
        };
        let e = self.encoding.apply(tape, x);
        let m = self.m;
        let w = self.scaling.map(|id| tape.param(store, id));
        let theta = self.theta.map(|id| tape.param(store, id));
        // Upload round r's angles `e ⊙ w_r` are recorded just before its first gate, so in
        // backward their gradient is consumed right after that round's gates (not held
        // through the whole circuit).
        let n_rounds = self.rounds;
        let mut rounds: Vec<Option<Var>> = vec![None; n_rounds];
        let s0 = tape_ops::zero_state(tape, self.circuit.n_qubits(), batch).map_err(op_err)?;
        let param = |_: &mut Tape<T>, k| TapeAngle::Shared {
            var: theta.expect("a circuit with parameters has a theta tensor"),
            index: k,
        };
        let input = |tape: &mut Tape<T>, i: usize| {
            if let Some(var) = amplitude {
                // Column i of the tree angles (the circuit's Input(i)).
                return TapeAngle::PerSample { var, col: i };
            }
            let r = i / m;
            let var = match (rounds[r], w) {
                (Some(v), _) => v,
                (None, None) => self.squashed(tape, e),
                (None, Some(w)) => {
                    let wr = if n_rounds == 1 {
                        w
                    } else {
                        tape.slice_cols(w, r * m, (r + 1) * m)
                    };
                    let scaled = tape.mul(e, wr);
                    self.squashed(tape, scaled)
                }
            };
            rounds[r] = Some(var);
            TapeAngle::PerSample { var, col: i % m }
        };
        let s =
            tape_ops::circuit_with(tape, &self.circuit, s0, param, input, par).map_err(op_err)?;
        tape_ops::expect_z(tape, s).map_err(op_err)
    }

    fn describe(&self, v: &VqcSpec) -> String {
        let enc = match v.encoding {
            Encoding::Identity => String::new(),
            Encoding::Atan => ", atan".into(),
            Encoding::Linear { lo, hi } => format!(", linear [{lo}, {hi}]"),
            Encoding::Amplitude => ", amplitude".into(),
        };
        let mut scale = if self.scaling.is_some() {
            ", scaled".to_string()
        } else {
            String::new()
        };
        if let Some(squash) = self.squash {
            scale += &format!(", {} squash", squash.name());
        }
        if self.rescale.is_some() {
            scale += ", rescaled readout";
        }
        let scale = match &self.noisy {
            Some(n) => format!("{scale}, noisy ({} channels)", n.channels().len()),
            None => scale,
        };
        let scale = match &self.sampled {
            Some((Sampler::Shots(n), _)) => format!("{scale}, {n} shots"),
            Some((Sampler::Trajectories(n), _)) => format!("{scale}, {n} trajectories"),
            None => scale,
        };
        match v.template {
            VqcTemplate::Custom => format!(
                "vqc custom {}q, {} gates{enc}{scale}",
                self.circuit.n_qubits(),
                self.circuit.ops().len()
            ),
            t => format!(
                "vqc {} {}q x {}L{enc}{scale}",
                template_name(t),
                v.qubits,
                v.layers
            ),
        }
    }
}

/// The body of a [`Model::save`] file, sealed by [`MODEL_FILE`].
#[derive(Serialize, Deserialize)]
#[serde(bound = "")]
struct ModelFile<T: Scalar> {
    scalar: String,
    spec: ModelSpec,
    params: ParamStore<T>,
}

/// The envelope of a saved model: readable JSON with an XXH3 checksum of its body.
pub const MODEL_FILE: JsonKind = JsonKind {
    what: "qsac model file",
    format: "qsac-model",
    version: 2,
    older: &[(1, "written by a qsac from before model files had checksums")],
};

impl<T: Scalar> Model<T> {
    /// The spec this model was built from.
    pub fn spec(&self) -> &ModelSpec {
        &self.spec
    }

    /// Width of the input rows the model reads.
    pub fn input_dim(&self) -> usize {
        self.spec.input
    }

    /// Width of the output rows (the last layer's, all heads together).
    pub fn output_dim(&self) -> usize {
        *self.widths.last().expect("a built model has layers")
    }

    /// How gate kernels use threads (default [`Parallelism::AUTO`]: rayon from `2^16`
    /// amplitudes per gate, e.g. 8 qubits at batch 256; results are bit-identical).
    pub fn with_parallelism(mut self, par: Parallelism) -> Self {
        self.par = par;
        self
    }

    /// How gate kernels use threads ([`Model::with_parallelism`]).
    pub fn parallelism(&self) -> Parallelism {
        self.par
    }

    /// Record VQC layers as one fused node (default) or one node per gate (the reference).
    pub fn with_gate_path(mut self, gates: GatePath) -> Self {
        self.gates = gates;
        self
    }

    /// Whether VQC layers record as one fused node or one node per gate
    /// ([`Model::with_gate_path`]).
    pub fn gate_path(&self) -> GatePath {
        self.gates
    }

    /// Head widths if the last layer is `heads`.
    pub fn heads(&self) -> Option<&[usize]> {
        match self.spec.layers.last() {
            Some(LayerSpec::Heads { units }) => Some(units),
            _ => None,
        }
    }

    /// Record the forward pass; errors (instead of panicking) if `x` is not a
    /// `batch x input_dim` tensor.
    pub fn try_forward(&self, tape: &mut Tape<T>, x: Var) -> Result<Var, ModelError> {
        match tape.value(x)? {
            Value::Tensor(t) if t.cols() == self.spec.input => {}
            Value::Tensor(t) => {
                return Err(ModelError::InputWidth {
                    expected: self.spec.input,
                    got: t.cols(),
                });
            }
            Value::State(_) => return Err(ModelError::InputNotTensor),
        }
        let mut h = x;
        for (i, layer) in self.layers.iter().enumerate() {
            h = match layer {
                Layer::Dense { dense, activation } => {
                    let y = dense.forward(tape, &self.store, h);
                    activation.apply(tape, y)
                }
                Layer::Vqc(v) => {
                    let z = match self.gates {
                        _ if v.noisy.is_some() || v.sampled.is_some() => {
                            v.forward_fused(tape, &self.store, h, i, self.par)?
                        }
                        GatePath::Fused => v.forward_fused(tape, &self.store, h, i, self.par)?,
                        GatePath::PerGate => v.forward(tape, &self.store, h, i, self.par)?,
                    };
                    v.rescaled(tape, &self.store, z)
                }
            };
        }
        Ok(h)
    }

    /// The forward pass split into the heads of a `heads` last layer (mean, log-std, ...);
    /// one output if the model has no heads.
    pub fn forward_heads(&self, tape: &mut Tape<T>, x: Var) -> Result<Vec<Var>, ModelError> {
        let y = self.try_forward(tape, x)?;
        let Some(units) = self.heads() else {
            return Ok(vec![y]);
        };
        let mut start = 0;
        Ok(units
            .iter()
            .map(|&u| {
                let v = tape.slice_cols(y, start, start + u);
                start += u;
                v
            })
            .collect())
    }

    /// Inference without recording backward data (a `no_grad` tape).
    pub fn infer(&self, x: &Tensor<T>) -> Result<Tensor<T>, ModelError> {
        let mut tape = Tape::no_grad();
        let v = tape.constant(x.clone());
        let y = self.try_forward(&mut tape, v)?;
        Ok(tape.tensor(y).clone())
    }

    /// A Keras-like table: layer, output shape, parameters, and the total.
    pub fn summary(&self) -> String {
        let mut rows = vec![(
            "input".to_string(),
            format!("(batch, {})", self.spec.input),
            "0".to_string(),
        )];
        for (i, (layer, spec)) in self.layers.iter().zip(&self.spec.layers).enumerate() {
            let (desc, n) = match (layer, spec) {
                (Layer::Dense { dense, .. }, LayerSpec::Heads { units }) => {
                    (format!("heads {units:?}"), dense.num_params())
                }
                (Layer::Dense { dense, .. }, LayerSpec::Standin { qubits }) => (
                    format!("standin {qubits}q (dense {qubits}->{qubits} tanh)"),
                    dense.num_params(),
                ),
                (Layer::Dense { dense, activation }, _) => (
                    format!("dense {} {}", dense.out_dim, activation_name(*activation)),
                    dense.num_params(),
                ),
                (Layer::Vqc(v), LayerSpec::Vqc(s)) => (v.describe(s), v.num_params()),
                (Layer::Vqc(_), _) => unreachable!("layers follow their spec"),
            };
            rows.push((
                format!("{i}: {desc}"),
                format!("(batch, {})", self.widths[i]),
                n.to_string(),
            ));
        }
        let w0 = rows.iter().map(|r| r.0.len()).max().unwrap_or(0).max(5);
        let w1 = rows.iter().map(|r| r.1.len()).max().unwrap_or(0).max(12);
        let w2 = rows.iter().map(|r| r.2.len()).max().unwrap_or(0).max(6);
        let line = "-".repeat(w0 + w1 + w2 + 4);
        let mut s = format!(
            "{:<w0$}  {:<w1$}  {:>w2$}\n{line}\n",
            "Layer", "Output shape", "Params"
        );
        for (a, b, c) in &rows {
            s += &format!("{a:<w0$}  {b:<w1$}  {c:>w2$}\n");
        }
        s += &format!(
            "{line}\nTotal params: {} ({} scalar)\n",
            self.num_params(),
            T::NAME
        );
        s
    }

    /// Write spec and parameters as JSON sealed with a checksum ([`MODEL_FILE`]), atomically
    /// (temporary file, then rename).
    pub fn save(&self, path: impl AsRef<std::path::Path>) -> Result<(), ModelError> {
        let path = path.as_ref();
        let body = ModelFile {
            scalar: T::NAME.into(),
            spec: self.spec.clone(),
            params: self.store.clone(),
        };
        let body = serde_json::to_string(&body).map_err(|source| ModelError::Json {
            path: path.display().to_string(),
            source,
        })?;
        let io = |source| ModelError::Io {
            path: path.display().to_string(),
            source,
        };
        let mut tmp = path.as_os_str().to_owned();
        tmp.push(".tmp");
        std::fs::write(&tmp, MODEL_FILE.seal(&body)).map_err(io)?;
        std::fs::rename(&tmp, path).map_err(io)
    }

    /// Read a file written by [`Model::save`] (either scalar type; values are converted),
    /// checking its checksum first.
    pub fn load(path: impl AsRef<std::path::Path>) -> Result<Self, ModelError> {
        let path = path.as_ref();
        let p = path.display().to_string();
        let text = crate::input::read_text(path).map_err(|source| ModelError::Io {
            path: p.clone(),
            source,
        })?;
        let body = MODEL_FILE.open(path, &text)?;
        let file: ModelFile<T> =
            serde_json::from_str(body).map_err(|source| ModelError::Json { path: p, source })?;
        // The rng only fills values that are overwritten at once.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let mut model = file.spec.build::<T>(&mut rng)?;
        model.store.copy_from(&file.params)?;
        Ok(model)
    }
}

fn activation_name(a: Activation) -> &'static str {
    match a {
        Activation::Identity => "identity",
        Activation::Relu => "relu",
        Activation::Tanh => "tanh",
        Activation::Sigmoid => "sigmoid",
        Activation::Softplus => "softplus",
    }
}

impl<T: Scalar> Module<T> for Model<T> {
    fn params(&self) -> &ParamStore<T> {
        &self.store
    }
    fn params_mut(&mut self) -> &mut ParamStore<T> {
        &mut self.store
    }
    /// Panics with the [`ModelError`] message if `x` is not `batch x input_dim` (the only
    /// failure left after `build`); use [`Model::try_forward`] to get the error instead.
    #[track_caller]
    fn forward(&self, tape: &mut Tape<T>, x: Var) -> Var {
        match self.try_forward(tape, x) {
            Ok(y) => y,
            Err(e) => panic!("{e}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn models_are_send_and_sync() {
        // SAC evaluates critics from rayon tasks and moves models across threads.
        fn check<S: Send + Sync>() {}
        check::<Model<f32>>();
        check::<Model<f64>>();
    }

    #[test]
    fn reuploading_layers_build_the_circuits_template_with_their_entangler() {
        use crate::models::{Entangler, Vqc};
        for ent in [Entangler::Ring, Entangler::Linear, Entangler::AllToAll] {
            let vqc = Vqc::reuploading(4, 3).entangle(ent).input_scaling(false);
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
            let model = Model::<f64>::builder(4).vqc(vqc).build(&mut rng).unwrap();
            let Layer::Vqc(v) = &model.layers[0] else {
                panic!("a vqc layer")
            };
            assert_eq!(v.circuit, templates::reuploading_with(4, 3, ent, true));
        }
    }

    use crate::models::{Squash, Vqc};
    use qsac_autodiff::gradcheck::uniform_tensor;

    fn rng(seed: u64) -> rand_chacha::ChaCha8Rng {
        rand_chacha::ChaCha8Rng::seed_from_u64(seed)
    }

    /// `Σ w ⊙ model(x)` without a tape.
    fn weighted(m: &Model<f64>, x: &Tensor<f64>, w: &Tensor<f64>) -> f64 {
        let y = m.infer(x).unwrap();
        y.data().iter().zip(w.data()).map(|(a, b)| a * b).sum()
    }

    /// Checks the tape's gradient of `Σ w ⊙ model(x)` in every parameter scalar and every
    /// input against central differences (error `|a - n| / max(1, |a|, |n|)` below 1e-6);
    /// returns how many partials it compared.
    fn check_finite_differences(m: &Model<f64>, x: &Tensor<f64>, w: &Tensor<f64>) -> usize {
        let mut tape = Tape::new();
        let xv = tape.leaf_with_grad(x.clone());
        let y = m.forward(&mut tape, xv);
        let wv = tape.constant(w.clone());
        let yw = tape.mul(y, wv);
        let l = tape.sum(yw);
        let g = tape.backward(l).unwrap();
        let eps = 1e-6;
        let err = |a: f64, n: f64| (a - n).abs() / 1f64.max(a.abs()).max(n.abs());
        let mut checked = 0;
        for id in m.params().ids() {
            let analytic = g
                .param(m.params(), id)
                .expect("every parameter has a gradient");
            for j in 0..m.params().get(id).len() {
                let mut mp = m.clone();
                let v = mp.params().get(id).data()[j];
                mp.params_mut().get_mut(id).data_mut()[j] = v + eps;
                let lp = weighted(&mp, x, w);
                mp.params_mut().get_mut(id).data_mut()[j] = v - eps;
                let lm = weighted(&mp, x, w);
                let (a, n) = (analytic.data()[j], (lp - lm) / (2.0 * eps));
                assert!(
                    err(a, n) < 1e-6,
                    "{} [{j}]: {a} vs {n}",
                    m.params().name(id)
                );
                checked += 1;
            }
        }
        let gx = g.tensor(xv).unwrap();
        for j in 0..x.len() {
            let mut xp = x.clone();
            xp.data_mut()[j] = x.data()[j] + eps;
            let lp = weighted(m, &xp, w);
            xp.data_mut()[j] = x.data()[j] - eps;
            let lm = weighted(m, &xp, w);
            let (a, n) = (gx.data()[j], (lp - lm) / (2.0 * eps));
            assert!(err(a, n) < 1e-6, "input [{j}]: {a} vs {n}");
            checked += 1;
        }
        checked
    }

    /// Moves the readout scale and bias away from the identity, where a wrong gradient of
    /// either would hide behind `s = 1`, `b = 0`.
    fn perturb_readout(m: &mut Model<f64>, seed: u64) {
        let ids: Vec<ParamId> = m.params().ids().collect();
        for id in ids {
            let name = m.params().name(id).to_string();
            if name.ends_with(".readout_scale") || name.ends_with(".readout_bias") {
                let cols = m.params().get(id).cols();
                *m.params_mut().get_mut(id) = uniform_tensor(1, cols, -2.0, 2.0, seed);
            }
        }
    }

    #[test]
    fn rescale_and_squash_gradients_match_finite_differences_on_both_gate_paths() {
        let x = uniform_tensor(4, 3, -1.5, 1.5, 11);
        let w = uniform_tensor(4, 2, -1.0, 1.0, 12);
        for (k, squash) in [None, Some(Squash::Tanh), Some(Squash::Atan)]
            .into_iter()
            .enumerate()
        {
            for scaled in [true, false] {
                let mut vqc = Vqc::reuploading(3, 2).input_scaling(scaled).rescale(true);
                if let Some(s) = squash {
                    vqc = vqc.squash(s);
                }
                let mut m = Model::<f64>::builder(3)
                    .dense(3, Activation::Tanh)
                    .vqc(vqc)
                    .dense(2, Activation::Identity)
                    .build(&mut rng(7 + k as u64))
                    .unwrap();
                perturb_readout(&mut m, 13 + k as u64);
                // 3x3+3 dense, 3*3 + 2*3 rotations, 2*3 scalings (if on), 3 + 3 readout,
                // 3x2+2 dense; 12 inputs.
                let expected = 12 + 15 + if scaled { 6 } else { 0 } + 6 + 8 + 12;
                for path in [GatePath::Fused, GatePath::PerGate] {
                    let m = m.clone().with_gate_path(path);
                    assert_eq!(check_finite_differences(&m, &x, &w), expected, "{path:?}");
                }
            }
        }
    }

    #[test]
    fn squash_with_amplitude_encoding_matches_finite_differences() {
        // The squashing acts on the scaled features before the rotation tree.
        let mut m = Model::<f64>::builder(3)
            .vqc(
                Vqc::reuploading(2, 2)
                    .encoding(Encoding::Amplitude)
                    .squash(Squash::Tanh)
                    .rescale(true),
            )
            .dense(2, Activation::Identity)
            .build(&mut rng(5))
            .unwrap();
        perturb_readout(&mut m, 6);
        let x = uniform_tensor(3, 3, 0.2, 1.5, 7);
        let w = uniform_tensor(3, 2, -1.0, 1.0, 8);
        // 3*2 + 2*2 rotations, 3 scalings, 2 + 2 readout, 2x2+2 dense; 9 inputs.
        assert_eq!(check_finite_differences(&m, &x, &w), 10 + 3 + 4 + 6 + 9);
    }

    #[test]
    fn rescale_starts_as_the_identity_and_squash_changes_the_angles() {
        let x = uniform_tensor(5, 4, -2.0, 2.0, 3);
        let build = |vqc: Vqc| {
            Model::<f64>::builder(4)
                .vqc(vqc)
                .build(&mut rng(9))
                .unwrap()
        };
        let plain = build(Vqc::reuploading(4, 3));
        let rescaled = build(Vqc::reuploading(4, 3).rescale(true));
        // The rescaling draws nothing from the rng and starts at s = 1, b = 0: bit-identical.
        assert_eq!(plain.infer(&x).unwrap(), rescaled.infer(&x).unwrap());
        assert_eq!(rescaled.num_params(), plain.num_params() + 2 * 4);
        for squash in [Squash::Tanh, Squash::Atan] {
            let squashed = build(Vqc::reuploading(4, 3).squash(squash));
            assert_eq!(squashed.num_params(), plain.num_params(), "no parameters");
            assert_ne!(plain.infer(&x).unwrap(), squashed.infer(&x).unwrap());
            // And it is the map of the angles: squash(x) fed to the plain layer without
            // scaling (scaling is 1 at build, so w ⊙ x = x) gives the same readout.
            let unscaled = build(Vqc::reuploading(4, 3).input_scaling(false));
            let squashed_unscaled =
                build(Vqc::reuploading(4, 3).input_scaling(false).squash(squash));
            let f = match squash {
                Squash::Tanh => f64::tanh,
                Squash::Atan => f64::atan,
            };
            let xs = Tensor::from_fn(5, 4, |r, c| f(x.get(r, c)));
            let a = unscaled.infer(&xs).unwrap();
            let b = squashed_unscaled.infer(&x).unwrap();
            assert!(a.max_abs_diff(&b) < 1e-12, "{squash:?}");
        }
        let s = rescaled.summary();
        assert!(s.contains("rescaled readout"), "{s}");
        assert!(
            s.contains(&format!("{}", 3 * 4 * 2 + 2 * 4 + 4 * 3 + 2 * 4)),
            "{s}"
        );
        let s = build(Vqc::reuploading(4, 3).squash(Squash::Atan)).summary();
        assert!(s.contains("atan squash"), "{s}");
    }

    #[test]
    fn standin_is_dense_tanh_of_the_vqcs_shape() {
        // The paper's critic with its VQC swapped for the stand-in: 8 -> 8 -> standin 8 ->
        // 8 relu -> 1.
        let critic = Model::<f32>::builder(8)
            .dense(8, Activation::Identity)
            .standin(8)
            .dense(8, Activation::Relu)
            .dense(1, Activation::Identity)
            .build(&mut rng(0))
            .unwrap();
        // 8x8+8 three times, then 8+1.
        assert_eq!(critic.num_params(), 72 + 72 + 72 + 9);
        assert_eq!(critic.num_params(), 225);
        let s = critic.summary();
        assert!(s.contains("1: standin 8q (dense 8->8 tanh)"), "{s}");
        assert!(s.contains("Total params: 225"), "{s}");

        // Its output is tanh of a dense layer: in (-1, 1), as <Z>.
        let m = Model::<f64>::builder(3)
            .standin(3)
            .build(&mut rng(1))
            .unwrap();
        let x = uniform_tensor(6, 3, -50.0, 50.0, 2);
        let y = m.infer(&x).unwrap();
        assert!(y.data().iter().all(|v| v.abs() <= 1.0), "{y:?}");
        let dense = Model::<f64>::builder(3)
            .dense(3, Activation::Tanh)
            .build(&mut rng(1))
            .unwrap();
        assert_eq!(
            dense.infer(&x).unwrap(),
            y,
            "the same layer, the same draws"
        );
        assert_eq!(
            check_finite_differences(
                &m,
                &uniform_tensor(2, 3, -1.0, 1.0, 4),
                &uniform_tensor(2, 3, -1.0, 1.0, 5)
            ),
            12 + 6
        );

        let e = Model::<f32>::builder(8)
            .dense(6, Activation::Identity)
            .standin(8)
            .build(&mut rng(0))
            .unwrap_err();
        assert!(
            matches!(
                e,
                ModelError::StandinWidth {
                    layer: 1,
                    qubits: 8,
                    width: 6
                }
            ),
            "{e}"
        );
        assert!(e.to_string().starts_with("layer 1 (standin):"), "{e}");
    }

    #[test]
    fn split_rounds_gives_each_encoding_layer_its_columns() {
        // Reuploading(3, 2): encoding layer r reads Input(q); after the split Input(3 r + q).
        let c = templates::reuploading(3, 2);
        let (s, rounds) = split_rounds(&c, 3).unwrap();
        assert_eq!((rounds, s.n_inputs(), s.n_params()), (2, 6, c.n_params()));
        let cols: Vec<usize> = s
            .ops()
            .iter()
            .filter_map(|o| match o.angles.first() {
                Some(Angle::Input(i)) => Some(*i),
                _ => None,
            })
            .collect();
        assert_eq!(cols, vec![0, 1, 2, 3, 4, 5]);
    }
}
