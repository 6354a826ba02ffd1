//! qsac-circuits: gates, circuits, a batched statevector simulator and every gradient method
//! (adjoint, parameter shift, finite differences), for `f32` and `f64`.
//!
//! Conventions, stated once: **wire 0 is the most significant bit** of the basis index
//! (PennyLane and Cirq order; on 2 qubits `|q0 q1>` has index `2*q0 + q1`), and
//! `RX(θ) = exp(-iθX/2)` (see [`gate`] for all gate conventions). States are
//! [`qsac_autodiff::StateBatch`]: amplitude-major, batch innermost, separate re/im.
//!
//! The layers, each depending only on those above it:
//! - [`gate`] (the gate table), [`channel`] (the noise-channel table), [`circuit`] (the IR),
//!   [`noise`] (circuits with channels, noise models), [`observable`], [`error`];
//! - [`kernels`]: the per-gate statevector kernels;
//! - [`gradient`]: the result types every gradient method returns;
//! - [`reference`](mod@reference): the per-gate simulator, adjoint sweep, parameter shift and finite
//!   differences, the oracle of the tests;
//! - [`density`]: the batched density-matrix simulator for noisy circuits, with its
//!   checkpointed reverse-mode gradient, parameter shift and finite differences;
//! - [`fused`]: the compiled engine ([`FusedCircuit`]: build once, keep, run);
//! - [`batched_shift`]: parameter shift and finite differences with every shifted circuit a row of
//!   one batch on the compiled engine;
//! - [`evaluate`]: the front door, one-shot calls that pick the engine;
//! - [`tape_ops`] (circuits on the autodiff tape), [`tape_noise`] (a noisy circuit as one
//!   tape node), [`amplitude`] (amplitude encoding: its rotation tree and its angles as a
//!   tape node), [`templates`], [`qasm`], [`json`],
//!   [`sampling`];
//! - [`trajectories`]: Monte Carlo trajectories of noisy circuits on the statevector;
//! - [`estimator`]: shots and trajectories behind one [`estimator::Sampler`], with sampled
//!   parameter-shift gradients.
//!
//! ```
//! use qsac_circuits::{Parallelism, evaluate, observable::Observable, templates};
//! // The paper's re-uploading circuit on 6 qubits with 5 layers.
//! let circ = templates::reuploading(6, 5);
//! let params = vec![0.1f64; circ.n_params()];
//! let inputs = vec![0.3f64; circ.n_inputs()]; // one sample
//! let obs = Observable::z(0);
//! let g = evaluate::adjoint_gradient(&circ, &obs, &params, &inputs, 1, Parallelism::Serial)
//!     .unwrap();
//! assert_eq!(g.d_params.len(), circ.n_params());
//! ```

// Kernels index several arrays with one batch index on purpose (it keeps loops unit-stride
// and easy to vectorise); iterator zips of six arrays would read worse.
#![allow(clippy::needless_range_loop)]

pub mod amplitude;
pub mod batched_shift;
pub mod channel;
pub mod circuit;
pub mod density;
pub mod error;
pub mod estimator;
pub mod evaluate;
pub mod fused;
pub mod gate;
pub mod gradient;
pub mod json;
pub mod kernels;
pub mod noise;
pub mod observable;
pub mod qasm;
pub mod reference;
pub mod sampling;
pub mod tape_noise;
pub mod tape_ops;
pub mod templates;
pub mod trajectories;

#[cfg(test)]
mod tests;

pub use channel::{Channel, ChannelOp};
pub use circuit::{Angle, Circuit, Op};
pub use error::CircuitError;
pub use fused::FusedCircuit;
pub use gate::{Gate, Matrix, ShiftRule, Structure};
pub use gradient::{ExpectationGradient, ZVjp};
pub use kernels::{GateAngles, Parallelism};
pub use noise::{NoiseModel, NoisyCircuit};
pub use observable::{Observable, Pauli, PauliTerm};
