//! The built-in ops, as methods on [`Tape`](crate::Tape): each file holds a few public
//! forwards, each with its backward right below it, the derivative rule in its doc comment and
//! its gradient check in the same file.
//!
//! Primitives: matmul; add, sub, mul, div, min, max (broadcasting); exp, log, tanh, relu,
//! abs, sqrt, clamp, scalar add/mul; sum (all, per axis); concat and slice of columns.
//! Everything else (neg, square, sigmoid, softplus, mean, MSE, the SAC Gaussian pieces) is
//! composed from them and has no gradient code of its own.

pub mod composite;
pub mod elementwise;
mod gemm;
pub mod matmul;
pub mod reduce;
pub mod shape;

#[cfg(test)]
pub(crate) mod test_util {
    use crate::gradcheck::{GradcheckOptions, gradcheck};
    use crate::{Tape, Value, Var};

    /// Gradient-check `f` at `inputs`, panicking with the report on failure.
    #[track_caller]
    pub fn check(f: impl Fn(&mut Tape<f64>, &[Var]) -> Var, inputs: Vec<Value<f64>>) {
        match gradcheck(f, &inputs, GradcheckOptions::default()) {
            Ok(r) => assert!(r.checked > 0 && r.max_err < 1e-6, "{r:?}"),
            Err(e) => panic!("gradcheck failed: {e}"),
        }
    }

    /// Random shapes for the checks, seeded: (rows, cols) in 1..=5 x 1..=5.
    pub fn shapes(seed: u64, n: usize) -> Vec<(usize, usize)> {
        let mut s = seed;
        (0..n)
            .map(|_| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (1 + ((s >> 33) % 5) as usize, 1 + ((s >> 45) % 5) as usize)
            })
            .collect()
    }
}
