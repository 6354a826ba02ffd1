//! [`DensityBatch`]: a batch of density matrices stored as row-major vectorised matrices,
//! i.e. a statevector batch on `2n` qubits, and the primitives on it: gates (`U ρ U†`, with
//! the statevector kernels on the row and column wires), channels (their superoperator on the
//! local row and column bits), expectations of Pauli sums and `<Z_q>`, and the cotangents
//! the backward pass starts from (`O`, `Σ_q g_q Z_q`).
//!
//! Layout: `ρ_b[r, c]` is amplitude `r * 2^n + c` of sample `b` of the inner
//! [`StateBatch`] (`re[(r * 2^n + c) * batch + b]`, batch innermost like every statevector).
//! Row bits are the more significant half, so wire `w` of the register is wire `w` (row side)
//! and wire `n + w` (column side) of the `2n`-qubit vector. Row-major vectorisation gives
//! `vec(A ρ B^T) = (A ⊗ B) vec(ρ)`, hence `vec(U ρ U†) = (U ⊗ conj U) vec(ρ)`: `U` on the row
//! wires and `conj U` on the column wires.

use crate::ir::channel::ChannelOp;
use crate::ir::circuit::Op;
use crate::ir::observable::Observable;
use crate::kernels::{GateAngles, Parallelism, PreparedGate};
use num_complex::Complex64 as C64;
use qsac_autodiff::{Scalar, StateBatch};

/// A batch of `batch` density matrices on `n_qubits` qubits (see the module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct DensityBatch<T: Scalar> {
    /// Qubits of each density matrix (`ρ_b` is `2^n_qubits` square).
    pub n_qubits: usize,
    /// `vec(ρ_b)` as a statevector batch on `2 n_qubits` qubits.
    pub vec: StateBatch<T>,
}

impl<T: Scalar> DensityBatch<T> {
    /// `batch` copies of `|0…0><0…0|`.
    pub fn zero_state(n_qubits: usize, batch: usize) -> Self {
        DensityBatch {
            n_qubits,
            vec: StateBatch::zero_state(2 * n_qubits, batch),
        }
    }

    /// All zeros (the start of a cotangent).
    pub fn zeros(n_qubits: usize, batch: usize) -> Self {
        DensityBatch {
            n_qubits,
            vec: StateBatch::zeros(2 * n_qubits, batch),
        }
    }

    /// `|ψ_b><ψ_b|` for every sample of a statevector batch.
    pub fn from_pure(psi: &StateBatch<T>) -> Self {
        let (n, batch) = (psi.n_qubits, psi.batch);
        let dim = psi.dim();
        let mut rho = Self::zeros(n, batch);
        for r in 0..dim {
            for c in 0..dim {
                let o = (r * dim + c) * batch;
                for b in 0..batch {
                    let (ar, ai) = (psi.re[r * batch + b], psi.im[r * batch + b]);
                    let (br, bi) = (psi.re[c * batch + b], psi.im[c * batch + b]);
                    // ψ_r conj(ψ_c)
                    rho.vec.re[o + b] = ar * br + ai * bi;
                    rho.vec.im[o + b] = ai * br - ar * bi;
                }
            }
        }
        rho
    }

    /// Overwrite with `other` (same shape), keeping this batch's allocation.
    pub fn copy_from(&mut self, other: &Self) {
        assert_eq!(self.n_qubits, other.n_qubits);
        self.vec.re.copy_from_slice(&other.vec.re);
        self.vec.im.copy_from_slice(&other.vec.im);
    }

    /// Density matrices in the batch.
    pub fn batch(&self) -> usize {
        self.vec.batch
    }
    /// `2^n_qubits`.
    pub fn dim(&self) -> usize {
        1 << self.n_qubits
    }

    /// Entry `ρ_b[r, c]` as `(re, im)`.
    pub fn entry(&self, r: usize, c: usize, b: usize) -> (T, T) {
        let i = (r * self.dim() + c) * self.batch() + b;
        (self.vec.re[i], self.vec.im[i])
    }

    /// The column-side wires of `wires`.
    fn column_wires(&self, wires: &[usize]) -> Vec<usize> {
        wires.iter().map(|w| w + self.n_qubits).collect()
    }

    /// `ρ -> U ρ U†` for gate op `op` with resolved angles.
    pub fn apply_gate(&mut self, op: &Op, angles: &GateAngles, par: Parallelism) {
        let (folds, angles) = self.fold_plan(angles);
        let m = self.fold_bits(folds, &op.wires);
        let prepared = PreparedGate::new(op.gate, &angles, self.batch() << m);
        self.folded(m, |v| prepared.apply(v, &op.wires, par));
        self.column_side(op, &angles, folds, par);
    }

    /// `ρ -> ρ U†` (the column half of [`Self::apply_gate`]).
    pub fn apply_gate_column_side(&mut self, op: &Op, angles: &GateAngles, par: Parallelism) {
        let (folds, angles) = self.fold_plan(angles);
        self.column_side(op, &angles, folds, par);
    }

    fn column_side(&mut self, op: &Op, angles: &GateAngles, folds: bool, par: Parallelism) {
        let cols = self.column_wires(&op.wires);
        let m = self.fold_bits(folds, &cols);
        let prepared = PreparedGate::conjugate(op.gate, angles, self.batch() << m);
        self.folded(m, |v| prepared.apply(v, &cols, par));
    }

    /// `ρ -> U† ρ U` (uncompute a gate, or pull a cotangent back through it).
    pub fn apply_gate_inverse(&mut self, op: &Op, angles: &GateAngles, par: Parallelism) {
        let (folds, angles) = self.fold_plan(angles);
        let cols = self.column_wires(&op.wires);
        let m = self.fold_bits(folds, &op.wires);
        let prepared = PreparedGate::inverse(op.gate, &angles, self.batch() << m);
        self.folded(m, |v| prepared.apply(v, &op.wires, par));
        let m = self.fold_bits(folds, &cols);
        let prepared = PreparedGate::conjugate_inverse(op.gate, &angles, self.batch() << m);
        self.folded(m, |v| prepared.apply(v, &cols, par));
    }

    /// Whether a gate pass may run on the folded view ([`Self::folded`]), and its angles
    /// there. Folding puts amplitudes of one sample into the batch dimension, so the matrix
    /// must be the same for all of them: shared angles, or a single sample (whose per-sample
    /// angles are then shared). Only small batches fold: from 16 samples on the batch already
    /// fills the SIMD lanes.
    fn fold_plan(&self, angles: &GateAngles) -> (bool, GateAngles) {
        if self.batch() >= FOLD_BELOW_BATCH {
            return (false, angles.clone());
        }
        match angles {
            GateAngles::Shared(_) => (true, angles.clone()),
            GateAngles::PerSample(v) if self.batch() == 1 => (true, GateAngles::Shared(v.clone())),
            GateAngles::PerSample(_) => (false, angles.clone()),
        }
    }

    /// How many low bits of the `2n`-bit index a pass on `wires` (in `2n`-qubit numbering,
    /// 0 the most significant) leaves untouched: the bits it folds into the batch (0 when
    /// it may not fold).
    fn fold_bits(&self, folds: bool, wires: &[usize]) -> usize {
        match wires.iter().max() {
            Some(&w) if folds => 2 * self.n_qubits - 1 - w,
            _ => 0,
        }
    }

    /// Runs `f` on the vector viewed as `2^m · batch` samples of `2n - m` qubits. Zero copy:
    /// index `(k_hi · 2^m + k_lo) · B + b` is `k_hi · (2^m B) + (k_lo B + b)`, so the `m`
    /// lowest bits of the amplitude index join the batch, innermost-but-one. Valid for every
    /// op that touches none of those bits (wires keep their numbers, counted from the most
    /// significant bit). Each output entry is computed from the same inputs as unfolded; at
    /// batch 1 it turns scalar loops into SIMD ones.
    fn folded<R>(&mut self, m: usize, f: impl FnOnce(&mut StateBatch<T>) -> R) -> R {
        let v = &mut self.vec;
        let (q, b) = (v.n_qubits, v.batch);
        v.n_qubits = q - m;
        v.batch = b << m;
        let r = f(v);
        v.n_qubits = q;
        v.batch = b;
        r
    }

    /// `ρ -> Σ_j K_j ρ K_j†`.
    pub fn apply_channel(&mut self, c: &ChannelOp) {
        self.apply_superoperator(&c.wires, &c.superoperator());
    }

    /// `σ -> Σ_j K_j† σ K_j` (the adjoint channel, for cotangents).
    pub fn apply_channel_adjoint(&mut self, c: &ChannelOp) {
        self.apply_superoperator(&c.wires, &c.adjoint_superoperator());
    }

    /// Apply a `4^k` square superoperator (row-major, on local bits `(rows…, columns…)`) of a
    /// channel on `k` wires. Channel superoperators are sparse (a Pauli channel's has about
    /// `4^k` non-zeros of `16^k`), so each output row sums only its non-zero entries.
    fn apply_superoperator(&mut self, wires: &[usize], s: &[C64]) {
        let n = self.n_qubits;
        let local: Vec<usize> = wires
            .iter()
            .copied()
            .chain(wires.iter().map(|w| w + n))
            .collect();
        // One superoperator for every sample, so every small batch folds (see `folded`).
        let m = self.fold_bits(self.batch() < FOLD_BELOW_BATCH, &local);
        self.folded(m, |v| superoperator_on(v, &local, s));
    }

    /// `Tr(O ρ_b)` for every sample.
    pub fn expectation(&self, obs: &Observable) -> Vec<T> {
        let (dim, batch) = (self.dim(), self.batch());
        let mut out = vec![T::zero(); batch];
        for w in obs.words(self.n_qubits) {
            // Tr(P ρ) = Σ_k <k|P|k^x>... = Σ_k P[k^x, k] ρ[k, k^x], with
            // P[k^x, k] = i^{n_Y} (-1)^{|k ∧ zmask|}.
            let (mut sr, mut si) = (vec![T::zero(); batch], vec![T::zero(); batch]);
            for k in 0..dim {
                let i = (k * dim + (k ^ w.xmask)) * batch;
                let neg = (k & w.zmask).count_ones() % 2 == 1;
                for b in 0..batch {
                    let (r, im) = (self.vec.re[i + b], self.vec.im[i + b]);
                    if neg {
                        sr[b] -= r;
                        si[b] -= im;
                    } else {
                        sr[b] += r;
                        si[b] += im;
                    }
                }
            }
            w.add_real_part(&sr, &si, &mut out);
        }
        out
    }

    /// `<Z_q>` for every sample and qubit, sample-major (`[b * n_qubits + q]`).
    pub fn expect_z(&self) -> Vec<T> {
        let (n, dim, batch) = (self.n_qubits, self.dim(), self.batch());
        let mut out = vec![T::zero(); batch * n];
        for k in 0..dim {
            let i = (k * dim + k) * batch;
            for q in 0..n {
                let one = k >> (n - 1 - q) & 1 == 1;
                for b in 0..batch {
                    let p = self.vec.re[i + b];
                    if one {
                        out[b * n + q] -= p;
                    } else {
                        out[b * n + q] += p;
                    }
                }
            }
        }
        out
    }

    /// `Tr ρ_b` for every sample (1 for a state; a check in tests).
    pub fn trace(&self) -> Vec<T> {
        let (dim, batch) = (self.dim(), self.batch());
        let mut out = vec![T::zero(); batch];
        for k in 0..dim {
            for b in 0..batch {
                out[b] += self.vec.re[(k * dim + k) * batch + b];
            }
        }
        out
    }

    /// The observable itself as a batch (the cotangent of `Tr(O ρ)` with respect to `ρ`).
    pub fn observable(obs: &Observable, n_qubits: usize, batch: usize) -> Self {
        let mut sigma = Self::zeros(n_qubits, batch);
        let dim = sigma.dim();
        for w in obs.words(n_qubits) {
            let phase = match w.n_y % 4 {
                0 => (1.0, 0.0),
                1 => (0.0, 1.0),
                2 => (-1.0, 0.0),
                _ => (0.0, -1.0),
            };
            for k in 0..dim {
                // P[k^x, k] = i^{n_Y} (-1)^{|k ∧ zmask|}
                let sign = if (k & w.zmask).count_ones() % 2 == 1 {
                    -w.coeff
                } else {
                    w.coeff
                };
                let i = ((k ^ w.xmask) * dim + k) * batch;
                for b in 0..batch {
                    sigma.vec.re[i + b] += T::from_f64(sign * phase.0);
                    sigma.vec.im[i + b] += T::from_f64(sign * phase.1);
                }
            }
        }
        sigma
    }

    /// `Σ_q g[b, q] Z_q` per sample (`g` sample-major `batch x n_qubits`): the cotangent of
    /// the `<Z_q>` readout for upstream weights `g`.
    pub fn weighted_z(g: &[T], n_qubits: usize, batch: usize) -> Self {
        assert_eq!(g.len(), batch * n_qubits);
        let mut sigma = Self::zeros(n_qubits, batch);
        let dim = sigma.dim();
        for k in 0..dim {
            let i = (k * dim + k) * batch;
            for b in 0..batch {
                let mut v = T::zero();
                for q in 0..n_qubits {
                    let gq = g[b * n_qubits + q];
                    if k >> (n_qubits - 1 - q) & 1 == 1 {
                        v -= gq;
                    } else {
                        v += gq;
                    }
                }
                sigma.vec.re[i + b] = v;
            }
        }
        sigma
    }
}

/// Below this batch size the gate and channel passes run on the folded view
/// ([`DensityBatch::folded`]).
const FOLD_BELOW_BATCH: usize = 16;

/// Apply a `4^k` square superoperator `s` on the `2k` wires `local` of `v` (rows first).
/// Channel superoperators are sparse (a Pauli channel's has about `4^k` non-zeros of
/// `16^k`), so each output row sums only its non-zero entries.
fn superoperator_on<T: Scalar>(v: &mut StateBatch<T>, local: &[usize], s: &[C64]) {
    let n2 = v.n_qubits;
    let d = 1usize << local.len();
    assert_eq!(s.len(), d * d);
    // Offset of local basis state l (local bit 0 = most significant = local[0]).
    let offsets: Vec<usize> = (0..d)
        .map(|l| {
            (0..local.len())
                .filter(|j| l >> (local.len() - 1 - j) & 1 == 1)
                .map(|j| 1usize << (n2 - 1 - local[j]))
                .sum()
        })
        .collect();
    let rows: Vec<Vec<(usize, T, T)>> = (0..d)
        .map(|r| {
            (0..d)
                .filter(|&c| s[r * d + c].norm() != 0.0)
                .map(|c| {
                    let v = s[r * d + c];
                    (c, T::from_f64(v.re), T::from_f64(v.im))
                })
                .collect()
        })
        .collect();
    let mut positions: Vec<usize> = local.iter().map(|&w| n2 - 1 - w).collect();
    positions.sort_unstable();
    let batch = v.batch;
    let (mut in_re, mut in_im) = (vec![T::zero(); d * batch], vec![T::zero(); d * batch]);
    for g in 0..(v.dim() >> local.len()) {
        let base = positions
            .iter()
            .fold(g, |k, &p| crate::kernels::drivers::insert_zero_bit(k, p));
        for (l, &off) in offsets.iter().enumerate() {
            let i = (base + off) * batch;
            in_re[l * batch..(l + 1) * batch].copy_from_slice(&v.re[i..i + batch]);
            in_im[l * batch..(l + 1) * batch].copy_from_slice(&v.im[i..i + batch]);
        }
        for (r, row) in rows.iter().enumerate() {
            let o = (base + offsets[r]) * batch;
            let (out_re, out_im) = (&mut v.re[o..o + batch], &mut v.im[o..o + batch]);
            out_re.fill(T::zero());
            out_im.fill(T::zero());
            for &(c, sr, si) in row {
                let (xr, xi) = (
                    &in_re[c * batch..(c + 1) * batch],
                    &in_im[c * batch..(c + 1) * batch],
                );
                for b in 0..batch {
                    out_re[b] += sr * xr[b] - si * xi[b];
                    out_im[b] += sr * xi[b] + si * xr[b];
                }
            }
        }
    }
}
