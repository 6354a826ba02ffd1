//! Circuit templates: angle embedding, amplitude encoding (the gates of
//! [`crate::ir::amplitude`]), the paper's data re-uploading ansatz, PennyLane's strongly
//! entangling layers, and linear / ring / all-to-all entanglers.
//!
//! Parameter layouts are documented per template; parameters are allocated in the order the
//! gates are appended, so `params[k]` is the k-th trainable angle of the circuit.

use crate::ir::circuit::{Angle, Circuit};
use crate::ir::gate::Gate;
use serde::{Deserialize, Serialize};

/// Which wire pairs an entangler connects (CNOT from the first wire to the second). The serde
/// names are `"linear"`, `"ring"` (the default) and `"all_to_all"`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Entangler {
    /// `(0,1), (1,2), ..., (n-2, n-1)`.
    Linear,
    /// Linear plus `(n-1, 0)`; on 2 wires just `(0,1)` (PennyLane's ring convention), none on 1.
    #[default]
    Ring,
    /// Every `(i, j)` with `i < j`, in lexicographic order.
    AllToAll,
}

impl Entangler {
    /// The ordered wire pairs on `n` wires.
    pub fn pairs(self, n: usize) -> Vec<(usize, usize)> {
        match self {
            Entangler::Linear => (0..n.saturating_sub(1)).map(|i| (i, i + 1)).collect(),
            Entangler::Ring => match n {
                0 | 1 => vec![],
                2 => vec![(0, 1)],
                _ => (0..n).map(|i| (i, (i + 1) % n)).collect(),
            },
            Entangler::AllToAll => (0..n)
                .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
                .collect(),
        }
    }
}

fn push(c: &mut Circuit, g: Gate, w: &[usize], a: &[Angle]) {
    // Templates only build ops that are valid by construction on their own register.
    c.push(g, w, a).expect("template op is valid");
}

/// Append a two-qubit gate (`cx`, `cz`, ...) on every pair of `kind`.
pub fn entangle(c: &mut Circuit, kind: Entangler, gate: Gate) {
    assert_eq!(gate.arity(), 2, "an entangler gate acts on two wires");
    assert_eq!(gate.n_angles(), 0, "an entangler gate has no angles");
    for (a, b) in kind.pairs(c.n_qubits()) {
        push(c, gate, &[a, b], &[]);
    }
}

/// Angle embedding: `rotation(x_{first_input + q})` on wire `q` for every wire
/// (`rotation` is `Rx`, `Ry` or `Rz`).
pub fn angle_embedding(c: &mut Circuit, rotation: Gate, first_input: usize) {
    assert!(
        matches!(rotation, Gate::Rx | Gate::Ry | Gate::Rz),
        "angle embedding uses rx, ry or rz"
    );
    for q in 0..c.n_qubits() {
        push(c, rotation, &[q], &[Angle::Input(first_input + q)]);
    }
}

/// Amplitude encoding on `n_qubits` wires: the RY-and-CNOT rotation tree of
/// [`crate::ir::amplitude::circuit`] (`2^n - 1` RY reading `Input(0..2^n - 1)`, `2^n - 2` CNOTs).
/// Its inputs are tree angles, not features: compute them with
/// [`crate::tape::amplitude::angles`] or, on the tape, [`crate::tape::amplitude::tape_angles`].
pub fn amplitude_encoding(n_qubits: usize) -> Circuit {
    crate::ir::amplitude::circuit(n_qubits).expect("1..=30 qubits")
}

/// The paper's data re-uploading ansatz on `n_qubits` wires with `n_layers` layers, reading
/// Section 5 ("The encoding layer of the VQC implements the angle encoding technique ... The
/// ansatz, that is repeated n-1 times, is composed by: a generic rotation over the three axis
/// controlled by three different parameters, the CNOT gates ..., and a further encoding layer
/// using data re-uploading. The last ansatz is composed by only y and z-axis rotations and
/// CNOT gates. Finally, measurement is applied using the Pauli-Z gate.") as:
///
/// ```text
/// layer l < L-1:  RX(x_q) on every q;  RX(θ) RY(θ) RZ(θ) on every q;  CNOT ring
/// layer L-1:      RX(x_q) on every q;  RY(θ) RZ(θ) on every q;        CNOT ring
/// readout:        <Z_q> on every q
/// ```
///
/// i.e. the encoding precedes every rotation block, the last one included: the paper's
/// sequence `Enc, (Rot3, CNOT, Enc) x (L-1), Rot2, CNOT` regrouped per layer. One input
/// feature per qubit (`n_inputs = n_qubits`, the raw value: any trainable input scaling is on
/// the classical side). Parameters: layer `l < L-1` uses `params[3 n l + 3 q + r]`
/// (`r` = 0, 1, 2 for x, y, z), the last layer `params[3 n (L-1) + 2 q + r]` (`r` = 0, 1 for
/// y, z); `3 n (L-1) + 2 n` in all. [`reuploading_with`] takes another entangler, or with
/// `encode_last = false` drops the last layer's encoding (the reading "each of the first L-1
/// layers re-encodes").
pub fn reuploading(n_qubits: usize, n_layers: usize) -> Circuit {
    reuploading_with(n_qubits, n_layers, Entangler::Ring, true)
}

/// [`reuploading`] with CNOTs on the pairs of `entangler` after every layer, choosing whether
/// the last layer starts with an encoding.
pub fn reuploading_with(
    n_qubits: usize,
    n_layers: usize,
    entangler: Entangler,
    encode_last: bool,
) -> Circuit {
    assert!(n_layers >= 1, "at least one layer");
    let mut c = Circuit::new(n_qubits).expect("1..=30 qubits");
    c.reserve_inputs(n_qubits);
    for l in 0..n_layers {
        let last = l + 1 == n_layers;
        if !last || encode_last {
            angle_embedding(&mut c, Gate::Rx, 0);
        }
        let rots: &[Gate] = if last {
            &[Gate::Ry, Gate::Rz]
        } else {
            &[Gate::Rx, Gate::Ry, Gate::Rz]
        };
        for q in 0..n_qubits {
            for &g in rots {
                let p = c.new_param();
                push(&mut c, g, &[q], &[p]);
            }
        }
        entangle(&mut c, entangler, Gate::Cx);
    }
    c
}

/// PennyLane's `StronglyEntanglingLayers`: per layer `l`, `Rot(φ, θ, ω) = RZ(ω) RY(θ) RZ(φ)` on
/// every wire (params `3 n l + 3 q + (0, 1, 2)` for `φ, θ, ω`), then CNOT `(q, q + r mod n)`
/// for every `q` with range `r = (l mod (n-1)) + 1` (no CNOTs on one wire).
pub fn strongly_entangling_layers(n_qubits: usize, n_layers: usize) -> Circuit {
    let mut c = Circuit::new(n_qubits).expect("1..=30 qubits");
    for l in 0..n_layers {
        for q in 0..n_qubits {
            for g in [Gate::Rz, Gate::Ry, Gate::Rz] {
                let p = c.new_param();
                push(&mut c, g, &[q], &[p]);
            }
        }
        if n_qubits > 1 {
            let r = l % (n_qubits - 1) + 1;
            for q in 0..n_qubits {
                push(&mut c, Gate::Cx, &[q, (q + r) % n_qubits], &[]);
            }
        }
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn template_shapes() {
        let c = reuploading(6, 5);
        assert_eq!(c.n_params(), 3 * 6 * 4 + 2 * 6);
        assert_eq!(c.n_inputs(), 6);
        // 5 encodings, 4*18 + 12 rotations, 5 rings of 6 CNOTs.
        assert_eq!(c.ops().len(), 5 * 6 + 84 + 5 * 6);
        let c = reuploading_with(8, 20, Entangler::Ring, false);
        assert_eq!(c.n_params(), 3 * 8 * 19 + 16);
        assert_eq!(c.ops().iter().filter(|o| o.is_per_sample()).count(), 19 * 8);
        assert_eq!(Entangler::Ring.pairs(3), vec![(0, 1), (1, 2), (2, 0)]);
        assert_eq!(Entangler::AllToAll.pairs(3), vec![(0, 1), (0, 2), (1, 2)]);
        assert_eq!(Entangler::Linear.pairs(1), vec![]);
        // Another entangler changes only the CNOTs.
        let lin = reuploading_with(3, 2, Entangler::Linear, true);
        let cx = |c: &Circuit| c.ops().iter().filter(|o| o.gate == Gate::Cx).count();
        assert_eq!((cx(&lin), cx(&reuploading(3, 2))), (2 * 2, 2 * 3));
        assert_eq!(lin.n_params(), reuploading(3, 2).n_params());
        assert_eq!(
            serde_json::to_string(&Entangler::AllToAll).unwrap(),
            "\"all_to_all\""
        );
        assert_eq!(Entangler::default(), Entangler::Ring);
        let s = strongly_entangling_layers(4, 3);
        assert_eq!(s.n_params(), 36);
        assert_eq!(s.ops()[12].wires, vec![0, 1]);
        assert_eq!(s.ops()[12 + 4 + 12].wires, vec![0, 2]);
    }
}
