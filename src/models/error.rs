//! Errors of building, running, saving and loading models: each names the layer (index and
//! kind) or the file at fault.

use qsac_autodiff::ParamError;
use qsac_circuits::CircuitError;
use qsac_circuits::tape::ops::TapeOpError;

/// The largest VQC register a model accepts (a 2^20 statevector per sample is already 16 MiB
/// in f64; batches of them do not fit).
pub const MAX_VQC_QUBITS: usize = 20;

/// Why a model could not be built, run, saved or loaded. `layer` is always the index of the
/// layer at fault in the model's spec (0: the first layer after the input).
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The spec's input width is 0.
    #[error("the model input width must be at least 1")]
    ZeroInput,
    /// The spec lists no layers.
    #[error("the model has no layers")]
    NoLayers,
    /// A dense or heads layer of zero units.
    #[error("layer {layer} ({kind}): zero units")]
    ZeroUnits {
        /// Index of the layer.
        layer: usize,
        /// The layer's kind ("dense", "heads").
        kind: &'static str,
    },
    /// A heads layer with an empty list of heads.
    #[error("layer {layer} (heads): no heads given")]
    NoHeads {
        /// Index of the layer.
        layer: usize,
    },
    /// A template VQC fed another number of features than it has qubits.
    #[error(
        "layer {layer} (vqc): {qubits} qubits fed {width} features; the template encodes one feature per qubit (put a dense layer of {qubits} units before it)"
    )]
    VqcWidth {
        /// Index of the layer.
        layer: usize,
        /// Qubits of the VQC.
        qubits: usize,
        /// Features the previous layer gives it.
        width: usize,
    },
    /// A classical stand-in fed another number of features than the qubits it stands in for.
    #[error(
        "layer {layer} (standin): it stands in for a VQC of {qubits} qubits and is fed {width} features; it reads one feature per qubit (put a dense layer of {qubits} units before it)"
    )]
    StandinWidth {
        /// Index of the layer.
        layer: usize,
        /// Qubits of the VQC it stands in for.
        qubits: usize,
        /// Features the previous layer gives it.
        width: usize,
    },
    /// A custom circuit fed another number of features than it reads.
    #[error("layer {layer} (vqc): the custom circuit reads {n_inputs} features, fed {width}")]
    CustomWidth {
        /// Index of the layer.
        layer: usize,
        /// Input features the circuit reads (`Angle::Input` slots).
        n_inputs: usize,
        /// Features the previous layer gives it.
        width: usize,
    },
    /// A VQC of zero qubits.
    #[error("layer {layer} (vqc): zero qubits")]
    ZeroQubits {
        /// Index of the layer.
        layer: usize,
    },
    /// A template VQC of zero ansatz layers.
    #[error("layer {layer} (vqc): zero layers")]
    ZeroLayers {
        /// Index of the layer.
        layer: usize,
    },
    /// A VQC larger than [`MAX_VQC_QUBITS`].
    #[error("layer {layer} (vqc): {qubits} qubits is more than the supported {max}")]
    TooManyQubits {
        /// Index of the layer.
        layer: usize,
        /// Qubits asked for.
        qubits: usize,
        /// The limit, [`MAX_VQC_QUBITS`].
        max: usize,
    },
    /// The model's input width is above the size limit for specs.
    #[error("the model's input width {input} is more than the limit {max}")]
    InputTooWide {
        /// The input width asked for.
        input: usize,
        /// The limit.
        max: usize,
    },
    /// One size of a layer (units, heads, layers) is above the limit for specs.
    #[error("layer {layer} ({kind}): {key} = {value} is more than the limit {max}")]
    TooLarge {
        /// Index of the layer.
        layer: usize,
        /// The layer's kind.
        kind: &'static str,
        /// The spec key that is too large.
        key: &'static str,
        /// Its value.
        value: usize,
        /// The limit.
        max: usize,
    },
    /// A layer that would take the model's parameter count above 2^28.
    #[error(
        "layer {layer} ({kind}): {key} = {value} brings the model to {params} parameters, more \
         than the limit {max} (2^28)"
    )]
    TooManyParams {
        /// Index of the layer.
        layer: usize,
        /// The layer's kind.
        kind: &'static str,
        /// The spec key whose value makes the count.
        key: &'static str,
        /// Its value.
        value: usize,
        /// The model's parameter count up to and including this layer.
        params: u64,
        /// The limit, 2^28.
        max: usize,
    },
    /// Template "custom" without a `circuit`.
    #[error("layer {layer} (vqc): template \"custom\" needs a `circuit`")]
    MissingCircuit {
        /// Index of the layer.
        layer: usize,
    },
    /// A `circuit` given with a named template.
    #[error("layer {layer} (vqc): a `circuit` is given with template {template}; use \"custom\"")]
    UnexpectedCircuit {
        /// Index of the layer.
        layer: usize,
        /// The template named instead of "custom".
        template: &'static str,
    },
    /// A custom circuit whose register differs from the layer's `qubits`.
    #[error(
        "layer {layer} (vqc): the custom circuit has {circuit} qubits, the layer says {qubits}"
    )]
    CircuitQubits {
        /// Index of the layer.
        layer: usize,
        /// Qubits of the circuit.
        circuit: usize,
        /// Qubits the layer declares.
        qubits: usize,
    },
    /// A custom circuit (angle-encoded) with no `Angle::Input` slot: it would ignore its input.
    #[error("layer {layer} (vqc): the custom circuit reads no input features")]
    CustomNoInputs {
        /// Index of the layer.
        layer: usize,
    },
    /// A linear encoding whose range is not finite with `lo < hi`.
    #[error("layer {layer} (vqc): linear encoding needs finite lo < hi, got [{lo}, {hi}]")]
    BadEncoding {
        /// Index of the layer.
        layer: usize,
        /// Lower end of the feature range.
        lo: f64,
        /// Upper end of the feature range.
        hi: f64,
    },
    /// Amplitude encoding of more features than `2^qubits` amplitudes.
    #[error(
        "layer {layer} (vqc): amplitude encoding of {width} features needs at least {needed} qubits (2^qubits >= features), the layer has {qubits}"
    )]
    AmplitudeWidth {
        /// Index of the layer.
        layer: usize,
        /// Features to encode.
        width: usize,
        /// Qubits of the layer.
        qubits: usize,
        /// Fewest qubits that hold `width` amplitudes.
        needed: usize,
    },
    /// Amplitude encoding with a custom circuit that also reads input features.
    #[error(
        "layer {layer} (vqc): with amplitude encoding a custom circuit is the trainable part after the encoding and must read no input features; it reads {n_inputs}"
    )]
    AmplitudeCustomInputs {
        /// Index of the layer.
        layer: usize,
        /// Input features the circuit reads.
        n_inputs: usize,
    },
    /// A forward pass on a batch of the wrong width.
    #[error("model input has {got} columns, the model expects {expected}")]
    InputWidth {
        /// The model's input width.
        expected: usize,
        /// Columns of the batch given.
        got: usize,
    },
    /// A forward pass on a statevector value instead of a tensor.
    #[error("model input is a state; a model reads a batch x features tensor")]
    InputNotTensor,
    /// The simulator rejected the layer's circuit.
    #[error("layer {layer} (vqc): {source}")]
    Circuit {
        /// Index of the layer.
        layer: usize,
        /// The circuit error.
        source: CircuitError,
    },
    /// A shots or trajectories setting the layer cannot run (zero shots, trajectories without
    /// a noise model, both at once, ...).
    #[error("layer {layer} (vqc): {reason}")]
    Sampling {
        /// Index of the layer.
        layer: usize,
        /// What is not supported.
        reason: &'static str,
    },
    /// Putting the circuit on the tape failed.
    #[error("layer {layer} (vqc): {source}")]
    TapeOp {
        /// Index of the layer.
        layer: usize,
        /// The tape-op error.
        source: TapeOpError,
    },
    /// The layer's noise model is invalid for its circuit.
    #[error("layer {layer} (vqc): {source}")]
    Noise {
        /// Index of the layer.
        layer: usize,
        /// What the noise model got wrong.
        source: qsac_circuits::ir::noise::NoiseError,
    },
    /// Recording or backward on the tape failed.
    #[error(transparent)]
    Tape(#[from] qsac_autodiff::TapeError),
    /// The parameter store rejected a parameter (a duplicate name, a shape on loading).
    #[error(transparent)]
    Param(#[from] ParamError),
    /// Reading or writing a model file failed.
    #[error("reading or writing {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A model file is not valid JSON of a model.
    #[error("parsing model file {path}: {source}")]
    Json {
        /// The file.
        path: String,
        /// The parse error.
        source: serde_json::Error,
    },
    /// A model file failed its checksum.
    #[error(transparent)]
    Integrity(#[from] crate::integrity::IntegrityError),
}
