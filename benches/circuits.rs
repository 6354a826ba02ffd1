//! Circuit benchmarks: forward pass, adjoint gradient (the tape's VJP: one forward + one
//! backward sweep) and parameter-shift gradient for the paper's circuits, the critic
//! (8 qubits, 20 layers of data re-uploading) and the actor (6 qubits, 5 layers), at batch 1
//! and 256, f32 and f64 (parameter shift in f64 only).
//!
//! The `grid` group covers the re-uploading ansatz in f64: qubits 2-12, layers 1-20, batch 1
//! and 256 on one thread (forward, adjoint, and parameter shift where one gradient stays
//! under about a second), and at 5 layers, batch 1, qubits up to 24 (the tiled amplitude layout
//! from 14 qubits), forward and adjoint on one thread and, from 6 qubits, on every thread
//! (`Parallelism::AUTO`; ids `forward_threads{T}` / `adjoint_threads{T}`). The forward and
//! adjoint time a circuit compiled once outside the timed loop (`FusedCircuit`, as the hybrid
//! layers and the Python package run it); parameter shift goes through
//! `evaluate::shift_gradient`. The scaling plots are written by
//! `cargo run --release --example plot_gradient_scaling` from `target/criterion/grid/`.
//!
//! Run: `cargo bench --bench circuits` (add a filter, e.g. `-- forward` or `-- grid`).
//! Parameter shift on the critic at batch 256 costs ~1300 forward passes per gradient; it is
//! skipped unless `QSAC_BENCH_SLOW=1`.

use criterion::measurement::WallTime;
use criterion::{
    BenchmarkGroup, BenchmarkId, Criterion, SamplingMode, criterion_group, criterion_main,
};
use qsac_autodiff::Scalar;
use qsac_circuits::engines::fused::FusedCircuit;
use qsac_circuits::{Circuit, Observable, Parallelism, evaluate, ir::templates};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;
use std::time::Duration;

struct Case {
    name: &'static str,
    circ: Circuit,
}

fn cases() -> Vec<Case> {
    vec![
        Case {
            name: "critic_8q_20l",
            circ: templates::reuploading(8, 20),
        },
        Case {
            name: "actor_6q_5l",
            circ: templates::reuploading(6, 5),
        },
    ]
}

fn args<T: Scalar>(c: &Circuit, batch: usize) -> (Vec<T>, Vec<T>, Vec<T>) {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut v = |n: usize| {
        (0..n)
            .map(|_| T::from_f64(rng.random_range(-1.0..1.0)))
            .collect::<Vec<T>>()
    };
    (
        v(c.n_params()),
        v(batch * c.n_inputs()),
        v(batch * c.n_qubits()),
    )
}

fn bench_forward_adjoint<T: Scalar>(cr: &mut Criterion) {
    let mut g = cr.benchmark_group(format!("circuits_{}", T::NAME));
    g.sample_size(10)
        .measurement_time(Duration::from_secs(2))
        .warm_up_time(Duration::from_millis(500));
    for case in cases() {
        for batch in [1usize, 256] {
            let (p, x, up) = args::<T>(&case.circ, batch);
            let id = format!("{}/b{batch}", case.name);
            g.bench_function(BenchmarkId::new("forward", &id), |b| {
                b.iter(|| {
                    evaluate::z_expectations(
                        black_box(&case.circ),
                        &p,
                        &x,
                        batch,
                        Parallelism::Serial,
                    )
                    .unwrap()
                })
            });
            g.bench_function(BenchmarkId::new("adjoint", &id), |b| {
                b.iter(|| {
                    evaluate::vjp_z(
                        black_box(&case.circ),
                        &p,
                        &x,
                        batch,
                        &up,
                        Parallelism::Serial,
                    )
                    .unwrap()
                })
            });
        }
    }
    g.finish();
}

fn bench_shift(cr: &mut Criterion) {
    let slow = std::env::var("QSAC_BENCH_SLOW").is_ok_and(|v| v == "1");
    let mut g = cr.benchmark_group("circuits_f64");
    g.sample_size(10)
        .measurement_time(Duration::from_secs(3))
        .warm_up_time(Duration::from_millis(200));
    for case in cases() {
        let obs = Observable::sum_z(case.circ.n_qubits());
        for batch in [1usize, 256] {
            if batch == 256 && case.name.starts_with("critic") && !slow {
                continue;
            }
            let (p, x, _) = args::<f64>(&case.circ, batch);
            let id = format!("{}/b{batch}", case.name);
            g.bench_function(BenchmarkId::new("parameter_shift", &id), |b| {
                b.iter(|| {
                    evaluate::shift_gradient(black_box(&case.circ), &obs, &p, &x, batch, None)
                        .unwrap()
                })
            });
        }
    }
    g.finish();
}

/// Forward (`<Z_q>`) and adjoint (fused VJP) of one compiled circuit, as `{method}{suffix}`.
fn bench_compiled(
    g: &mut BenchmarkGroup<'_, WallTime>,
    suffix: &str,
    id: &str,
    fc: &FusedCircuit,
    (p, x, up): &(Vec<f64>, Vec<f64>, Vec<f64>),
    batch: usize,
    par: Parallelism,
) {
    g.bench_function(BenchmarkId::new(format!("forward{suffix}"), id), |b| {
        b.iter(|| black_box(fc).z_expectations(p, x, batch, par).unwrap())
    });
    g.bench_function(BenchmarkId::new(format!("adjoint{suffix}"), id), |b| {
        b.iter(|| black_box(fc).vjp_z(p, x, batch, up, par).unwrap())
    });
}

/// Qubits x layers x batch grid of the re-uploading ansatz, f64. The forward and the adjoint
/// time the compiled circuit (`FusedCircuit::new` once, outside the timed loop, as the hybrid
/// layers and the Python package use it); parameter shift goes through
/// `evaluate::shift_gradient` (which lifts and compiles its shifted circuit in every call).
///
/// * Qubits 2-12, layers 1, 2, 5, 10, 20, batch 1 and 256, one thread: `forward`, `adjoint`,
///   and `parameter_shift` where `slots x 2^n x layers x batch` stays small (it costs
///   `2 x slots` forward passes).
/// * Qubits 14-24 (the tiled amplitude layout), 5 layers, batch 1: `forward` and `adjoint`
///   on one thread, flat sampling (10 samples of one call each once a call takes over 0.1 s:
///   a cell costs about 11 calls).
/// * Qubits 6-24, 5 layers, batch 1, also on rayon's pool (`Parallelism::AUTO`, every core
///   unless `RAYON_NUM_THREADS` says otherwise): `forward_threads{T}` and
///   `adjoint_threads{T}`, `T` the pool's thread count.
fn bench_grid(cr: &mut Criterion) {
    let threads = format!("_threads{}", rayon::current_num_threads());
    let mut g = cr.benchmark_group("grid");
    g.sample_size(10)
        .measurement_time(Duration::from_millis(800))
        .warm_up_time(Duration::from_millis(100));
    for n in [2usize, 4, 6, 8, 10, 12] {
        for l in [1usize, 2, 5, 10, 20] {
            for batch in [1usize, 256] {
                let circ = templates::reuploading(n, l);
                let fc = FusedCircuit::new(&circ);
                let a = args::<f64>(&circ, batch);
                let id = format!("q{n}_l{l}_b{batch}");
                bench_compiled(&mut g, "", &id, &fc, &a, batch, Parallelism::Serial);
                if n >= 6 && l == 5 && batch == 1 {
                    bench_compiled(&mut g, &threads, &id, &fc, &a, batch, Parallelism::AUTO);
                }
                let slots = circ.n_params() + l * n;
                let work = slots * (1usize << n) * l * n * batch;
                if work <= 40_000_000 {
                    let obs = Observable::sum_z(n);
                    let (p, x, _) = &a;
                    g.bench_function(BenchmarkId::new("parameter_shift", &id), |b| {
                        b.iter(|| {
                            evaluate::shift_gradient(black_box(&circ), &obs, p, x, batch, None)
                                .unwrap()
                        })
                    });
                }
            }
        }
    }
    // Large states: one call takes from milliseconds (14 qubits) to seconds (24 qubits).
    // Flat sampling gives every sample the same iteration count, one call once a call takes
    // over 0.1 s, so a big cell costs its warm-up call plus ten.
    g.sampling_mode(SamplingMode::Flat)
        .measurement_time(Duration::from_secs(1))
        .warm_up_time(Duration::from_millis(100));
    for n in [14usize, 16, 18, 20, 22, 24] {
        let (l, batch) = (5, 1);
        let circ = templates::reuploading(n, l);
        let fc = FusedCircuit::new(&circ);
        let a = args::<f64>(&circ, batch);
        let id = format!("q{n}_l{l}_b{batch}");
        bench_compiled(&mut g, "", &id, &fc, &a, batch, Parallelism::Serial);
        bench_compiled(&mut g, &threads, &id, &fc, &a, batch, Parallelism::AUTO);
    }
    g.finish();
}

fn all(c: &mut Criterion) {
    bench_forward_adjoint::<f32>(c);
    bench_forward_adjoint::<f64>(c);
    bench_shift(c);
    bench_grid(c);
}

criterion_group! {
    name = benches;
    // Plots need system fonts (plotters); the numbers are what matter here.
    config = Criterion::default().without_plots();
    targets = all
}
criterion_main!(benches);
