//! Observables: weighted sums of Pauli words (`0.5 Z0 Z1 - X2`), with `<Z_q>` on every
//! qubit as the common readout. Expectations, `O|ψ>` (the adjoint method's starting state) and
//! the weighted-Z form used by the tape's VJP all live here.
//!
//! A Pauli word acts on a basis state as `P|k> = i^{n_Y} (-1)^{|k ∧ zmask|} |k ⊕ xmask>`,
//! where `xmask` has the bits of the X and Y factors, `zmask` those of Z and Y (`Y = iXZ`).

use crate::error::CircuitError;
use qsac_autodiff::{Scalar, StateBatch};
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Pauli {
    I,
    X,
    Y,
    Z,
}

impl Pauli {
    pub fn from_char(c: char) -> Option<Pauli> {
        match c.to_ascii_uppercase() {
            'I' => Some(Pauli::I),
            'X' => Some(Pauli::X),
            'Y' => Some(Pauli::Y),
            'Z' => Some(Pauli::Z),
            _ => None,
        }
    }
    pub fn to_char(self) -> char {
        match self {
            Pauli::I => 'I',
            Pauli::X => 'X',
            Pauli::Y => 'Y',
            Pauli::Z => 'Z',
        }
    }
}

/// `coeff * ⊗_j P_j(wire_j)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PauliTerm {
    pub coeff: f64,
    pub paulis: Vec<(Pauli, usize)>,
}

/// A weighted sum of Pauli words.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Observable {
    pub terms: Vec<PauliTerm>,
}

/// Bit masks of one word on `n` qubits.
struct Word {
    coeff: f64,
    xmask: usize,
    zmask: usize,
    n_y: u32,
}

impl Observable {
    /// `<Z_q>`.
    pub fn z(q: usize) -> Self {
        Observable {
            terms: vec![PauliTerm {
                coeff: 1.0,
                paulis: vec![(Pauli::Z, q)],
            }],
        }
    }
    /// `Σ_q Z_q` on `n` qubits.
    pub fn sum_z(n: usize) -> Self {
        Observable {
            terms: (0..n)
                .map(|q| PauliTerm {
                    coeff: 1.0,
                    paulis: vec![(Pauli::Z, q)],
                })
                .collect(),
        }
    }
    /// Append `coeff * paulis` with one letter per wire (`"ZX"`, `[0, 2]`).
    pub fn add_term(
        &mut self,
        coeff: f64,
        paulis: &str,
        wires: &[usize],
    ) -> Result<&mut Self, CircuitError> {
        let term = self.terms.len();
        let letters: Vec<char> = paulis.chars().collect();
        if letters.len() != wires.len() {
            return Err(CircuitError::PauliWireCount {
                term,
                n_paulis: letters.len(),
                n_wires: wires.len(),
            });
        }
        let mut ps = Vec::new();
        for (&c, &w) in letters.iter().zip(wires) {
            let p = Pauli::from_char(c).ok_or(CircuitError::BadPauli { term, symbol: c })?;
            ps.push((p, w));
        }
        self.terms.push(PauliTerm { coeff, paulis: ps });
        Ok(self)
    }
    pub fn empty() -> Self {
        Observable { terms: Vec::new() }
    }

    /// Check wires and coefficients against a register.
    pub fn validate(&self, n_qubits: usize) -> Result<(), CircuitError> {
        for (term, t) in self.terms.iter().enumerate() {
            if !t.coeff.is_finite() {
                return Err(CircuitError::NonFiniteCoeff {
                    term,
                    value: t.coeff,
                });
            }
            for (i, &(_, w)) in t.paulis.iter().enumerate() {
                if w >= n_qubits {
                    return Err(CircuitError::ObservableWire {
                        term,
                        wire: w,
                        n_qubits,
                    });
                }
                if t.paulis[..i].iter().any(|&(_, v)| v == w) {
                    return Err(CircuitError::ObservableDuplicateWire { term, wire: w });
                }
            }
        }
        Ok(())
    }

    fn words(&self, n: usize) -> Vec<Word> {
        self.terms
            .iter()
            .map(|t| {
                let mut w = Word {
                    coeff: t.coeff,
                    xmask: 0,
                    zmask: 0,
                    n_y: 0,
                };
                for &(p, q) in &t.paulis {
                    let bit = 1usize << (n - 1 - q);
                    match p {
                        Pauli::I => {}
                        Pauli::X => w.xmask |= bit,
                        Pauli::Z => w.zmask |= bit,
                        Pauli::Y => {
                            w.xmask |= bit;
                            w.zmask |= bit;
                            w.n_y += 1;
                        }
                    }
                }
                w
            })
            .collect()
    }

    /// `<ψ_b|O|ψ_b>` for every sample (the observable must be valid for the state's size).
    pub fn expectation<T: Scalar>(&self, s: &StateBatch<T>) -> Vec<T> {
        let batch = s.batch;
        let mut out = vec![T::zero(); batch];
        for w in self.words(s.n_qubits) {
            let (mut sr, mut si) = (vec![T::zero(); batch], vec![T::zero(); batch]);
            for k in 0..s.dim() {
                let j = k ^ w.xmask;
                let neg = (k & w.zmask).count_ones() % 2 == 1;
                let (a, c) = (k * batch, j * batch);
                for b in 0..batch {
                    // conj(ψ_j) ψ_k
                    let (rj, ij, rk, ik) = (s.re[c + b], s.im[c + b], s.re[a + b], s.im[a + b]);
                    let (pr, pi) = (rj * rk + ij * ik, rj * ik - ij * rk);
                    if neg {
                        sr[b] -= pr;
                        si[b] -= pi;
                    } else {
                        sr[b] += pr;
                        si[b] += pi;
                    }
                }
            }
            let coeff = T::from_f64(w.coeff);
            for b in 0..batch {
                // Re(i^{n_Y} S)
                let v = match w.n_y % 4 {
                    0 => sr[b],
                    1 => -si[b],
                    2 => -sr[b],
                    _ => si[b],
                };
                out[b] += coeff * v;
            }
        }
        out
    }

    /// `O|ψ_b>` for every sample (not normalised).
    pub fn apply<T: Scalar>(&self, s: &StateBatch<T>) -> StateBatch<T> {
        let batch = s.batch;
        let mut out = StateBatch::zeros(s.n_qubits, batch);
        for w in self.words(s.n_qubits) {
            // i^{n_Y} * coeff as a complex scalar (cr, ci).
            let (cr, ci) = match w.n_y % 4 {
                0 => (w.coeff, 0.0),
                1 => (0.0, w.coeff),
                2 => (-w.coeff, 0.0),
                _ => (0.0, -w.coeff),
            };
            for k in 0..s.dim() {
                let sign = if (k & w.zmask).count_ones() % 2 == 1 {
                    -1.0
                } else {
                    1.0
                };
                let (fr, fi) = (T::from_f64(sign * cr), T::from_f64(sign * ci));
                let (a, c) = (k * batch, (k ^ w.xmask) * batch);
                for b in 0..batch {
                    let (r, i) = (s.re[a + b], s.im[a + b]);
                    out.re[c + b] += fr * r - fi * i;
                    out.im[c + b] += fr * i + fi * r;
                }
            }
        }
        out
    }
}

/// `<Z_q>` for every sample and qubit, sample-major: `out[b * n_qubits + q]`.
pub fn expect_z<T: Scalar>(s: &StateBatch<T>) -> Vec<T> {
    let (n, batch) = (s.n_qubits, s.batch);
    let mut acc = vec![T::zero(); n * batch]; // qubit-major while accumulating
    let mut p = vec![T::zero(); batch];
    for k in 0..s.dim() {
        let (re, im) = (
            &s.re[k * batch..(k + 1) * batch],
            &s.im[k * batch..(k + 1) * batch],
        );
        for ((p, &r), &i) in p.iter_mut().zip(re).zip(im) {
            *p = r * r + i * i;
        }
        for (q, row) in acc.chunks_exact_mut(batch).enumerate() {
            // The sign is per row, so each inner loop is a plain vector add or subtract.
            if (k >> (n - 1 - q)) & 1 == 1 {
                row.iter_mut().zip(&p).for_each(|(a, &v)| *a -= v);
            } else {
                row.iter_mut().zip(&p).for_each(|(a, &v)| *a += v);
            }
        }
    }
    let mut out = vec![T::zero(); n * batch];
    for q in 0..n {
        for b in 0..batch {
            out[b * n + q] = acc[q * batch + b];
        }
    }
    out
}

/// `(Σ_q g[b, q] Z_q) |ψ_b>` for every sample, `g` sample-major `batch x n_qubits`: the
/// adjoint start state for the VJP of the `<Z_q>` outputs.
pub fn apply_weighted_z<T: Scalar>(s: &StateBatch<T>, g: &[T]) -> StateBatch<T> {
    let (n, batch) = (s.n_qubits, s.batch);
    assert_eq!(g.len(), n * batch);
    let mut gq = vec![T::zero(); n * batch]; // qubit-major, so that rows vectorise
    for b in 0..batch {
        for q in 0..n {
            gq[q * batch + b] = g[b * n + q];
        }
    }
    let mut out = StateBatch::zeros(n, batch);
    let mut w = vec![T::zero(); batch];
    for k in 0..s.dim() {
        w.fill(T::zero());
        for (q, gr) in gq.chunks_exact(batch).enumerate() {
            if (k >> (n - 1 - q)) & 1 == 1 {
                w.iter_mut().zip(gr).for_each(|(a, &v)| *a -= v);
            } else {
                w.iter_mut().zip(gr).for_each(|(a, &v)| *a += v);
            }
        }
        let rows = k * batch..(k + 1) * batch;
        for (o, i) in [(&mut out.re, &s.re), (&mut out.im, &s.im)] {
            for ((o, &x), &wv) in o[rows.clone()].iter_mut().zip(&i[rows.clone()]).zip(&w) {
                *o = wv * x;
            }
        }
    }
    out
}
