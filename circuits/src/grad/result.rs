//! The result types of every gradient method: [`ExpectationGradient`] (values and per-sample
//! gradients of `<O>`) and [`ZVjp`] (the vector-Jacobian product of the `<Z_q>` readout, for
//! the gradients [`Wanted`] names),
//! shared by the per-gate [`crate::engines::reference`] methods and the compiled [`crate::engines::fused`]
//! engine.

use qsac_autodiff::Scalar;

/// Expectation values and their gradients for a batch (every method returns this).
#[derive(Clone, Debug, PartialEq)]
pub struct ExpectationGradient<T> {
    /// `<O>` for each sample.
    pub values: Vec<T>,
    /// `d<O>_b / d params[k]` at `[b * n_params + k]` (per sample; with batch 1 simply the
    /// gradient).
    pub d_params: Vec<T>,
    /// `d<O>_b / d inputs[b, i]` at `[b * n_inputs + i]`.
    pub d_inputs: Vec<T>,
}

impl<T: Scalar> ExpectationGradient<T> {
    /// `Σ_b d<O>_b / d params[k]`.
    pub fn d_params_summed(&self, n_params: usize) -> Vec<T> {
        sum_rows(&self.d_params, n_params)
    }
}

/// The vector-Jacobian product of the `<Z_q>` readout for upstream weights `g[b, q]`.
#[derive(Clone, Debug, PartialEq)]
pub struct ZVjp<T> {
    /// The forward outputs `<Z_q>_b` at `[b * n_qubits + q]`.
    pub z: Vec<T>,
    /// `Σ_b Σ_q g[b, q] ∂<Z_q>_b / ∂params[k]` (summed over the batch).
    pub d_params: Vec<T>,
    /// `Σ_q g[b, q] ∂<Z_q>_b / ∂inputs[b, i]` at `[b * n_inputs + i]`.
    pub d_inputs: Vec<T>,
}

/// Which gradients a VJP computes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wanted {
    /// With respect to the trainable angles and the inputs.
    All,
    /// With respect to the inputs only, the parameters held fixed (nothing upstream reads
    /// their gradient): [`ZVjp::d_params`] is left empty. A block that reads
    /// no input is only uncomputed, and one whose only input angle is its first constituent, a
    /// Pauli rotation (the re-uploading encoding), accumulates one trace instead of `R`: 36
    /// FMAs per pair and sample instead of 44.
    InputsOnly,
}

impl Wanted {
    /// The length of the VJP's `d_params` for a circuit of `n_params` parameters.
    pub(crate) fn params_len(self, n_params: usize) -> usize {
        match self {
            Wanted::All => n_params,
            Wanted::InputsOnly => 0,
        }
    }
}

/// `Σ_b rows[b * width + k]` for every `k`, summed in sample order.
pub(crate) fn sum_rows<T: Scalar>(rows: &[T], width: usize) -> Vec<T> {
    let mut s = vec![T::zero(); width];
    for row in rows.chunks(width.max(1)) {
        for (a, &v) in s.iter_mut().zip(row) {
            *a += v;
        }
    }
    s
}
