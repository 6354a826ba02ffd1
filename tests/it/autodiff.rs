//! qsac-autodiff used from outside the crate, as qsac-circuits and the SAC code will: an op
//! defined here through the public `Op` trait (a reversible per-amplitude phase on a state),
//! checked with the public gradient checker, and the SAC gradient paths (min of two critics,
//! dQ/da through a frozen critic).

use qsac_autodiff::gradcheck::{GradcheckOptions, gradcheck, uniform_tensor};
use qsac_autodiff::nn::{Activation, Mlp, Module};
use qsac_autodiff::{BackwardCtx, Op, StateBatch, Tape, Tensor, Value, Var};
use rand::SeedableRng;

/// `psi_kb -> exp(i w_b (k + 1)) psi_kb`, consuming its input. Backward: input restored by
/// the inverse phase; input gradient `exp(-i theta) G` (as (re, im) pairs); and
/// `dL/dw_b = sum_k (k + 1) (G_im Re' - G_re Im')`.
struct Phase;

fn phase(s: &mut StateBatch<f64>, w: &[f64], sign: f64) {
    for k in 0..s.dim() {
        for (b, &wb) in w.iter().enumerate().take(s.batch) {
            let i = k * s.batch + b;
            let (sn, cs) = (sign * wb * (k + 1) as f64).sin_cos();
            let (r, m) = (s.re[i], s.im[i]);
            s.re[i] = cs * r - sn * m;
            s.im[i] = sn * r + cs * m;
        }
    }
}

impl Op<f64> for Phase {
    fn name(&self) -> &'static str {
        "phase"
    }
    fn backward(&mut self, ctx: &mut BackwardCtx<'_, f64>) {
        let w = ctx.input_tensor(1).data().to_vec();
        let mut out = ctx.take_output_value().into_state();
        let mut g = ctx.take_output_grad().into_state();
        let mut dw = Tensor::zeros(out.batch, 1);
        for k in 0..out.dim() {
            for b in 0..out.batch {
                let i = k * out.batch + b;
                dw.data_mut()[b] += (k + 1) as f64 * (g.im[i] * out.re[i] - g.re[i] * out.im[i]);
            }
        }
        ctx.accumulate(1, dw);
        phase(&mut out, &w, -1.0);
        ctx.restore_input(0, Value::State(out));
        phase(&mut g, &w, -1.0);
        ctx.accumulate(0, Value::State(g));
    }
}

fn apply_phase(tape: &mut Tape<f64>, s: Var, w: Var) -> Var {
    let wv = tape.tensor(w).data().to_vec();
    let mut st = tape.take_value(s).expect("live state").into_state();
    phase(&mut st, &wv, 1.0);
    tape.record(st, &[s, w], Phase)
}

#[test]
fn external_reversible_op_passes_gradcheck_as_state_output() {
    let n = 2 * 4 * 3;
    let re = uniform_tensor(n / 2, 1, -1.0, 1.0, 1).into_vec();
    let im = uniform_tensor(n / 2, 1, -1.0, 1.0, 2).into_vec();
    let s = StateBatch {
        n_qubits: 2,
        batch: 3,
        re,
        im,
    };
    let w1 = uniform_tensor(3, 1, -2.0, 2.0, 3);
    let w2 = uniform_tensor(3, 1, -2.0, 2.0, 4);
    // The output is a state: the checker weights its re and im parts.
    let r = gradcheck(
        |t, v| {
            let a = apply_phase(t, v[0], v[1]);
            apply_phase(t, a, v[2])
        },
        &[Value::State(s), w1.into(), w2.into()],
        GradcheckOptions::default(),
    )
    .unwrap();
    assert_eq!(r.checked, n + 6);
}

#[test]
fn actor_gradient_through_frozen_twin_critics() {
    // Q(s, a) = min(Q1, Q2) with both critics frozen; dQ/da from the action leaf must equal
    // the finite difference of min(Q1, Q2) in a.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    let q1 = Mlp::<f64>::new(
        &[5, 16, 1],
        Activation::Relu,
        Activation::Identity,
        &mut rng,
    )
    .unwrap();
    let q2 = Mlp::<f64>::new(
        &[5, 16, 1],
        Activation::Relu,
        Activation::Identity,
        &mut rng,
    )
    .unwrap();
    let state = uniform_tensor(4, 3, -1.0, 1.0, 10);
    let action = uniform_tensor(4, 2, -1.0, 1.0, 11);
    let q_of = |a: &Tensor<f64>, with_grad: bool| {
        let mut tape = Tape::new();
        tape.freeze(q1.params());
        tape.freeze(q2.params());
        let s = tape.constant(state.clone());
        let av = if with_grad {
            tape.leaf_with_grad(a.clone())
        } else {
            tape.constant(a.clone())
        };
        let x = tape.concat_cols(&[s, av]);
        let (y1, y2) = (q1.forward(&mut tape, x), q2.forward(&mut tape, x));
        let q = tape.minimum(y1, y2);
        let l = tape.sum(q);
        let value = tape.tensor(l).item();
        let g = tape.backward(l).unwrap();
        assert!(g.param(q1.params(), q1.layers()[0].weight).is_none());
        (value, g.tensor(av).cloned())
    };
    let (_, grad) = q_of(&action, true);
    let grad = grad.expect("the action asked for a gradient");
    let eps = 1e-6;
    for i in 0..action.len() {
        let mut p = action.clone();
        p.data_mut()[i] += eps;
        let mut m = action.clone();
        m.data_mut()[i] -= eps;
        let fd = (q_of(&p, false).0 - q_of(&m, false).0) / (2.0 * eps);
        assert!(
            (grad.data()[i] - fd).abs() < 1e-6,
            "{i}: {} vs {fd}",
            grad.data()[i]
        );
    }
}
