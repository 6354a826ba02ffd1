//! Circuit benchmarks: forward pass, adjoint gradient (the tape's VJP: one forward + one
//! backward sweep) and parameter-shift gradient for the paper's circuits, the critic
//! (8 qubits, 20 layers of data re-uploading) and the actor (6 qubits, 5 layers), at batch 1
//! and 256, f32 and f64 (parameter shift in f64 only).
//!
//! The `grid` group covers the re-uploading ansatz over qubits 2-12, layers 1-20, batch 1 and
//! 256: forward, adjoint (fused VJP) and parameter shift (where one gradient stays under about
//! a second), for the scaling plot written by
//! `cargo run --release --example plot_gradient_scaling` from `target/criterion/grid/`.
//!
//! Run: `cargo bench --bench circuits` (add a filter, e.g. `-- forward` or `-- grid`).
//! Parameter shift on the critic at batch 256 costs ~1300 forward passes per gradient; it is
//! skipped unless `QSAC_BENCH_SLOW=1`.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use qsac_autodiff::Scalar;
use qsac_circuits::{Circuit, Observable, Parallelism, evaluate, templates};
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

/// Qubits x layers x batch grid (f64, one thread). Parameter shift costs `2 x slots` forward
/// passes: it is run where `slots x 2^n x layers x batch` stays small.
fn bench_grid(cr: &mut Criterion) {
    let mut g = cr.benchmark_group("grid");
    g.sample_size(10)
        .measurement_time(Duration::from_millis(800))
        .warm_up_time(Duration::from_millis(100));
    for n in [2usize, 4, 6, 8, 10, 12] {
        for l in [1usize, 2, 5, 10, 20] {
            for batch in [1usize, 256] {
                let circ = templates::reuploading(n, l);
                let (p, x, up) = args::<f64>(&circ, batch);
                let id = format!("q{n}_l{l}_b{batch}");
                g.bench_function(BenchmarkId::new("forward", &id), |b| {
                    b.iter(|| {
                        evaluate::z_expectations(
                            black_box(&circ),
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
                        evaluate::vjp_z(black_box(&circ), &p, &x, batch, &up, Parallelism::Serial)
                            .unwrap()
                    })
                });
                let slots = circ.n_params() + l * n;
                let work = slots * (1usize << n) * l * n * batch;
                if work <= 40_000_000 {
                    let obs = Observable::sum_z(n);
                    g.bench_function(BenchmarkId::new("parameter_shift", &id), |b| {
                        b.iter(|| {
                            evaluate::shift_gradient(black_box(&circ), &obs, &p, &x, batch, None)
                                .unwrap()
                        })
                    });
                }
            }
        }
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
