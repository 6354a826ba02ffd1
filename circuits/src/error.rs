//! The crate's error type: every variant carries the culprit (op index, wire, field).

use thiserror::Error;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum CircuitError {
    #[error("op {op}: wire {wire} out of range for {n_qubits} qubits")]
    WireOutOfRange {
        op: usize,
        wire: usize,
        n_qubits: usize,
    },
    #[error("op {op}: gate {gate} acts on {expected} wire(s), got {got}")]
    WrongWireCount {
        op: usize,
        gate: &'static str,
        expected: usize,
        got: usize,
    },
    #[error("op {op}: wire {wire} used twice")]
    DuplicateWire { op: usize, wire: usize },
    #[error("op {op}: gate {gate} takes {expected} angle(s), got {got}")]
    WrongAngleCount {
        op: usize,
        gate: &'static str,
        expected: usize,
        got: usize,
    },
    #[error("op {op}: angle {slot} is not finite ({value})")]
    NonFiniteAngle { op: usize, slot: usize, value: f64 },
    #[error("op {op}: parameter index {index} out of range for {n_params} parameters")]
    ParamOutOfRange {
        op: usize,
        index: usize,
        n_params: usize,
    },
    #[error("a circuit needs at least one qubit")]
    NoQubits,
    #[error("{n_qubits} qubits is too many for a statevector (at most 30)")]
    TooManyQubits { n_qubits: usize },
    #[error("expected {expected} parameter values, got {got}")]
    ParamCount { expected: usize, got: usize },
    #[error("parameter {index} is not finite ({value})")]
    NonFiniteParam { index: usize, value: f64 },
    #[error("inputs: expected batch x {n_inputs} = {expected} values, got {got}")]
    InputShape {
        n_inputs: usize,
        expected: usize,
        got: usize,
    },
    #[error("batch must be at least 1")]
    EmptyBatch,
    #[error("observable term {term}: wire {wire} out of range for {n_qubits} qubits")]
    ObservableWire {
        term: usize,
        wire: usize,
        n_qubits: usize,
    },
    #[error("observable term {term}: `{symbol}` is not a Pauli (use I, X, Y or Z)")]
    BadPauli { term: usize, symbol: char },
    #[error("observable term {term}: {n_paulis} Pauli letter(s) for {n_wires} wire(s)")]
    PauliWireCount {
        term: usize,
        n_paulis: usize,
        n_wires: usize,
    },
    #[error("observable term {term}: wire {wire} used twice")]
    ObservableDuplicateWire { term: usize, wire: usize },
    #[error("observable term {term}: coefficient is not finite ({value})")]
    NonFiniteCoeff { term: usize, value: f64 },
    #[error("upstream weights: expected batch x n_qubits = {expected} values, got {got}")]
    UpstreamShape { expected: usize, got: usize },
    #[error("shots must be at least 1")]
    NoShots,
    #[error("trajectories must be at least 1")]
    NoTrajectories,
    #[error("op {op}: channel {channel} acts on {expected} wire(s), got {got}")]
    ChannelWireCount {
        op: usize,
        channel: &'static str,
        expected: usize,
        got: usize,
    },
    #[error("op {op}: {source}")]
    ChannelParam {
        op: usize,
        source: crate::channel::ChannelError,
    },
    #[error("{n_qubits} qubits is too many for the density-matrix backend (at most {max})")]
    DensityTooManyQubits { n_qubits: usize, max: usize },
    #[error(
        "amplitude encoding: {width} features do not fit {n_qubits} qubits (at most 2^{n_qubits})"
    )]
    AmplitudeWidth { width: usize, n_qubits: usize },
    #[error("amplitude encoding: sample {sample}, feature {feature} is not finite ({value})")]
    NonFiniteFeature {
        sample: usize,
        feature: usize,
        value: f64,
    },
}
