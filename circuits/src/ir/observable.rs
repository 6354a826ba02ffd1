//! Observables: weighted sums of Pauli words (`0.5 Z0 Z1 - X2`), with `<Z_q>` on every
//! qubit as the common readout. Expectations, `O|ψ>` (the adjoint method's starting state) and
//! the weighted-Z form used by the tape's VJP all live here.
//!
//! A Pauli word acts on a basis state as `P|k> = i^{n_Y} (-1)^{|k ∧ zmask|} |k ⊕ xmask>`,
//! where `xmask` has the bits of the X and Y factors, `zmask` those of Z and Y (`Y = iXZ`).

use crate::ir::error::CircuitError;
use qsac_autodiff::{Scalar, StateBatch};
use serde::{Deserialize, Serialize};

/// A single-qubit Pauli factor of an observable word.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Pauli {
    /// The identity.
    I,
    /// Pauli X.
    X,
    /// Pauli Y.
    Y,
    /// Pauli Z.
    Z,
}

impl Pauli {
    /// The factor spelled by `c` (`I`, `X`, `Y` or `Z`, either case), or `None`.
    pub fn from_char(c: char) -> Option<Pauli> {
        match c.to_ascii_uppercase() {
            'I' => Some(Pauli::I),
            'X' => Some(Pauli::X),
            'Y' => Some(Pauli::Y),
            'Z' => Some(Pauli::Z),
            _ => None,
        }
    }
    /// The factor's upper-case letter.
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
    /// The real weight of the word.
    pub coeff: f64,
    /// The word's factors with their wires; wires absent from the list carry the identity.
    pub paulis: Vec<(Pauli, usize)>,
}

/// A weighted sum of Pauli words.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Observable {
    /// The terms of the sum.
    pub terms: Vec<PauliTerm>,
}

/// Bit masks of one word on `n` qubits.
pub(crate) struct Word {
    pub(crate) coeff: f64,
    pub(crate) xmask: usize,
    pub(crate) zmask: usize,
    pub(crate) n_y: u32,
}

impl Word {
    /// `out[b] += coeff Re(i^{n_Y} (sr[b] + i si[b]))`: a word's contribution to an
    /// expectation, from the signed sum `S` of the amplitude products it pairs.
    pub(crate) fn add_real_part<T: Scalar>(&self, sr: &[T], si: &[T], out: &mut [T]) {
        let coeff = T::from_f64(self.coeff);
        for b in 0..out.len() {
            // Re(i^{n_Y} S)
            let v = match self.n_y % 4 {
                0 => sr[b],
                1 => -si[b],
                2 => -sr[b],
                _ => si[b],
            };
            out[b] += coeff * v;
        }
    }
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
    /// The zero observable, with no terms (add them with [`Observable::add_term`]).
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

    /// Every term's bit masks on `n` wires.
    pub(crate) fn words(&self, n: usize) -> Vec<Word> {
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
            w.add_real_part(&sr, &si, &mut out);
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
///
/// `<Z_q> = Σ_k p_k - 2 Σ_{k: bit_q(k) = 1} p_k`. The rows of probabilities are folded in half
/// once per qubit, most significant first: the upper half's sum is that qubit's second term,
/// and the folded rows keep the marginals of every later qubit. That is about `2 · 2^n` row
/// additions instead of `n · 2^n`, vectorised across the batch.
pub fn expect_z<T: Scalar>(s: &StateBatch<T>) -> Vec<T> {
    qsac_autodiff::simd::dispatch(ExpectZ { s })
}

struct ExpectZ<'a, T: Scalar> {
    s: &'a StateBatch<T>,
}

impl<T: Scalar> pulp::WithSimd for ExpectZ<'_, T> {
    type Output = Vec<T>;
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> Vec<T> {
        let s = self.s;
        let (n, c) = (s.n_qubits, s.batch);
        let mut p: Vec<T> =
            s.re.iter()
                .zip(&s.im)
                .map(|(&r, &i)| r * r + i * i)
                .collect();
        let mut upper = vec![T::zero(); n * c]; // qubit-major
        let mut rows = s.dim();
        for m in upper.chunks_exact_mut(c) {
            let half = rows / 2;
            let (lo, hi) = p[..rows * c].split_at_mut(half * c);
            for row in hi.chunks_exact(c) {
                m.iter_mut().zip(row).for_each(|(a, &v)| *a += v);
            }
            lo.iter_mut().zip(&*hi).for_each(|(a, &v)| *a += v);
            rows = half;
        }
        // After every fold, the first row holds each sample's total probability.
        let two = T::from_f64(2.0);
        let mut out = vec![T::zero(); n * c];
        for (q, m) in upper.chunks_exact(c).enumerate() {
            for (b, &v) in m.iter().enumerate() {
                out[b * n + q] = p[b] - two * v;
            }
        }
        out
    }
}

/// `(Σ_q g[b, q] Z_q) |ψ_b>` for every sample, `g` sample-major `batch x n_qubits`: the
/// adjoint start state for the VJP of the `<Z_q>` outputs.
pub fn apply_weighted_z<T: Scalar>(s: &StateBatch<T>, g: &[T]) -> StateBatch<T> {
    assert_eq!(g.len(), s.n_qubits * s.batch);
    qsac_autodiff::simd::dispatch(WeightedZ { s, g })
}

struct WeightedZ<'a, T: Scalar> {
    s: &'a StateBatch<T>,
    g: &'a [T],
}

impl<T: Scalar> pulp::WithSimd for WeightedZ<'_, T> {
    type Output = StateBatch<T>;
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> StateBatch<T> {
        let (s, g) = (self.s, self.g);
        let (n, batch) = (s.n_qubits, s.batch);
        // Row k's weight `Σ_q ±g_q` (minus where qubit q, bit n-1-q, is set), built by
        // doubling from the most significant qubit: the rows of q+1 leading bits are those of
        // q bits with `+g_q` and `-g_q` appended, `2 · 2^n` row additions in all.
        let mut w = vec![T::zero(); s.dim() * batch];
        for q in 0..n {
            let rows = 1usize << q;
            for r in (0..rows).rev() {
                for b in 0..batch {
                    let (v, gq) = (w[r * batch + b], g[b * n + q]);
                    w[2 * r * batch + b] = v + gq;
                    w[(2 * r + 1) * batch + b] = v - gq;
                }
            }
        }
        let mut out = StateBatch::zeros(n, batch);
        for (o, i) in [(&mut out.re, &s.re), (&mut out.im, &s.im)] {
            for ((o, &x), &wv) in o.iter_mut().zip(i).zip(&w) {
                *o = wv * x;
            }
        }
        out
    }
}
