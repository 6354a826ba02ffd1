//! Hybrid-model benchmarks at batch 256, f32, serial kernels (the machine's cores are shared,
//! so thread counts would only add noise; results are bit-identical either way):
//!
//! - `critic`: forward + backward of the paper's hybrid critic, 8 -> dense 8 -> VQC
//!   (re-uploading, 8 qubits x 20 layers, trainable input scaling) -> dense 8 relu -> dense 1;
//! - `actor`: the full-QSAC actor, 6 -> VQC (6 qubits x 5 layers) -> dense 8 relu -> heads
//!   [2, 2] (mean and log-std of the 2 joint actions; the hidden layer of 8 follows the
//!   paper's hybrid critic, since its actor table gives the VQC and the heads only);
//! - `vqc_tape` vs `vqc_adjoint`: the critic's circuit alone, recorded gate by gate on the
//!   tape with `<Z>` readout and backward, against `qsac_circuits::evaluate::vjp_z` (the
//!   standalone forward + adjoint sweep) on the same circuit, batch and upstream weights.
//!   Their ratio is the tape's overhead.
//!
//! Before the timings it prints the tape's peak bytes of a critic forward + backward at 2 and
//! 20 layers (8 qubits, batch 256). Run: `cargo bench --bench hybrid`.

use criterion::{Criterion, criterion_group, criterion_main};
use qsac::models::{Model, Vqc};
use qsac_autodiff::nn::{Activation, Module};
use qsac_autodiff::{Tape, Tensor};
use qsac_circuits::{Parallelism, evaluate, ir::templates, tape::ops as tape_ops};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;
use std::time::Duration;

const BATCH: usize = 256;
const PAR: Parallelism = Parallelism::Serial;

fn uniform(rows: usize, cols: usize, seed: u64) -> Tensor<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    Tensor::from_fn(rows, cols, |_, _| rng.random_range(-1.0..1.0))
}

fn critic(layers: usize) -> Model<f32> {
    Model::builder(8)
        .dense(8, Activation::Identity)
        .vqc(Vqc::reuploading(8, layers))
        .dense(8, Activation::Relu)
        .dense(1, Activation::Identity)
        .build(&mut ChaCha8Rng::seed_from_u64(0))
        .expect("valid critic")
        .with_parallelism(PAR)
}

fn actor() -> Model<f32> {
    Model::builder(6)
        .vqc(Vqc::reuploading(6, 5))
        .dense(8, Activation::Relu)
        .heads(&[2, 2])
        .build(&mut ChaCha8Rng::seed_from_u64(0))
        .expect("valid actor")
        .with_parallelism(PAR)
}

/// One forward + backward of `mean(model(x))`; returns the tape's peak bytes.
fn step(m: &Model<f32>, x: &Tensor<f32>) -> usize {
    let mut tape = Tape::new();
    let xv = tape.leaf_with_grad(x.clone());
    let y = m.forward(&mut tape, xv);
    let l = tape.mean(y);
    let g = tape.backward(l).expect("scalar loss");
    black_box(&g);
    tape.stats().peak_bytes
}

fn all(c: &mut Criterion) {
    let xc = uniform(BATCH, 8, 1);
    for layers in [2, 20] {
        let peak = step(&critic(layers), &xc);
        eprintln!(
            "critic peak bytes, 8 qubits x {layers} layers, batch {BATCH}: {peak} ({:.2} MiB; one state {} KiB)",
            peak as f64 / (1 << 20) as f64,
            2 * 256 * BATCH * 4 / 1024
        );
    }
    let mut g = c.benchmark_group("hybrid");
    let m = critic(20);
    g.bench_function("critic_8q_20l_fwd_bwd_b256_f32", |b| {
        b.iter(|| step(&m, &xc))
    });
    let a = actor();
    let xa = uniform(BATCH, 6, 2);
    g.bench_function("actor_6q_5l_fwd_bwd_b256_f32", |b| b.iter(|| step(&a, &xa)));

    let circ = templates::reuploading(8, 20);
    let params: Vec<f32> = (0..circ.n_params())
        .map(|k| (k as f32 * 0.37) % std::f32::consts::TAU)
        .collect();
    let inputs = uniform(BATCH, 8, 3);
    let up = uniform(BATCH, 8, 4);
    g.bench_function("vqc_tape_8q_20l_b256_f32", |b| {
        b.iter(|| {
            let mut tape = Tape::<f32>::new();
            let p = tape.leaf_with_grad(Tensor::from_vec(1, params.len(), params.clone()).unwrap());
            let x = tape.leaf_with_grad(inputs.clone());
            let s0 = tape_ops::zero_state(&mut tape, 8, BATCH).unwrap();
            let s = tape_ops::circuit(&mut tape, &circ, s0, Some(p), Some(x), PAR).unwrap();
            let z = tape_ops::expect_z(&mut tape, s).unwrap();
            let u = tape.constant(up.clone());
            let zu = tape.mul(z, u);
            let l = tape.sum(zu);
            black_box(tape.backward(l).unwrap())
        })
    });
    g.bench_function("vqc_adjoint_8q_20l_b256_f32", |b| {
        b.iter(|| {
            black_box(
                evaluate::vjp_z(&circ, &params, inputs.data(), BATCH, up.data(), PAR).unwrap(),
            )
        })
    });
    g.finish();
}

criterion_group! {
    name = benches;
    // Plots need system fonts (plotters); short runs: each iteration is tens of ms.
    config = Criterion::default()
        .without_plots()
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(4));
    targets = all
}
criterion_main!(benches);
