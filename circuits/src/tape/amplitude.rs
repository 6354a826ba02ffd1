//! Amplitude encoding: a real feature vector `x` of width `m ≤ 2^n` prepared as the state
//! `x / ‖x‖` (zero-padded to `2^n` amplitudes) on `n` qubits, by a binary tree of RY
//! rotations (the state preparation of Möttönen et al., "Transformation of quantum states
//! using uniformly controlled rotations", 2004, restricted to real amplitudes). This module
//! owns the map from features to the angles ([`angles`]) and that map as one differentiable
//! tape node ([`tape_angles`]); the fixed gate sequence is the IR's
//! ([`crate::ir::amplitude::circuit`], re-exported here as [`circuit`]).
//!
//! # The rotation tree
//! Amplitude index `i` read from its most significant bit is a path from the root of a
//! binary tree (wire 0 is the most significant bit, as everywhere in this crate). Level `k`
//! (wire `k`) has `2^k` nodes, one per value `p` of wires `0..k`; node `(k, p)` splits the
//! squared norm of its subtree between its left child (wire `k` = 0) and its right child:
//!
//! ```text
//! inner levels k < n-1:  θ_{k,p} = 2 atan2(‖right subtree‖, ‖left subtree‖)   ∈ [0, π]
//! last level   k = n-1:  θ_{k,p} = 2 atan2(x_{2p+1}, x_{2p})                   ∈ (-2π, 2π]
//! ```
//!
//! so `RY(θ)|0> = cos(θ/2)|0> + sin(θ/2)|1>` sends each parent's amplitude into its children
//! in the ratio of their norms, and the products along a path telescope to `x_i / ‖x‖`. The
//! last level uses the signed pair, so signs are exact (no phase gates needed for real `x`).
//!
//! # Uniformly controlled RY as RY and CNOT
//! Level `k` applies `RY(θ_{k,p})` to wire `k` when wires `0..k` read `p`. With `g(i) = i ^ (i
//! >> 1)` the Gray code, the gate sequence `RY(α_0) CX RY(α_1) CX … RY(α_{2^k-1}) CX`, where
//! CNOT `i` is controlled by the wire of the bit in which `g(i)` and `g(i+1 mod 2^k)` differ,
//! does exactly that: a CNOT flips the sign of every later RY angle when its control is 1, the
//! controls in state `p` have flipped the target `p·g(i)` times (mod 2) before `RY(α_i)`, and
//! each bit flips an even number of times in the cycle, so the target ends in
//! `RY(Σ_i (-1)^{p·g(i)} α_i)`. Inverting that Walsh-Hadamard system,
//!
//! ```text
//! α_{k,i} = 2^-k Σ_p (-1)^{popcount(p & g(i))} θ_{k,p}     (one fast Walsh-Hadamard transform)
//! ```
//!
//! Level 0 is one plain `RY(θ_0)`. In all: `2^n - 1` RY gates (one per tree node) and
//! `2^n - 2` CNOTs. Input column `2^k - 1 + i` of the circuit is `α_{k,i}` (levels in order).
//!
//! # Conventions at zero
//! - A zero pair or zero subtree (`atan2(0, 0)`, `-0.0` included) has angle 0 and contributes
//!   gradient 0. Its amplitudes are zero whatever the angle, so the state is still exact.
//! - So `x = 0` (all features zero) prepares `|0…0>`, the state of `x = e_0`, with gradient 0.
//! - Where a subtree norm is zero the angles are not differentiable (a `|·|` kink: e.g. at
//!   `x = e_0` the root angle is `2 atan(|x_right| / |x_0|)`); there the gradient is the
//!   subgradient 0 and finite, but it is not the derivative of the state `x / ‖x‖` in the
//!   directions of the zero features. Everywhere else (every node with both children
//!   non-zero) it is exact. Zero-padding is harmless: padded entries are constants.
//!
//! The angles depend only on the direction of `x`, so they are computed from `x / max|x_i|`
//! (no overflow or underflow of the squares); by Euler's identity for a function homogeneous
//! of degree 0 the gradient is then the gradient at `x / c` divided by `c`.

use crate::ir::amplitude::gray;
pub use crate::ir::amplitude::{circuit, min_qubits, n_angles};
use crate::ir::error::CircuitError;
use crate::tape::ops::TapeOpError;
use qsac_autodiff::{BackwardCtx, Op, Scalar, Tape, Tensor, Value, Var};

/// In-place unnormalised Walsh-Hadamard transform `u_j ← Σ_p (-1)^{popcount(p & j)} u_p` of a
/// power-of-two length (symmetric: it is its own transpose).
fn walsh_hadamard(u: &mut [f64]) {
    let mut h = 1;
    while h < u.len() {
        for start in (0..u.len()).step_by(2 * h) {
            for j in start..start + h {
                let (a, b) = (u[j], u[j + h]);
                u[j] = a + b;
                u[j + h] = a - b;
            }
        }
        h *= 2;
    }
}

/// One sample's scratch: the padded, rescaled features and the heap of subtree squared norms
/// (node `v` in `1..N`, children `2v`, `2v + 1`; leaf `N + i` is amplitude `i`).
struct Tree {
    n: usize,
    /// `x / c`, zero-padded to `N = 2^n`.
    x: Vec<f64>,
    /// `c = max |x_i|` (0 for the zero vector).
    scale: f64,
    sq: Vec<f64>,
    /// Backward scratch: `dL/d(x / c)`, padded.
    dx: Vec<f64>,
}

impl Tree {
    fn new(n: usize) -> Self {
        let big = 1usize << n;
        Tree {
            n,
            x: vec![0.0; big],
            scale: 0.0,
            sq: vec![0.0; 2 * big],
            dx: vec![0.0; big],
        }
    }

    fn big(&self) -> usize {
        1 << self.n
    }

    /// Load one sample (finite, width ≤ N) and fill the norms.
    fn load(&mut self, x: impl Iterator<Item = f64> + Clone) {
        let big = self.big();
        self.scale = x.clone().fold(0.0, |m, v| m.max(v.abs()));
        let inv = if self.scale > 0.0 {
            self.scale.recip()
        } else {
            0.0
        };
        self.x.fill(0.0);
        for (slot, v) in self.x.iter_mut().zip(x) {
            *slot = v * inv;
        }
        for i in 0..big {
            self.sq[big + i] = self.x[i] * self.x[i];
        }
        for v in (1..big).rev() {
            self.sq[v] = self.sq[2 * v] + self.sq[2 * v + 1];
        }
    }

    /// Tree angles `θ` of nodes `1..N` into `theta[v - 1]`.
    fn theta(&self, theta: &mut [f64]) {
        let big = self.big();
        for v in 1..big {
            theta[v - 1] = if 2 * v >= big {
                let (a, b) = (self.x[2 * v - big], self.x[2 * v + 1 - big]);
                // `== 0.0` also catches -0.0, for which atan2 would give ±π.
                if a == 0.0 && b == 0.0 {
                    0.0
                } else {
                    2.0 * b.atan2(a)
                }
            } else {
                let (l, r) = (self.sq[2 * v], self.sq[2 * v + 1]);
                if l + r == 0.0 {
                    0.0
                } else {
                    2.0 * r.sqrt().atan2(l.sqrt())
                }
            };
        }
    }

    /// `dL/dx` (the unpadded first `out.len()` features) from `dL/dθ` (`d_theta[v - 1]`).
    ///
    /// Leaves: `θ = 2 atan2(b, a)`, `dθ/da = -2b / (a² + b²)`, `dθ/db = 2a / (a² + b²)`.
    /// Inner nodes: `θ = 2 atan2(√R, √L)` with `R`, `L` the squared norms of the children, so
    /// feature `j` below the right child gets `2 x_j √L / ((L + R) √R)` and below the left
    /// `-2 x_j √R / ((L + R) √L)`: a coefficient per subtree, summed top-down in `acc`, times
    /// `x_j` at the leaves. Zero norms contribute 0 (see the module docs).
    fn backward(&mut self, d_theta: &[f64], acc: &mut [f64], out: &mut [f64]) {
        let big = self.big();
        let mut dx = std::mem::take(&mut self.dx);
        dx.fill(0.0);
        acc[1] = 0.0;
        for v in 1..big {
            let g = d_theta[v - 1];
            if 2 * v >= big {
                let i = 2 * v - big;
                let (a, b) = (self.x[i], self.x[i + 1]);
                let r2 = a * a + b * b;
                if r2 > 0.0 {
                    dx[i] -= 2.0 * b / r2 * g;
                    dx[i + 1] += 2.0 * a / r2 * g;
                }
                dx[i] += a * acc[v];
                dx[i + 1] += b * acc[v];
            } else {
                let (l, r) = (self.sq[2 * v], self.sq[2 * v + 1]);
                let s = l + r;
                let (sl, sr) = (l.sqrt(), r.sqrt());
                let left = if l > 0.0 {
                    -2.0 * g * sr / (s * sl)
                } else {
                    0.0
                };
                let right = if r > 0.0 {
                    2.0 * g * sl / (s * sr)
                } else {
                    0.0
                };
                acc[2 * v] = acc[v] + left;
                acc[2 * v + 1] = acc[v] + right;
            }
        }
        let inv = if self.scale > 0.0 {
            self.scale.recip()
        } else {
            0.0
        };
        for (o, d) in out.iter_mut().zip(&dx) {
            *o = d * inv;
        }
        self.dx = dx;
    }
}

/// Tree angles to circuit angles, level by level: `α_k = 2^-k · H θ_k` read at Gray-code
/// positions (`H` the Walsh-Hadamard matrix).
fn theta_to_alpha(n: usize, theta: &[f64], alpha: &mut [f64], u: &mut [f64]) {
    for k in 0..n {
        let (len, off) = (1usize << k, (1usize << k) - 1);
        let u = &mut u[..len];
        u.copy_from_slice(&theta[off..off + len]);
        walsh_hadamard(u);
        let scale = (len as f64).recip();
        for i in 0..len {
            alpha[off + i] = u[gray(i)] * scale;
        }
    }
}

/// The transpose of [`theta_to_alpha`]: `dL/dθ_k = 2^-k · H (dL/dα_k scattered to g(i))`.
fn alpha_to_theta_grad(n: usize, d_alpha: &[f64], d_theta: &mut [f64], u: &mut [f64]) {
    for k in 0..n {
        let (len, off) = (1usize << k, (1usize << k) - 1);
        let u = &mut u[..len];
        for i in 0..len {
            u[gray(i)] = d_alpha[off + i];
        }
        walsh_hadamard(u);
        let scale = (len as f64).recip();
        for p in 0..len {
            d_theta[off + p] = u[p] * scale;
        }
    }
}

fn check_sample(x: &[f64], sample: usize, n_qubits: usize) -> Result<(), CircuitError> {
    if n_qubits == 0 {
        return Err(CircuitError::NoQubits);
    }
    if x.len() > 1 << n_qubits.min(usize::BITS as usize - 1) {
        return Err(CircuitError::AmplitudeWidth {
            width: x.len(),
            n_qubits,
        });
    }
    if let Some((feature, &value)) = x.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(CircuitError::NonFiniteFeature {
            sample,
            feature,
            value,
        });
    }
    Ok(())
}

/// The [`circuit`]'s input angles (length [`n_angles`]) that prepare `x / ‖x‖` for one sample
/// of at most `2^n_qubits` finite features (`|0…0>` for `x = 0`).
pub fn angles(x: &[f64], n_qubits: usize) -> Result<Vec<f64>, CircuitError> {
    check_sample(x, 0, n_qubits)?;
    let mut tree = Tree::new(n_qubits);
    tree.load(x.iter().copied());
    let mut theta = vec![0.0; n_angles(n_qubits)];
    tree.theta(&mut theta);
    let mut alpha = vec![0.0; theta.len()];
    let mut u = vec![0.0; tree.big()];
    theta_to_alpha(n_qubits, &theta, &mut alpha, &mut u);
    Ok(alpha)
}

/// [`angles`] of every row of the `batch x m` tensor `x` (`m ≤ 2^n_qubits`) as one tape node:
/// a `batch x (2^n_qubits - 1)` tensor for [`circuit`]'s inputs, whose backward is the
/// transposed Walsh-Hadamard map, then the tree rule of `Tree::backward`.
pub fn tape_angles<T: Scalar>(
    tape: &mut Tape<T>,
    x: Var,
    n_qubits: usize,
) -> Result<Var, TapeOpError> {
    let t = match tape.value(x)? {
        Value::Tensor(t) => t,
        Value::State(_) => {
            return Err(TapeOpError::WrongKind {
                var: x,
                found: "state",
                expected: "tensor",
            });
        }
    };
    let (batch, m) = t.shape();
    let rows: Vec<f64> = t.data().iter().map(|&v| Scalar::to_f64(v)).collect();
    for b in 0..batch {
        check_sample(&rows[b * m..(b + 1) * m], b, n_qubits)?;
    }
    let na = n_angles(n_qubits);
    let mut tree = Tree::new(n_qubits);
    let mut theta = vec![0.0; na];
    let mut alpha = vec![0.0; na];
    let mut u = vec![0.0; tree.big()];
    let mut out = Vec::with_capacity(batch * na);
    for b in 0..batch {
        tree.load(rows[b * m..(b + 1) * m].iter().copied());
        tree.theta(&mut theta);
        theta_to_alpha(n_qubits, &theta, &mut alpha, &mut u);
        out.extend(alpha.iter().map(|&a| T::from_f64(a)));
    }
    let y = Tensor::from_vec(batch, na, out).expect("batch x n_angles values");
    let keep = tape.grad_enabled() && tape.requires_grad(x);
    let op = AmplitudeAngles {
        n_qubits,
        m,
        rows: if keep { rows } else { Vec::new() },
    };
    Ok(tape.record(y, &[x], op))
}

struct AmplitudeAngles {
    n_qubits: usize,
    /// Features per sample.
    m: usize,
    /// The input rows in f64 (empty when no gradient was expected at forward).
    rows: Vec<f64>,
}

impl<T: Scalar> Op<T> for AmplitudeAngles {
    fn name(&self) -> &'static str {
        "amplitude_angles"
    }
    fn backward(&mut self, ctx: &mut BackwardCtx<'_, T>) {
        if !ctx.needs_grad(0) {
            return;
        }
        if self.rows.is_empty() {
            self.rows = ctx
                .input_tensor(0)
                .data()
                .iter()
                .map(|&v| Scalar::to_f64(v))
                .collect();
        }
        let g: Vec<f64> = ctx
            .output_grad_tensor()
            .data()
            .iter()
            .map(|&v| Scalar::to_f64(v))
            .collect();
        let (n, m) = (self.n_qubits, self.m);
        let na = n_angles(n);
        let batch = g.len() / na;
        let mut tree = Tree::new(n);
        let mut d_theta = vec![0.0; na];
        let mut u = vec![0.0; tree.big()];
        let mut acc = vec![0.0; tree.big()];
        let mut dx = vec![0.0; m];
        let mut out = Vec::with_capacity(batch * m);
        for b in 0..batch {
            tree.load(self.rows[b * m..(b + 1) * m].iter().copied());
            alpha_to_theta_grad(n, &g[b * na..(b + 1) * na], &mut d_theta, &mut u);
            tree.backward(&d_theta, &mut acc, &mut dx);
            out.extend(dx.iter().map(|&v| T::from_f64(v)));
        }
        ctx.accumulate(
            0,
            Tensor::from_vec(batch, m, out).expect("batch x m values"),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engines::reference::simulate;
    use crate::ir::gate::Gate;
    use crate::kernels::Parallelism;
    use qsac_autodiff::gradcheck::{GradcheckOptions, gradcheck, uniform_tensor};

    /// The reference simulator's state for `x` against `x / ‖x‖` padded (`e_0` for `x = 0`).
    fn assert_prepares(x: &[f64], n: usize) {
        let c = circuit(n).unwrap();
        let a = angles(x, n).unwrap();
        let s = simulate::forward(&c, &[], &a, 1, Parallelism::Serial).unwrap();
        // The norm of x / max|x| (x itself may over- or underflow when squared).
        let c = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let norm = x.iter().map(|v| (v / c).powi(2)).sum::<f64>().sqrt();
        for i in 0..1usize << n {
            let want = match (c > 0.0, x.get(i)) {
                (true, Some(v)) => v / c / norm,
                (true, None) => 0.0,
                (false, _) => f64::from(i == 0),
            };
            let (re, im) = s.amp(i, 0);
            assert!(
                (re - want).abs() < 1e-12 && im.abs() < 1e-12,
                "x = {x:?} on {n} qubits: amplitude {i} is {re}+{im}i, want {want}"
            );
        }
    }

    #[test]
    fn gate_counts_follow_the_tree() {
        for n in 1..=6 {
            let c = circuit(n).unwrap();
            let count = |g| c.ops().iter().filter(|o| o.gate == g).count();
            // 2^n - 1 RY (one per node), 2^n - 2 CNOTs (2^k per level k ≥ 1), no parameters.
            assert_eq!(count(Gate::Ry), (1 << n) - 1);
            assert_eq!(count(Gate::Cx), (1 << n) - 2);
            assert_eq!((c.n_inputs(), c.n_params()), (n_angles(n), 0));
        }
        assert_eq!(
            (1..=9).map(min_qubits).collect::<Vec<_>>(),
            [1, 1, 2, 2, 3, 3, 3, 3, 4]
        );
    }

    #[test]
    fn the_state_is_the_normalised_input_at_every_width() {
        // Random signed features, widths 1..=9 on the fewest qubits and on more.
        for m in 1..=9 {
            for n in min_qubits(m)..=min_qubits(m) + 2 {
                for seed in 0..4 {
                    let x = uniform_tensor(1, m, -2.0, 2.0, 100 * m as u64 + seed);
                    assert_prepares(x.data(), n);
                }
            }
        }
    }

    #[test]
    fn zeros_one_hots_and_signed_zeros_are_exact() {
        for m in 1..=9 {
            let n = min_qubits(m);
            for hot in 0..m {
                let mut x = vec![0.0; m];
                x[hot] = 1.0;
                assert_prepares(&x, n);
                x[hot] = -3.5;
                assert_prepares(&x, n);
            }
            let mut x = uniform_tensor(1, m, -1.0, 1.0, 7 + m as u64).into_vec();
            for i in (0..m).step_by(2) {
                x[i] = 0.0;
            }
            assert_prepares(&x, n);
            assert_prepares(&vec![0.0; m], n);
            assert_prepares(&vec![-0.0; m], n);
        }
        // Squares that would overflow or underflow.
        assert_prepares(&[1e300, -2e300, 3e299], 2);
        assert_prepares(&[1e-300, 0.0, -2e-300, 5e-301, 1e-300], 3);
    }

    #[test]
    fn the_angle_node_passes_gradcheck() {
        for (m, n) in [(1, 1), (2, 1), (3, 2), (5, 3), (8, 3), (6, 4)] {
            let x = uniform_tensor(3, m, -2.0, 2.0, 11 + m as u64);
            let f = |t: &mut Tape<f64>, v: &[Var]| tape_angles(t, v[0], n).unwrap();
            let r = gradcheck(f, &[x.into()], GradcheckOptions::default()).unwrap();
            assert_eq!(r.checked, 3 * m);
        }
    }

    #[test]
    fn the_prepared_state_passes_gradcheck_through_the_circuit() {
        // <Z_q> of the encoded state, against central differences through the whole chain.
        let (m, n) = (5, 3);
        let c = std::sync::Arc::new(crate::FusedCircuit::new(&circuit(n).unwrap()));
        let x = uniform_tensor(2, m, -2.0, 2.0, 21);
        let f = |t: &mut Tape<f64>, v: &[Var]| {
            let a = tape_angles(t, v[0], n).unwrap();
            crate::tape::circuit_node::fused_expect_z(t, &c, None, Some(a), 2, Parallelism::Serial)
                .unwrap()
        };
        gradcheck(f, &[x.into()], GradcheckOptions::default()).unwrap();
    }

    #[test]
    fn zero_inputs_give_zero_finite_gradients() {
        // x = 0 and a one-hot: every angle is 0 or exact, every gradient finite; at x = 0 it is 0.
        let x = Tensor::from_vec(2, 4, vec![0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0]).unwrap();
        let mut tape = Tape::<f64>::new();
        let v = tape.leaf_with_grad(x);
        let a = tape_angles(&mut tape, v, 2).unwrap();
        assert!(tape.tensor(a).data()[..3].iter().all(|&t| t == 0.0));
        let w = tape.constant(uniform_tensor(2, 3, -1.0, 1.0, 5));
        let aw = tape.mul(a, w);
        let loss = tape.sum(aw);
        let g = tape.backward(loss).unwrap();
        let d = g.tensor(v).unwrap().data();
        assert!(d.iter().all(|v| v.is_finite()), "{d:?}");
        assert!(d[..4].iter().all(|&v| v == 0.0), "{d:?}");
    }

    #[test]
    fn bad_samples_are_errors_naming_the_culprit() {
        assert_eq!(
            angles(&[1.0; 5], 2),
            Err(CircuitError::AmplitudeWidth {
                width: 5,
                n_qubits: 2
            })
        );
        let mut tape = Tape::<f64>::new();
        let x = tape.constant(Tensor::from_vec(2, 2, vec![1.0, 0.0, 2.0, f64::NAN]).unwrap());
        let e = tape_angles(&mut tape, x, 1).unwrap_err();
        assert!(
            matches!(
                e,
                TapeOpError::Circuit(CircuitError::NonFiniteFeature {
                    sample: 1,
                    feature: 1,
                    ..
                })
            ),
            "{e}"
        );
    }
}
