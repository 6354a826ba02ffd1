//! A batch of complex statevectors: the quantum value type of the tape.
//!
//! Layout (fixed; every kernel relies on it): amplitude-major with the **batch index
//! innermost**, real and imaginary parts in **separate arrays**:
//!
//! ```text
//! re[k * batch + b] = Re <k|psi_b>,   im[k * batch + b] = Im <k|psi_b>
//! ```
//!
//! for basis index `k` in `0..2^n_qubits` and sample `b` in `0..batch`. Wire 0 is the most
//! significant bit of `k` (PennyLane and Cirq order): on 2 qubits, `k = 2*q0 + q1`.
//! With the batch innermost, a gate's inner loop runs over `b` with unit stride, which
//! vectorises without shuffles; separate re/im arrays avoid interleaving.

use crate::Scalar;
use crate::alloc::zeroed_vec;

/// A batch of `batch` statevectors on `n_qubits` qubits (see the module docs for the layout).
#[derive(Clone, Debug, PartialEq)]
pub struct StateBatch<T: Scalar> {
    /// Qubits per statevector; each holds `2^n_qubits` amplitudes.
    pub n_qubits: usize,
    /// Statevectors in the batch (samples).
    pub batch: usize,
    /// Real parts, `2^n_qubits * batch` values, index `k * batch + b`.
    pub re: Vec<T>,
    /// Imaginary parts, laid out like `re`.
    pub im: Vec<T>,
}

impl<T: Scalar> StateBatch<T> {
    /// Number of amplitudes of one statevector, `2^n_qubits`.
    #[inline]
    pub fn dim(&self) -> usize {
        1usize << self.n_qubits
    }

    /// `batch` copies of |0...0>.
    pub fn zero_state(n_qubits: usize, batch: usize) -> Self {
        let len = (1usize << n_qubits) * batch;
        let mut re = vec![T::zero(); len];
        let im = vec![T::zero(); len];
        re[..batch].fill(T::one());
        Self {
            n_qubits,
            batch,
            re,
            im,
        }
    }

    /// All-zero amplitudes (not a valid state; the starting value of an adjoint).
    pub fn zeros(n_qubits: usize, batch: usize) -> Self {
        let len = (1usize << n_qubits) * batch;
        Self {
            n_qubits,
            batch,
            re: zeroed_vec(len, T::zero()),
            im: zeroed_vec(len, T::zero()),
        }
    }

    /// Amplitude `<k|psi_b>` as (re, im).
    #[inline]
    pub fn amp(&self, k: usize, b: usize) -> (T, T) {
        let i = k * self.batch + b;
        (self.re[i], self.im[i])
    }

    /// Squared norm of sample `b`'s statevector.
    pub fn norm_sqr(&self, b: usize) -> T {
        (0..self.dim())
            .map(|k| {
                let (r, i) = self.amp(k, b);
                r * r + i * i
            })
            .sum()
    }

    /// All-zero amplitudes of the same shape (a gradient's starting value).
    pub fn zeros_like(&self) -> Self {
        Self::zeros(self.n_qubits, self.batch)
    }

    /// `self += other`, amplitude by amplitude, on re and im: gradient accumulation at fan-out.
    #[track_caller]
    pub fn add_assign(&mut self, other: &Self) {
        assert_eq!(
            (self.n_qubits, self.batch),
            (other.n_qubits, other.batch),
            "StateBatch::add_assign shape mismatch"
        );
        for (a, &b) in self.re.iter_mut().zip(&other.re) {
            *a += b;
        }
        for (a, &b) in self.im.iter_mut().zip(&other.im) {
            *a += b;
        }
    }

    /// Multiply every amplitude by the real `s`.
    pub fn scale(&mut self, s: T) {
        for a in self.re.iter_mut().chain(self.im.iter_mut()) {
            *a *= s;
        }
    }

    /// Bytes held by the amplitude buffers (memory accounting on the tape).
    pub fn nbytes(&self) -> usize {
        (self.re.len() + self.im.len()) * std::mem::size_of::<T>()
    }

    /// Largest absolute difference over all re and im parts (tests).
    #[track_caller]
    pub fn max_abs_diff(&self, other: &Self) -> T {
        assert_eq!(
            (self.n_qubits, self.batch),
            (other.n_qubits, other.batch),
            "StateBatch::max_abs_diff shape mismatch"
        );
        self.re
            .iter()
            .zip(&other.re)
            .chain(self.im.iter().zip(&other.im))
            .fold(T::zero(), |m, (&a, &b)| m.max((a - b).abs()))
    }

    /// Sample `b` as a vector of (re, im) pairs, basis index order.
    pub fn sample(&self, b: usize) -> Vec<(T, T)> {
        (0..self.dim()).map(|k| self.amp(k, b)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_state_is_normalised_basis_zero() {
        let s = StateBatch::<f64>::zero_state(3, 4);
        for b in 0..4 {
            assert_eq!(s.amp(0, b), (1.0, 0.0));
            assert_eq!(s.norm_sqr(b), 1.0);
        }
        assert_eq!(s.re.len(), 8 * 4);
    }
}
