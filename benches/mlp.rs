//! Forward + backward of the paper's largest critic, 8 -> 256 -> 256 -> 1 (ReLU), batch 256,
//! f32: build a tape, bind the parameters, forward, MSE loss, backward. The PyTorch CPU twin
//! is `benches/compare/mlp_torch.py`.
//!
//! `cargo bench --bench mlp`

use criterion::{Criterion, criterion_group, criterion_main};
use qsac_autodiff::nn::{Activation, Mlp, Module};
use qsac_autodiff::{MatmulPar, Tape, Tensor};
use rand::{RngExt, SeedableRng};
use std::hint::black_box;

fn step(m: &Mlp<f32>, x: &Tensor<f32>, y: &Tensor<f32>, par: MatmulPar) -> f32 {
    let mut tape = Tape::new().with_matmul_par(par);
    let xv = tape.constant(x.clone());
    let yv = tape.constant(y.clone());
    let pred = m.forward(&mut tape, xv);
    let loss = tape.mse(pred, yv);
    let g = tape.backward(loss).expect("scalar loss");
    let w0 = m.layers()[0].weight;
    g.param(m.params(), w0).expect("bound").data()[0]
}

fn bench_mlp(c: &mut Criterion) {
    // As the qsac binary does at startup (see qsac_autodiff::alloc); without it glibc returns
    // each step's buffers to the kernel and page-faults them back (about 30% here).
    let tuned = qsac_autodiff::alloc::tune_malloc_for_tapes();
    eprintln!("malloc tuned for tapes: {tuned}");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let m = Mlp::<f32>::new(
        &[8, 256, 256, 1],
        Activation::Relu,
        Activation::Identity,
        &mut rng,
    )
    .expect("valid sizes");
    let x = Tensor::from_fn(256, 8, |_, _| rng.random_range(-1.0f32..1.0));
    let y = Tensor::from_fn(256, 1, |_, _| rng.random_range(-1.0f32..1.0));
    let mut g = c.benchmark_group("mlp_8_256_256_1_b256_f32");
    for (name, par) in [
        ("fwd_bwd_seq", MatmulPar::Seq),
        ("fwd_bwd_rayon2", MatmulPar::Rayon(2)),
        ("fwd_bwd_auto", MatmulPar::Auto),
    ] {
        g.bench_function(name, |b| b.iter(|| black_box(step(&m, &x, &y, par))));
    }
    g.bench_function("infer_no_grad", |b| b.iter(|| black_box(m.infer(&x))));
    g.finish();
}

criterion_group! {
    name = benches;
    // No plots: plotters here has no system fonts (see NOTES-crates).
    config = Criterion::default().without_plots();
    targets = bench_mlp
}
criterion_main!(benches);
