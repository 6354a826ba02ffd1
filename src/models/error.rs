//! Errors of building, running, saving and loading models: each names the layer (index and
//! kind) or the file at fault.

use qsac_autodiff::ParamError;
use qsac_circuits::CircuitError;
use qsac_circuits::tape_ops::TapeOpError;

/// The largest VQC register a model accepts (a 2^20 statevector per sample is already 16 MiB
/// in f64; batches of them do not fit).
pub const MAX_VQC_QUBITS: usize = 20;

#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("the model input width must be at least 1")]
    ZeroInput,
    #[error("the model has no layers")]
    NoLayers,
    #[error("layer {layer} ({kind}): zero units")]
    ZeroUnits { layer: usize, kind: &'static str },
    #[error("layer {layer} (heads): no heads given")]
    NoHeads { layer: usize },
    #[error(
        "layer {layer} (vqc): {qubits} qubits fed {width} features; the template encodes one feature per qubit (put a dense layer of {qubits} units before it)"
    )]
    VqcWidth {
        layer: usize,
        qubits: usize,
        width: usize,
    },
    #[error(
        "layer {layer} (standin): it stands in for a VQC of {qubits} qubits and is fed {width} features; it reads one feature per qubit (put a dense layer of {qubits} units before it)"
    )]
    StandinWidth {
        layer: usize,
        qubits: usize,
        width: usize,
    },
    #[error("layer {layer} (vqc): the custom circuit reads {n_inputs} features, fed {width}")]
    CustomWidth {
        layer: usize,
        n_inputs: usize,
        width: usize,
    },
    #[error("layer {layer} (vqc): zero qubits")]
    ZeroQubits { layer: usize },
    #[error("layer {layer} (vqc): zero layers")]
    ZeroLayers { layer: usize },
    #[error("layer {layer} (vqc): {qubits} qubits is more than the supported {max}")]
    TooManyQubits {
        layer: usize,
        qubits: usize,
        max: usize,
    },
    #[error("the model's input width {input} is more than the limit {max}")]
    InputTooWide { input: usize, max: usize },
    #[error("layer {layer} ({kind}): {key} = {value} is more than the limit {max}")]
    TooLarge {
        layer: usize,
        kind: &'static str,
        key: &'static str,
        value: usize,
        max: usize,
    },
    #[error(
        "layer {layer} ({kind}): {key} = {value} brings the model to {params} parameters, more \
         than the limit {max} (2^28)"
    )]
    TooManyParams {
        layer: usize,
        kind: &'static str,
        key: &'static str,
        value: usize,
        params: u64,
        max: usize,
    },
    #[error("layer {layer} (vqc): template \"custom\" needs a `circuit`")]
    MissingCircuit { layer: usize },
    #[error("layer {layer} (vqc): a `circuit` is given with template {template}; use \"custom\"")]
    UnexpectedCircuit {
        layer: usize,
        template: &'static str,
    },
    #[error(
        "layer {layer} (vqc): the custom circuit has {circuit} qubits, the layer says {qubits}"
    )]
    CircuitQubits {
        layer: usize,
        circuit: usize,
        qubits: usize,
    },
    #[error("layer {layer} (vqc): the custom circuit reads no input features")]
    CustomNoInputs { layer: usize },
    #[error("layer {layer} (vqc): linear encoding needs finite lo < hi, got [{lo}, {hi}]")]
    BadEncoding { layer: usize, lo: f64, hi: f64 },
    #[error(
        "layer {layer} (vqc): amplitude encoding of {width} features needs at least {needed} qubits (2^qubits >= features), the layer has {qubits}"
    )]
    AmplitudeWidth {
        layer: usize,
        width: usize,
        qubits: usize,
        needed: usize,
    },
    #[error(
        "layer {layer} (vqc): with amplitude encoding a custom circuit is the trainable part after the encoding and must read no input features; it reads {n_inputs}"
    )]
    AmplitudeCustomInputs { layer: usize, n_inputs: usize },
    #[error("model input has {got} columns, the model expects {expected}")]
    InputWidth { expected: usize, got: usize },
    #[error("model input is a state; a model reads a batch x features tensor")]
    InputNotTensor,
    #[error("layer {layer} (vqc): {source}")]
    Circuit { layer: usize, source: CircuitError },
    #[error("layer {layer} (vqc): {reason}")]
    Sampling { layer: usize, reason: &'static str },
    #[error("layer {layer} (vqc): {source}")]
    TapeOp { layer: usize, source: TapeOpError },
    #[error("layer {layer} (vqc): {source}")]
    Noise {
        layer: usize,
        source: qsac_circuits::noise::NoiseError,
    },
    #[error(transparent)]
    Tape(#[from] qsac_autodiff::TapeError),
    #[error(transparent)]
    Param(#[from] ParamError),
    #[error("reading or writing {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("parsing model file {path}: {source}")]
    Json {
        path: String,
        source: serde_json::Error,
    },
    #[error(transparent)]
    Integrity(#[from] crate::integrity::IntegrityError),
}
