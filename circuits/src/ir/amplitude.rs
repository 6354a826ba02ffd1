//! Amplitude encoding's fixed gate sequence (the rotation tree of [`crate::tape::amplitude`],
//! which owns the angles and their tape node): `2^n - 1` RY gates, one per tree node, with
//! Gray-code CNOTs between them, so that level `k` is a uniformly controlled RY.

use crate::ir::circuit::{Angle, Circuit};
use crate::ir::error::CircuitError;
use crate::ir::gate::Gate;

/// RY angles of the encoding on `n_qubits` wires: `2^n_qubits - 1`.
pub fn n_angles(n_qubits: usize) -> usize {
    (1usize << n_qubits) - 1
}

/// The fewest qubits that hold `width` features: `max(1, ⌈log2 width⌉)`.
pub fn min_qubits(width: usize) -> usize {
    (width.max(2).next_power_of_two().trailing_zeros()) as usize
}

/// The encoding's gates on `n_qubits` wires (1 ..= 30): level `k` is `2^k` RY gates on wire
/// `k` reading `Input(2^k - 1 + i)`, each followed (for `k ≥ 1`) by its Gray-code CNOT. No
/// trainable parameters; `n_inputs` = [`n_angles`]. Feed it the output of
/// [`crate::tape::amplitude::angles`] or [`crate::tape::amplitude::tape_angles`].
pub fn circuit(n_qubits: usize) -> Result<Circuit, CircuitError> {
    let mut c = Circuit::new(n_qubits)?;
    for k in 0..n_qubits {
        let len = 1usize << k;
        for i in 0..len {
            c.rot(Gate::Ry, &[k], Angle::Input(len - 1 + i))?;
            if k > 0 {
                // The one bit in which g(i) and g(i + 1) differ (cyclically), as a wire:
                // bit b of the prefix p is wire k - 1 - b.
                let flip = gray(i) ^ gray((i + 1) % len);
                let bit = flip.trailing_zeros() as usize;
                c.fixed(Gate::Cx, &[k - 1 - bit, k])?;
            }
        }
    }
    Ok(c)
}

/// The Gray code `i ^ (i >> 1)`.
pub(crate) fn gray(i: usize) -> usize {
    i ^ (i >> 1)
}
