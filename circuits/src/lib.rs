//! qsac-circuits: gates, circuits, a batched statevector simulator and every gradient method
//! (adjoint, parameter shift, finite differences), for `f32` and `f64`.
//!
//! Conventions, stated once: **wire 0 is the most significant bit** of the basis index
//! (PennyLane and Cirq order; on 2 qubits `|q0 q1>` has index `2*q0 + q1`), and
//! `RX(θ) = exp(-iθX/2)` (see [`gate`] for all gate conventions). States are
//! [`qsac_autodiff::StateBatch`]: amplitude-major, batch innermost, separate re/im.
//!
//! ```
//! use qsac_circuits::{templates, observable::Observable, adjoint};
//! // The paper's actor circuit: 6 qubits, 5 layers of data re-uploading.
//! let circ = templates::reuploading(6, 5);
//! let params = vec![0.1f64; circ.n_params()];
//! let inputs = vec![0.3f64; circ.n_inputs()]; // one sample
//! let obs = Observable::z(0);
//! let g = adjoint::expectation_gradient(&circ, &obs, &params, &inputs, 1).unwrap();
//! assert_eq!(g.d_params.len(), circ.n_params());
//! ```

// Kernels index several arrays with one batch index on purpose (it keeps loops unit-stride
// and easy to vectorise); iterator zips of six arrays would read worse.
#![allow(clippy::needless_range_loop)]

pub mod adjoint;
pub mod circuit;
pub mod error;
pub mod finite_diff;
pub mod fused;
pub mod gate;
pub mod json;
pub mod kernels;
pub mod observable;
pub mod qasm;
pub mod sampling;
pub mod shift;
pub mod simulate;
pub mod tape_ops;
pub mod templates;

#[cfg(test)]
mod tests;

pub use circuit::{Angle, Circuit, Op};
pub use error::CircuitError;
pub use gate::{Gate, Matrix, ShiftRule, Structure};
pub use kernels::{GateAngles, Parallelism};
pub use observable::{Observable, Pauli, PauliTerm};
