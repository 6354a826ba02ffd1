//! Shape ops: concatenation along features (state ++ action) and column slices.

use crate::tape::{BackwardCtx, Op, Tape, Var};
use crate::{Scalar, Tensor};

/// Backward of `concat_cols`: input `i` gets its column block of `g`.
struct ConcatCols {
    widths: Vec<usize>,
}

impl<T: Scalar> Op<T> for ConcatCols {
    fn name(&self) -> &'static str {
        "concat_cols"
    }
    fn backward(&mut self, ctx: &mut BackwardCtx<'_, T>) {
        let mut start = 0;
        for i in 0..self.widths.len() {
            let w = self.widths[i];
            if ctx.needs_grad(i) {
                let g = slice_cols_of(ctx.output_grad_tensor(), start, start + w);
                ctx.accumulate(i, g);
            }
            start += w;
        }
    }
}

fn slice_cols_of<T: Scalar>(t: &Tensor<T>, start: usize, end: usize) -> Tensor<T> {
    let mut out = Vec::with_capacity(t.rows() * (end - start));
    for r in 0..t.rows() {
        out.extend_from_slice(&t.row(r)[start..end]);
    }
    Tensor::from_vec(t.rows(), end - start, out).expect("rows * width")
}

/// Backward of `slice_cols`: `g` placed into columns `start..end` of zeros.
struct SliceCols {
    start: usize,
}

impl<T: Scalar> Op<T> for SliceCols {
    fn name(&self) -> &'static str {
        "slice_cols"
    }
    fn backward(&mut self, ctx: &mut BackwardCtx<'_, T>) {
        if !ctx.needs_grad(0) {
            return;
        }
        let (r, c) = ctx.input_tensor(0).shape();
        let g = ctx.output_grad_tensor();
        let mut dx = Tensor::zeros(r, c);
        let w = g.cols();
        for row in 0..r {
            dx.data_mut()[row * c + self.start..row * c + self.start + w]
                .copy_from_slice(g.row(row));
        }
        ctx.accumulate(0, dx);
    }
}

impl<T: Scalar> Tape<T> {
    /// Concatenate tensors with equal row counts along columns; each input's gradient is its
    /// block of `g`. Panics on unequal rows or no inputs.
    #[track_caller]
    pub fn concat_cols(&mut self, xs: &[Var]) -> Var {
        assert!(!xs.is_empty(), "concat_cols of nothing");
        let rows = self.shape(xs[0]).0;
        let widths: Vec<usize> = xs
            .iter()
            .map(|&x| {
                let (r, c) = self.shape(x);
                assert_eq!(
                    r, rows,
                    "concat_cols: {x} has {r} rows, the first input {rows}"
                );
                c
            })
            .collect();
        let cols: usize = widths.iter().sum();
        let mut out = Vec::with_capacity(rows * cols);
        for r in 0..rows {
            for &x in xs {
                out.extend_from_slice(self.tensor(x).row(r));
            }
        }
        let y = Tensor::from_vec(rows, cols, out).expect("rows * cols");
        self.record(y, xs, ConcatCols { widths })
    }

    /// Columns `start..end` of `x`; the gradient is `g` in those columns, zero elsewhere.
    /// Panics if the range is empty or out of bounds.
    #[track_caller]
    pub fn slice_cols(&mut self, x: Var, start: usize, end: usize) -> Var {
        let c = self.shape(x).1;
        assert!(
            start < end && end <= c,
            "slice_cols: columns {start}..{end} of a tensor with {c}"
        );
        let y = slice_cols_of(self.tensor(x), start, end);
        self.record(y, &[x], SliceCols { start })
    }
}

#[cfg(test)]
mod tests {
    use crate::gradcheck::uniform_tensor;
    use crate::ops::test_util::{check, shapes};

    #[test]
    fn gradcheck_concat_and_slice() {
        for (i, (r, c)) in shapes(31, 5).into_iter().enumerate() {
            let a = uniform_tensor(r, c, -1.0, 1.0, i as u64);
            let b = uniform_tensor(r, 1 + i % 3, -1.0, 1.0, 50 + i as u64);
            check(
                |t, v| t.concat_cols(&[v[0], v[1], v[0]]),
                vec![a.clone().into(), b.into()],
            );
            let s = i % c;
            check(|t, v| t.slice_cols(v[0], s, c), vec![a.into()]);
        }
    }
}
