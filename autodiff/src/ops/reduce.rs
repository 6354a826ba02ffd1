//! Reductions: sum over everything or along one axis (keeping the axis as size 1), and the
//! means composed from them.

use crate::tape::{BackwardCtx, Op, Tape, Var};
use crate::{Scalar, Tensor};

/// Backward of every sum: `dx = broadcast(g)` back to the input shape.
struct SumOp;

impl<T: Scalar> Op<T> for SumOp {
    fn name(&self) -> &'static str {
        "sum"
    }
    fn backward(&mut self, ctx: &mut BackwardCtx<'_, T>) {
        if !ctx.needs_grad(0) {
            return;
        }
        let (r, c) = ctx.input_tensor(0).shape();
        let g = ctx.output_grad_tensor().broadcast_to(r, c);
        ctx.accumulate(0, g);
    }
}

impl<T: Scalar> Tape<T> {
    /// Sum of all elements, a 1x1 tensor; `dx = g` everywhere.
    #[track_caller]
    pub fn sum(&mut self, x: Var) -> Var {
        let s = Tensor::scalar(self.tensor(x).sum());
        self.record(s, &[x], SumOp)
    }

    /// Sum along `axis` keeping it as size 1: axis 0 sums over rows (result `1 x cols`),
    /// axis 1 over columns (result `rows x 1`); `dx = g` broadcast back. Panics on another
    /// axis.
    #[track_caller]
    pub fn sum_axis(&mut self, x: Var, axis: usize) -> Var {
        let t = self.tensor(x);
        let s = match axis {
            0 => t.clone().sum_to_shape(1, t.cols()),
            1 => t.clone().sum_to_shape(t.rows(), 1),
            _ => panic!("sum_axis: axis {axis} of a 2-D tensor (use 0 or 1)"),
        };
        self.record(s, &[x], SumOp)
    }

    /// Mean of all elements (composed: `sum / n`).
    #[track_caller]
    pub fn mean(&mut self, x: Var) -> Var {
        let n = self.tensor(x).len();
        let s = self.sum(x);
        self.mul_scalar(s, T::from_f64(1.0 / n as f64))
    }

    /// Mean along `axis` (composed: `sum_axis / n`).
    #[track_caller]
    pub fn mean_axis(&mut self, x: Var, axis: usize) -> Var {
        let (r, c) = self.shape(x);
        let n = if axis == 0 { r } else { c };
        let s = self.sum_axis(x, axis);
        self.mul_scalar(s, T::from_f64(1.0 / n as f64))
    }
}

#[cfg(test)]
mod tests {
    use crate::Tape;
    use crate::gradcheck::uniform_tensor;
    use crate::ops::test_util::{check, shapes};

    #[test]
    fn gradcheck_reductions_random_shapes() {
        for (i, (r, c)) in shapes(77, 5).into_iter().enumerate() {
            let x = || uniform_tensor(r, c, -1.0, 1.0, i as u64).into();
            check(|t, v| t.sum(v[0]), vec![x()]);
            check(|t, v| t.mean(v[0]), vec![x()]);
            check(|t, v| t.sum_axis(v[0], 0), vec![x()]);
            check(|t, v| t.sum_axis(v[0], 1), vec![x()]);
            check(|t, v| t.mean_axis(v[0], 0), vec![x()]);
            check(|t, v| t.mean_axis(v[0], 1), vec![x()]);
        }
    }

    #[test]
    fn reduction_values() {
        let x = uniform_tensor(3, 4, -1.0, 1.0, 5);
        let mut t = Tape::no_grad();
        let v = t.constant(x.clone());
        let rows = t.sum_axis(v, 0);
        let cols = t.mean_axis(v, 1);
        for c in 0..4 {
            let s: f64 = (0..3).map(|r| x.get(r, c)).sum();
            assert!((t.tensor(rows).get(0, c) - s).abs() < 1e-15);
        }
        for r in 0..3 {
            let m: f64 = x.row(r).iter().sum::<f64>() / 4.0;
            assert!((t.tensor(cols).get(r, 0) - m).abs() < 1e-15);
        }
    }
}
