//! Before/after timing of CNOT folding in the amplitude layout ([`CnotFolding`]), in one run:
//! the same compiled circuit with folding off and on, calls interleaved (off, on, off, on, ...)
//! so that both see the same machine, batch 1, `<Z_q>` forward and the adjoint VJP of
//! `Σ_q <Z_q>`, one thread and every rayon thread.
//!
//! Circuits: the re-uploading ansatz (`templates::reuploading`) and the random circuit of
//! `benches/compare/large_tools.py` (per layer one random trainable rotation per qubit, then
//! CNOTs on a random perfect matching). Both engines' values are compared before timing.
//!
//! Run: `cargo run --release -p qsac-circuits --example folding -- [--qubits 16,20]
//! [--layers 5] [--reps 5] [--precision f32|f64]`. Prints one row per cell: medians in ms,
//! the spread (min-max) of each, and the ratio off/on of the medians.

use qsac_autodiff::Scalar;
use qsac_circuits::Parallelism;
use qsac_circuits::engines::fused::{CnotFolding, EngineOptions, FusedCircuit};
use qsac_circuits::ir::circuit::Circuit;
use qsac_circuits::ir::gate::Gate;
use qsac_circuits::ir::templates;
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::time::Instant;

fn arg(name: &str, default: &str) -> String {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1).cloned())
        .unwrap_or_else(|| default.to_string())
}

/// `benches/compare/large_tools.py`'s `random_circuit` in shape (not its draws).
fn random_circuit(n: usize, layers: usize, seed: u64) -> Circuit {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut c = Circuit::new(n).expect("a register");
    for _ in 0..layers {
        for q in 0..n {
            let g = [Gate::Rx, Gate::Ry, Gate::Rz][rng.random_range(0..3)];
            let p = c.new_param();
            c.push(g, &[q], &[p]).expect("a rotation");
        }
        let mut perm: Vec<usize> = (0..n).collect();
        perm.shuffle(&mut rng);
        for pair in perm.chunks_exact(2) {
            c.push(Gate::Cx, pair, &[]).expect("a CNOT");
        }
    }
    c
}

/// Median, min and max of `reps` timings of each of `fs`, interleaved, in ms.
fn interleaved(fs: &mut [&mut dyn FnMut()], reps: usize) -> Vec<(f64, f64, f64)> {
    for f in fs.iter_mut() {
        f();
    }
    let mut times = vec![Vec::with_capacity(reps); fs.len()];
    for _ in 0..reps {
        for (f, t) in fs.iter_mut().zip(&mut times) {
            let start = Instant::now();
            f();
            t.push(start.elapsed().as_secs_f64() * 1e3);
        }
    }
    times
        .into_iter()
        .map(|mut t| {
            t.sort_by(f64::total_cmp);
            (t[t.len() / 2], t[0], t[t.len() - 1])
        })
        .collect()
}

fn cell<T: Scalar>(name: &str, circ: &Circuit, reps: usize) {
    let off = FusedCircuit::new(circ).with_options(EngineOptions {
        cnot_folding: CnotFolding::Off,
        ..Default::default()
    });
    let on = FusedCircuit::new(circ);
    let n = circ.n_qubits();
    let params: Vec<T> = (0..circ.n_params())
        .map(|k| T::from_f64((0.37 * k as f64).sin()))
        .collect();
    let inputs: Vec<T> = (0..circ.n_inputs())
        .map(|k| T::from_f64((0.11 * k as f64).cos()))
        .collect();
    let g = vec![T::one(); n];
    for (threads, par) in [("1", Parallelism::Serial), ("all", Parallelism::AUTO)] {
        let z0 = off.z_expectations(&params, &inputs, 1, par).unwrap();
        let z1 = on.z_expectations(&params, &inputs, 1, par).unwrap();
        let v0 = off.vjp_z(&params, &inputs, 1, &g, par).unwrap();
        let v1 = on.vjp_z(&params, &inputs, 1, &g, par).unwrap();
        let diff = |a: &[T], b: &[T]| {
            a.iter()
                .zip(b)
                .map(|(x, y)| (Scalar::to_f64(*x) - Scalar::to_f64(*y)).abs())
                .fold(0.0, f64::max)
        };
        let d = diff(&z0, &z1).max(diff(&v0.d_params, &v1.d_params));
        let (mut f_off, mut f_on) = (
            || {
                drop(std::hint::black_box(
                    off.z_expectations(&params, &inputs, 1, par),
                ))
            },
            || {
                drop(std::hint::black_box(
                    on.z_expectations(&params, &inputs, 1, par),
                ))
            },
        );
        let fwd = interleaved(&mut [&mut f_off, &mut f_on], reps);
        let (mut b_off, mut b_on) = (
            || {
                drop(std::hint::black_box(
                    off.vjp_z(&params, &inputs, 1, &g, par),
                ))
            },
            || drop(std::hint::black_box(on.vjp_z(&params, &inputs, 1, &g, par))),
        );
        let back = interleaved(&mut [&mut b_off, &mut b_on], reps);
        let show = |(m, lo, hi): (f64, f64, f64)| format!("{m:9.2} ({lo:.1}-{hi:.1})");
        println!(
            "{name:<14} {:<4} {threads:<4} fwd off {} on {} x{:.2} | grad off {} on {} x{:.2} | max diff {d:.1e}",
            std::any::type_name::<T>(),
            show(fwd[0]),
            show(fwd[1]),
            fwd[0].0 / fwd[1].0,
            show(back[0]),
            show(back[1]),
            back[0].0 / back[1].0,
        );
    }
}

fn main() {
    let qubits: Vec<usize> = arg("--qubits", "16,20")
        .split(',')
        .map(|s| {
            s.trim()
                .parse()
                .expect("--qubits: a comma-separated list of numbers")
        })
        .collect();
    let layers: usize = arg("--layers", "5").parse().expect("--layers: a number");
    let reps: usize = arg("--reps", "5").parse().expect("--reps: a number");
    let precision = arg("--precision", "f32");
    println!(
        "CNOT folding off vs on, batch 1, {reps} reps interleaved, medians in ms (min-max); rayon threads: {}",
        rayon::current_num_threads()
    );
    for &n in &qubits {
        for (kind, circ) in [
            ("reupload", templates::reuploading(n, layers)),
            ("random", random_circuit(n, layers, 7 + n as u64)),
        ] {
            let name = format!("{kind} {n}x{layers}");
            match precision.as_str() {
                "f64" => cell::<f64>(&name, &circ, reps),
                _ => cell::<f32>(&name, &circ, reps),
            }
        }
    }
}
