//! Elementwise ops: unary maps `y = f(x)` with their derivative `f'(x, y)` side by side, and
//! binary ops with 2-D broadcasting (a dimension of size 1 repeats), whose gradients are summed
//! back to each input's shape by `Tensor::sum_to_shape` (the one place that knows broadcasting).

use crate::tape::{BackwardCtx, Op, Tape, Var};
use crate::{Scalar, Tensor};

/// `y = f(x)` elementwise; backward `dx = g * df(x, y)`, computed in the output gradient's
/// buffer (no allocation).
struct Unary<D> {
    name: &'static str,
    df: D,
}

impl<T: Scalar, D: Fn(T, T) -> T + Send + 'static> Op<T> for Unary<D> {
    fn name(&self) -> &'static str {
        self.name
    }
    fn backward(&mut self, ctx: &mut BackwardCtx<'_, T>) {
        if !ctx.needs_grad(0) {
            return;
        }
        let mut g = ctx.take_output_grad().into_tensor();
        let x = ctx.input_tensor(0).data();
        let y = ctx.output_value().tensor().data();
        for ((g, &x), &y) in g.data_mut().iter_mut().zip(x).zip(y) {
            *g *= (self.df)(x, y);
        }
        ctx.accumulate(0, g);
    }
}

impl<T: Scalar> Tape<T> {
    /// Record `y = f(x)` with derivative `df(x, y)`: the building block of every unary op,
    /// public so other crates add theirs in one line.
    #[track_caller]
    pub fn unary(
        &mut self,
        x: Var,
        name: &'static str,
        f: impl Fn(T) -> T,
        df: impl Fn(T, T) -> T + Send + 'static,
    ) -> Var {
        let y = self.tensor(x).map(f);
        self.record(y, &[x], Unary { name, df })
    }

    /// `exp(x)`; `d/dx = y`.
    pub fn exp(&mut self, x: Var) -> Var {
        self.unary(x, "exp", T::exp, |_, y| y)
    }

    /// Natural log; `d/dx = 1/x`.
    pub fn log(&mut self, x: Var) -> Var {
        self.unary(x, "log", T::ln, |x, _| x.recip())
    }

    /// `tanh(x)`; `d/dx = 1 - y^2`.
    pub fn tanh(&mut self, x: Var) -> Var {
        self.unary(x, "tanh", T::tanh, |_, y| T::one() - y * y)
    }

    /// `max(x, 0)`; `d/dx = [x > 0]`.
    pub fn relu(&mut self, x: Var) -> Var {
        self.unary(
            x,
            "relu",
            |x| x.max(T::zero()),
            |x, _| if x > T::zero() { T::one() } else { T::zero() },
        )
    }

    /// `|x|`; `d/dx = sign(x)` (0 at 0).
    pub fn abs(&mut self, x: Var) -> Var {
        self.unary(x, "abs", T::abs, |x, _| {
            if x > T::zero() {
                T::one()
            } else if x < T::zero() {
                -T::one()
            } else {
                T::zero()
            }
        })
    }

    /// `sqrt(x)`; `d/dx = 1 / (2 y)`.
    pub fn sqrt(&mut self, x: Var) -> Var {
        self.unary(x, "sqrt", T::sqrt, |_, y| (y + y).recip())
    }

    /// `x + c`; `d/dx = 1`.
    pub fn add_scalar(&mut self, x: Var, c: T) -> Var {
        self.unary(x, "add_scalar", move |x| x + c, |_, _| T::one())
    }

    /// `c x`; `d/dx = c`.
    pub fn mul_scalar(&mut self, x: Var, c: T) -> Var {
        self.unary(x, "mul_scalar", move |x| x * c, move |_, _| c)
    }

    /// `min(max(x, lo), hi)`; `d/dx = [lo <= x <= hi]` (zero outside: the log-std clamp).
    pub fn clamp(&mut self, x: Var, lo: T, hi: T) -> Var {
        self.unary(
            x,
            "clamp",
            move |x| x.max(lo).min(hi),
            move |x, _| {
                if x >= lo && x <= hi {
                    T::one()
                } else {
                    T::zero()
                }
            },
        )
    }

    /// `-x` (composed: `mul_scalar(x, -1)`).
    pub fn neg(&mut self, x: Var) -> Var {
        self.mul_scalar(x, -T::one())
    }

    /// `x^2` (composed: `mul(x, x)`, whose fan-out sums to `2 x g`).
    pub fn square(&mut self, x: Var) -> Var {
        self.mul(x, x)
    }

    /// `1 / (1 + e^-x)` (composed: `(tanh(x/2) + 1) / 2`, exact and stable).
    pub fn sigmoid(&mut self, x: Var) -> Var {
        let half = T::from_f64(0.5);
        let h = self.mul_scalar(x, half);
        let t = self.tanh(h);
        let s = self.add_scalar(t, T::one());
        self.mul_scalar(s, half)
    }

    /// `log(1 + e^x)` (composed, stable: `relu(x) + log(1 + exp(-|x|))`).
    pub fn softplus(&mut self, x: Var) -> Var {
        let r = self.relu(x);
        let a = self.abs(x);
        let na = self.neg(a);
        let e = self.exp(na);
        let e1 = self.add_scalar(e, T::one());
        let l = self.log(e1);
        self.add(r, l)
    }
}

/// Output shape of broadcasting `a` with `b` (each dimension equal, or one of them 1).
#[track_caller]
fn broadcast_shape(op: &str, a: (usize, usize), b: (usize, usize)) -> (usize, usize) {
    let dim = |x: usize, y: usize| {
        if x == y || y == 1 {
            Some(x)
        } else if x == 1 {
            Some(y)
        } else {
            None
        }
    };
    match (dim(a.0, b.0), dim(a.1, b.1)) {
        (Some(r), Some(c)) => (r, c),
        _ => panic!(
            "{op}: shapes {}x{} and {}x{} do not broadcast",
            a.0, a.1, b.0, b.1
        ),
    }
}

/// `out[r][c] = f(a[r'][c'], b[r''][c''])` over the broadcast shape, the inner loop free of
/// index arithmetic so it vectorises.
fn zip_broadcast<T: Scalar>(
    a: &Tensor<T>,
    b: &Tensor<T>,
    (rows, cols): (usize, usize),
    f: impl Fn(T, T) -> T,
) -> Tensor<T> {
    let mut out = Vec::with_capacity(rows * cols);
    for r in 0..rows {
        let ar = a.row(if a.rows() == 1 { 0 } else { r });
        let br = b.row(if b.rows() == 1 { 0 } else { r });
        match (ar.len() == cols, br.len() == cols) {
            (true, true) => out.extend(ar.iter().zip(br).map(|(&x, &y)| f(x, y))),
            (true, false) => out.extend(ar.iter().map(|&x| f(x, br[0]))),
            (false, true) => out.extend(br.iter().map(|&y| f(ar[0], y))),
            (false, false) => out.extend((0..cols).map(|_| f(ar[0], br[0]))),
        }
    }
    Tensor::from_vec(rows, cols, out).expect("length is rows * cols")
}

/// Binary op `y = f(a, b)` with partials `da(a, b)`, `db(a, b)`; backward
/// `dA = sum_to_shape(g * da)`, `dB = sum_to_shape(g * db)`.
struct Binary<DA, DB> {
    name: &'static str,
    da: DA,
    db: DB,
}

impl<T: Scalar, DA, DB> Op<T> for Binary<DA, DB>
where
    DA: Fn(T, T) -> T + Send + 'static,
    DB: Fn(T, T) -> T + Send + 'static,
{
    fn name(&self) -> &'static str {
        self.name
    }
    fn backward(&mut self, ctx: &mut BackwardCtx<'_, T>) {
        let g = ctx.output_grad_tensor();
        let (a, b) = (ctx.input_tensor(0), ctx.input_tensor(1));
        let shape = g.shape();
        let partial = |d: &dyn Fn(T, T) -> T, src: &Tensor<T>| {
            let mut full = zip_broadcast(a, b, shape, d);
            for (x, &g) in full.data_mut().iter_mut().zip(g.data()) {
                *x *= g;
            }
            full.sum_to_shape(src.rows(), src.cols())
        };
        let ga = ctx.needs_grad(0).then(|| partial(&self.da, a));
        let gb = ctx.needs_grad(1).then(|| partial(&self.db, b));
        if let Some(ga) = ga {
            ctx.accumulate(0, ga);
        }
        if let Some(gb) = gb {
            ctx.accumulate(1, gb);
        }
    }
}

/// `a + s b` with broadcasting, for add (`s = 1`) and sub (`s = -1`); backward
/// `dA = sum_to_shape(g)`, `dB = s sum_to_shape(g)`: no multiplications, and `g` itself is
/// handed on when no reduction is needed.
struct AddSub {
    sign: f64,
}

impl<T: Scalar> Op<T> for AddSub {
    fn name(&self) -> &'static str {
        if self.sign > 0.0 { "add" } else { "sub" }
    }
    fn backward(&mut self, ctx: &mut BackwardCtx<'_, T>) {
        let sa = ctx.input_tensor(0).shape();
        let sb = ctx.input_tensor(1).shape();
        let gb = ctx.needs_grad(1).then(|| {
            let mut gb = ctx.output_grad_tensor().reduced_to(sb.0, sb.1);
            if self.sign < 0.0 {
                gb.scale(-T::one());
            }
            gb
        });
        if ctx.needs_grad(0) {
            let g = ctx.take_output_grad().into_tensor();
            ctx.accumulate(0, g.sum_to_shape(sa.0, sa.1));
        }
        if let Some(gb) = gb {
            ctx.accumulate(1, gb);
        }
    }
}

impl<T: Scalar> Tape<T> {
    #[track_caller]
    fn binary_fwd(&mut self, name: &str, a: Var, b: Var, f: impl Fn(T, T) -> T) -> Tensor<T> {
        let (ta, tb) = (self.tensor(a), self.tensor(b));
        let shape = broadcast_shape(name, ta.shape(), tb.shape());
        zip_broadcast(ta, tb, shape, f)
    }

    /// `a + b` (broadcasting); `dA = g`, `dB = g`, summed to each shape.
    #[track_caller]
    pub fn add(&mut self, a: Var, b: Var) -> Var {
        let y = self.binary_fwd("add", a, b, |x, y| x + y);
        self.record(y, &[a, b], AddSub { sign: 1.0 })
    }

    /// `a - b` (broadcasting); `dA = g`, `dB = -g`, summed to each shape.
    #[track_caller]
    pub fn sub(&mut self, a: Var, b: Var) -> Var {
        let y = self.binary_fwd("sub", a, b, |x, y| x - y);
        self.record(y, &[a, b], AddSub { sign: -1.0 })
    }

    /// `a * b` (broadcasting); `dA = g b`, `dB = g a`.
    #[track_caller]
    pub fn mul(&mut self, a: Var, b: Var) -> Var {
        let y = self.binary_fwd("mul", a, b, |x, y| x * y);
        let op = Binary {
            name: "mul",
            da: |_: T, b: T| b,
            db: |a: T, _: T| a,
        };
        self.record(y, &[a, b], op)
    }

    /// `a / b` (broadcasting); `dA = g / b`, `dB = -g a / b^2`.
    #[track_caller]
    pub fn div(&mut self, a: Var, b: Var) -> Var {
        let y = self.binary_fwd("div", a, b, |x, y| x / y);
        let op = Binary {
            name: "div",
            da: |_: T, b: T| b.recip(),
            db: |a: T, b: T| -a / (b * b),
        };
        self.record(y, &[a, b], op)
    }

    /// Elementwise `min(a, b)` (SAC's min of two Q's); the gradient goes to the smaller
    /// input, to `a` on ties.
    #[track_caller]
    pub fn minimum(&mut self, a: Var, b: Var) -> Var {
        let y = self.binary_fwd("minimum", a, b, |x, y| if x <= y { x } else { y });
        let op = Binary {
            name: "minimum",
            da: |a: T, b: T| if a <= b { T::one() } else { T::zero() },
            db: |a: T, b: T| if a <= b { T::zero() } else { T::one() },
        };
        self.record(y, &[a, b], op)
    }

    /// Elementwise `max(a, b)`; the gradient goes to the larger input, to `a` on ties.
    #[track_caller]
    pub fn maximum(&mut self, a: Var, b: Var) -> Var {
        let y = self.binary_fwd("maximum", a, b, |x, y| if x >= y { x } else { y });
        let op = Binary {
            name: "maximum",
            da: |a: T, b: T| if a >= b { T::one() } else { T::zero() },
            db: |a: T, b: T| if a >= b { T::zero() } else { T::one() },
        };
        self.record(y, &[a, b], op)
    }
}

#[cfg(test)]
mod tests {
    use crate::gradcheck::{uniform_away_from, uniform_tensor};
    use crate::ops::test_util::{check, shapes};
    use crate::{Tape, Tensor, Var};

    type UnaryFn = fn(&mut Tape<f64>, Var) -> Var;

    #[test]
    fn gradcheck_unary_ops_random_shapes() {
        // (name, op, lo, hi, kinks to stay away from)
        let table: &[(&str, UnaryFn, f64, f64, &[f64])] = &[
            ("exp", |t, x| t.exp(x), -2.0, 2.0, &[]),
            ("log", |t, x| t.log(x), 0.2, 3.0, &[]),
            ("tanh", |t, x| t.tanh(x), -2.0, 2.0, &[]),
            ("relu", |t, x| t.relu(x), -2.0, 2.0, &[0.0]),
            ("abs", |t, x| t.abs(x), -2.0, 2.0, &[0.0]),
            ("sqrt", |t, x| t.sqrt(x), 0.2, 3.0, &[]),
            ("add_scalar", |t, x| t.add_scalar(x, 0.7), -2.0, 2.0, &[]),
            ("mul_scalar", |t, x| t.mul_scalar(x, -1.3), -2.0, 2.0, &[]),
            (
                "clamp",
                |t, x| t.clamp(x, -0.5, 0.8),
                -2.0,
                2.0,
                &[-0.5, 0.8],
            ),
            ("neg", |t, x| t.neg(x), -2.0, 2.0, &[]),
            ("square", |t, x| t.square(x), -2.0, 2.0, &[]),
            ("sigmoid", |t, x| t.sigmoid(x), -3.0, 3.0, &[]),
            ("softplus", |t, x| t.softplus(x), -3.0, 3.0, &[0.0]),
        ];
        for (i, &(name, f, lo, hi, kinks)) in table.iter().enumerate() {
            for (j, (r, c)) in shapes(i as u64, 3).into_iter().enumerate() {
                let x = uniform_away_from(r, c, lo, hi, kinks, 0.05, (i * 10 + j) as u64);
                eprintln!("{name} {r}x{c}");
                check(|t, v| f(t, v[0]), vec![x.into()]);
            }
        }
    }

    #[test]
    fn composed_values_match_closed_forms() {
        let x = uniform_tensor(3, 4, -30.0, 30.0, 9);
        let mut t = Tape::no_grad();
        let v = t.constant(x.clone());
        let sp = t.softplus(v);
        let sg = t.sigmoid(v);
        for (i, &x) in x.data().iter().enumerate() {
            let sp_ref = (1.0 + x.exp()).ln(); // accurate enough for |x| <= 30
            assert!((t.tensor(sp).data()[i] - sp_ref).abs() < 1e-12 * sp_ref.max(1.0));
            let sg_ref = 1.0 / (1.0 + (-x).exp());
            assert!((t.tensor(sg).data()[i] - sg_ref).abs() < 1e-15);
        }
        // softplus stays finite where exp overflows.
        let big = t.constant(Tensor::scalar(1000.0));
        let sb = t.softplus(big);
        assert_eq!(t.tensor(sb).item(), 1000.0);
    }

    type BinaryFn = fn(&mut Tape<f64>, Var, Var) -> Var;

    #[test]
    fn gradcheck_binary_ops_with_broadcasting() {
        let table: &[(&str, BinaryFn)] = &[
            ("add", |t, a, b| t.add(a, b)),
            ("sub", |t, a, b| t.sub(a, b)),
            ("mul", |t, a, b| t.mul(a, b)),
            ("div", |t, a, b| t.div(a, b)),
            ("minimum", |t, a, b| t.minimum(a, b)),
            ("maximum", |t, a, b| t.maximum(a, b)),
        ];
        for (i, &(name, f)) in table.iter().enumerate() {
            for (j, (r, c)) in shapes(50 + i as u64, 3).into_iter().enumerate() {
                // Every broadcast pattern: full, row (bias), column, scalar, on either side.
                for (k, ((ar, ac), (br, bc))) in [
                    ((r, c), (r, c)),
                    ((r, c), (1, c)),
                    ((1, c), (r, c)),
                    ((r, c), (r, 1)),
                    ((r, 1), (1, c)),
                    ((r, c), (1, 1)),
                ]
                .into_iter()
                .enumerate()
                {
                    let seed = (i * 100 + j * 10 + k) as u64;
                    // b away from 0 for div; a and b on disjoint ranges for min/max so no
                    // finite difference crosses a tie.
                    let a = uniform_tensor(ar, ac, -2.0, -0.3, seed);
                    let b = uniform_tensor(br, bc, 0.3, 2.0, seed + 1000);
                    eprintln!("{name} {ar}x{ac} with {br}x{bc}");
                    check(
                        |t, v| f(t, v[0], v[1]),
                        vec![a.clone().into(), b.clone().into()],
                    );
                    check(|t, v| f(t, v[1], v[0]), vec![a.into(), b.into()]);
                }
            }
        }
    }

    #[test]
    fn fan_out_sums_gradients() {
        // L = sum(x * x + x) => dL/dx = 2x + 1.
        let x = Tensor::from_rows(&[vec![1.5, -2.0], vec![0.25, 3.0]]).unwrap();
        let mut t = Tape::new();
        let v = t.leaf_with_grad(x.clone());
        let sq = t.mul(v, v);
        let y = t.add(sq, v);
        let l = t.sum(y);
        let g = t.backward(l).unwrap();
        let expect = x.map(|x| 2.0 * x + 1.0);
        assert_eq!(g.tensor(v).unwrap(), &expect);
    }

    #[test]
    fn constants_and_detach_stop_gradients() {
        // L = sum(x * detach(x)) => dL/dx = x (not 2x); the constant gets nothing.
        let x = Tensor::from_rows(&[vec![1.5, -2.0]]).unwrap();
        let mut t = Tape::new();
        let v = t.leaf_with_grad(x.clone());
        let d = t.detach(v);
        let c = t.constant(Tensor::scalar(3.0));
        let y = t.mul(v, d);
        let y = t.mul(y, c);
        let l = t.sum(y);
        let g = t.backward(l).unwrap();
        assert_eq!(g.tensor(v).unwrap(), &x.map(|x| 3.0 * x));
        assert!(g.get(d).is_none() && g.get(c).is_none());
        assert!(!t.requires_grad(d));
    }
}
