//! Quick before/after timing of the paper's circuits in one run: the per-gate reference path
//! (`reference::simulate::forward`, `reference::adjoint::vjp_z`) against the fused path (`forward` via
//! `z_expectations`, `vjp_z`), f32 and f64, batch 256, with GFLOP/s of the fused kernels
//! (flops counted by `FusedCircuit::{forward,backward}_flops`).
//!
//! Last, the practical roofline of this CPU for these kernels: a sweep of one shared `RY` per
//! wire and layer (CNOT rings in between, so no two layers fuse), batch 256, the same
//! batch-innermost split re/im layout and dispatch, no per-sample matrices; its GFLOP/s is
//! the ceiling the paper circuits' forward is compared with.
//!
//! Run: `cargo run --release -p qsac-circuits --example perf [-- --threads]`.
//! Medians of repeated runs; criterion benches (`cargo bench --bench circuits`) are the
//! committed measurement.

use qsac_autodiff::Scalar;
use qsac_circuits::engines::fused::{FusedCircuit, Wanted};
use qsac_circuits::engines::reference::{adjoint, simulate};
use qsac_circuits::ir::circuit::Circuit;
use qsac_circuits::ir::gate::Gate;
use qsac_circuits::ir::templates::{Entangler, entangle};
use qsac_circuits::{Parallelism, ir::observable, ir::templates};
use std::time::Instant;

fn median_ms(mut f: impl FnMut(), reps: usize) -> f64 {
    f();
    let mut v: Vec<f64> = (0..reps)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn run<T: Scalar>(name: &str, n: usize, l: usize, batch: usize, par: Parallelism) {
    let circ = templates::reuploading(n, l);
    let p: Vec<T> = (0..circ.n_params())
        .map(|i| T::from_f64((i as f64 * 0.37).sin()))
        .collect();
    let x: Vec<T> = (0..batch * n)
        .map(|i| T::from_f64((i as f64 * 0.11).cos()))
        .collect();
    let g: Vec<T> = (0..batch * n)
        .map(|i| T::from_f64(((i % 7) as f64 - 3.0) * 0.1))
        .collect();
    let reps = if n >= 8 { 9 } else { 31 };
    let f0 = median_ms(
        || {
            let s = simulate::forward(&circ, &p, &x, batch, par).unwrap();
            std::hint::black_box(observable::expect_z(&s));
        },
        reps,
    );
    let a0 = median_ms(
        || {
            std::hint::black_box(adjoint::vjp_z(&circ, &p, &x, batch, &g, par).unwrap());
        },
        reps,
    );
    let fc = FusedCircuit::new(&circ);
    let f1 = median_ms(
        || {
            std::hint::black_box(fc.z_expectations(&p, &x, batch, par).unwrap());
        },
        reps,
    );
    let a1 = median_ms(
        || {
            std::hint::black_box(fc.vjp_z(&p, &x, batch, &g, par).unwrap());
        },
        reps,
    );
    // The backward sweep alone from kept final states, with every gradient and with the
    // inputs' only (parameters held fixed).
    let from = |wanted: Wanted| {
        let mut v: Vec<f64> = (0..reps)
            .map(|_| {
                let (_, kept) = fc.z_expectations_keep(&p, &x, batch, par).unwrap();
                let t = Instant::now();
                std::hint::black_box(fc.vjp_z_from(&p, &x, &g, kept, par, wanted).unwrap());
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (b_all, b_in) = (from(Wanted::All), from(Wanted::InputsOnly));
    let ff = fc.forward_flops(batch);
    let bf = fc.backward_flops(batch);
    println!(
        "{name:6} {:3} b{batch:3}  before fwd {f0:8.3} ms vjp {a0:8.3} ms | after fwd {f1:7.3} ms vjp {a1:7.3} ms | speedup fwd {:5.1}x vjp {:5.1}x | vjp/fwd {:.2} bwd/fwd {:.2} | fwd {:5.1} GFLOP/s, vjp {:5.1} GFLOP/s",
        T::NAME,
        f0 / f1,
        a0 / a1,
        a1 / f1,
        (a1 - f1) / f1,
        ff / f1 / 1e6,
        (ff + bf) / a1 / 1e6,
    );
    println!(
        "{name:6} {:3} b{batch:3}  backward sweep from kept states: all gradients {b_all:7.3} ms, inputs only {b_in:7.3} ms ({:.2}x)",
        T::NAME,
        b_all / b_in,
    );
}

/// GFLOP/s of a shared-matrix one-qubit-gate sweep (see the module doc).
fn sweep<T: Scalar>(n: usize, layers: usize, batch: usize, par: Parallelism) {
    let mut circ = Circuit::new(n).expect("qubits");
    for _ in 0..layers {
        for q in 0..n {
            let p = circ.new_param();
            circ.rot(Gate::Ry, &[q], p).expect("a one-qubit gate");
        }
        entangle(&mut circ, Entangler::Ring, Gate::Cx);
    }
    let p: Vec<T> = (0..circ.n_params())
        .map(|i| T::from_f64((i as f64 * 0.37).sin()))
        .collect();
    let fc = FusedCircuit::new(&circ);
    let t = median_ms(
        || {
            std::hint::black_box(fc.z_expectations(&p, &[], batch, par).unwrap());
        },
        9,
    );
    println!(
        "sweep  {:3} b{batch:3}  {n} qubits x {layers} layers of shared RY: {t:7.3} ms, {:5.1} GFLOP/s (roofline)",
        T::NAME,
        fc.forward_flops(batch) / t / 1e6,
    );
}

fn main() {
    let threads = std::env::args().any(|a| a == "--threads");
    let par = if threads {
        Parallelism::AUTO
    } else {
        Parallelism::Serial
    };
    for batch in [256usize, 1] {
        run::<f32>("8x20", 8, 20, batch, par);
        run::<f64>("8x20", 8, 20, batch, par);
        run::<f32>("6x5", 6, 5, batch, par);
        run::<f64>("6x5", 6, 5, batch, par);
    }
    sweep::<f32>(8, 40, 256, par);
    sweep::<f64>(8, 40, 256, par);
}
