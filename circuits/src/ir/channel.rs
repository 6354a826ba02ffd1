//! The noise channels, defined once: every channel is one row of the table at the
//! `channel_set!` call below ([`ChannelRow`]: JSON name, arity, parameter names, Kraus
//! operators), and everything else (the density-matrix superoperator, the adjoint channel used
//! by the backward pass, JSON, validation) reads those rows. [`Channel::ALL`] is built from the
//! same list, so a new channel is covered by the table tests the moment it exists.
//!
//! A channel maps `ρ -> Σ_j K_j ρ K_j†`; its adjoint (Heisenberg picture, what reverse mode
//! propagates) is `σ -> Σ_j K_j† σ K_j`, derived from the same Kraus operators. Every
//! parameter is a probability in `[0, 1]`.
//!
//! Conventions (pinned by tests, and by PennyLane `default.mixed` vectors):
//! - `depolarizing(p)`: X, Y, Z each with probability `p/3` (PennyLane `DepolarizingChannel`,
//!   Cirq `depolarize`): `K_0 = √(1-p) I`, `K_P = √(p/3) P`.
//! - `depolarizing2(p)`: each of the 15 non-identity two-qubit Paulis with probability `p/15`
//!   (Cirq `depolarize(p, n_qubits=2)`); the Pauli on wires `[a, b]` is `P_a ⊗ P_b` with `a` the
//!   more significant factor.
//! - `amplitude_damping(gamma)`: `K_0 = [[1, 0], [0, √(1-γ)]]`, `K_1 = [[0, √γ], [0, 0]]`
//!   (PennyLane `AmplitudeDamping`); `phase_damping(gamma)`: `K_0` as above,
//!   `K_1 = [[0, 0], [0, √γ]]` (PennyLane `PhaseDamping`).
//! - `bit_flip(p)` / `phase_flip(p)`: X / Z with probability `p`.
//! - `readout_error(p01, p10)`: a classical error on the qubit's measured bit, `p01 =
//!   P(read 1 | qubit 0)`, `p10 = P(read 0 | qubit 1)`. As a channel it is "measure in Z, then
//!   flip the bit": `√(1-p01)|0><0|`, `√p01 |1><0|`, `√(1-p10)|1><1|`, `√p10 |0><1|`, which gives
//!   `<Z> -> (p10 - p01) + (1 - p01 - p10) <Z>` exactly and removes the qubit's coherences (an X
//!   or Y measured after it reads 0). Put it last on its wire, as [`crate::ir::noise::NoiseModel`]
//!   does.

use crate::ir::gate::{Matrix, pauli_x, pauli_y, pauli_z};
use num_complex::Complex64 as C64;
use thiserror::Error;

/// Everything about one channel: one row of the table in `channel_set!`.
#[derive(Clone, Copy, Debug)]
pub struct ChannelRow {
    /// The JSON name (`"depolarizing"`).
    pub name: &'static str,
    /// Number of wires.
    pub arity: usize,
    /// The parameter names in order, as the JSON fields spell them (`["p01", "p10"]`).
    pub params: &'static [&'static str],
    /// The Kraus operators as a function of the parameters (`2^arity` square each).
    pub kraus: fn(&[f64]) -> Vec<Matrix>,
}

/// The channel set: `Variant => ChannelRow { .. }` per channel. Makes the [`Channel`] enum,
/// [`Channel::ALL`] in table order and [`Channel::row`].
macro_rules! channel_set {
    ($($channel:ident => $row:expr,)*) => {
        /// Every channel of the set (JSON name in its row).
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
        pub enum Channel {
            $(
                #[doc = concat!("The `", stringify!($channel), "` channel; its row in the table gives its JSON name, wires, parameters and Kraus operators.")]
                $channel,
            )*
        }

        impl Channel {
            /// Every channel, in the order of the table (for table tests).
            pub const ALL: [Channel; 0 $(+ channel_set!(@one $channel))*] =
                [$(Channel::$channel,)*];

            /// This channel's row of the table.
            pub fn row(self) -> &'static ChannelRow {
                match self {
                    $(Channel::$channel => {
                        const ROW: ChannelRow = $row;
                        &ROW
                    })*
                }
            }
        }
    };
    (@one $channel:ident) => {
        1
    };
}

channel_set! {
    Depolarizing => ChannelRow {
        name: "depolarizing", arity: 1, params: &["p"],
        kraus: |a| pauli_mixture(a[0], &[pauli_x(), pauli_y(), pauli_z()]),
    },
    Depolarizing2 => ChannelRow {
        name: "depolarizing2", arity: 2, params: &["p"],
        kraus: |a| pauli_mixture(a[0], &two_qubit_paulis()),
    },
    AmplitudeDamping => ChannelRow {
        name: "amplitude_damping", arity: 1, params: &["gamma"],
        kraus: |a| {
            let g = a[0];
            vec![
                Matrix::from_rows([[re(1.0), re(0.0)], [re(0.0), re((1.0 - g).sqrt())]]),
                Matrix::from_rows([[re(0.0), re(g.sqrt())], [re(0.0), re(0.0)]]),
            ]
        },
    },
    PhaseDamping => ChannelRow {
        name: "phase_damping", arity: 1, params: &["gamma"],
        kraus: |a| {
            let g = a[0];
            vec![
                Matrix::from_rows([[re(1.0), re(0.0)], [re(0.0), re((1.0 - g).sqrt())]]),
                Matrix::from_rows([[re(0.0), re(0.0)], [re(0.0), re(g.sqrt())]]),
            ]
        },
    },
    BitFlip => ChannelRow {
        name: "bit_flip", arity: 1, params: &["p"],
        kraus: |a| pauli_mixture(a[0], &[pauli_x()]),
    },
    PhaseFlip => ChannelRow {
        name: "phase_flip", arity: 1, params: &["p"],
        kraus: |a| pauli_mixture(a[0], &[pauli_z()]),
    },
    ReadoutError => ChannelRow {
        name: "readout_error", arity: 1, params: &["p01", "p10"],
        kraus: |a| {
            let (p01, p10) = (a[0], a[1]);
            let at = |r: usize, c: usize, v: f64| {
                let mut m = Matrix::zeros(2);
                m.m[r * 2 + c] = re(v.sqrt());
                m
            };
            vec![at(0, 0, 1.0 - p01), at(1, 0, p01), at(1, 1, 1.0 - p10), at(0, 1, p10)]
        },
    },
}

fn re(v: f64) -> C64 {
    C64::new(v, 0.0)
}

/// `√(1-p) I` and `√(p/m) P` for each of the `m` Paulis.
fn pauli_mixture(p: f64, paulis: &[Matrix]) -> Vec<Matrix> {
    let dim = paulis[0].dim;
    let weight = (p / paulis.len() as f64).sqrt();
    let mut k = vec![Matrix::identity(dim).scale(re((1.0 - p).sqrt()))];
    k.extend(paulis.iter().map(|m| m.scale(re(weight))));
    k
}

/// The 15 non-identity `P_a ⊗ P_b`, in the order `IX, IY, IZ, XI, XX, ...`.
fn two_qubit_paulis() -> Vec<Matrix> {
    let one = [Matrix::identity(2), pauli_x(), pauli_y(), pauli_z()];
    let mut out = Vec::with_capacity(15);
    for (i, a) in one.iter().enumerate() {
        for (j, b) in one.iter().enumerate() {
            if i + j > 0 {
                out.push(Matrix::kron(a, b));
            }
        }
    }
    out
}

impl Channel {
    /// The JSON name (`"depolarizing"`, ...).
    pub fn name(self) -> &'static str {
        self.row().name
    }
    /// The channel with this JSON name.
    pub fn from_name(name: &str) -> Option<Channel> {
        Channel::ALL.into_iter().find(|c| c.name() == name)
    }
    /// Number of wires it acts on.
    pub fn arity(self) -> usize {
        self.row().arity
    }
    /// The names of its parameters, in order (`["p"]`, `["gamma"]`, ...).
    pub fn param_names(self) -> &'static [&'static str] {
        self.row().params
    }
    /// The Kraus operators at these parameters.
    pub fn kraus(self, params: &[f64]) -> Vec<Matrix> {
        (self.row().kraus)(params)
    }
}

/// A channel parameter outside `[0, 1]` or not finite.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum ChannelError {
    /// The channel was given a different number of parameters than it takes.
    #[error("channel {channel}: expected {expected} parameter(s), got {got}")]
    ParamCount {
        /// The channel's JSON name.
        channel: &'static str,
        /// Parameters it takes.
        expected: usize,
        /// Parameters it was given.
        got: usize,
    },
    /// A parameter is not finite or lies outside `[0, 1]`.
    #[error("channel {channel}: {field} = {value} is not a probability in [0, 1]")]
    NotAProbability {
        /// The channel's JSON name.
        channel: &'static str,
        /// The parameter's name (`"p"`, `"gamma"`, ...).
        field: &'static str,
        /// The value found.
        value: f64,
    },
}

/// One channel application: `channel(params)` on `wires`.
#[derive(Clone, Debug, PartialEq)]
pub struct ChannelOp {
    /// The channel applied.
    pub channel: Channel,
    /// The wires it acts on (its first wire is the more significant bit of its Kraus matrices).
    pub wires: Vec<usize>,
    /// Its parameters, in the order of [`Channel::param_names`].
    pub params: Vec<f64>,
}

impl ChannelOp {
    /// Check the parameters (count, each finite and in `[0, 1]`); wires are checked by the
    /// circuit that receives the op.
    pub fn new(channel: Channel, wires: &[usize], params: &[f64]) -> Result<Self, ChannelError> {
        let names = channel.param_names();
        if params.len() != names.len() {
            return Err(ChannelError::ParamCount {
                channel: channel.name(),
                expected: names.len(),
                got: params.len(),
            });
        }
        for (&field, &value) in names.iter().zip(params) {
            if !(value.is_finite() && (0.0..=1.0).contains(&value)) {
                return Err(ChannelError::NotAProbability {
                    channel: channel.name(),
                    field,
                    value,
                });
            }
        }
        Ok(ChannelOp {
            channel,
            wires: wires.to_vec(),
            params: params.to_vec(),
        })
    }

    /// The superoperator on the vectorised density matrix, `S = Σ_j K_j ⊗ conj(K_j)`, a
    /// `4^arity` square row-major matrix acting on the local bits `(rows..., columns...)`:
    /// row-major `vec(ρ)` has `vec(K ρ K†) = (K ⊗ conj K) vec(ρ)`.
    pub fn superoperator(&self) -> Vec<C64> {
        superoperator(&self.channel.kraus(&self.params))
    }

    /// The adjoint channel's superoperator, `S† = Σ_j K_j† ⊗ conj(K_j†)` (the Hilbert-Schmidt
    /// adjoint of `S`): what the backward pass applies to the cotangent.
    pub fn adjoint_superoperator(&self) -> Vec<C64> {
        let kraus: Vec<Matrix> = self
            .channel
            .kraus(&self.params)
            .iter()
            .map(Matrix::dagger)
            .collect();
        superoperator(&kraus)
    }
}

fn superoperator(kraus: &[Matrix]) -> Vec<C64> {
    let d = kraus[0].dim;
    let dd = d * d;
    let mut s = vec![C64::new(0.0, 0.0); dd * dd];
    for k in kraus {
        for (r, c, rr, cc) in quadruples(d) {
            s[(r * d + c) * dd + rr * d + cc] += k.get(r, rr) * k.get(c, cc).conj();
        }
    }
    s
}

/// All `(r, c, r', c')` in `0..d`.
fn quadruples(d: usize) -> impl Iterator<Item = (usize, usize, usize, usize)> {
    (0..d * d * d * d).map(move |i| (i / (d * d * d), (i / (d * d)) % d, (i / d) % d, i % d))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Parameters in the interior of `[0, 1]`, different per slot.
    fn sample_params(c: Channel) -> Vec<f64> {
        (0..c.param_names().len())
            .map(|i| 0.17 + 0.31 * i as f64)
            .collect()
    }

    #[test]
    fn names_round_trip_and_are_unique() {
        for c in Channel::ALL {
            assert_eq!(Channel::from_name(c.name()), Some(c));
        }
        assert_eq!(Channel::from_name("depolarise"), None);
    }

    #[test]
    fn every_channel_is_trace_preserving() {
        // Σ_j K_j† K_j = I, at the ends and inside the parameter range.
        for c in Channel::ALL {
            for p in [0.0, 1.0] {
                let params = vec![p; c.param_names().len()];
                assert_trace_preserving(c, &params);
            }
            assert_trace_preserving(c, &sample_params(c));
        }
    }

    fn assert_trace_preserving(c: Channel, params: &[f64]) {
        let kraus = c.kraus(params);
        let d = 1 << c.arity();
        let mut sum = Matrix::zeros(d);
        for k in &kraus {
            assert_eq!(k.dim, d, "{}", c.name());
            let kk = k.dagger().mul(k);
            for i in 0..d * d {
                sum.m[i] += kk.m[i];
            }
        }
        let err = sum.max_diff(&Matrix::identity(d));
        assert!(
            err < 1e-14,
            "{} at {params:?}: |Σ K†K - I| = {err}",
            c.name()
        );
    }

    #[test]
    fn every_channel_is_completely_positive() {
        // Choi's theorem: the channel is CP iff its Choi matrix J = Σ_ij E(|i><j|) ⊗ |i><j|
        // is positive semi-definite. J is read off the superoperator (not the Kraus list), so
        // this also checks that the superoperator the backend applies is a CP map.
        for c in Channel::ALL {
            let op = ChannelOp::new(c, &vec![0; c.arity()], &sample_params(c)).unwrap();
            let s = op.superoperator();
            let d = 1usize << c.arity();
            let dd = d * d;
            // J[(r, i), (c, j)] = <r|E(|i><j|)|c> = S[(r, c), (i, j)].
            let mut choi = vec![C64::new(0.0, 0.0); dd * dd];
            for (r, cc, i, j) in quadruples(d) {
                choi[(r * d + i) * dd + cc * d + j] = s[(r * d + cc) * dd + i * d + j];
            }
            assert!(is_psd(&mut choi, dd), "{}: Choi matrix not PSD", c.name());
        }
    }

    /// Positive semi-definiteness of a Hermitian matrix by Cholesky with a tolerance: a
    /// pivot may only be ~0 if its whole remaining column is ~0.
    fn is_psd(a: &mut [C64], n: usize) -> bool {
        for k in 0..n {
            for i in 0..n {
                if (a[i * n + k] - a[k * n + i].conj()).norm() > 1e-13 {
                    return false; // not Hermitian
                }
            }
        }
        for k in 0..n {
            let pivot = a[k * n + k].re;
            if pivot < -1e-13 {
                return false;
            }
            if pivot.abs() <= 1e-13 {
                if (k + 1..n).any(|i| a[i * n + k].norm() > 1e-7) {
                    return false;
                }
                continue;
            }
            for i in k + 1..n {
                let f = a[i * n + k] / pivot;
                for j in k..n {
                    let v = a[k * n + j];
                    a[i * n + j] -= f * v;
                }
            }
        }
        true
    }

    #[test]
    fn a_not_positive_map_is_caught() {
        // The transpose map is positive but not CP: its Choi matrix (the swap) must fail.
        let (d, dd) = (2, 4);
        let mut swap = vec![C64::new(0.0, 0.0); dd * dd];
        for i in 0..d {
            for j in 0..d {
                swap[(i * d + j) * dd + j * d + i] = re(1.0);
            }
        }
        assert!(!is_psd(&mut swap, dd));
    }

    #[test]
    fn depolarizing_matches_its_closed_form() {
        // depolarizing(p) ρ = (1 - 4p/3) ρ + (4p/3) I/2: for ρ = |0><0|, ρ_00 = 1 - 2p/3.
        let p = 0.3;
        let s = ChannelOp::new(Channel::Depolarizing, &[0], &[p])
            .unwrap()
            .superoperator();
        // vec(|0><0|) = e_0, so E(ρ)_00 = S[0, 0] and E(ρ)_11 = S[3, 0].
        assert!((s[0].re - (1.0 - 2.0 * p / 3.0)).abs() < 1e-15);
        assert!((s[3 * 4].re - 2.0 * p / 3.0).abs() < 1e-15);
        // depolarizing2 at p = 15/16 is the fully depolarising channel: every Pauli with 1/16.
        let s2 = ChannelOp::new(Channel::Depolarizing2, &[0, 1], &[15.0 / 16.0])
            .unwrap()
            .superoperator();
        for k in 0..4 {
            // <kk|E(|00><00|)|kk> = 1/4 for each basis state k.
            assert!((s2[(k * 4 + k) * 16].re - 0.25).abs() < 1e-15);
        }
    }

    #[test]
    fn readout_error_maps_z_as_documented() {
        // <Z> -> (p10 - p01) + (1 - p01 - p10) <Z>: on |0> (Z = 1) it is 1 - 2 p01.
        let (p01, p10) = (0.1, 0.25);
        let s = ChannelOp::new(Channel::ReadoutError, &[0], &[p01, p10])
            .unwrap()
            .superoperator();
        let z_on = |col: usize| s[col].re - s[3 * 4 + col].re; // E(|x><x|)_00 - E(..)_11
        assert!((z_on(0) - (1.0 - 2.0 * p01)).abs() < 1e-15);
        assert!((z_on(3) - (-(1.0 - 2.0 * p10))).abs() < 1e-15);
    }

    #[test]
    fn parameters_must_be_probabilities() {
        let e = ChannelOp::new(Channel::ReadoutError, &[0], &[0.1, 1.5]).unwrap_err();
        assert_eq!(
            e,
            ChannelError::NotAProbability {
                channel: "readout_error",
                field: "p10",
                value: 1.5
            }
        );
        assert!(ChannelOp::new(Channel::BitFlip, &[0], &[f64::NAN]).is_err());
        assert!(ChannelOp::new(Channel::BitFlip, &[0], &[-0.0]).is_ok());
        assert!(matches!(
            ChannelOp::new(Channel::BitFlip, &[0], &[]),
            Err(ChannelError::ParamCount { expected: 1, .. })
        ));
    }
}
