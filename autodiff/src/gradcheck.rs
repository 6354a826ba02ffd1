//! A reusable finite-difference gradient checker, public so other crates check their ops.
//!
//! [`gradcheck`] builds the caller's expression on a fresh tape from `inputs` (leaves with
//! gradients), reduces its output to the scalar `L = sum_i w_i out_i` with fixed pseudo-random
//! weights `w` (so every output element matters, with distinct weights), runs `backward`, and
//! compares each analytic partial with the central difference
//! `(L(x + eps e_j) - L(x - eps e_j)) / (2 eps)` evaluated on `no_grad` tapes.
//! The error of one partial is `|a - n| / max(1, |a|, |n|)`: relative for large gradients,
//! absolute below 1 (where a relative error of a near-zero partial says nothing).
//! State inputs and outputs are perturbed and weighted on re and im separately.

use crate::tape::{BackwardCtx, Op, Tape, TapeError, Var};
use crate::{Tensor, Value};

/// Settings of a check.
#[derive(Clone, Copy, Debug)]
pub struct GradcheckOptions {
    /// Central-difference step.
    pub eps: f64,
    /// Largest accepted error per partial (see the module docs).
    pub tol: f64,
    /// Seed of the output weights.
    pub seed: u64,
}

impl Default for GradcheckOptions {
    fn default() -> Self {
        Self {
            eps: 1e-6,
            tol: 1e-6,
            seed: 0x5eed,
        }
    }
}

/// Outcome of a passing check.
#[derive(Clone, Copy, Debug)]
pub struct GradcheckReport {
    /// Largest error over all partials.
    pub max_err: f64,
    /// Number of partials compared.
    pub checked: usize,
}

/// Why a check failed.
#[derive(Debug, thiserror::Error)]
pub enum GradcheckError {
    #[error(
        "input {input}, element {index}: analytic {analytic:e} vs numeric {numeric:e} (error {err:e} > tol)"
    )]
    /// An analytic partial and its central-difference estimate disagree by more than the tolerance.
    Mismatch {
        /// Position of the offending input in the `inputs` slice.
        input: usize,
        /// Flat element index inside that input (row-major for tensors).
        index: usize,
        /// The partial from the tape's backward.
        analytic: f64,
        /// The central-difference estimate.
        numeric: f64,
        /// `|analytic - numeric| / max(1, |analytic|, |numeric|)` (see the module docs).
        err: f64,
    },
    /// Recording or backward failed on the tape.
    #[error(transparent)]
    Tape(#[from] TapeError),
}

fn splitmix(state: &mut u64) -> f64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    // Uniform in [0.5, 1.5) with a random sign: no weight near zero.
    let u = (z >> 11) as f64 / (1u64 << 53) as f64;
    if z & 1 == 0 { 0.5 + u } else { -0.5 - u }
}

/// `L = sum_i w_i flat_i(x)`; the gradient is `w` in `x`'s kind and shape.
struct WeightedSum {
    w: Vec<f64>,
}

impl Op<f64> for WeightedSum {
    fn name(&self) -> &'static str {
        "gradcheck_weighted_sum"
    }
    fn backward(&mut self, ctx: &mut BackwardCtx<'_, f64>) {
        let g = ctx.output_grad_tensor().item();
        let mut grad = ctx.input_value(0).zeros_like();
        for (i, &w) in self.w.iter().enumerate() {
            grad.flat_set(i, g * w);
        }
        ctx.accumulate(0, grad);
    }
}

fn weights(n: usize, seed: u64) -> Vec<f64> {
    let mut s = seed;
    (0..n).map(|_| splitmix(&mut s)).collect()
}

fn weighted_sum(tape: &mut Tape<f64>, out: Var, w: &[f64]) -> Var {
    let v = tape.value_or_panic(out);
    assert_eq!(
        v.num_scalars(),
        w.len(),
        "output size changed between evaluations"
    );
    let l: f64 = w.iter().enumerate().map(|(i, wi)| wi * v.flat_get(i)).sum();
    tape.record(Tensor::scalar(l), &[out], WeightedSum { w: w.to_vec() })
}

/// Check the gradients of `f` at `inputs` (see the module docs). `f` receives one `Var` per
/// input, in order, and returns the output to differentiate (tensor or state).
pub fn gradcheck(
    f: impl Fn(&mut Tape<f64>, &[Var]) -> Var,
    inputs: &[Value<f64>],
    opts: GradcheckOptions,
) -> Result<GradcheckReport, GradcheckError> {
    // Analytic pass.
    let mut tape = Tape::new();
    let vars: Vec<Var> = inputs
        .iter()
        .map(|v| tape.leaf_with_grad(v.clone()))
        .collect();
    let out = f(&mut tape, &vars);
    let n_out = tape.value(out)?.num_scalars();
    let w = weights(n_out, opts.seed);
    let loss = weighted_sum(&mut tape, out, &w);
    let grads = tape.backward(loss)?;

    let eval = |xs: &[Value<f64>]| -> f64 {
        let mut t = Tape::no_grad();
        let vs: Vec<Var> = xs.iter().map(|v| t.constant(v.clone())).collect();
        let o = f(&mut t, &vs);
        let v = t.value_or_panic(o);
        w.iter().enumerate().map(|(i, wi)| wi * v.flat_get(i)).sum()
    };

    let mut xs: Vec<Value<f64>> = inputs.to_vec();
    let mut report = GradcheckReport {
        max_err: 0.0,
        checked: 0,
    };
    for (input, var) in vars.iter().enumerate() {
        let g = grads.get(*var);
        for index in 0..inputs[input].num_scalars() {
            let x0 = inputs[input].flat_get(index);
            xs[input].flat_set(index, x0 + opts.eps);
            let lp = eval(&xs);
            xs[input].flat_set(index, x0 - opts.eps);
            let lm = eval(&xs);
            xs[input].flat_set(index, x0);
            let numeric = (lp - lm) / (2.0 * opts.eps);
            let analytic = g.map_or(0.0, |g| g.flat_get(index));
            let err = (analytic - numeric).abs() / 1f64.max(analytic.abs()).max(numeric.abs());
            report.max_err = report.max_err.max(err);
            report.checked += 1;
            if err.is_nan() || err > opts.tol {
                return Err(GradcheckError::Mismatch {
                    input,
                    index,
                    analytic,
                    numeric,
                    err,
                });
            }
        }
    }
    Ok(report)
}

/// Random test tensors for gradient checks: uniform in `[lo, hi)`, seeded.
pub fn uniform_tensor(rows: usize, cols: usize, lo: f64, hi: f64, seed: u64) -> Tensor<f64> {
    let mut s = seed;
    Tensor::from_fn(rows, cols, |_, _| {
        // splitmix gives |u| in [0.5, 1.5) with a sign; fold to [0, 1).
        let u = (splitmix(&mut s).abs() - 0.5).clamp(0.0, 1.0 - f64::EPSILON);
        lo + (hi - lo) * u
    })
}

/// Like [`uniform_tensor`] but every element at least `gap` away from each of `kinks`
/// (relu, abs, clamp: finite differences across a kink are meaningless).
pub fn uniform_away_from(
    rows: usize,
    cols: usize,
    lo: f64,
    hi: f64,
    kinks: &[f64],
    gap: f64,
    seed: u64,
) -> Tensor<f64> {
    let mut s = seed;
    Tensor::from_fn(rows, cols, |_, _| {
        loop {
            let u = (splitmix(&mut s).abs() - 0.5).clamp(0.0, 1.0 - f64::EPSILON);
            let x = lo + (hi - lo) * u;
            if kinks.iter().all(|k| (x - k).abs() >= gap) {
                break x;
            }
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An op with a deliberately wrong backward must be caught.
    struct WrongSquare;
    impl Op<f64> for WrongSquare {
        fn name(&self) -> &'static str {
            "wrong_square"
        }
        fn backward(&mut self, ctx: &mut BackwardCtx<'_, f64>) {
            // d(x^2)/dx is 2x; this returns x.
            let g = ctx
                .output_grad_tensor()
                .zip_map(ctx.input_tensor(0), |g, x| g * x);
            ctx.accumulate(0, g);
        }
    }

    #[test]
    fn catches_a_wrong_backward() {
        let x = uniform_tensor(2, 3, 0.5, 2.0, 1);
        let r = gradcheck(
            |t, v| {
                let y = t.tensor(v[0]).map(|x| x * x);
                t.record(y, &[v[0]], WrongSquare)
            },
            &[x.into()],
            GradcheckOptions::default(),
        );
        assert!(matches!(r, Err(GradcheckError::Mismatch { .. })), "{r:?}");
    }
}
