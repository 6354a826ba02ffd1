//! Amplitude-encoded VQC layers end to end: the layer's output against the reference simulator
//! started from `x / ‖x‖`, fused vs per-gate paths, finite differences of a whole model
//! (parameters and input, noiseless and noisy), a small regression fit, spec parsing, save and
//! load, build errors, and the parameter count `qsac models --config` prints.

use qsac::models::{Encoding, LayerSpec, Model, ModelError, ModelSpec, Vqc, VqcTemplate};
use qsac_autodiff::gradcheck::uniform_tensor;
use qsac_autodiff::nn::{Activation, Module};
use qsac_autodiff::{StateBatch, Tensor};
use qsac_circuits::engines::reference::simulate;
use qsac_circuits::{Circuit, Gate, NoiseModel, Parallelism, ir::observable, ir::templates};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::process::Command;

use crate::hybrid::{adam_mse_losses, loss_and_grads, weighted};

fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// A fresh scratch directory of this test process.
fn scratch(tag: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("qsac-amplitude-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn amplitude(qubits: usize, layers: usize) -> Vqc {
    Vqc::reuploading(qubits, layers).encoding(Encoding::Amplitude)
}

/// `Σ w ⊙ model(x)` and its gradients (per parameter tensor, and w.r.t. `x`).
/// Central differences of `Σ w ⊙ model(x)` against the tape, every parameter and input
/// scalar; returns how many were checked.
fn check_finite_differences(m: &Model<f64>, x: &Tensor<f64>, w: &Tensor<f64>) -> usize {
    let (_, gp, gx) = loss_and_grads(m, x, w);
    let eps = 1e-6;
    let rel = |a: f64, n: f64| (a - n).abs() / 1f64.max(a.abs()).max(n.abs());
    let mut checked = 0;
    for (k, id) in m.params().ids().enumerate() {
        for j in 0..m.params().get(id).len() {
            let mut mp = m.clone();
            let v = mp.params().get(id).data()[j];
            mp.params_mut().get_mut(id).data_mut()[j] = v + eps;
            let lp = weighted(&mp, x, w);
            mp.params_mut().get_mut(id).data_mut()[j] = v - eps;
            let lm = weighted(&mp, x, w);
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
    for j in 0..x.len() {
        let mut xp = x.clone();
        xp.data_mut()[j] = x.data()[j] + eps;
        let lp = weighted(m, &xp, w);
        xp.data_mut()[j] = x.data()[j] - eps;
        let lm = weighted(m, &xp, w);
        let numeric = (lp - lm) / (2.0 * eps);
        let analytic = gx.data()[j];
        assert!(
            rel(analytic, numeric) < 1e-6,
            "input [{j}]: {analytic} vs {numeric}"
        );
        checked += 1;
    }
    checked
}

#[test]
fn the_layer_is_the_trainable_circuit_run_from_the_normalised_input() {
    // An independent oracle: the reference simulator started from x / ‖x‖ (padded), running
    // the re-uploading template without its encoding gates, with the model's own angles.
    let (m, n, layers) = (5, 3, 2);
    let model = Model::<f64>::builder(m)
        .vqc(amplitude(n, layers).input_scaling(false))
        .build(&mut rng(3))
        .unwrap();
    let theta = model
        .params()
        .get(model.params().id("layer0.theta").unwrap());
    let full = templates::reuploading(n, layers);
    let mut trainable = Circuit::new(n).unwrap();
    for op in full.ops().iter().filter(|op| !op.is_per_sample()) {
        trainable.push(op.gate, &op.wires, &op.angles).unwrap();
    }
    assert_eq!(theta.len(), trainable.n_params());
    let mut x = uniform_tensor(4, m, -2.0, 2.0, 9);
    // One sample with zeros, one one-hot.
    for j in [1, 3] {
        x.data_mut()[j] = 0.0;
    }
    for j in 0..m {
        x.data_mut()[3 * m + j] = f64::from(j == 2);
    }
    let y = model.infer(&x).unwrap();
    let batch = x.rows();
    let mut s = StateBatch::<f64>::zero_state(n, batch);
    s.re.fill(0.0);
    for b in 0..batch {
        let row = &x.data()[b * m..(b + 1) * m];
        let norm = row.iter().map(|v| v * v).sum::<f64>().sqrt();
        for (i, v) in row.iter().enumerate() {
            s.re[i * batch + b] = v / norm;
        }
    }
    simulate::forward_from(&trainable, &mut s, theta.data(), &[], Parallelism::Serial).unwrap();
    let z = observable::expect_z(&s);
    for (a, b) in y.data().iter().zip(&z) {
        assert!((a - b).abs() < 1e-12, "{a} vs {b}");
    }
}

#[test]
fn fused_per_gate_and_zero_noise_paths_agree() {
    let specs = [
        amplitude(3, 2),
        amplitude(3, 3).input_scaling(false),
        Vqc::strongly_entangling(4, 2).encoding(Encoding::Amplitude),
    ];
    for (k, vqc) in specs.into_iter().enumerate() {
        let fused = Model::<f64>::builder(6)
            .vqc(vqc.clone())
            .dense(2, Activation::Identity)
            .build(&mut rng(20 + k as u64))
            .unwrap();
        let per_gate = fused
            .clone()
            .with_gate_path(qsac::models::GatePath::PerGate);
        let x = uniform_tensor(4, 6, -1.0, 1.0, 30 + k as u64);
        let w = uniform_tensor(4, 2, -1.0, 1.0, 40);
        let (l1, g1, dx1) = loss_and_grads(&fused, &x, &w);
        let (l2, g2, dx2) = loss_and_grads(&per_gate, &x, &w);
        assert!((l1 - l2).abs() < 1e-12, "spec {k}: {l1} vs {l2}");
        for (a, b) in g1.iter().zip(&g2) {
            assert!(a.max_abs_diff(b) < 1e-10, "spec {k}: parameter gradients");
        }
        assert!(dx1.max_abs_diff(&dx2) < 1e-10, "spec {k}: input gradients");
        // The density-matrix backend with no noise gives the same numbers.
        let mut noisy = ModelSpec {
            input: 6,
            layers: vec![
                LayerSpec::Vqc(vqc.noise(NoiseModel::default())),
                LayerSpec::Dense {
                    units: 2,
                    activation: Activation::Identity,
                },
            ],
        }
        .build::<f64>(&mut rng(0))
        .unwrap();
        noisy.params_mut().copy_from(fused.params()).unwrap();
        let (l3, _, dx3) = loss_and_grads(&noisy, &x, &w);
        assert!(
            (l1 - l3).abs() < 1e-10,
            "spec {k}: noiseless {l1}, density {l3}"
        );
        assert!(
            dx1.max_abs_diff(&dx3) < 1e-10,
            "spec {k}: density input gradients"
        );
    }
}

#[test]
fn finite_differences_of_amplitude_models_noiseless_and_noisy() {
    // A VQC first (the actor's shape: gradient w.r.t. the raw input through the tree angles and
    // the scaling), then one after a dense layer, then under noise.
    let x = uniform_tensor(3, 5, -1.5, 1.5, 51);
    let w = uniform_tensor(3, 2, -1.0, 1.0, 52);
    let first = Model::<f64>::builder(5)
        .vqc(amplitude(3, 2))
        .dense(2, Activation::Identity)
        .build(&mut rng(5))
        .unwrap();
    // (3*3 + 2*3) rotations + 5 scalings + 3*2+2, and 15 inputs.
    assert_eq!(check_finite_differences(&first, &x, &w), 15 + 5 + 8 + 15);
    let inner = Model::<f64>::builder(5)
        .dense(4, Activation::Tanh)
        .vqc(amplitude(2, 2))
        .dense(2, Activation::Identity)
        .build(&mut rng(6))
        .unwrap();
    check_finite_differences(&inner, &x, &w);
    let noise = NoiseModel {
        depolarizing: 0.02,
        depolarizing2: 0.04,
        amplitude_damping: 0.01,
        phase_damping: 0.01,
        readout_p01: 0.02,
        readout_p10: 0.03,
    };
    let noisy = Model::<f64>::builder(5)
        .vqc(amplitude(3, 2).noise(noise))
        .dense(2, Activation::Identity)
        .build(&mut rng(7))
        .unwrap()
        .with_parallelism(Parallelism::Serial);
    check_finite_differences(&noisy, &x, &w);
}

#[test]
fn an_amplitude_model_without_dense_input_layers_fits_a_small_regression() {
    // y = (x0 - x1 + x2 x3) / (2 ‖x‖) on 24 seeded points of [-1, 1]^4: a function of the
    // direction of x, which is what amplitude encoding sees. 2 qubits x 3 layers, then 2 -> 1.
    let x = uniform_tensor(24, 4, -1.0, 1.0, 61).cast::<f32>();
    let y = Tensor::from_fn(24, 1, |r, _| {
        let v: Vec<f32> = (0..4).map(|c| x.get(r, c)).collect();
        let norm = v.iter().map(|a| a * a).sum::<f32>().sqrt();
        (v[0] - v[1] + v[2] * v[3]) / (2.0 * norm)
    });
    let mut m = Model::<f32>::builder(4)
        .vqc(amplitude(2, 3))
        .dense(1, Activation::Identity)
        .build(&mut rng(1))
        .unwrap()
        .with_parallelism(Parallelism::Serial);
    let losses = adam_mse_losses(&mut m, &x, &y, 0.03, 150);
    let (first, last) = (losses[0], *losses.last().unwrap());
    eprintln!("amplitude fit: loss {first} -> {last} ({}x)", first / last);
    assert!(last < 0.3 * first, "loss {first} -> {last}");
}

#[test]
fn specs_parse_save_load_and_bad_specs_name_the_layer() {
    let text = r#"
        input = 6
        layers = [
          { vqc = { qubits = 3, layers = 2, encoding = "amplitude" } },
          { dense = { units = 4 } },
        ]
    "#;
    let spec: ModelSpec = toml::from_str(text).unwrap();
    let LayerSpec::Vqc(v) = &spec.layers[0] else {
        panic!("a vqc layer")
    };
    assert_eq!(v.encoding, Encoding::Amplitude);
    let json = serde_json::to_string(&spec).unwrap();
    assert!(json.contains("\"encoding\":\"amplitude\""), "{json}");
    assert_eq!(serde_json::from_str::<ModelSpec>(&json).unwrap(), spec);

    // Save and load give the same numbers.
    let m = spec.build::<f64>(&mut rng(2)).unwrap();
    let dir = scratch("save");
    let path = dir.join("amp.json");
    m.save(&path).unwrap();
    let back = Model::<f64>::load(&path).unwrap();
    let x = uniform_tensor(3, 6, -1.0, 1.0, 70);
    assert_eq!(m.infer(&x).unwrap(), back.infer(&x).unwrap());
    assert!(
        m.summary()
            .contains("vqc reuploading 3q x 2L, amplitude, scaled")
    );
    std::fs::remove_dir_all(dir).unwrap();

    // Too many features for the register.
    let e = Model::<f64>::builder(9)
        .dense(2, Activation::Identity)
        .dense(9, Activation::Identity)
        .vqc(amplitude(3, 1))
        .build(&mut rng(0))
        .unwrap_err();
    assert!(
        matches!(
            e,
            ModelError::AmplitudeWidth {
                layer: 2,
                width: 9,
                qubits: 3,
                needed: 4
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("layer 2"), "{e}");
    // A custom circuit after the encoding must not read features of its own.
    let mut c = Circuit::new(2).unwrap();
    c.rot(Gate::Rx, &[0], qsac_circuits::Angle::Input(0))
        .unwrap();
    let e = Model::<f64>::builder(3)
        .vqc(Vqc::custom(c).encoding(Encoding::Amplitude))
        .build(&mut rng(0))
        .unwrap_err();
    assert!(
        matches!(
            e,
            ModelError::AmplitudeCustomInputs {
                layer: 0,
                n_inputs: 1
            }
        ),
        "{e}"
    );
    // A custom circuit without inputs is the trainable part.
    let mut c = Circuit::new(2).unwrap();
    let p = c.new_param();
    c.rot(Gate::Ry, &[1], p).unwrap();
    let m = Model::<f64>::builder(3)
        .vqc(Vqc::custom(c).encoding(Encoding::Amplitude))
        .build(&mut rng(0))
        .unwrap();
    assert_eq!(m.num_params(), 1);
    assert_eq!(m.spec().layers.len(), 1);
    assert!(matches!(
        &m.spec().layers[0],
        LayerSpec::Vqc(v) if v.template == VqcTemplate::Custom
    ));
    // Non-finite features are an error naming the sample and feature, not a NaN output.
    let mut x = uniform_tensor(2, 3, -1.0, 1.0, 71);
    x.data_mut()[4] = f64::INFINITY;
    let e = m.infer(&x).unwrap_err();
    assert!(e.to_string().contains("sample 1, feature 1"), "{e}");
}

#[test]
fn qsac_models_prints_the_amplitude_configs_parameter_count() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let path = root.join("configs/qsac_actor_amplitude.toml");
    let out = Command::new(env!("CARGO_BIN_EXE_qsac"))
        .args(["models", "--json", "--config"])
        .arg(&path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let row = &v["configs"][0];
    let config = qsac::experiments::config::load_config(&path).unwrap();
    let actor = config.actor.build::<f32>(&mut rng(0)).unwrap();
    let critic = config.critic.build::<f32>(&mut rng(0)).unwrap();
    // Actor: 3 qubits x 4 layers, 3*3*3 + 2*3 rotations + 6 scalings, then 3*4 + 4.
    assert_eq!(actor.num_params(), 33 + 6 + 16);
    assert_eq!(row["actor"], actor.num_params());
    assert_eq!(row["critic"], critic.num_params());
    assert_eq!(row["total"], actor.num_params() + 4 * critic.num_params());
    // The text form says the same.
    let out = Command::new(env!("CARGO_BIN_EXE_qsac"))
        .args(["models", "--config"])
        .arg(&path)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("actor 55,"), "{text}");
    assert!(text.contains("amplitude"), "{text}");
    // A bad config exits non-zero with the layer named.
    let dir = scratch("cli");
    let bad = dir.join("bad.toml");
    let body = std::fs::read_to_string(&path)
        .unwrap()
        .replace("qubits = 3, layers = 4", "qubits = 2, layers = 4");
    std::fs::write(&bad, body).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_qsac"))
        .args(["models", "--config"])
        .arg(&bad)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("actor") && err.contains("layer 0"), "{err}");
    std::fs::remove_dir_all(dir).unwrap();
}
