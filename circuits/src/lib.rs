//! qsac-circuits: gates, circuits, a batched statevector simulator and every gradient method
//! (adjoint, parameter shift, finite differences), for `f32` and `f64`.
//!
//! Conventions, stated once: **wire 0 is the most significant bit** of the basis index
//! (PennyLane and Cirq order; on 2 qubits `|q0 q1>` has index `2*q0 + q1`), and
//! `RX(θ) = exp(-iθX/2)` (see [`ir::gate`] for all gate conventions). States are
//! [`qsac_autodiff::StateBatch`]: amplitude-major, batch innermost, separate re/im.
//!
//! The layers, one folder each, every one depending only on those above it (no import runs up,
//! no circle: `python3 scripts/import_graph.py circuits`):
//! - [`ir`]: the gate table, the noise-channel table, the circuit IR, noisy circuits and noise
//!   models, observables, circuit templates (amplitude encoding's gates among them), the error
//!   type;
//! - [`kernels`]: the per-gate statevector kernels (index drivers plus small cores);
//! - [`io`]: the JSON circuit file and OpenQASM 2.0;
//! - [`grad`]: the result types every gradient method returns, and the parameter-shift and
//!   finite-difference rules written once over any evaluator;
//! - [`engines`]: the backends that run circuits, all behind one [`Engine`] trait (arguments
//!   bound once in a [`Bound`]; parameter shift and central differences are its default
//!   methods): the per-gate [`engines::reference`] (the tests' oracle), the compiled [`engines::fused`] ([`FusedCircuit`]: build once, keep, run),
//!   the density-matrix [`engines::density`], Monte Carlo [`engines::trajectories`], shot
//!   [`engines::sampling`], the sampled [`engines::estimator`], and
//!   [`engines::batched_shift`] (parameter shift with every shifted circuit a row of one batch);
//! - [`tape`]: circuits on the autodiff tape (per gate, fused, noisy, amplitude encoding);
//! - [`evaluate`]: the front door, one-shot calls that pick the engine.
//!
//! ```
//! use qsac_circuits::{Observable, Parallelism, evaluate, ir::templates};
//! // The paper's re-uploading circuit on 6 qubits with 5 layers.
//! let circ = templates::reuploading(6, 5);
//! let params = vec![0.1f64; circ.n_params()];
//! let inputs = vec![0.3f64; circ.n_inputs()]; // one sample
//! let obs = Observable::z(0);
//! let g = evaluate::adjoint_gradient(&circ, &obs, &params, &inputs, 1, Parallelism::Serial)
//!     .unwrap();
//! assert_eq!(g.d_params.len(), circ.n_params());
//! ```

#![warn(missing_docs)]
// Kernels index several arrays with one batch index on purpose (it keeps loops unit-stride
// and easy to vectorise); iterator zips of six arrays would read worse.
#![allow(clippy::needless_range_loop)]

pub mod engines;
pub mod evaluate;
pub mod grad;
pub mod io;
pub mod ir;
pub mod kernels;
pub mod tape;

#[cfg(test)]
mod tests;

pub use engines::fused::{EngineOptions, FusedCircuit};
pub use engines::{Engine, ForwardMemory};
pub use grad::{ExpectationGradient, Wanted, ZVjp};
pub use ir::channel::{Channel, ChannelOp};
pub use ir::circuit::{Angle, Bound, Circuit, GateAngles, Op};
pub use ir::error::CircuitError;
pub use ir::gate::{Gate, Matrix, ShiftRule, Structure};
pub use ir::noise::{NoiseModel, NoisyCircuit};
pub use ir::observable::{Observable, Pauli, PauliTerm};
pub use kernels::Parallelism;
