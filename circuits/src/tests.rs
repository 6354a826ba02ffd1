//! Cross-module tests: kernels against the dense reference for every gate in both angle
//! modes, qubit order, norm preservation, and agreement of the three gradient methods (the
//! front door's and the per-gate reference's); the seeded helpers the other test modules use.

use crate::engines::Engine;
use crate::engines::reference::{self, Reference, shift};
use crate::evaluate;
use crate::ir::circuit::Bound;
use crate::ir::circuit::{Angle, Circuit};
use crate::ir::error::CircuitError;
use crate::ir::gate::Gate;
use crate::ir::observable::{self, Observable};
use crate::kernels::{self, GateAngles, Parallelism, dense};
use num_complex::Complex64 as C64;
use qsac_autodiff::{Scalar, StateBatch};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub(crate) fn random_state(n: usize, batch: usize, rng: &mut ChaCha8Rng) -> StateBatch<f64> {
    let mut s = StateBatch::<f64>::zeros(n, batch);
    for x in s.re.iter_mut().chain(s.im.iter_mut()) {
        *x = rng.random_range(-1.0..1.0);
    }
    for b in 0..batch {
        let norm: f64 = s.norm_sqr(b).sqrt();
        for k in 0..s.dim() {
            s.re[k * batch + b] /= norm;
            s.im[k * batch + b] /= norm;
        }
    }
    s
}

fn column(s: &StateBatch<f64>, b: usize) -> Vec<C64> {
    s.sample(b)
        .into_iter()
        .map(|(r, i)| C64::new(r, i))
        .collect()
}

fn random_wires(g: Gate, n: usize, rng: &mut ChaCha8Rng) -> Vec<usize> {
    let a = rng.random_range(0..n);
    if g.arity() == 1 {
        return vec![a];
    }
    let mut b = rng.random_range(0..n - 1);
    if b >= a {
        b += 1;
    }
    vec![a, b]
}

/// A seeded random circuit over every gate: angles are constants, parameters (reused) or
/// input features, each with probability 1/3.
pub(crate) fn random_circuit(
    rng: &mut ChaCha8Rng,
    n: usize,
    n_ops: usize,
    n_params: usize,
    n_inputs: usize,
) -> Circuit {
    let mut c = Circuit::new(n).unwrap();
    c.reserve_params(n_params);
    c.reserve_inputs(n_inputs);
    let gates: Vec<Gate> = Gate::ALL.into_iter().filter(|g| g.arity() <= n).collect();
    for _ in 0..n_ops {
        let g = gates[rng.random_range(0..gates.len())];
        let w = random_wires(g, n, rng);
        let a: Vec<Angle> = (0..g.n_angles())
            .map(|_| match rng.random_range(0..3) {
                0 => Angle::Const(rng.random_range(-3.0..3.0)),
                1 if n_params > 0 => Angle::Param(rng.random_range(0..n_params)),
                _ if n_inputs > 0 => Angle::Input(rng.random_range(0..n_inputs)),
                _ => Angle::Const(rng.random_range(-3.0..3.0)),
            })
            .collect();
        c.push(g, &w, &a).unwrap();
    }
    c
}

/// Layers of one random Pauli rotation per qubit (a parameter's angle, or now and then an
/// input's) and a ring of CNOTs: the benchmarks' random circuits, whose blocks are one
/// rotation each, with a CNOT folded into many.
pub(crate) fn rotation_layers(rng: &mut ChaCha8Rng, n: usize, layers: usize) -> Circuit {
    let mut c = Circuit::new(n).unwrap();
    c.reserve_params(n * layers);
    c.reserve_inputs(2);
    for l in 0..layers {
        for q in 0..n {
            let gate = [Gate::Rx, Gate::Ry, Gate::Rz][rng.random_range(0..3)];
            let angle = match rng.random_range(0..4) {
                0 => Angle::Input(q % 2),
                _ => Angle::Param(l * n + q),
            };
            c.push(gate, &[q], &[angle]).unwrap();
        }
        for q in 0..n {
            c.push(Gate::Cx, &[q, (q + 1) % n], &[]).unwrap();
        }
    }
    c
}

pub(crate) fn random_observable(n: usize, rng: &mut ChaCha8Rng) -> Observable {
    let mut o = Observable::empty();
    for _ in 0..3 {
        let k = rng.random_range(1..=n.min(3));
        let mut wires: Vec<usize> = Vec::new();
        while wires.len() < k {
            let w = rng.random_range(0..n);
            if !wires.contains(&w) {
                wires.push(w);
            }
        }
        let letters: String = (0..k)
            .map(|_| ['I', 'X', 'Y', 'Z'][rng.random_range(0..4)])
            .collect();
        o.add_term(rng.random_range(-1.0..1.0), &letters, &wires)
            .unwrap();
    }
    o
}

fn to_f32(s: &StateBatch<f64>) -> StateBatch<f32> {
    StateBatch {
        n_qubits: s.n_qubits,
        batch: s.batch,
        re: s.re.iter().map(|&x| x as f32).collect(),
        im: s.im.iter().map(|&x| x as f32).collect(),
    }
}

#[test]
fn kernels_match_dense_reference_for_every_gate_and_angle_mode() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let batch = 3;
    for n in [2usize, 3, 4] {
        for g in Gate::ALL {
            for _ in 0..4 {
                let wires = random_wires(g, n, &mut rng);
                let na = g.n_angles();
                let per: Vec<f64> = (0..batch * na)
                    .map(|_| rng.random_range(-3.0..3.0))
                    .collect();
                let modes = [
                    GateAngles::Shared(per[..na].to_vec()),
                    GateAngles::PerSample(per.clone()),
                ];
                for (mode_i, angles) in modes.iter().enumerate() {
                    if na == 0 && mode_i == 1 {
                        continue;
                    }
                    let ang = |b: usize| {
                        if mode_i == 0 {
                            per[..na].to_vec()
                        } else {
                            per[b * na..(b + 1) * na].to_vec()
                        }
                    };
                    let s0 = random_state(n, batch, &mut rng);
                    for inverse in [false, true] {
                        let mut s = s0.clone();
                        let mut s32 = to_f32(&s0);
                        let mut sp = s0.clone();
                        let par = Parallelism::Rayon { min_elems: 0 };
                        if inverse {
                            kernels::apply_gate_inverse(
                                &mut s,
                                g,
                                &wires,
                                angles,
                                Parallelism::Serial,
                            );
                            kernels::apply_gate_inverse(
                                &mut s32,
                                g,
                                &wires,
                                angles,
                                Parallelism::Serial,
                            );
                            kernels::apply_gate_inverse(&mut sp, g, &wires, angles, par);
                        } else {
                            kernels::apply_gate(&mut s, g, &wires, angles, Parallelism::Serial);
                            kernels::apply_gate(&mut s32, g, &wires, angles, Parallelism::Serial);
                            kernels::apply_gate(&mut sp, g, &wires, angles, par);
                        }
                        assert_eq!(s, sp, "{g:?}: parallel result differs from serial");
                        for b in 0..batch {
                            let m = g.matrix(&ang(b));
                            let m = if inverse { m.dagger() } else { m };
                            let want = dense::apply(&dense::embed(n, &m, &wires), &column(&s0, b));
                            for (k, w) in want.iter().enumerate() {
                                let (r, i) = s.amp(k, b);
                                assert!(
                                    (C64::new(r, i) - w).norm() < 1e-14,
                                    "{g:?} {wires:?} mode {mode_i} inv {inverse}"
                                );
                                let (r, i) = s32.amp(k, b);
                                assert!(
                                    (C64::new(r as f64, i as f64) - w).norm() < 1e-6,
                                    "{g:?} f32"
                                );
                            }
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn derivative_contraction_matches_dense_reference() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let (n, batch) = (3, 2);
    for g in Gate::ALL {
        for k in 0..g.n_angles() {
            let wires = random_wires(g, n, &mut rng);
            let na = g.n_angles();
            let per: Vec<f64> = (0..batch * na)
                .map(|_| rng.random_range(-3.0..3.0))
                .collect();
            for mode in 0..2 {
                let angles = if mode == 0 {
                    GateAngles::Shared(per[..na].to_vec())
                } else {
                    GateAngles::PerSample(per.clone())
                };
                let lam = random_state(n, batch, &mut rng);
                let psi = random_state(n, batch, &mut rng);
                let mut out = vec![0.0; batch];
                kernels::gate_angle_derivative(&lam, &psi, g, &wires, &angles, k, &mut out);
                for b in 0..batch {
                    let a = if mode == 0 {
                        per[..na].to_vec()
                    } else {
                        per[b * na..(b + 1) * na].to_vec()
                    };
                    let dpsi = dense::apply(
                        &dense::embed(n, &g.derivative(&a, k), &wires),
                        &column(&psi, b),
                    );
                    let want: f64 = 2.0
                        * column(&lam, b)
                            .iter()
                            .zip(&dpsi)
                            .map(|(l, d)| l.conj() * d)
                            .sum::<C64>()
                            .re;
                    assert!(
                        (out[b] - want).abs() < 1e-13,
                        "{g:?} angle {k} mode {mode}: {} vs {want}",
                        out[b]
                    );
                }
            }
        }
    }
}

#[test]
fn qubit_order_wire_zero_is_the_most_significant_bit() {
    let none = GateAngles::none();
    let mut s = StateBatch::<f64>::zero_state(3, 1);
    kernels::apply_gate(&mut s, Gate::X, &[0], &none, Parallelism::Serial);
    // |100> has index 4.
    assert_eq!(s.amp(4, 0), (1.0, 0.0));
    kernels::apply_gate(&mut s, Gate::Cx, &[0, 2], &none, Parallelism::Serial);
    // |101> = 5
    assert_eq!(s.amp(5, 0), (1.0, 0.0));
    // <Z_0> = <Z_2> = -1, <Z_1> = +1
    assert_eq!(observable::expect_z(&s), vec![-1.0, 1.0, -1.0]);
    // Observable with Z on wire 1 only: +1; X on wire 1 flips to |111> which is orthogonal.
    assert_eq!(Observable::z(1).expectation(&s), vec![1.0]);
}

#[test]
fn norm_is_preserved_after_ten_thousand_random_gates() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let (n, batch) = (6, 2);
    let circ = random_circuit(&mut rng, n, 10_000, 8, 2);
    let params: Vec<f64> = (0..8).map(|_| rng.random_range(-3.0..3.0)).collect();
    let inputs: Vec<f64> = (0..batch * 2)
        .map(|_| rng.random_range(-3.0..3.0))
        .collect();
    let s = evaluate::forward(&circ, &params, &inputs, batch, Parallelism::Serial).unwrap();
    for b in 0..batch {
        assert!(
            (s.norm_sqr(b) - 1.0).abs() < 1e-12,
            "norm drift {}",
            s.norm_sqr(b) - 1.0
        );
    }
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// `n` seeded values in `[-2, 2)`.
pub(crate) fn vals(rng: &mut ChaCha8Rng, n: usize) -> Vec<f64> {
    (0..n).map(|_| rng.random_range(-2.0..2.0)).collect()
}

/// The largest `|a_i - b_i|` (same lengths).
pub(crate) fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    max_abs_diff(a, b)
}

#[test]
fn adjoint_parameter_shift_and_finite_differences_agree() {
    let mut rng = ChaCha8Rng::seed_from_u64(14);
    for (n, n_ops) in [
        (1usize, 12usize),
        (2, 20),
        (3, 30),
        (5, 40),
        (8, 40),
        (10, 30),
    ] {
        let (np, ni, batch) = (6, 3, 2);
        let circ = random_circuit(&mut rng, n, n_ops, np, ni);
        let obs = random_observable(n, &mut rng);
        let params: Vec<f64> = (0..np).map(|_| rng.random_range(-3.0..3.0)).collect();
        let inputs: Vec<f64> = (0..batch * ni)
            .map(|_| rng.random_range(-3.0..3.0))
            .collect();
        let par = Parallelism::Serial;
        let a = evaluate::adjoint_gradient(&circ, &obs, &params, &inputs, batch, par).unwrap();
        let s = shift::expectation_gradient(&circ, &obs, &params, &inputs, batch, None).unwrap();
        let h = crate::grad::finite_diff::DEFAULT_STEP;
        let f = evaluate::finite_diff_gradient(&circ, &obs, &params, &inputs, batch, h).unwrap();
        // The per-gate reference of each (forward pass included) agrees with the front door's.
        let ra =
            reference::adjoint::expectation_gradient(&circ, &obs, &params, &inputs, batch, par)
                .unwrap();
        assert!(max_abs_diff(&ra.d_params, &a.d_params) < 1e-11, "n={n}");
        assert!(max_abs_diff(&ra.d_inputs, &a.d_inputs) < 1e-11, "n={n}");
        let rf = Reference(&circ)
            .finite_diff_gradient(
                &obs,
                Bound::new(&params, &inputs, batch),
                h,
                Parallelism::Serial,
            )
            .unwrap();
        assert!(max_abs_diff(&rf.d_params, &f.d_params) < 1e-8, "n={n}");
        assert!(max_abs_diff(&rf.d_inputs, &f.d_inputs) < 1e-8, "n={n}");
        assert!(max_abs_diff(&a.values, &s.values) < 1e-12);
        let tol = 1e-8;
        assert!(
            max_abs_diff(&a.d_params, &s.d_params) < 1e-10,
            "n={n}: adjoint vs shift params"
        );
        assert!(
            max_abs_diff(&a.d_inputs, &s.d_inputs) < 1e-10,
            "n={n}: adjoint vs shift inputs"
        );
        assert!(
            max_abs_diff(&a.d_params, &f.d_params) < tol,
            "n={n}: adjoint vs fd params {}",
            max_abs_diff(&a.d_params, &f.d_params)
        );
        assert!(
            max_abs_diff(&a.d_inputs, &f.d_inputs) < tol,
            "n={n}: adjoint vs fd inputs"
        );
        // The gradient is not trivially zero.
        assert!(a.d_params.iter().any(|v| v.abs() > 1e-3) || n == 1);
    }
}

#[test]
fn vjp_equals_weighted_sum_of_z_gradients() {
    let mut rng = ChaCha8Rng::seed_from_u64(15);
    let (n, batch) = (4, 3);
    let circ = crate::ir::templates::reuploading(n, 3);
    let params: Vec<f64> = (0..circ.n_params())
        .map(|_| rng.random_range(-3.0..3.0))
        .collect();
    let inputs: Vec<f64> = (0..batch * n)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    let g: Vec<f64> = (0..batch * n)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    let v = evaluate::vjp_z(&circ, &params, &inputs, batch, &g, Parallelism::Serial).unwrap();
    let mut want_p = vec![0.0; circ.n_params()];
    let mut want_x = vec![0.0; batch * n];
    for q in 0..n {
        let obs = Observable::z(q);
        let e =
            evaluate::adjoint_gradient(&circ, &obs, &params, &inputs, batch, Parallelism::Serial)
                .unwrap();
        for b in 0..batch {
            assert!((e.values[b] - v.z[b * n + q]).abs() < 1e-14);
            for k in 0..circ.n_params() {
                want_p[k] += g[b * n + q] * e.d_params[b * circ.n_params() + k];
            }
            for i in 0..n {
                want_x[b * n + i] += g[b * n + q] * e.d_inputs[b * n + i];
            }
        }
    }
    assert!(max_abs_diff(&v.d_params, &want_p) < 1e-12);
    assert!(max_abs_diff(&v.d_inputs, &want_x) < 1e-12);
    // f32 VJP close to f64.
    let f = |x: &[f64]| x.iter().map(|&v| v as f32).collect::<Vec<f32>>();
    let v32 = evaluate::vjp_z(
        &circ,
        &f(&params),
        &f(&inputs),
        batch,
        &f(&g),
        Parallelism::Serial,
    )
    .unwrap();
    for (a, b) in v32.d_params.iter().zip(&v.d_params) {
        assert!((Scalar::to_f64(*a) - b).abs() < 1e-4);
    }
}

#[test]
fn parameter_shift_with_shots_approaches_the_exact_gradient() {
    let mut rng = ChaCha8Rng::seed_from_u64(16);
    let circ = crate::ir::templates::strongly_entangling_layers(3, 2);
    let obs = Observable::sum_z(3);
    let params: Vec<f64> = (0..circ.n_params())
        .map(|_| rng.random_range(-3.0..3.0))
        .collect();
    let exact = shift::expectation_gradient(&circ, &obs, &params, &[], 1, None).unwrap();
    let shots = crate::engines::sampling::Shots {
        shots: 20_000,
        seed: 3,
    };
    let est = shift::expectation_gradient(&circ, &obs, &params, &[], 1, Some(shots)).unwrap();
    let again = shift::expectation_gradient(&circ, &obs, &params, &[], 1, Some(shots)).unwrap();
    assert_eq!(est, again, "same seed, same estimate");
    // Each slot's estimate has standard error <= sqrt(Σ a_j^2 * 2 * 3 / shots); generous bound.
    // Per parameter (one use, two-term rule): Var <= 2 * (1/2)^2 * 3 terms * 1/shots.
    let tol = 5.0 * (1.5 / shots.shots as f64).sqrt();
    assert!(exact.d_params.iter().any(|v| v.abs() > 0.1));
    assert!(
        max_abs_diff(&exact.d_params, &est.d_params) < tol,
        "{:?} vs {:?}",
        exact.d_params,
        est.d_params
    );
}

/// Committed vectors from PennyLane's default.qubit (float64), generated by
/// `scripts/gen_pennylane_vectors.py`: random circuits over every gate.
#[test]
fn pennylane_vectors_match_within_1e_10() {
    let text = include_str!("../tests/data/pennylane_vectors.json");
    let v: serde_json::Value = serde_json::from_str(text).unwrap();
    let cases = v["cases"].as_array().unwrap();
    assert!(cases.len() >= 10);
    let mut gates_seen = std::collections::HashSet::new();
    let nums = |x: &serde_json::Value| -> Vec<f64> {
        x.as_array()
            .unwrap()
            .iter()
            .map(|a| a.as_f64().unwrap())
            .collect()
    };
    for (ci, case) in cases.iter().enumerate() {
        let f = crate::io::json::parse(&case["circuit"].to_string()).unwrap();
        f.circuit.ops().iter().for_each(|o| {
            gates_seen.insert(o.gate);
        });
        let obs = f.observable.clone().unwrap();
        let s = evaluate::forward(&f.circuit, &f.params, &[], 1, Parallelism::Serial).unwrap();
        let (re, im) = (nums(&case["state_re"]), nums(&case["state_im"]));
        assert!(max_abs_diff(&s.re, &re) < 1e-10, "case {ci}: state re");
        assert!(max_abs_diff(&s.im, &im) < 1e-10, "case {ci}: state im");
        assert!(
            max_abs_diff(&observable::expect_z(&s), &nums(&case["z"])) < 1e-10,
            "case {ci}: z"
        );
        let want_e = case["expectation"].as_f64().unwrap();
        let grad = nums(&case["gradient"]);
        let a =
            evaluate::adjoint_gradient(&f.circuit, &obs, &f.params, &[], 1, Parallelism::Serial)
                .unwrap();
        assert!(
            (a.values[0] - want_e).abs() < 1e-10,
            "case {ci}: expectation"
        );
        assert!(
            max_abs_diff(&a.d_params, &grad) < 1e-10,
            "case {ci}: adjoint gradient"
        );
        let p = shift::expectation_gradient(&f.circuit, &obs, &f.params, &[], 1, None).unwrap();
        assert!(
            max_abs_diff(&p.d_params, &grad) < 1e-10,
            "case {ci}: shift gradient"
        );
    }
    assert_eq!(
        gates_seen.len(),
        Gate::ALL.len(),
        "every gate appears in the vectors"
    );
}

#[test]
fn expect_z_folds_agree_with_the_pauli_word_expectation() {
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    for n in 1..=7 {
        for batch in [1, 3, 16] {
            let mut s = StateBatch::<f64>::zeros(n, batch);
            for v in s.re.iter_mut().chain(s.im.iter_mut()) {
                *v = rng.random_range(-1.0..1.0);
            }
            // Unnormalised on purpose: <Z_q> is the signed sum of |amp|^2 either way.
            let z = observable::expect_z(&s);
            for q in 0..n {
                let word = Observable::z(q).expectation(&s);
                for b in 0..batch {
                    let d = (z[b * n + q] - word[b]).abs();
                    assert!(d < 1e-12, "n {n} batch {batch} qubit {q} sample {b}: {d}");
                }
            }
        }
    }
}

#[test]
fn weighted_z_equals_the_sum_of_z_applied_one_qubit_at_a_time() {
    let mut rng = ChaCha8Rng::seed_from_u64(18);
    for n in 1..=7 {
        for batch in [1, 3, 16] {
            let mut s = StateBatch::<f64>::zeros(n, batch);
            for v in s.re.iter_mut().chain(s.im.iter_mut()) {
                *v = rng.random_range(-1.0..1.0);
            }
            let g: Vec<f64> = (0..n * batch)
                .map(|_| rng.random_range(-2.0..2.0))
                .collect();
            let got = observable::apply_weighted_z(&s, &g);
            let mut want = StateBatch::<f64>::zeros(n, batch);
            for q in 0..n {
                let zq = Observable::z(q).apply(&s);
                for k in 0..s.dim() {
                    for b in 0..batch {
                        let (i, w) = (k * batch + b, g[b * n + q]);
                        want.re[i] += w * zq.re[i];
                        want.im[i] += w * zq.im[i];
                    }
                }
            }
            assert!(
                max_abs_diff(&got.re, &want.re) < 1e-12,
                "n {n} batch {batch}"
            );
            assert!(
                max_abs_diff(&got.im, &want.im) < 1e-12,
                "n {n} batch {batch}"
            );
        }
    }
}

/// Every exact engine behind the one trait: the reference's trait parameter shift is the
/// per-gate shift to the bit, the density matrix of a channel-free circuit agrees with it,
/// the compiled engine's batched rows agree too, and a shift naming no slot is an error.
#[test]
fn exact_engines_agree_through_the_trait() {
    let mut rng = ChaCha8Rng::seed_from_u64(77);
    let circ = random_circuit(&mut rng, 3, 18, 4, 2);
    let obs = random_observable(3, &mut rng);
    let batch = 2;
    let params = vals(&mut rng, circ.n_params());
    let inputs = vals(&mut rng, batch * circ.n_inputs());
    let args = Bound::new(&params[..], &inputs[..], batch);
    let par = Parallelism::Serial;
    let want = shift::expectation_gradient(&circ, &obs, &params, &inputs, batch, None).unwrap();
    let noisy = crate::NoisyCircuit::new(circ.clone());
    let fused = crate::FusedCircuit::new(&circ);
    let reference = Reference(&circ);
    let density = crate::engines::density::Density(&noisy);
    let engines: [&dyn Engine<f64>; 3] = [&reference, &density, &fused];
    assert_eq!(reference.shift_gradient(&obs, args, par).unwrap(), want);
    for engine in engines {
        let g = engine.shift_gradient(&obs, args, par).unwrap();
        assert!(
            max_diff(&g.d_params, &want.d_params) < 1e-12,
            "{}",
            engine.name()
        );
        assert!(
            max_diff(&g.d_inputs, &want.d_inputs) < 1e-12,
            "{}",
            engine.name()
        );
        let a = engine.adjoint_gradient(&obs, args, par).unwrap();
        assert!(
            max_diff(&a.d_params, &want.d_params) < 1e-12,
            "{}",
            engine.name()
        );
    }
    let bad = Some((circ.ops().len(), 0, 0.5));
    assert!(matches!(
        reference.shifted_expectations(&obs, args, bad, par),
        Err(CircuitError::ShiftOutOfRange { .. })
    ));
}

/// The kept forward memory through the trait: for every exact engine, `z_expectations_keep`
/// then `vjp_z_kept` is `vjp_z` to the bit (the memory only spares the forward pass), and so
/// is `vjp_z_kept` from an empty memory; the compiled engine's `Wanted::InputsOnly` skips
/// `d_params` and keeps `d_inputs`; memory one engine (or scalar type) kept is refused by
/// another; the sampled engine's kept VJP returns the kept `<Z_q>` and draws exactly what
/// `shift_vjp_z` draws from the same stream.
#[test]
fn kept_forward_memory_gives_the_same_vjp_through_the_trait() {
    use crate::engines::ForwardMemory;
    use crate::engines::estimator::{self, Sampled, Sampler};
    use crate::grad::Wanted;
    let mut rng = ChaCha8Rng::seed_from_u64(78);
    let circ = random_circuit(&mut rng, 3, 18, 4, 2);
    let batch = 3;
    let params = vals(&mut rng, circ.n_params());
    let inputs = vals(&mut rng, batch * circ.n_inputs());
    let g = vals(&mut rng, batch * circ.n_qubits());
    let args = Bound::new(&params[..], &inputs[..], batch);
    let par = Parallelism::Serial;
    let noisy = crate::NoisyCircuit::new(circ.clone());
    let fused = crate::FusedCircuit::new(&circ);
    let reference = Reference(&circ);
    let density = crate::engines::density::Density(&noisy);
    let engines: [&dyn Engine<f64>; 3] = [&reference, &density, &fused];
    for engine in engines {
        let name = engine.name();
        let want = engine.vjp_z(args, &g, par).unwrap();
        let (z, memory) = engine.z_expectations_keep(args, par).unwrap();
        assert_eq!(z, want.z, "{name}");
        let kept = engine.vjp_z_kept(args, &g, memory, Wanted::All, par);
        assert_eq!(kept.unwrap(), want, "{name}");
        let fresh = engine.vjp_z_kept(args, &g, ForwardMemory::none(), Wanted::All, par);
        assert_eq!(fresh.unwrap(), want, "{name}");
    }

    let all = Engine::<f64>::vjp_z(&fused, args, &g, par).unwrap();
    let (_, memory) = Engine::<f64>::z_expectations_keep(&fused, args, par).unwrap();
    let only = fused
        .vjp_z_kept(args, &g, memory, Wanted::InputsOnly, par)
        .unwrap();
    assert!(only.d_params.is_empty());
    assert!(max_diff(&only.d_inputs, &all.d_inputs) < 1e-12);

    let foreign = |memory: ForwardMemory, engine: &dyn Engine<f64>| match engine.vjp_z_kept(
        args,
        &g,
        memory,
        Wanted::All,
        par,
    ) {
        Err(CircuitError::ForeignMemory { engine }) => engine,
        other => panic!("{}: {other:?}", engine.name()),
    };
    let kept_by_fused = || {
        Engine::<f64>::z_expectations_keep(&fused, args, par)
            .unwrap()
            .1
    };
    assert_eq!(foreign(kept_by_fused(), &density), "density-matrix");
    assert_eq!(foreign(kept_by_fused(), &reference), "reference");
    let (p32, x32): (Vec<f32>, Vec<f32>) = (
        params.iter().map(|&v| v as f32).collect(),
        inputs.iter().map(|&v| v as f32).collect(),
    );
    let args32 = Bound::new(&p32[..], &x32[..], batch);
    let (_, kept_in_f32) = Engine::<f32>::z_expectations_keep(&fused, args32, par).unwrap();
    assert_eq!(foreign(kept_in_f32, &fused), "compiled");

    let shots = Sampler::Shots(200);
    let forward = Sampled::new(&noisy, shots, ChaCha8Rng::seed_from_u64(5));
    let (z, memory) = Engine::<f64>::z_expectations_keep(&forward, args, par).unwrap();
    let backward = Sampled::new(&noisy, shots, ChaCha8Rng::seed_from_u64(6));
    let v = backward
        .vjp_z_kept(args, &g, memory, Wanted::All, par)
        .unwrap();
    let mut stream = ChaCha8Rng::seed_from_u64(5);
    let direct = estimator::z_expectations(&noisy, shots, args, &mut stream, par).unwrap();
    assert_eq!(z, direct.mean);
    let mut stream = ChaCha8Rng::seed_from_u64(6);
    let (dp, dx) = estimator::shift_vjp_z(&noisy, shots, args, &g, &mut stream, par).unwrap();
    assert_eq!((v.z, v.d_params, v.d_inputs), (z, dp, dx));
}
