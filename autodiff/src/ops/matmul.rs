//! Matrix products on the tape (plain and the fused dense layer); the kernel, with its one
//! summation order on every CPU, is `super::gemm`, and its thread choice is
//! [`MatmulPar`].

use super::gemm::{View, gemm};
use crate::tape::{BackwardCtx, Op, Tape, Var};
use crate::{MatmulPar, Scalar, Tensor};

#[inline]
fn view<T: Scalar>(t: &Tensor<T>) -> View<'_, T> {
    View::row_major(t.data(), t.rows(), t.cols())
}

/// `dst (+)= a * b` (either may be a transposed view).
fn product<T: Scalar>(
    dst: &mut Tensor<T>,
    accumulate: bool,
    a: View<'_, T>,
    b: View<'_, T>,
    par: MatmulPar,
) {
    let threads = par.threads(a.rows(), b.cols(), a.cols());
    gemm(dst.data_mut(), accumulate, a, b, threads);
}

/// Plain product of two tensors (no tape): `a (m x k) * b (k x n)`.
#[track_caller]
pub fn matmul_tensors<T: Scalar>(a: &Tensor<T>, b: &Tensor<T>, par: MatmulPar) -> Tensor<T> {
    assert_eq!(
        a.cols(),
        b.rows(),
        "matmul: {}x{} times {}x{}",
        a.rows(),
        a.cols(),
        b.rows(),
        b.cols()
    );
    let mut out = Tensor::zeros(a.rows(), b.cols());
    product(&mut out, false, view(a), view(b), par);
    out
}

impl<T: Scalar> Tape<T> {
    /// `C = A B` for `A: m x k`, `B: k x n`. Panics on mismatched inner sizes.
    ///
    /// Backward: `dA = G B^T`, `dB = A^T G`, each computed only if needed.
    #[track_caller]
    pub fn matmul(&mut self, a: Var, b: Var) -> Var {
        let out = matmul_tensors(self.tensor(a), self.tensor(b), self.matmul_par());
        self.record(
            out,
            &[a, b],
            MatmulOp {
                par: self.matmul_par(),
            },
        )
    }
}

impl<T: Scalar> Tape<T> {
    /// Fused dense layer `Y = X W + b` for `X: m x k`, `W: k x n`, bias `b: 1 x n` (fused
    /// because the MLP bench showed the separate bias pass and its gradient copy).
    ///
    /// Backward: `dX = G W^T`, `dW = X^T G`, `db = sum over rows of G`.
    #[track_caller]
    pub fn linear(&mut self, x: Var, w: Var, b: Var) -> Var {
        let (tx, tw, tb) = (self.tensor(x), self.tensor(w), self.tensor(b));
        assert!(
            tx.cols() == tw.rows() && tb.shape() == (1, tw.cols()),
            "linear: x {}x{}, w {}x{}, b {}x{} (need x: m x k, w: k x n, b: 1 x n)",
            tx.rows(),
            tx.cols(),
            tw.rows(),
            tw.cols(),
            tb.rows(),
            tb.cols()
        );
        let (m, n) = (tx.rows(), tw.cols());
        let mut out = Vec::with_capacity(m * n);
        for _ in 0..m {
            out.extend_from_slice(tb.data());
        }
        let mut out = Tensor::from_vec(m, n, out).expect("m * n");
        product(&mut out, true, view(tx), view(tw), self.matmul_par());
        let par = self.matmul_par();
        self.record(out, &[x, w, b], LinearOp { par })
    }
}

struct LinearOp {
    par: MatmulPar,
}

impl<T: Scalar> Op<T> for LinearOp {
    fn name(&self) -> &'static str {
        "linear"
    }
    fn backward(&mut self, ctx: &mut BackwardCtx<'_, T>) {
        let g = ctx.output_grad_tensor();
        let (x, w) = (ctx.input_tensor(0), ctx.input_tensor(1));
        let gx = ctx.needs_grad(0).then(|| {
            let mut gx = Tensor::zeros(x.rows(), x.cols());
            product(&mut gx, false, view(g), view(w).transpose(), self.par);
            gx
        });
        let gw = ctx.needs_grad(1).then(|| {
            let mut gw = Tensor::zeros(w.rows(), w.cols());
            product(&mut gw, false, view(x).transpose(), view(g), self.par);
            gw
        });
        let gb = ctx.needs_grad(2).then(|| g.reduced_to(1, g.cols()));
        for (i, gi) in [gx, gw, gb].into_iter().enumerate() {
            if let Some(gi) = gi {
                ctx.accumulate(i, gi);
            }
        }
    }
}

struct MatmulOp {
    par: MatmulPar,
}

impl<T: Scalar> Op<T> for MatmulOp {
    fn name(&self) -> &'static str {
        "matmul"
    }
    fn backward(&mut self, ctx: &mut BackwardCtx<'_, T>) {
        let g = ctx.output_grad_tensor();
        let a = ctx.input_tensor(0);
        let b = ctx.input_tensor(1);
        let ga = ctx.needs_grad(0).then(|| {
            let mut ga = Tensor::zeros(a.rows(), a.cols());
            product(&mut ga, false, view(g), view(b).transpose(), self.par);
            ga
        });
        let gb = ctx.needs_grad(1).then(|| {
            let mut gb = Tensor::zeros(b.rows(), b.cols());
            product(&mut gb, false, view(a).transpose(), view(g), self.par);
            gb
        });
        if let Some(ga) = ga {
            ctx.accumulate(0, ga);
        }
        if let Some(gb) = gb {
            ctx.accumulate(1, gb);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gradcheck::uniform_tensor;
    use crate::ops::test_util::{check, shapes};

    #[test]
    fn matmul_matches_naive_product() {
        let a = uniform_tensor(7, 5, -1.0, 1.0, 3);
        let b = uniform_tensor(5, 4, -1.0, 1.0, 4);
        let c = matmul_tensors(&a, &b, MatmulPar::Seq);
        for i in 0..7 {
            for j in 0..4 {
                let naive: f64 = (0..5).map(|k| a.get(i, k) * b.get(k, j)).sum();
                assert!((c.get(i, j) - naive).abs() < 1e-14);
            }
        }
        let cp = matmul_tensors(&a, &b, MatmulPar::Rayon(2));
        assert!(cp.max_abs_diff(&c) < 1e-14);
    }

    #[test]
    fn gradcheck_linear_random_shapes() {
        for (i, (m, k)) in shapes(13, 6).into_iter().enumerate() {
            let n = 1 + i % 4;
            let x = uniform_tensor(m, k, -1.0, 1.0, 300 + i as u64);
            let w = uniform_tensor(k, n, -1.0, 1.0, 400 + i as u64);
            let b = uniform_tensor(1, n, -1.0, 1.0, 500 + i as u64);
            check(
                |t, v| t.linear(v[0], v[1], v[2]),
                vec![x.into(), w.into(), b.into()],
            );
        }
    }

    #[test]
    fn linear_equals_matmul_plus_bias() {
        let x = uniform_tensor(6, 4, -1.0, 1.0, 1);
        let w = uniform_tensor(4, 3, -1.0, 1.0, 2);
        let b = uniform_tensor(1, 3, -1.0, 1.0, 3);
        let mut t = Tape::<f64>::no_grad();
        let (xv, wv, bv) = (t.constant(x), t.constant(w), t.constant(b));
        let fused = t.linear(xv, wv, bv);
        let mm = t.matmul(xv, wv);
        let sep = t.add(mm, bv);
        assert!(t.tensor(fused).max_abs_diff(t.tensor(sep)) < 1e-15);
    }

    #[test]
    fn gradcheck_matmul_random_shapes() {
        for (i, (m, k)) in shapes(11, 6).into_iter().enumerate() {
            let n = 1 + i % 4;
            let a = uniform_tensor(m, k, -1.0, 1.0, 100 + i as u64);
            let b = uniform_tensor(k, n, -1.0, 1.0, 200 + i as u64);
            check(|t, v| t.matmul(v[0], v[1]), vec![a.into(), b.into()]);
        }
    }
}
