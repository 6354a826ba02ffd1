//! Tests of the trajectory backend: without channels it is the statevector bit for bit; on
//! random noisy circuits with every channel the trajectory mean is within 5 standard errors
//! of the density-matrix value and the standard error shrinks like `1/√N`; the
//! parameter-shift estimator's mean over repeats matches the exact gradient within 5 of its
//! standard errors (amplitude damping included); the same seed gives the same bits.

use super::*;
use crate::engines::Engine;
use crate::engines::density::tests::with_random_channels;
use crate::engines::reference::simulate;
use crate::ir::channel::Channel;
use crate::ir::circuit::Circuit;
use crate::tests::{random_circuit, random_observable, vals};

const PAR: Parallelism = Parallelism::Serial;

fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

#[test]
fn without_channels_every_trajectory_is_the_statevector() {
    let mut r = rng(1);
    let circ = random_circuit(&mut r, 3, 20, 3, 2);
    let noisy = NoisyCircuit::new(circ.clone());
    let (batch, n) = (2, 3);
    let params = vals(&mut r, circ.n_params());
    let inputs = vals(&mut r, batch * circ.n_inputs());
    let psi = simulate::forward(&circ, &params, &inputs, batch, PAR).unwrap();
    let s = run(
        &noisy,
        Bound::new(&params, &inputs, batch),
        n,
        None,
        &mut rng(2),
        PAR,
    );
    for b in 0..batch {
        for t in 0..n {
            assert_eq!(
                s.sample(b * n + t),
                psi.sample(b),
                "sample {b}, trajectory {t}"
            );
        }
    }
    let z = z_expectations(
        &noisy,
        Bound::new(&params, &inputs, batch),
        n,
        &mut rng(2),
        PAR,
    )
    .unwrap();
    assert_eq!(z.mean, observable::expect_z(&psi));
    assert!(z.stderr.iter().all(|&e| e == 0.0));
}

#[test]
fn the_trajectory_mean_converges_to_the_density_matrix() {
    // Every channel of the table appears (with_random_channels cycles through them). Bound:
    // |mean - exact| < 5 standard errors (+1e-12 for entries with no spread), and a 4x
    // larger N gives a standard error between 0.4x and 0.6x (1/√4 = 0.5).
    let mut r = rng(3);
    for (n, n_ops, batch) in [(1usize, 10usize, 2usize), (2, 16, 2), (3, 21, 1)] {
        let circ = random_circuit(&mut r, n, n_ops, 3, 2);
        let noisy = with_random_channels(&circ, &mut r);
        let used: std::collections::HashSet<_> =
            noisy.channels().iter().map(|(_, c)| c.channel).collect();
        let usable = Channel::ALL.iter().filter(|c| c.arity() <= n).count();
        assert_eq!(used.len(), usable, "n={n}");
        let obs = random_observable(n, &mut r);
        let params = vals(&mut r, noisy.n_params());
        let inputs = vals(&mut r, batch * noisy.n_inputs());
        let exact_z = density::z_expectations(&noisy, &params, &inputs, batch, PAR).unwrap();
        let exact = density::expectation(&noisy, &obs, &params, &inputs, batch, PAR).unwrap();
        let n_traj = 2000;
        let z = z_expectations(
            &noisy,
            Bound::new(&params, &inputs, batch),
            n_traj,
            &mut rng(4),
            PAR,
        )
        .unwrap();
        let e = expectation(
            &noisy,
            &obs,
            Bound::new(&params, &inputs, batch),
            n_traj,
            &mut rng(5),
            PAR,
        )
        .unwrap();
        let z4 = z_expectations(
            &noisy,
            Bound::new(&params, &inputs, batch),
            4 * n_traj,
            &mut rng(6),
            PAR,
        )
        .unwrap();
        for (est, exact) in [(&z, &exact_z), (&e, &exact)] {
            for (i, (&m, &x)) in est.mean.iter().zip(exact.iter()).enumerate() {
                let se = est.stderr[i];
                assert!(
                    (m - x).abs() < 5.0 * se + 1e-12,
                    "n={n} entry {i}: {m} vs exact {x} (stderr {se})"
                );
            }
        }
        for (i, (&a, &b)) in z.stderr.iter().zip(&z4.stderr).enumerate() {
            if a > 1e-3 {
                let ratio = b / a;
                assert!((0.4..0.6).contains(&ratio), "n={n} entry {i}: {a} -> {b}");
            }
        }
    }
}

#[test]
fn the_same_seed_gives_the_same_bits() {
    let mut r = rng(7);
    let circ = random_circuit(&mut r, 3, 15, 3, 2);
    let noisy = with_random_channels(&circ, &mut r);
    let obs = random_observable(3, &mut r);
    let params = vals(&mut r, noisy.n_params());
    let inputs = vals(&mut r, 2 * noisy.n_inputs());
    let go = |seed, par| {
        let t = Trajectories {
            trajectories: 50,
            seed,
        };
        shift_gradient(&noisy, &obs, Bound::new(&params, &inputs, 2), t, par).unwrap()
    };
    let a = go(11, PAR);
    assert_eq!(a, go(11, PAR));
    assert_eq!(a, go(11, Parallelism::Rayon { min_elems: 1 }));
    assert_ne!(a.0.values, go(12, PAR).0.values);
    let zero = Trajectories {
        trajectories: 0,
        seed: 0,
    };
    assert!(matches!(
        shift_gradient(&noisy, &obs, Bound::new(&params, &inputs, 2), zero, PAR),
        Err(CircuitError::NoTrajectories)
    ));
}

#[test]
fn the_shift_estimator_is_unbiased_through_every_channel() {
    // R repeats of the sampled gradient with different seeds; per component, the mean over
    // repeats is within 5 standard errors of the mean (+1e-9) of the exact density-matrix
    // gradient. One circuit with amplitude damping on every wire after every gate (non-unital:
    // a frozen-choice adjoint would fail here), one with every channel.
    let mut r = rng(8);
    let circ = random_circuit(&mut r, 2, 10, 3, 2);
    let mut damped = NoisyCircuit::new(Circuit::new(2).unwrap());
    damped.reserve_params(circ.n_params());
    for op in circ.ops() {
        damped.push_gate(op.gate, &op.wires, &op.angles).unwrap();
        for w in 0..2 {
            damped
                .push_channel(Channel::AmplitudeDamping, &[w], &[0.3])
                .unwrap();
        }
    }
    let every = with_random_channels(&circ, &mut r);
    for noisy in [damped, every] {
        let obs = random_observable(2, &mut r);
        let batch = 2;
        let params = vals(&mut r, noisy.n_params());
        let inputs = vals(&mut r, batch * noisy.n_inputs());
        let exact = density::Density(&noisy)
            .shift_gradient(&obs, Bound::new(&params, &inputs, batch), PAR)
            .unwrap();
        let repeats = 30;
        let runs: Vec<_> = (0..repeats)
            .map(|k| {
                let t = Trajectories {
                    trajectories: 100,
                    seed: 100 + k,
                };
                shift_gradient(&noisy, &obs, Bound::new(&params, &inputs, batch), t, PAR)
                    .unwrap()
                    .0
            })
            .collect();
        let check =
            |name: &str, exact: &[f64], pick: &dyn Fn(&ExpectationGradient<f64>) -> &[f64]| {
                for (i, &x) in exact.iter().enumerate() {
                    let (mut s, mut ss) = (0.0, 0.0);
                    for g in &runs {
                        let v = pick(g)[i];
                        s += v;
                        ss += v * v;
                    }
                    let (m, se) = mean_and_stderr(s, ss, runs.len());
                    assert!(
                        (m - x).abs() < 5.0 * se + 1e-9,
                        "{name}[{i}]: {m} vs exact {x} (stderr {se})"
                    );
                }
            };
        check("d_params", &exact.d_params, &|g| &g.d_params);
        check("d_inputs", &exact.d_inputs, &|g| &g.d_inputs);
        check("values", &exact.values, &|g| &g.values);
    }
}
