//! Environment throughput: single-thread steps per second of the default two-link arm under
//! uniform random actions, resetting (which rebuilds the rapier world) when an episode ends.
//! Target: at least 100,000 steps/s in release.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use qsac::rl::env::{ArmConfig, ArmEnv, Env};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

fn env_steps(c: &mut Criterion) {
    // criterion's HTML plots draw text through plotters; with the ab_glyph feature unified into
    // the build there is no system font, so register the shipped one or the report panics.
    qsac::plot::ensure_fonts();
    const STEPS: u64 = 1000;
    let mut group = c.benchmark_group("arm_env");
    group.throughput(Throughput::Elements(STEPS));
    group.bench_function("random_actions_2_links_1000_steps", |b| {
        let mut env = ArmEnv::new(ArmConfig::default(), 0).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut obs = env.reset(Some(0));
        b.iter(|| {
            for _ in 0..STEPS {
                let a = [
                    rng.random_range(-1.0f32..1.0),
                    rng.random_range(-1.0f32..1.0),
                ];
                let t = env.step_into(&a, &mut obs).unwrap();
                if t.done() {
                    env.reset_into(None, &mut obs).unwrap();
                }
            }
            black_box(&obs);
        })
    });
    group.throughput(Throughput::Elements(1));
    group.bench_function("reset", |b| {
        let mut env = ArmEnv::new(ArmConfig::default(), 0).unwrap();
        let mut obs = [0.0f32; 6];
        b.iter(|| env.reset_into(None, black_box(&mut obs)).unwrap())
    });
    group.finish();
}

criterion_group!(benches, env_steps);
criterion_main!(benches);
