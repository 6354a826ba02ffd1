//! Sampled hybrid layers (`shots`, `trajectories` in a VQC spec): a few Adam steps are
//! bit-identical for the same seed and differ for another; the sampled gradient is within a
//! stated statistical bound of the exact one; the spec fields parse, and stay out of specs
//! without them; `qsac eval --shots / --trajectories` reads a trained actor sampled, seeded,
//! with exit-2 errors for the combinations that make no sense.

use qsac::models::{Model, ModelSpec, Vqc};
use qsac_autodiff::gradcheck::uniform_tensor;
use qsac_autodiff::nn::{Activation, Module};
use qsac_autodiff::optim::{Adam, AdamConfig};
use qsac_autodiff::{Tape, Tensor};
use qsac_circuits::{NoiseModel, Parallelism};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn noise() -> NoiseModel {
    NoiseModel {
        depolarizing: 0.02,
        depolarizing2: 0.04,
        amplitude_damping: 0.05,
        readout_p01: 0.02,
        readout_p10: 0.03,
        ..NoiseModel::default()
    }
}

fn hybrid(vqc: Vqc, seed: u64) -> Model<f64> {
    Model::<f64>::builder(3)
        .dense(3, Activation::Tanh)
        .vqc(vqc)
        .dense(1, Activation::Identity)
        .build(&mut ChaCha8Rng::seed_from_u64(seed))
        .unwrap()
        .with_parallelism(Parallelism::Serial)
}

/// Every parameter after `steps` Adam steps on a small regression.
fn train(mut m: Model<f64>, steps: usize) -> Vec<f64> {
    let x = uniform_tensor(8, 3, -1.0, 1.0, 31);
    let y = Tensor::from_fn(8, 1, |r, _| x.get(r, 0).sin() * x.get(r, 1) / 2.0);
    let mut adam = Adam::new(m.params(), AdamConfig::default());
    for _ in 0..steps {
        let mut tape = Tape::new();
        let (xv, yv) = (tape.constant(x.clone()), tape.constant(y.clone()));
        let p = m.forward(&mut tape, xv);
        let l = tape.mse(p, yv);
        let g = tape.backward(l).unwrap();
        adam.step(m.params_mut(), &g);
    }
    m.params()
        .iter()
        .flat_map(|(_, _, t)| t.data().to_vec())
        .collect()
}

#[test]
fn sampled_training_is_bit_identical_for_a_seed() {
    for vqc in [
        Vqc::reuploading(3, 2).shots(64),
        Vqc::reuploading(3, 2).noise(noise()).shots(64),
        Vqc::reuploading(3, 2).noise(noise()).trajectories(8),
    ] {
        let a = train(hybrid(vqc.clone(), 1), 3);
        assert_eq!(a, train(hybrid(vqc.clone(), 1), 3), "{vqc:?}");
        assert_ne!(a, train(hybrid(vqc.clone(), 2), 3), "{vqc:?}");
        // And the sampled run is not the exact one.
        let mut exact = vqc.clone();
        (exact.shots, exact.trajectories) = (None, None);
        assert_ne!(a, train(hybrid(exact, 1), 3), "{vqc:?}");
    }
}

#[test]
fn the_sampled_gradient_is_within_its_bound_of_the_exact_one() {
    // A model that is one VQC layer (no input scaling), loss Σ w ⊙ <Z>. Each circuit angle
    // sits in one RX/RY/RZ slot: d = ½ (f(+π/2) - f(-π/2)) with f = Σ_b Σ_q w_bq ẑ_bq, and a
    // ±1 mean over S shots (or a mean over N trajectories of values in [-1, 1]) has variance
    // at most 1/S per qubit, so sd(d) <= ½ √(2 Σ_b (Σ_q |w_bq|)² / S). Bound: 5 of those.
    let x = uniform_tensor(4, 3, -1.0, 1.0, 5);
    let w = uniform_tensor(4, 3, -1.0, 1.0, 6);
    let theta_grad = |vqc: Vqc| {
        let mut vqc = vqc;
        vqc.input_scaling = false;
        let m = Model::<f64>::builder(3)
            .vqc(vqc)
            .build(&mut ChaCha8Rng::seed_from_u64(3))
            .unwrap();
        let mut tape = Tape::new();
        let xv = tape.constant(x.clone());
        let y = m.forward(&mut tape, xv);
        let wv = tape.constant(w.clone());
        let yw = tape.mul(y, wv);
        let l = tape.sum(yw);
        let g = tape.backward(l).unwrap();
        let id = m.params().ids().next().unwrap();
        assert!(m.params().name(id).ends_with("theta"));
        g.param(m.params(), id).unwrap().data().to_vec()
    };
    let sum_sq: f64 = (0..4)
        .map(|b| (0..3).map(|q| w.get(b, q).abs()).sum::<f64>().powi(2))
        .sum();
    let n = 4000.0;
    let bound = 5.0 * 0.5 * (2.0 * sum_sq / n).sqrt();
    for (sampled, exact) in [
        (Vqc::reuploading(3, 2).shots(4000), Vqc::reuploading(3, 2)),
        (
            Vqc::reuploading(3, 2).noise(noise()).shots(4000),
            Vqc::reuploading(3, 2).noise(noise()),
        ),
        (
            Vqc::reuploading(3, 2).noise(noise()).trajectories(4000),
            Vqc::reuploading(3, 2).noise(noise()),
        ),
    ] {
        let (gs, ge) = (theta_grad(sampled.clone()), theta_grad(exact));
        let worst = gs
            .iter()
            .zip(&ge)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        eprintln!("{sampled:?}: max |sampled - exact| = {worst:.4} (bound {bound:.4})");
        assert!(worst < bound, "{sampled:?}: {worst} >= {bound}");
        assert!(worst > 0.0, "{sampled:?}: the sampled gradient is exact?");
    }
}

#[test]
fn shots_and_trajectories_in_a_spec_parse_check_and_stay_out_of_exact_specs() {
    let text = r#"
        input = 3
        layers = [{ vqc = { qubits = 3, layers = 2, shots = 1000, noise = { depolarizing = 0.01 } } }]
    "#;
    let spec: ModelSpec = toml::from_str(text).unwrap();
    let m = spec
        .build::<f64>(&mut ChaCha8Rng::seed_from_u64(0))
        .unwrap();
    assert!(m.summary().contains("1000 shots"), "{}", m.summary());
    let json = serde_json::to_string(&spec).unwrap();
    assert!(json.contains("\"shots\":1000"));
    let exact: ModelSpec =
        toml::from_str("input = 3\nlayers = [{ vqc = { qubits = 3, layers = 2 } }]").unwrap();
    let json = serde_json::to_string(&exact).unwrap();
    assert!(
        !json.contains("shots") && !json.contains("trajectories"),
        "{json}"
    );
    let err = |text: &str| {
        let spec: ModelSpec = toml::from_str(text).unwrap();
        spec.build::<f64>(&mut ChaCha8Rng::seed_from_u64(0))
            .unwrap_err()
            .to_string()
    };
    let layer = |fields: &str| {
        format!("input = 3\nlayers = [{{ vqc = {{ qubits = 3, layers = 1, {fields} }} }}]")
    };
    assert!(err(&layer("shots = 0")).contains("shots must be at least 1"));
    assert!(err(&layer("trajectories = 5")).contains("trajectories need a noise model"));
    assert!(
        err(&layer(
            "shots = 5, trajectories = 5, noise = { depolarizing = 0.1 }"
        ))
        .contains("give one")
    );
}

#[test]
fn eval_reads_a_trained_actor_with_shots_and_trajectories() {
    let dir = std::env::temp_dir().join(format!("qsac-eval-sampled-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let configs = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
    let qsac = |args: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_qsac"))
            .args(args)
            .output()
            .unwrap()
    };
    let out = dir.join("q");
    let cfg = configs.join("qsac_actor.toml");
    let o = qsac(&[
        "train",
        "--quiet",
        "--config",
        cfg.to_str().unwrap(),
        "--episodes",
        "1",
        "--benchmark-episodes",
        "5",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let ckpt = out.join("checkpoint.qsac");
    let hist = dir.join("h.png");
    let eval = |extra: &[&str]| {
        let mut args = vec![
            "eval",
            "--json",
            "--episodes",
            "2",
            "--checkpoint",
            ckpt.to_str().unwrap(),
            "--histogram",
            hist.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        qsac(&args)
    };
    let report = |o: std::process::Output| -> serde_json::Value {
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let noisy_shots = ["--noise", "depolarizing=0.01", "--shots", "1000"];
    let a = report(eval(&noisy_shots));
    assert_eq!(
        a,
        report(eval(&noisy_shots)),
        "same checkpoint, same samples"
    );
    let clean_shots = report(eval(&["--shots", "1000"]));
    let traj = report(eval(&[
        "--noise",
        "depolarizing=0.01",
        "--trajectories",
        "20",
    ]));
    for r in [&a, &clean_shots, &traj] {
        assert!(r["return"]["mean"].as_f64().unwrap().is_finite());
    }
    let fails = |extra: &[&str], want: &str| {
        let o = eval(extra);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {err}");
        assert!(err.contains(want), "{extra:?}: {err}");
    };
    fails(&["--trajectories", "10"], "--trajectories needs --noise");
    fails(&["--shots", "0"], "--shots must be at least 1");
    fails(
        &[
            "--noise",
            "depolarizing=0.01",
            "--shots",
            "5",
            "--trajectories",
            "5",
        ],
        "give one",
    );
}
