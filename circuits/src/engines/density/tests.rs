//! Tests of the density-matrix backend: without channels it equals the statevector (values
//! and gradients, to 1e-12 in f64); every channel on every wire choice matches the dense
//! Kraus sum; reverse mode through channels matches parameter shift and finite differences,
//! for parameters and inputs, in any segment layout; `f32` agrees with `f64`.

use super::gradient::{backward, forward_keep};
use super::*;
use crate::engines::Engine;
use crate::evaluate;
use crate::ir::channel::Channel;
use crate::ir::circuit::Bound;
use crate::ir::circuit::Circuit;
use crate::ir::gate::Gate;
use crate::kernels::dense;
use crate::tests::{max_diff, random_circuit, random_observable, random_state, vals};
use num_complex::Complex64 as C64;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const PAR: Parallelism = Parallelism::Serial;

/// Probabilities in `[0, 0.4)` for a channel's parameters.
fn random_channel_params(c: Channel, rng: &mut ChaCha8Rng) -> Vec<f64> {
    (0..c.param_names().len())
        .map(|_| rng.random_range(0.0..0.4))
        .collect()
}

/// `circ` with a random channel (every channel of the table in turn) after each gate, on
/// random wires.
pub(crate) fn with_random_channels(circ: &Circuit, rng: &mut ChaCha8Rng) -> NoisyCircuit {
    let n = circ.n_qubits();
    let mut noisy = NoisyCircuit::new(Circuit::new(n).unwrap());
    noisy.reserve_params(circ.n_params());
    let usable: Vec<Channel> = Channel::ALL
        .into_iter()
        .filter(|c| c.arity() <= n)
        .collect();
    for (i, op) in circ.ops().iter().enumerate() {
        noisy.push_gate(op.gate, &op.wires, &op.angles).unwrap();
        let c = usable[i % usable.len()];
        let a = rng.random_range(0..n);
        let wires = if c.arity() == 1 {
            vec![a]
        } else {
            vec![a, (a + 1 + rng.random_range(0..n - 1)) % n]
        };
        let p = random_channel_params(c, rng);
        noisy.push_channel(c, &wires, &p).unwrap();
    }
    noisy
}

#[test]
fn without_channels_it_equals_the_statevector() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    for (n, n_ops, batch) in [
        (1usize, 10usize, 2usize),
        (2, 20, 3),
        (3, 30, 2),
        (4, 25, 1),
    ] {
        let circ = random_circuit(&mut rng, n, n_ops, 4, 2);
        let noisy = NoisyCircuit::new(circ.clone());
        let obs = random_observable(n, &mut rng);
        let params = vals(&mut rng, circ.n_params());
        let inputs = vals(&mut rng, batch * circ.n_inputs());
        let psi = evaluate::forward(&circ, &params, &inputs, batch, PAR).unwrap();
        let rho = forward(&noisy, &params, &inputs, batch, PAR).unwrap();
        let pure = DensityBatch::from_pure(&psi);
        assert!(max_diff(&rho.vec.re, &pure.vec.re) < 1e-12, "n={n}");
        assert!(max_diff(&rho.vec.im, &pure.vec.im) < 1e-12, "n={n}");
        assert!(max_diff(&rho.expect_z(), &crate::ir::observable::expect_z(&psi)) < 1e-12);
        let sv = evaluate::adjoint_gradient(&circ, &obs, &params, &inputs, batch, PAR).unwrap();
        let dm = adjoint_gradient(&noisy, &obs, &params, &inputs, batch, PAR).unwrap();
        assert!(max_diff(&dm.values, &sv.values) < 1e-12, "n={n}");
        assert!(max_diff(&dm.d_params, &sv.d_params) < 1e-12, "n={n}");
        assert!(max_diff(&dm.d_inputs, &sv.d_inputs) < 1e-12, "n={n}");
    }
}

#[test]
fn every_channel_matches_the_dense_kraus_sum() {
    // E(ρ) = Σ_j K_j ρ K_j† with K_j embedded as a full 2^n matrix, on 3 qubits and wire
    // choices that test the order of a two-qubit channel's wires.
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let n = 3;
    let psi = random_state(n, 2, &mut rng);
    let rho = DensityBatch::from_pure(&psi);
    for c in Channel::ALL {
        let wire_sets: Vec<Vec<usize>> = if c.arity() == 1 {
            vec![vec![0], vec![2]]
        } else {
            vec![vec![0, 2], vec![2, 1]]
        };
        for wires in wire_sets {
            let params = random_channel_params(c, &mut rng);
            let op = crate::ir::channel::ChannelOp::new(c, &wires, &params).unwrap();
            let mut got = rho.clone();
            got.apply_channel(&op);
            let kraus: Vec<Vec<Vec<C64>>> = c
                .kraus(&params)
                .iter()
                .map(|k| dense::embed(n, k, &wires))
                .collect();
            for b in 0..2 {
                let dim = 1 << n;
                let r: Vec<Vec<C64>> = (0..dim)
                    .map(|i| {
                        (0..dim)
                            .map(|j| {
                                let (re, im) = rho.entry(i, j, b);
                                C64::new(re, im)
                            })
                            .collect()
                    })
                    .collect();
                for i in 0..dim {
                    for j in 0..dim {
                        let mut want = C64::new(0.0, 0.0);
                        for k in &kraus {
                            for x in 0..dim {
                                for y in 0..dim {
                                    want += k[i][x] * r[x][y] * k[j][y].conj();
                                }
                            }
                        }
                        let (re, im) = got.entry(i, j, b);
                        let err = (C64::new(re, im) - want).norm();
                        assert!(
                            err < 1e-14,
                            "{} on {wires:?}: entry ({i},{j}) off by {err}",
                            c.name()
                        );
                    }
                }
            }
            assert!(got.trace().iter().all(|t| (t - 1.0).abs() < 1e-14));
        }
    }
}

#[test]
fn gradients_through_channels_match_shift_and_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for (n, n_ops, batch) in [(1usize, 8usize, 2usize), (2, 14, 3), (3, 18, 2)] {
        let circ = random_circuit(&mut rng, n, n_ops, 3, 2);
        let noisy = with_random_channels(&circ, &mut rng);
        let obs = random_observable(n, &mut rng);
        let params = vals(&mut rng, noisy.n_params());
        let inputs = vals(&mut rng, batch * noisy.n_inputs());
        let rm = adjoint_gradient(&noisy, &obs, &params, &inputs, batch, PAR).unwrap();
        let ps = Density(&noisy)
            .shift_gradient(
                &obs,
                Bound::new(&params, &inputs, batch),
                Parallelism::Serial,
            )
            .unwrap();
        let fd = Density(&noisy)
            .finite_diff_gradient(
                &obs,
                Bound::new(&params, &inputs, batch),
                1e-5,
                Parallelism::Serial,
            )
            .unwrap();
        assert!(max_diff(&rm.values, &ps.values) < 1e-14);
        assert!(max_diff(&rm.d_params, &ps.d_params) < 1e-12, "n={n}");
        assert!(max_diff(&rm.d_inputs, &ps.d_inputs) < 1e-12, "n={n}");
        assert!(max_diff(&rm.d_params, &fd.d_params) < 1e-8, "n={n}");
        assert!(max_diff(&rm.d_inputs, &fd.d_inputs) < 1e-8, "n={n}");
        // The noise does something: the values differ from the noiseless circuit's.
        let clean = expectation(
            &NoisyCircuit::new(noisy.gates().clone()),
            &obs,
            &params,
            &inputs,
            batch,
            PAR,
        )
        .unwrap();
        assert!(max_diff(&rm.values, &clean) > 1e-3, "n={n}");
    }
}

#[test]
fn the_z_vjp_is_the_weighted_gradient() {
    // Σ_q g_q ∂<Z_q>/∂θ from vjp_z equals the gradient of the observable Σ_q g_q Z_q
    // (batch 1, where the weights are one observable).
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let n = 3;
    let circ = random_circuit(&mut rng, n, 15, 3, 2);
    let noisy = with_random_channels(&circ, &mut rng);
    let params = vals(&mut rng, noisy.n_params());
    let inputs = vals(&mut rng, noisy.n_inputs());
    let g = vals(&mut rng, n);
    let v = vjp_z(&noisy, &params, &inputs, 1, &g, PAR).unwrap();
    let mut obs = crate::ir::observable::Observable::empty();
    for (q, &w) in g.iter().enumerate() {
        obs.add_term(w, "Z", &[q]).unwrap();
    }
    let e = adjoint_gradient(&noisy, &obs, &params, &inputs, 1, PAR).unwrap();
    assert!(max_diff(&v.d_params, &e.d_params) < 1e-12);
    assert!(max_diff(&v.d_inputs, &e.d_inputs) < 1e-12);
    let z = z_expectations(&noisy, &params, &inputs, 1, PAR).unwrap();
    assert_eq!(v.z, z);
}

#[test]
fn checkpoints_stay_within_the_documented_bound() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let circ = random_circuit(&mut rng, 2, 40, 2, 0);
    let noisy = with_random_channels(&circ, &mut rng); // 80 steps
    let params = vals(&mut rng, noisy.n_params());
    let (_, cp) = forward_keep(&noisy, &params, &[], 1, PAR).unwrap();
    // ⌈√80⌉ = 9: ⌈80 / 9⌉ = 9 checkpoints.
    assert_eq!(cp.len(), 9);
    let sigma = DensityBatch::observable(&Observable::sum_z(2), 2, 1);
    let (d, _) = backward(&noisy, &params, &[], sigma, cp, PAR);
    let ps = Density(&noisy)
        .shift_gradient(
            &Observable::sum_z(2),
            Bound::new(&params, &[], 1),
            Parallelism::Serial,
        )
        .unwrap();
    assert!(max_diff(&d, &ps.d_params) < 1e-12);
}

#[test]
fn f32_agrees_with_f64() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let circ = random_circuit(&mut rng, 3, 20, 3, 2);
    let noisy = with_random_channels(&circ, &mut rng);
    let obs = random_observable(3, &mut rng);
    let params = vals(&mut rng, noisy.n_params());
    let inputs = vals(&mut rng, 2 * noisy.n_inputs());
    let g64 = adjoint_gradient(&noisy, &obs, &params, &inputs, 2, PAR).unwrap();
    let to32 = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
    let g32 = adjoint_gradient(&noisy, &obs, &to32(&params), &to32(&inputs), 2, PAR).unwrap();
    let back = |v: &[f32]| v.iter().map(|&x| x as f64).collect::<Vec<f64>>();
    assert!(max_diff(&back(&g32.values), &g64.values) < 1e-4);
    assert!(max_diff(&back(&g32.d_params), &g64.d_params) < 1e-4);
    assert!(max_diff(&back(&g32.d_inputs), &g64.d_inputs) < 1e-4);
}

#[test]
fn closed_forms_pin_the_conventions() {
    // RX(θ) then depolarizing(p) on one qubit: <Z> = (1 - 4p/3) cos θ,
    // d<Z>/dθ = -(1 - 4p/3) sin θ. Then readout_error(p01, p10):
    // <Z> -> (p10 - p01) + (1 - p01 - p10) <Z>.
    let (theta, p, p01, p10) = (0.7f64, 0.12, 0.03, 0.08);
    let mut n = NoisyCircuit::new(Circuit::new(1).unwrap());
    n.push_gate(Gate::Rx, &[0], &[crate::ir::circuit::Angle::Param(0)])
        .unwrap();
    n.push_channel(Channel::Depolarizing, &[0], &[p]).unwrap();
    let g = adjoint_gradient(&n, &Observable::z(0), &[theta], &[], 1, PAR).unwrap();
    let s = 1.0 - 4.0 * p / 3.0;
    assert!((g.values[0] - s * theta.cos()).abs() < 1e-15);
    assert!((g.d_params[0] + s * theta.sin()).abs() < 1e-15);
    n.push_channel(Channel::ReadoutError, &[0], &[p01, p10])
        .unwrap();
    let z = z_expectations(&n, &[theta], &[], 1, PAR).unwrap();
    let want = (p10 - p01) + (1.0 - p01 - p10) * s * theta.cos();
    assert!((z[0] - want).abs() < 1e-15);
    // Amplitude damping of |1>: <Z> = -1 + 2γ. Wire 0 is the most significant bit.
    let mut a = NoisyCircuit::new(Circuit::new(2).unwrap());
    a.push_gate(Gate::X, &[0], &[]).unwrap();
    a.push_channel(Channel::AmplitudeDamping, &[0], &[0.25])
        .unwrap();
    let z = z_expectations::<f64>(&a, &[], &[], 1, PAR).unwrap();
    assert!((z[0] - (-0.5)).abs() < 1e-15 && (z[1] - 1.0).abs() < 1e-15);
}

#[test]
fn too_many_qubits_is_an_error() {
    let n = NoisyCircuit::new(Circuit::new(MAX_DENSITY_QUBITS + 1).unwrap());
    assert_eq!(
        forward::<f64>(&n, &[], &[], 1, PAR).unwrap_err(),
        CircuitError::DensityTooManyQubits {
            n_qubits: MAX_DENSITY_QUBITS + 1,
            max: MAX_DENSITY_QUBITS
        }
    );
}

/// Committed vectors from PennyLane's default.mixed (float64), generated by
/// `scripts/gen_noise_vectors.py`: random circuits over every gate with every channel.
#[test]
fn pennylane_default_mixed_vectors_match_within_1e_10() {
    let text = include_str!("../../../tests/data/noise_vectors.json");
    let v: serde_json::Value = serde_json::from_str(text).unwrap();
    let cases = v["cases"].as_array().unwrap();
    assert!(cases.len() >= 6);
    let mut channels_seen = std::collections::HashSet::new();
    let nums = |x: &serde_json::Value| -> Vec<f64> {
        x.as_array()
            .unwrap()
            .iter()
            .map(|a| a.as_f64().unwrap())
            .collect()
    };
    for (ci, case) in cases.iter().enumerate() {
        let f = crate::io::json::parse_noisy(&case["circuit"].to_string()).unwrap();
        let circ = &f.circuit;
        circ.channels().iter().for_each(|(_, c)| {
            channels_seen.insert(c.channel);
        });
        let obs = f.observable.clone().unwrap();
        let rho = forward(circ, &f.params, &[], 1, PAR).unwrap();
        assert!(
            max_diff(&rho.vec.re, &nums(&case["rho_re"])) < 1e-10,
            "case {ci}: rho re"
        );
        assert!(
            max_diff(&rho.vec.im, &nums(&case["rho_im"])) < 1e-10,
            "case {ci}: rho im"
        );
        assert!(
            max_diff(&rho.expect_z(), &nums(&case["z"])) < 1e-10,
            "case {ci}: z"
        );
        let want_e = case["expectation"].as_f64().unwrap();
        let grad = nums(&case["gradient"]);
        let rm = adjoint_gradient(circ, &obs, &f.params, &[], 1, PAR).unwrap();
        assert!(
            (rm.values[0] - want_e).abs() < 1e-10,
            "case {ci}: expectation"
        );
        assert!(
            max_diff(&rm.d_params, &grad) < 1e-10,
            "case {ci}: reverse-mode gradient"
        );
        let ps = Density(circ)
            .shift_gradient(&obs, Bound::new(&f.params, &[], 1), Parallelism::Serial)
            .unwrap();
        assert!(
            max_diff(&ps.d_params, &grad) < 1e-10,
            "case {ci}: shift gradient"
        );
    }
    assert_eq!(
        channels_seen.len(),
        Channel::ALL.len(),
        "every channel appears in the vectors"
    );
}

/// Small batches run their gate and channel passes on the folded view (amplitudes joined to
/// the batch); from 16 samples on they do not. Each sample of a batch of 16 (unfolded) must
/// equal the same sample run alone (batch 1, folded) and in a batch of 3 (folded, shared
/// angles only), values and gradients, on random circuits with every gate and channel.
#[test]
fn folded_small_batches_equal_the_unfolded_pass() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    for n in [1, 2, 4] {
        let circ = random_circuit(&mut rng, n, 30, 3, 2);
        let noisy = with_random_channels(&circ, &mut rng);
        let obs = random_observable(n, &mut rng);
        let params = vals(&mut rng, noisy.n_params());
        let ni = noisy.n_inputs();
        let inputs = vals(&mut rng, 16 * ni);
        let wide = adjoint_gradient(&noisy, &obs, &params, &inputs, 16, PAR).unwrap();
        for b in [0, 7, 15] {
            let one = &inputs[b * ni..(b + 1) * ni];
            let alone = adjoint_gradient(&noisy, &obs, &params, one, 1, PAR).unwrap();
            assert!(
                (alone.values[0] - wide.values[b]).abs() < 1e-12,
                "n {n} b {b}"
            );
            assert!(max_diff(&alone.d_inputs, &wide.d_inputs[b * ni..(b + 1) * ni]) < 1e-12);
        }
        let three = adjoint_gradient(&noisy, &obs, &params, &inputs[..3 * ni], 3, PAR).unwrap();
        assert!(max_diff(&three.values, &wide.values[..3]) < 1e-12, "n {n}");
        assert!(
            max_diff(&three.d_inputs, &wide.d_inputs[..3 * ni]) < 1e-12,
            "n {n}"
        );
    }
}
