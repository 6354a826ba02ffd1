//! The crate's error type: every variant carries the culprit (op index, wire, field).

use thiserror::Error;

/// Why a circuit, its arguments, an observable or an engine call was rejected; each variant
/// names the culprit (op or term index, wire, slot) and the bound it broke.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum CircuitError {
    /// A shift asked for an angle slot that the op does not have, or an op past the end.
    #[error("op {op}: no angle slot {slot} to shift (the circuit has {n_ops} ops)")]
    ShiftOutOfRange {
        /// Index of the op in the circuit's op list.
        op: usize,
        /// The angle slot asked for (0 for single-angle gates; 0..3 for `u3`).
        slot: usize,
        /// How many ops the circuit has.
        n_ops: usize,
    },
    /// The engine does not implement this method (e.g. an adjoint pass on a sampled backend).
    #[error("the {engine} engine has no {method}")]
    Unsupported {
        /// The engine's name.
        engine: &'static str,
        /// The method it lacks.
        method: &'static str,
    },
    /// A VJP was handed forward memory that another engine (or another scalar type) kept.
    #[error("the {engine} engine was given forward memory it did not keep")]
    ForeignMemory {
        /// The engine's name.
        engine: &'static str,
    },
    /// A gate names a wire at or past the circuit's qubit count.
    #[error("op {op}: wire {wire} out of range for {n_qubits} qubits")]
    WireOutOfRange {
        /// Index of the op in the circuit's op list.
        op: usize,
        /// The offending wire.
        wire: usize,
        /// The circuit's qubit count.
        n_qubits: usize,
    },
    /// A gate was given a different number of wires than it acts on.
    #[error("op {op}: gate {gate} acts on {expected} wire(s), got {got}")]
    WrongWireCount {
        /// Index of the op in the circuit's op list.
        op: usize,
        /// The gate's name, as in the circuit file (`"cx"`, `"rx"`, ...).
        gate: &'static str,
        /// Wires the gate acts on.
        expected: usize,
        /// Wires it was given.
        got: usize,
    },
    /// A multi-qubit gate names the same wire twice.
    #[error("op {op}: wire {wire} used twice")]
    DuplicateWire {
        /// Index of the op in the circuit's op list.
        op: usize,
        /// The repeated wire.
        wire: usize,
    },
    /// A gate was given a different number of angles than it takes.
    #[error("op {op}: gate {gate} takes {expected} angle(s), got {got}")]
    WrongAngleCount {
        /// Index of the op in the circuit's op list.
        op: usize,
        /// The gate's name, as in the circuit file.
        gate: &'static str,
        /// Angles the gate takes (0, 1 or 3).
        expected: usize,
        /// Angles it was given.
        got: usize,
    },
    /// A constant angle is NaN or infinite.
    #[error("op {op}: angle {slot} is not finite ({value})")]
    NonFiniteAngle {
        /// Index of the op in the circuit's op list.
        op: usize,
        /// The angle slot within the op.
        slot: usize,
        /// The value found, in radians.
        value: f64,
    },
    /// An angle refers to a trainable parameter index the circuit does not have.
    #[error("op {op}: parameter index {index} out of range for {n_params} parameters")]
    ParamOutOfRange {
        /// Index of the op in the circuit's op list.
        op: usize,
        /// The parameter index referred to.
        index: usize,
        /// How many trainable parameters the circuit has.
        n_params: usize,
    },
    /// The circuit was declared with zero qubits.
    #[error("a circuit needs at least one qubit")]
    NoQubits,
    /// The statevector of this many qubits would not fit (the limit is 30).
    #[error("{n_qubits} qubits is too many for a statevector (at most 30)")]
    TooManyQubits {
        /// The qubit count asked for.
        n_qubits: usize,
    },
    /// The parameter slice has a different length from the circuit's parameter count.
    #[error("expected {expected} parameter values, got {got}")]
    ParamCount {
        /// The circuit's parameter count.
        expected: usize,
        /// The slice's length.
        got: usize,
    },
    /// A parameter value is NaN or infinite.
    #[error("parameter {index} is not finite ({value})")]
    NonFiniteParam {
        /// Index into the parameter slice.
        index: usize,
        /// The value found, in radians.
        value: f64,
    },
    /// The input slice is not `batch x n_inputs` long (row-major, one row a sample).
    #[error("inputs: expected batch x {n_inputs} = {expected} values, got {got}")]
    InputShape {
        /// Inputs per sample the circuit reads.
        n_inputs: usize,
        /// `batch * n_inputs`.
        expected: usize,
        /// The slice's length.
        got: usize,
    },
    /// A batch size of zero was asked for.
    #[error("batch must be at least 1")]
    EmptyBatch,
    /// An observable term names a wire at or past the qubit count.
    #[error("observable term {term}: wire {wire} out of range for {n_qubits} qubits")]
    ObservableWire {
        /// Index of the term in the observable.
        term: usize,
        /// The offending wire.
        wire: usize,
        /// The circuit's qubit count.
        n_qubits: usize,
    },
    /// An observable term has a letter other than I, X, Y or Z.
    #[error("observable term {term}: `{symbol}` is not a Pauli (use I, X, Y or Z)")]
    BadPauli {
        /// Index of the term in the observable.
        term: usize,
        /// The letter found.
        symbol: char,
    },
    /// An observable term has a different number of Pauli letters from wires.
    #[error("observable term {term}: {n_paulis} Pauli letter(s) for {n_wires} wire(s)")]
    PauliWireCount {
        /// Index of the term in the observable.
        term: usize,
        /// Letters in the term's Pauli string.
        n_paulis: usize,
        /// Wires the term lists.
        n_wires: usize,
    },
    /// An observable term names the same wire twice.
    #[error("observable term {term}: wire {wire} used twice")]
    ObservableDuplicateWire {
        /// Index of the term in the observable.
        term: usize,
        /// The repeated wire.
        wire: usize,
    },
    /// An observable term's coefficient is NaN or infinite.
    #[error("observable term {term}: coefficient is not finite ({value})")]
    NonFiniteCoeff {
        /// Index of the term in the observable.
        term: usize,
        /// The coefficient found.
        value: f64,
    },
    /// The upstream weights of a vector-Jacobian product are not `batch x n_qubits` long.
    #[error("upstream weights: expected batch x n_qubits = {expected} values, got {got}")]
    UpstreamShape {
        /// `batch * n_qubits`.
        expected: usize,
        /// The slice's length.
        got: usize,
    },
    /// A sampled evaluation was asked for with zero shots.
    #[error("shots must be at least 1")]
    NoShots,
    /// A Monte Carlo evaluation was asked for with zero trajectories.
    #[error("trajectories must be at least 1")]
    NoTrajectories,
    /// A noise channel was given a different number of wires than it acts on.
    #[error("op {op}: channel {channel} acts on {expected} wire(s), got {got}")]
    ChannelWireCount {
        /// Index of the op in the noisy circuit's op list.
        op: usize,
        /// The channel's name, as in the circuit file (`"depolarizing"`, ...).
        channel: &'static str,
        /// Wires the channel acts on.
        expected: usize,
        /// Wires it was given.
        got: usize,
    },
    /// A noise channel's parameter (a probability, a damping rate) is out of its range.
    #[error("op {op}: {source}")]
    ChannelParam {
        /// Index of the op in the noisy circuit's op list.
        op: usize,
        /// What is wrong with the parameter.
        source: crate::ir::channel::ChannelError,
    },
    /// The density matrix of this many qubits is past the density backend's limit.
    #[error("{n_qubits} qubits is too many for the density-matrix backend (at most {max})")]
    DensityTooManyQubits {
        /// The qubit count asked for.
        n_qubits: usize,
        /// The backend's largest qubit count.
        max: usize,
    },
    /// Amplitude encoding was given more features per sample than `2^n_qubits` amplitudes.
    #[error(
        "amplitude encoding: {width} features do not fit {n_qubits} qubits (at most 2^{n_qubits})"
    )]
    AmplitudeWidth {
        /// Features per sample.
        width: usize,
        /// Qubits of the encoding register.
        n_qubits: usize,
    },
    /// An amplitude-encoding feature is NaN or infinite.
    #[error("amplitude encoding: sample {sample}, feature {feature} is not finite ({value})")]
    NonFiniteFeature {
        /// The sample (batch row).
        sample: usize,
        /// The feature within the sample.
        feature: usize,
        /// The value found.
        value: f64,
    },
}
