//! `min(Q_1(s, a), Q_2(s, a))` of the twin critics as one tape node whose forward and backward
//! run the two critics side by side (`rayon::join`), each on a tape of its own.
//!
//! The target (Algorithm 1's step (a)) and the actor loss (c) both take the smaller of two
//! independent critics at the same input. On one tape the two run one after the other; here
//! each critic records onto its own tape, on its own core. The critics' parameters are held
//! fixed on those tapes (as both steps need): the node's only gradient is the one with
//! respect to its input, `Q_i`'s input gradient for the samples where `Q_i` is the smaller
//! (`Q_1` on ties, as [`Tape::minimum`]). The values are those of the one-tape form.

use qsac_autodiff::nn::Module;
use qsac_autodiff::{BackwardCtx, Op, Scalar, Tape, Tensor, Var};

/// One critic's forward on its own tape: the tape, its input and its output.
struct CriticRun<T: Scalar> {
    tape: Tape<T>,
    input: Var,
    q: Var,
}

impl<T: Scalar> CriticRun<T> {
    fn forward<C: Module<T>>(critic: &C, x: &Tensor<T>, track: bool) -> Self {
        let mut tape = if track { Tape::new() } else { Tape::no_grad() };
        tape.freeze(critic.params());
        let input = tape.leaf_with_grad(x.clone());
        let q = critic.forward(&mut tape, input);
        CriticRun { tape, input, q }
    }

    /// `(∂/∂input) Σ_b upstream_b Q(input)_b`.
    fn input_grad(&mut self, upstream: Tensor<T>) -> Tensor<T> {
        let g = self.tape.constant(upstream);
        let weighted = self.tape.mul(self.q, g);
        let loss = self.tape.sum(weighted);
        let mut grads = self
            .tape
            .backward(loss)
            .expect("a critic's own tape backpropagates from its scalar");
        match grads.take(self.input) {
            Some(v) => v.into_tensor(),
            None => {
                let (rows, cols) = self.tape.shape(self.input);
                Tensor::zeros(rows, cols)
            }
        }
    }
}

/// `min(Q_1(sa), Q_2(sa))` (`batch x 1`) on `tape`, the critics run side by side.
pub fn min_q<T, C>(tape: &mut Tape<T>, critics: &[C; 2], sa: Var) -> Var
where
    T: Scalar,
    C: Module<T> + Sync,
{
    let x = tape.tensor(sa);
    let track = tape.grad_enabled() && tape.requires_grad(sa);
    let (r1, r2) = rayon::join(
        || CriticRun::forward(&critics[0], x, track),
        || CriticRun::forward(&critics[1], x, track),
    );
    let (q1, q2) = (r1.tape.tensor(r1.q), r2.tape.tensor(r2.q));
    let first: Vec<bool> = q1
        .data()
        .iter()
        .zip(q2.data())
        .map(|(a, b)| a <= b)
        .collect();
    let y = Tensor::from_fn(q1.rows(), q1.cols(), |r, c| {
        let (a, b) = (q1.get(r, c), q2.get(r, c));
        if a <= b { a } else { b }
    });
    let op = TwinMin {
        runs: Some([r1, r2]),
        first,
    };
    tape.record(y, &[sa], op)
}

struct TwinMin<T: Scalar> {
    /// The critics' tapes (taken by backward).
    runs: Option<[CriticRun<T>; 2]>,
    /// Per sample: whether `Q_1` is the smaller.
    first: Vec<bool>,
}

impl<T: Scalar> Op<T> for TwinMin<T> {
    fn name(&self) -> &'static str {
        "twin_min_q"
    }

    fn backward(&mut self, ctx: &mut BackwardCtx<'_, T>) {
        let Some([mut r1, mut r2]) = self.runs.take() else {
            return;
        };
        if !ctx.needs_grad(0) {
            return;
        }
        let g = ctx.output_grad_tensor();
        let share = |to_first: bool| {
            let mut gi = g.clone();
            for (v, &f) in gi.data_mut().iter_mut().zip(&self.first) {
                if f != to_first {
                    *v = T::zero();
                }
            }
            gi
        };
        let (g1, g2) = (share(true), share(false));
        let (d1, d2) = rayon::join(|| r1.input_grad(g1), || r2.input_grad(g2));
        ctx.accumulate(0, d1);
        ctx.accumulate(0, d2);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use qsac_autodiff::nn::{Activation, Mlp};
    use rand::SeedableRng;

    /// The one-tape form: both critics on `tape`, then `minimum`.
    fn min_q_one_tape(tape: &mut Tape<f64>, critics: &[Mlp<f64>; 2], sa: Var) -> Var {
        for c in critics {
            tape.freeze(c.params());
        }
        let q1 = critics[0].forward(tape, sa);
        let q2 = critics[1].forward(tape, sa);
        tape.minimum(q1, q2)
    }

    #[test]
    fn side_by_side_equals_one_tape_in_value_and_input_gradient() {
        let x = qsac_autodiff::gradcheck::uniform_tensor(33, 5, -3.0, 3.0, 9);
        let w = qsac_autodiff::gradcheck::uniform_tensor(33, 1, -1.0, 1.0, 10);
        let mlp = |rng: &mut rand_chacha::ChaCha8Rng| {
            Mlp::<f64>::new(&[5, 16, 16, 1], Activation::Relu, Activation::Identity, rng)
                .expect("sizes")
        };
        let wins = |critics: &[Mlp<f64>; 2]| -> Vec<bool> {
            let mut t = Tape::no_grad();
            let sa = t.constant(x.clone());
            let q1 = critics[0].forward(&mut t, sa);
            let q2 = critics[1].forward(&mut t, sa);
            let (a, b) = (t.tensor(q1).clone(), t.tensor(q2).clone());
            a.data().iter().zip(b.data()).map(|(a, b)| a <= b).collect()
        };
        // Critics that each win somewhere, so that the masking is exercised.
        let critics = (0..64)
            .map(|seed| {
                let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
                [mlp(&mut rng), mlp(&mut rng)]
            })
            .find(|c| {
                let w = wins(c);
                w.iter().any(|&f| f) && w.iter().any(|&f| !f)
            })
            .expect("a pair of critics that cross");
        let run = |twin: bool| {
            let mut tape = Tape::new();
            let sa = tape.leaf_with_grad(x.clone());
            let q = if twin {
                min_q(&mut tape, &critics, sa)
            } else {
                min_q_one_tape(&mut tape, &critics, sa)
            };
            let wv = tape.constant(w.clone());
            let l = tape.mul(q, wv);
            let loss = tape.sum(l);
            let q = tape.tensor(q).clone();
            let grads = tape.backward(loss).expect("backward");
            (q, grads.tensor(sa).expect("input gradient").clone())
        };
        let ((q_twin, d_twin), (q_one, d_one)) = (run(true), run(false));
        assert_eq!(q_twin.data(), q_one.data());
        assert_eq!(d_twin.data(), d_one.data());
        // No gradient tape for a no-grad input: the value alone.
        let mut tape = Tape::no_grad();
        let sa = tape.constant(x.clone());
        let q = min_q(&mut tape, &critics, sa);
        assert_eq!(tape.tensor(q).data(), q_one.data());
    }
}
