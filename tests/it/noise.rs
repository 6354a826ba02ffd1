//! Hybrid models under exact noise: a noisy VQC layer (density-matrix backend on the tape)
//! trains with Adam, its gradient matches finite differences (parameters and model input), a
//! zero noise model gives the noiseless model's numbers, and `[noise]` in a spec's VQC layer
//! parses, builds, and leaves specs without it serialised as before.

use qsac::models::{LayerSpec, Model, ModelError, ModelSpec, Vqc};
use qsac_autodiff::gradcheck::uniform_tensor;
use qsac_autodiff::nn::{Activation, Module};
use qsac_autodiff::{Tape, Tensor};
use qsac_circuits::{NoiseModel, Parallelism};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::hybrid::{adam_mse_losses, weighted};

fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

fn noise() -> NoiseModel {
    NoiseModel {
        depolarizing: 0.02,
        depolarizing2: 0.04,
        amplitude_damping: 0.01,
        phase_damping: 0.01,
        readout_p01: 0.02,
        readout_p10: 0.03,
    }
}

fn noisy_hybrid(seed: u64) -> Model<f64> {
    Model::<f64>::builder(3)
        .dense(3, Activation::Tanh)
        .vqc(Vqc::reuploading(3, 2).noise(noise()))
        .dense(1, Activation::Identity)
        .build(&mut rng(seed))
        .unwrap()
        .with_parallelism(Parallelism::Serial)
}

#[test]
fn a_noisy_hybrid_model_trains_with_adam() {
    // y = sin(x0) x1 / 2 on 16 seeded points; the loss must fall by half in 40 steps.
    let x = uniform_tensor(16, 3, -1.0, 1.0, 31);
    let y = Tensor::from_fn(16, 1, |r, _| x.get(r, 0).sin() * x.get(r, 1) / 2.0);
    let mut m = noisy_hybrid(2);
    let losses = adam_mse_losses(&mut m, &x, &y, 0.05, 40);
    let (first, last) = (losses[0], *losses.last().unwrap());
    eprintln!("noisy hybrid fit: loss {first} -> {last}");
    assert!(last < 0.5 * first, "loss {first} -> {last}");
}

#[test]
fn the_noisy_models_gradient_matches_finite_differences() {
    let m = noisy_hybrid(5);
    let x = uniform_tensor(3, 3, -1.5, 1.5, 6);
    let w = uniform_tensor(3, 1, -1.0, 1.0, 7);
    let mut tape = Tape::new();
    let xv = tape.leaf_with_grad(x.clone());
    let y = m.forward(&mut tape, xv);
    let wv = tape.constant(w.clone());
    let yw = tape.mul(y, wv);
    let l = tape.sum(yw);
    let grads = tape.backward(l).unwrap();
    let gp: Vec<Tensor<f64>> = m
        .params()
        .ids()
        .map(|id| grads.param(m.params(), id).unwrap().clone())
        .collect();
    let eps = 1e-6;
    let rel = |a: f64, n: f64| (a - n).abs() / 1f64.max(a.abs()).max(n.abs());
    let mut checked = 0;
    for (k, id) in m.params().ids().enumerate() {
        for j in 0..m.params().get(id).len() {
            let mut mp = m.clone();
            let v = mp.params().get(id).data()[j];
            mp.params_mut().get_mut(id).data_mut()[j] = v + eps;
            let lp = weighted(&mp, &x, &w);
            mp.params_mut().get_mut(id).data_mut()[j] = v - eps;
            let lm = weighted(&mp, &x, &w);
            let numeric = (lp - lm) / (2.0 * eps);
            let analytic = gp[k].data()[j];
            assert!(
                rel(analytic, numeric) < 1e-6,
                "{} [{j}]: {analytic} vs {numeric}",
                m.params().name(id)
            );
            checked += 1;
        }
    }
    let gx = grads.tensor(xv).unwrap();
    for j in 0..x.len() {
        let mut xp = x.clone();
        xp.data_mut()[j] = x.data()[j] + eps;
        let lp = weighted(&m, &xp, &w);
        xp.data_mut()[j] = x.data()[j] - eps;
        let lm = weighted(&m, &xp, &w);
        let numeric = (lp - lm) / (2.0 * eps);
        assert!(rel(gx.data()[j], numeric) < 1e-6, "input [{j}]");
        checked += 1;
    }
    // dense 3x3+3, vqc 3*3 + 2*3 rotations + 2*3 scalings, dense 3+1, and 9 inputs.
    assert_eq!(checked, 12 + 21 + 4 + 9);
}

#[test]
fn a_zero_noise_model_gives_the_noiseless_numbers() {
    let build = |noise: Option<NoiseModel>| {
        let mut v = Vqc::reuploading(3, 3);
        v.noise = noise;
        Model::<f64>::builder(3)
            .vqc(v)
            .dense(2, Activation::Identity)
            .build(&mut rng(9))
            .unwrap()
    };
    let x = uniform_tensor(4, 3, -1.0, 1.0, 10);
    let clean = build(None).infer(&x).unwrap();
    let zero = build(Some(NoiseModel::default())).infer(&x).unwrap();
    assert!(clean.max_abs_diff(&zero) < 1e-12);
    let noisy = build(Some(noise())).infer(&x).unwrap();
    assert!(
        clean.max_abs_diff(&noisy) > 1e-3,
        "the noise changes the outputs"
    );
}

#[test]
fn noise_in_a_spec_parses_builds_and_stays_out_of_noiseless_specs() {
    let text = r#"
        input = 3
        layers = [
          { vqc = { qubits = 3, layers = 2, noise = { depolarizing = 0.01, readout_p01 = 0.02 } } },
          { dense = { units = 1 } },
        ]
    "#;
    let spec: ModelSpec = toml::from_str(text).unwrap();
    match &spec.layers[0] {
        LayerSpec::Vqc(v) => assert_eq!(
            v.noise,
            Some(NoiseModel {
                depolarizing: 0.01,
                readout_p01: 0.02,
                ..NoiseModel::default()
            })
        ),
        other => panic!("expected a vqc layer, got {other:?}"),
    }
    let m = spec.build::<f32>(&mut rng(0)).unwrap();
    assert!(m.summary().contains("noisy ("), "{}", m.summary());
    let bad = text.replace("readout_p01", "readout_p2");
    let err = toml::from_str::<ModelSpec>(&bad).unwrap_err();
    assert!(err.to_string().contains("readout_p2"), "{err}");
    let out_of_range = text.replace("0.01", "1.5");
    let spec: ModelSpec = toml::from_str(&out_of_range).unwrap();
    let e = spec.build::<f32>(&mut rng(0)).unwrap_err();
    assert!(matches!(e, ModelError::Noise { layer: 0, .. }), "{e}");
    assert_eq!(
        e.to_string(),
        "layer 0 (vqc): noise: depolarizing = 1.5 is not a probability in [0, 1]"
    );
    // A spec without noise serialises without the key (configs' fingerprints stay put).
    let plain: ModelSpec =
        toml::from_str(&text.replace(", noise = { depolarizing = 0.01, readout_p01 = 0.02 }", ""))
            .unwrap();
    assert!(!serde_json::to_string(&plain).unwrap().contains("noise"));
}

/// `qsac eval --noise`: a trained quantum actor evaluated under noise (zero noise gives the
/// noiseless returns up to the backends' rounding; real noise changes them), and a classical
/// actor or a bad spec refused with exit 2.
#[test]
fn eval_puts_noise_on_a_trained_quantum_actor() {
    let dir = std::env::temp_dir().join(format!("qsac-eval-noise-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let configs = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
    let qsac = |args: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_qsac"))
            .args(args)
            .output()
            .unwrap()
    };
    let train = |config: &str, out: &std::path::Path| {
        let cfg = configs.join(config);
        let o = qsac(&[
            "train",
            "--quiet",
            "--config",
            cfg.to_str().unwrap(),
            "--episodes",
            "1",
            "--benchmark-episodes",
            "20",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        out.join("checkpoint.qsac")
    };
    let quantum = train("qsac_actor.toml", &dir.join("q"));
    let classical = train("sac.toml", &dir.join("c"));
    let eval = |ckpt: &std::path::Path, noise: Option<&str>| {
        let hist = dir.join("h.png");
        let mut args = vec![
            "eval",
            "--json",
            "--episodes",
            "3",
            "--checkpoint",
            ckpt.to_str().unwrap(),
            "--histogram",
            hist.to_str().unwrap(),
        ];
        if let Some(n) = noise {
            args.extend(["--noise", n]);
        }
        qsac(&args)
    };
    let returns = |o: std::process::Output| -> Vec<f64> {
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        ["mean", "min", "max"]
            .iter()
            .map(|k| v["return"][k].as_f64().unwrap())
            .collect()
    };
    let clean = returns(eval(&quantum, None));
    let zero = returns(eval(&quantum, Some("depolarizing=0")));
    let noisy = returns(eval(&quantum, Some("depolarizing=0.3,readout=0.2")));
    for (a, b) in clean.iter().zip(&zero) {
        assert!(
            (a - b).abs() < 1e-2 * (1.0 + a.abs()),
            "{clean:?} vs {zero:?}"
        );
    }
    assert_ne!(clean, noisy, "strong noise left every return unchanged");
    let o = eval(&classical, Some("depolarizing=0.01"));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("has no quantum layer"), "{err}");
    let o = eval(&quantum, Some("depolarizing=2"));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("depolarizing = 2 is not a probability"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `qsac robustness` on a committed campaign policy file: one CSV row per strength and shot
/// count, the exact strength-0 row equal to `qsac eval` of the same file, the figure written; a bad sweep
/// exits 2 before anything is written.
#[test]
fn robustness_sweeps_a_committed_policy_file() {
    let dir = std::env::temp_dir().join(format!("qsac-robustness-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let policy = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("results/campaigns/paper/qsac_actor/seed0/policy.qsacp");
    let policy_arg = format!("qa={}", policy.display());
    let qsac = |args: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_qsac"))
            .args(args)
            .output()
            .unwrap()
    };
    let stem = dir.join("sweep");
    let o = qsac(&[
        "robustness",
        "--policy",
        &policy_arg,
        "--noise",
        "depolarizing,depolarizing2",
        "--strengths",
        "0,0.3",
        "--shots",
        "0,50",
        "--episodes",
        "2",
        "--out",
        stem.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(stem.with_extension("csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(rows.len(), 4, "{csv}");
    let at = |r: &Vec<&str>| (r[2].to_string(), r[3].to_string());
    let grid: Vec<(String, String)> = rows.iter().map(at).collect();
    let want = [("0", "exact"), ("0", "50"), ("0.3", "exact"), ("0.3", "50")];
    assert_eq!(
        grid,
        want.map(|(a, b)| (a.to_string(), b.to_string())),
        "{csv}"
    );
    assert_eq!(
        (rows[0][0], rows[0][1], rows[0][2]),
        ("qa", "depolarizing+depolarizing2", "0")
    );
    for ext in ["png", "svg"] {
        assert!(stem.with_extension(ext).is_file(), "no {ext}");
    }
    let hist = dir.join("h.png");
    let o = qsac(&[
        "eval",
        "--json",
        "--episodes",
        "2",
        "--checkpoint",
        policy.to_str().unwrap(),
        "--histogram",
        hist.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let mean = |r: &Vec<&str>| -> f64 { r[6].parse().unwrap() };
    let clean = mean(&rows[0]);
    assert_eq!(clean, v["return"]["mean"].as_f64().unwrap());
    assert_ne!(
        clean,
        mean(&rows[2]),
        "strong noise left the mean return unchanged"
    );
    assert_ne!(
        clean,
        mean(&rows[1]),
        "50 shots left the mean return unchanged"
    );

    let bad = dir.join("bad");
    let o = qsac(&[
        "robustness",
        "--policy",
        &policy_arg,
        "--noise",
        "depolarizing",
        "--strengths",
        "0,1.5",
        "--out",
        bad.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("1.5"), "{err}");
    assert!(!bad.with_extension("csv").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}
