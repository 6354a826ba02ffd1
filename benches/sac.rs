//! SAC costs: one full update (target, both critics, actor, polyak) at batch 256 for the
//! classical configs `sac.toml` (critics 8-64-64-1) and `sac_270k.toml` (critics
//! 8-256-256-1), and the throughput of training on the arm with one update per step.
//!
//! `cargo bench --bench sac`

use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use qsac::experiments::load_config;
use qsac::rl::env::{ArmEnv, Env};
use qsac::rl::replay::{Batch, ReplayBuffer};
use qsac::rl::train::Trainer;
use rand::{RngExt, SeedableRng};
use std::hint::black_box;

fn config(name: &str) -> qsac::rl::train::RunConfig {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("configs/{name}.toml"));
    load_config(&path).expect("shipped config")
}

fn bench_update(c: &mut Criterion) {
    qsac_autodiff::alloc::tune_malloc_for_tapes();
    let mut g = c.benchmark_group("sac_update_b256_f32");
    for name in ["sac", "sac_270k"] {
        let cfg = config(name);
        let env = ArmEnv::new(cfg.env.clone(), 0).expect("arm");
        let mut tr = Trainer::<ArmEnv>::new(cfg, env).expect("trainer");
        // A replay memory of random transitions in the observation box.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut rb = ReplayBuffer::new(10_000, 6, 2).unwrap();
        for _ in 0..10_000 {
            let o: Vec<f32> = (0..6).map(|_| rng.random_range(-1.0..1.0)).collect();
            let a: Vec<f32> = (0..2).map(|_| rng.random_range(-1.0..1.0)).collect();
            rb.push(&o, &a, rng.random_range(-2.0..0.0), &o, false)
                .unwrap();
        }
        let mut batch = Batch::<f32>::zeros(256, 6, 2);
        g.bench_function(name, |b| {
            b.iter(|| {
                rb.sample_into(&mut batch, &mut rng).unwrap();
                black_box(tr.sac.update(&batch, &mut rng).unwrap())
            })
        });
    }
    g.finish();
}

fn bench_training_steps(c: &mut Criterion) {
    let mut g = c.benchmark_group("sac_train_arm");
    g.sample_size(10);
    // Past the warm-up: each element is one env step plus one update at batch 256.
    let cfg = config("sac");
    let env = ArmEnv::new(cfg.env.clone(), 0).expect("arm");
    let mut tr = Trainer::<ArmEnv>::new(cfg, env).expect("trainer");
    while tr.total_steps < 1000 {
        tr.run_episode().unwrap();
    }
    g.throughput(criterion::Throughput::Elements(1));
    g.bench_function("sac_episode_per_step", |b| {
        b.iter_custom(|iters| {
            let mut steps = 0u64;
            let start = std::time::Instant::now();
            while steps < iters {
                let before = tr.total_steps;
                tr.run_episode().unwrap();
                steps += tr.total_steps - before;
            }
            // Time per env step (episodes overshoot `iters`; scale back).
            start.elapsed().mul_f64(iters as f64 / steps as f64)
        })
    });
    g.finish();
    let _ = tr.env.observation_space();
}

criterion_group! {
    name = benches;
    config = Criterion::default().without_plots();
    targets = bench_update, bench_training_steps
}
criterion_main!(benches);
