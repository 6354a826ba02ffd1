//! The dense kernel, the kernels' test oracle: embeds a gate into the full `2^n x 2^n`
//! matrix (small `n` only) and multiplies each sample's vector by it. Tests only.

use crate::ir::gate::Matrix;
use num_complex::Complex64 as C64;

/// Full matrix of `m` (2x2 or 4x4, local order `2*q_{w0} + q_{w1}`) acting on `wires` of `n`
/// qubits, wire 0 = most significant bit.
pub fn embed(n: usize, m: &Matrix, wires: &[usize]) -> Vec<Vec<C64>> {
    assert!(n <= 10);
    let dim = 1usize << n;
    let bit = |k: usize, w: usize| (k >> (n - 1 - w)) & 1;
    let local = |k: usize| wires.iter().fold(0, |acc, &w| 2 * acc + bit(k, w));
    let rest_mask: usize = !wires.iter().fold(0, |acc, &w| acc | 1 << (n - 1 - w));
    let mut full = vec![vec![C64::new(0.0, 0.0); dim]; dim];
    for (r, row) in full.iter_mut().enumerate() {
        for (c, v) in row.iter_mut().enumerate() {
            if r & rest_mask == c & rest_mask {
                *v = m.get(local(r), local(c));
            }
        }
    }
    full
}

/// `full * v`.
pub fn apply(full: &[Vec<C64>], v: &[C64]) -> Vec<C64> {
    full.iter()
        .map(|row| row.iter().zip(v).map(|(a, b)| a * b).sum())
        .collect()
}
