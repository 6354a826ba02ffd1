//! The reversible-backward protocol, tested with toy state ops the way `qsac-circuits` will
//! use it: a rotation that consumes its input state and uncomputes it in backward, and a
//! measurement-like readout from state to tensor.

use crate::gradcheck::{GradcheckOptions, gradcheck, uniform_tensor};
use crate::{BackwardCtx, Op, StateBatch, Tape, TapeError, Tensor, Value, Var};

/// Real rotation on one qubit, angle per sample: for every basis pair `(k0, k1)` differing
/// only in `qubit`, `(a0, a1) -> (c a0 - s a1, s a0 + c a1)` on re and im alike,
/// `c = cos theta_b`, `s = sin theta_b`.
fn rotate(state: &mut StateBatch<f64>, qubit: usize, theta: &[f64], sign: f64) {
    let bit = 1usize << (state.n_qubits - 1 - qubit);
    let batch = state.batch;
    for k0 in (0..state.dim()).filter(|k| k & bit == 0) {
        let k1 = k0 | bit;
        for b in 0..batch {
            let (s, c) = (sign * theta[b]).sin_cos();
            for part in [&mut state.re, &mut state.im] {
                let (a0, a1) = (part[k0 * batch + b], part[k1 * batch + b]);
                part[k0 * batch + b] = c * a0 - s * a1;
                part[k1 * batch + b] = s * a0 + c * a1;
            }
        }
    }
}

/// Backward: the input is `R(-theta) out` (restored), the input gradient is
/// `R(theta)^T G = R(-theta) G` (computed in G's buffer), and
/// `dL/dtheta_b = sum_pairs G0 . (-a1') + G1 . a0'` since `dR/dtheta R^-1 = [[0,-1],[1,0]]`.
struct ToyRot {
    qubit: usize,
}

impl Op<f64> for ToyRot {
    fn name(&self) -> &'static str {
        "toy_rot"
    }
    fn backward(&mut self, ctx: &mut BackwardCtx<'_, f64>) {
        let theta = ctx.input_tensor(1).data().to_vec();
        let mut out = ctx.take_output_value().into_state();
        let mut g = ctx.take_output_grad().into_state();
        if ctx.needs_grad(1) {
            let bit = 1usize << (out.n_qubits - 1 - self.qubit);
            let batch = out.batch;
            let mut dtheta = Tensor::zeros(batch, 1);
            for k0 in (0..out.dim()).filter(|k| k & bit == 0) {
                let k1 = k0 | bit;
                for b in 0..batch {
                    let (i0, i1) = (k0 * batch + b, k1 * batch + b);
                    let d = g.re[i0] * -out.re[i1]
                        + g.re[i1] * out.re[i0]
                        + g.im[i0] * -out.im[i1]
                        + g.im[i1] * out.im[i0];
                    dtheta.data_mut()[b] += d;
                }
            }
            ctx.accumulate(1, dtheta);
        }
        rotate(&mut out, self.qubit, &theta, -1.0);
        ctx.restore_input(0, Value::State(out));
        rotate(&mut g, self.qubit, &theta, -1.0);
        ctx.accumulate(0, Value::State(g));
    }
}

/// Consume `state`, rotate it in place, record.
fn toy_rot(tape: &mut Tape<f64>, state: Var, theta: Var, qubit: usize) -> Result<Var, TapeError> {
    let th = tape.tensor(theta).data().to_vec();
    let mut s = tape.take_value(state)?.into_state();
    rotate(&mut s, qubit, &th, 1.0);
    Ok(tape.record(s, &[state, theta], ToyRot { qubit }))
}

/// `y_b = sum_k c_k |psi_kb|^2` with `c_k = 1 + k`; `dL/dRe psi_kb = 2 g_b c_k Re psi_kb`,
/// same for Im. Reads its input without consuming it.
struct Readout;

impl Op<f64> for Readout {
    fn name(&self) -> &'static str {
        "toy_readout"
    }
    fn backward(&mut self, ctx: &mut BackwardCtx<'_, f64>) {
        let g = ctx.output_grad_tensor().data().to_vec();
        let s = ctx.input_value(0).state();
        let mut gs = s.zeros_like();
        for k in 0..s.dim() {
            for (b, gb) in g.iter().enumerate() {
                let i = k * s.batch + b;
                let w = 2.0 * gb * (1 + k) as f64;
                gs.re[i] = w * s.re[i];
                gs.im[i] = w * s.im[i];
            }
        }
        ctx.accumulate(0, Value::State(gs));
    }
}

fn readout(tape: &mut Tape<f64>, state: Var) -> Var {
    let s = tape.state(state);
    let y = Tensor::from_fn(s.batch, 1, |b, _| {
        (0..s.dim())
            .map(|k| {
                let (r, i) = s.amp(k, b);
                (1 + k) as f64 * (r * r + i * i)
            })
            .sum()
    });
    tape.record(y, &[state], Readout)
}

fn random_state(n_qubits: usize, batch: usize, seed: u64) -> StateBatch<f64> {
    let len = (1 << n_qubits) * batch;
    let re = uniform_tensor(len, 1, -1.0, 1.0, seed).into_vec();
    let im = uniform_tensor(len, 1, -1.0, 1.0, seed + 1).into_vec();
    StateBatch {
        n_qubits,
        batch,
        re,
        im,
    }
}

const N_QUBITS: usize = 3;
const BATCH: usize = 2;
const DEPTH: usize = 50;

fn chain(tape: &mut Tape<f64>, v: &[Var]) -> Var {
    let mut s = v[0];
    for (i, &th) in v[1..].iter().enumerate() {
        s = toy_rot(tape, s, th, i % N_QUBITS).expect("each state is consumed once");
    }
    readout(tape, s)
}

fn inputs() -> Vec<Value<f64>> {
    let mut xs = vec![Value::State(random_state(N_QUBITS, BATCH, 7))];
    for i in 0..DEPTH {
        xs.push(uniform_tensor(BATCH, 1, -3.0, 3.0, 100 + i as u64).into());
    }
    xs
}

#[test]
fn gradcheck_through_50_reversible_ops() {
    let r = gradcheck(chain, &inputs(), GradcheckOptions::default()).unwrap();
    // 2 * 8 * 2 state scalars + 50 * 2 angles.
    assert_eq!(r.checked, 2 * 8 * BATCH + DEPTH * BATCH);
}

#[test]
fn one_live_state_after_forward_and_input_restored_after_backward() {
    let xs = inputs();
    let mut tape = Tape::new();
    let vars: Vec<Var> = xs.iter().map(|x| tape.leaf_with_grad(x.clone())).collect();
    let y = chain(&mut tape, &vars);
    let stats = tape.stats();
    assert_eq!(tape.live_state_values(), 1, "{stats:?}");
    assert_eq!(stats.evicted_values, DEPTH);
    let one_state = 2 * (1 << N_QUBITS) * BATCH * 8;
    // Live: one state + 50 angle leaves (2 f64 each) + readout (2 f64).
    assert_eq!(stats.live_bytes, one_state + DEPTH * BATCH * 8 + BATCH * 8);
    // Reading a consumed value is a clear error naming its consumer.
    assert!(matches!(
        tape.value(vars[0]),
        Err(TapeError::Evicted { consumed_by, op: "toy_rot", .. }) if consumed_by == DEPTH + 1
    ));
    let loss = tape.sum(y);
    let g = tape.backward(loss).unwrap();
    // Backward uncomputed every state back to the first: it equals the original leaf.
    let back = tape.state(vars[0]);
    assert!(back.max_abs_diff(xs[0].state()) < 1e-12);
    assert!(g.state(vars[0]).is_some());
    // Depth does not grow memory: beyond the forward's bytes, the peak holds the 50 angle
    // gradients (results) and at most a couple of states in flight, never 50 states.
    let bound = stats.live_bytes + DEPTH * BATCH * 8 + 3 * one_state;
    assert!(tape.stats().peak_bytes < bound, "{:?}", tape.stats());
}

#[test]
fn consuming_twice_is_an_error() {
    let mut tape = Tape::new();
    let s = tape.leaf_with_grad(random_state(2, 1, 1));
    let th = tape.constant(Tensor::scalar(0.3));
    let _s1 = toy_rot(&mut tape, s, th, 0).unwrap();
    let e = toy_rot(&mut tape, s, th, 1).unwrap_err();
    assert!(
        e.to_string().contains("consumed by node 2 (toy_rot)"),
        "{e}"
    );
}

#[test]
fn consumed_input_restored_even_without_gradient_reaching_the_consumer() {
    // s0 -> readout (in the loss) and s0 -> rot -> s1 (not in the loss): the rot node gets
    // no gradient, but must still restore s0 for the readout's backward.
    let x = random_state(2, 1, 3);
    let mut tape = Tape::new();
    let s0 = tape.leaf_with_grad(x.clone());
    let m = readout(&mut tape, s0);
    let th = tape.constant(Tensor::scalar(0.4));
    let _s1 = toy_rot(&mut tape, s0, th, 0).unwrap();
    let loss = tape.sum(m);
    let g = tape.backward(loss).unwrap();
    // dL/dRe = 2 c_k Re, dL/dIm = 2 c_k Im.
    let gs = g.state(s0).unwrap();
    for k in 0..4 {
        assert!((gs.re[k] - 2.0 * (1 + k) as f64 * x.re[k]).abs() < 1e-12);
        assert!((gs.im[k] - 2.0 * (1 + k) as f64 * x.im[k]).abs() < 1e-12);
    }
}
