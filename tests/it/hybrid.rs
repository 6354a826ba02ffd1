//! Hybrid models end to end: parameter counts of the paper's networks, finite differences of
//! a whole dense -> vqc -> dense model (parameters and the model input, which SAC needs for
//! dQ/da), a small regression fit with Adam, build errors, save/load, target-network clones,
//! and the depth-independence of peak memory.

use qsac::models::{
    Encoding, Entangler, GatePath, LayerSpec, Model, ModelError, ModelSpec, Readout, Vqc,
    VqcTemplate,
};
use qsac_autodiff::gradcheck::uniform_tensor;
use qsac_autodiff::nn::{Activation, Module};
use qsac_autodiff::optim::{Adam, AdamConfig};
use qsac_autodiff::{Tape, Tensor};
use qsac_circuits::{Angle, Circuit, Gate};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// Rotations of the paper's re-uploading ansatz: `3 n (L-1) + 2 n`; scaling: one per qubit
/// and encoding layer, `n L`.
fn vqc_params(n: usize, l: usize) -> usize {
    3 * n * (l - 1) + 2 * n + n * l
}

/// Full-batch Adam on the MSE of `m(x)` against `y` for `steps` steps: the loss before each
/// step (shared by the regression tests of the hybrid, amplitude and noise models).
pub(crate) fn adam_mse_losses<T: qsac_autodiff::Scalar>(
    m: &mut Model<T>,
    x: &Tensor<T>,
    y: &Tensor<T>,
    lr: f64,
    steps: usize,
) -> Vec<T> {
    let mut adam = Adam::new(
        m.params(),
        AdamConfig {
            lr,
            ..AdamConfig::default()
        },
    );
    let mut losses = Vec::new();
    for _ in 0..steps {
        let mut tape = Tape::new();
        let (xv, yv) = (tape.constant(x.clone()), tape.constant(y.clone()));
        let p = m.forward(&mut tape, xv);
        let l = tape.mse(p, yv);
        losses.push(tape.tensor(l).item());
        let g = tape.backward(l).unwrap();
        adam.step(m.params_mut(), &g);
    }
    losses
}

#[test]
fn parameter_counts_of_the_papers_networks() {
    let critic = Model::<f32>::builder(8)
        .dense(8, Activation::Identity)
        .vqc(Vqc::reuploading(8, 20).entangle(Entangler::Ring))
        .dense(8, Activation::Relu)
        .dense(1, Activation::Identity)
        .build(&mut rng(0))
        .unwrap();
    // dense 8x8+8, vqc 456+16 rotations + 160 scalings, dense 8x8+8, dense 8+1.
    assert_eq!(critic.num_params(), 72 + vqc_params(8, 20) + 72 + 9);
    assert_eq!(critic.num_params(), 785);

    let quantum_actor = Model::<f32>::builder(6)
        .vqc(Vqc::reuploading(6, 4))
        .dense(4, Activation::Identity)
        .build(&mut rng(0))
        .unwrap();
    // vqc 54+12 rotations + 24 scalings, dense 6x4+4.
    assert_eq!(quantum_actor.num_params(), vqc_params(6, 4) + 28);
    assert_eq!(quantum_actor.num_params(), 118);

    let qsac_actor = Model::<f32>::builder(6)
        .vqc(Vqc::reuploading(6, 5))
        .dense(8, Activation::Relu)
        .heads(&[2, 2])
        .build(&mut rng(0))
        .unwrap();
    // vqc 72+12 rotations + 30 scalings, dense 6x8+8, heads 8x4+4.
    assert_eq!(qsac_actor.num_params(), vqc_params(6, 5) + 56 + 36);
    assert_eq!(qsac_actor.num_params(), 206);
    assert_eq!(qsac_actor.heads(), Some(&[2usize, 2][..]));
    let s = qsac_actor.summary();
    assert!(s.contains("Total params: 206"), "{s}");
    assert!(s.contains("vqc reuploading 6q x 5L"), "{s}");
    assert!(s.contains("(batch, 4)"), "{s}");
}

fn small_hybrid(seed: u64) -> Model<f64> {
    Model::<f64>::builder(3)
        .dense(3, Activation::Tanh)
        .vqc(
            Vqc::reuploading(3, 2)
                .encoding(Encoding::Atan)
                .input_scaling(true),
        )
        .dense(2, Activation::Identity)
        .build(&mut rng(seed))
        .unwrap()
}

/// `L = Σ w ⊙ model(x)` with fixed weights; returns (L, dL/dparams per tensor, dL/dx).
/// `Σ w ⊙ model(x)`, its parameter gradients and its input gradient through the tape
/// (shared by the hybrid, amplitude and noise tests).
pub(crate) fn loss_and_grads(
    m: &Model<f64>,
    x: &Tensor<f64>,
    w: &Tensor<f64>,
) -> (f64, Vec<Tensor<f64>>, Tensor<f64>) {
    let mut tape = Tape::new();
    let xv = tape.leaf_with_grad(x.clone());
    let y = m.forward(&mut tape, xv);
    let wv = tape.constant(w.clone());
    let yw = tape.mul(y, wv);
    let l = tape.sum(yw);
    let lv = tape.tensor(l).item();
    let g = tape.backward(l).unwrap();
    let gp = m
        .params()
        .ids()
        .map(|id| g.param(m.params(), id).unwrap().clone())
        .collect();
    (lv, gp, g.tensor(xv).unwrap().clone())
}

/// `Σ w ⊙ model(x)` without a tape.
pub(crate) fn weighted(m: &Model<f64>, x: &Tensor<f64>, w: &Tensor<f64>) -> f64 {
    let y = m.infer(x).unwrap();
    y.data().iter().zip(w.data()).map(|(a, b)| a * b).sum()
}

fn rel_err(a: f64, n: f64) -> f64 {
    (a - n).abs() / 1f64.max(a.abs()).max(n.abs())
}

#[test]
fn finite_differences_of_the_whole_hybrid_model_including_its_input() {
    let m = small_hybrid(7);
    let x = uniform_tensor(4, 3, -1.5, 1.5, 11);
    let w = uniform_tensor(4, 2, -1.0, 1.0, 12);
    let (_, gp, gx) = loss_and_grads(&m, &x, &w);
    let eps = 1e-6;
    let mut checked = 0;
    // Every parameter scalar: dense weights, rotation angles, input scalings.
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
            let e = rel_err(analytic, numeric);
            assert!(
                e < 1e-6,
                "{} [{j}]: {analytic} vs {numeric}",
                m.params().name(id)
            );
            checked += 1;
        }
    }
    // The model input (dQ/da for SAC's actor loss).
    for j in 0..x.len() {
        let mut xp = x.clone();
        xp.data_mut()[j] = x.data()[j] + eps;
        let lp = weighted(&m, &xp, &w);
        xp.data_mut()[j] = x.data()[j] - eps;
        let lm = weighted(&m, &xp, &w);
        let numeric = (lp - lm) / (2.0 * eps);
        let e = rel_err(gx.data()[j], numeric);
        assert!(e < 1e-6, "input [{j}]: {} vs {numeric}", gx.data()[j]);
        checked += 1;
    }
    // 3x3+3 + (3*3 + 2*3 rotations + 2*3 scalings) + 3x2+2, and 12 inputs.
    assert_eq!(checked, 12 + 21 + 8 + 12);
}

#[test]
fn fused_and_per_gate_paths_give_the_same_values_and_gradients() {
    // Re-uploading with scaling (several upload rounds), without scaling, and the strongly
    // entangling template; parameters and the model input.
    let specs = [
        Vqc::reuploading(3, 3)
            .encoding(Encoding::Atan)
            .input_scaling(true),
        Vqc::reuploading(3, 2).input_scaling(false),
        Vqc::strongly_entangling(3, 2),
    ];
    for (k, vqc) in specs.into_iter().enumerate() {
        let fused = Model::<f64>::builder(4)
            .dense(3, Activation::Tanh)
            .vqc(vqc)
            .dense(2, Activation::Identity)
            .build(&mut rng(11 + k as u64))
            .unwrap();
        assert_eq!(
            fused.gate_path(),
            GatePath::Fused,
            "the fused path is the default"
        );
        let per_gate = fused.clone().with_gate_path(GatePath::PerGate);
        let x = uniform_tensor(5, 4, -1.0, 1.0, 3);
        let w = uniform_tensor(5, 2, -1.0, 1.0, 4);
        let (l1, g1, dx1) = loss_and_grads(&fused, &x, &w);
        let (l2, g2, dx2) = loss_and_grads(&per_gate, &x, &w);
        assert!((l1 - l2).abs() < 1e-12, "spec {k}: {l1} vs {l2}");
        for (a, b) in g1.iter().zip(&g2) {
            assert!(
                a.max_abs_diff(b) < 1e-10,
                "spec {k}: parameter gradients differ"
            );
        }
        assert!(
            dx1.max_abs_diff(&dx2) < 1e-10,
            "spec {k}: input gradients differ"
        );
    }
}

#[test]
fn finite_differences_with_linear_encoding_and_a_vqc_first() {
    // The actor's shape: the VQC reads the raw input (gradient w.r.t. x through the
    // encoding, the scaling and the per-sample gates).
    let m = Model::<f64>::builder(2)
        .vqc(Vqc::strongly_entangling(2, 2).encoding(Encoding::Linear { lo: -2.0, hi: 2.0 }))
        .heads(&[1, 1])
        .build(&mut rng(3))
        .unwrap();
    let x = uniform_tensor(3, 2, -2.0, 2.0, 5);
    let w = uniform_tensor(3, 2, -1.0, 1.0, 6);
    let (_, _, gx) = loss_and_grads(&m, &x, &w);
    let eps = 1e-6;
    for j in 0..x.len() {
        let mut xp = x.clone();
        xp.data_mut()[j] = x.data()[j] + eps;
        let lp = weighted(&m, &xp, &w);
        xp.data_mut()[j] = x.data()[j] - eps;
        let lm = weighted(&m, &xp, &w);
        let numeric = (lp - lm) / (2.0 * eps);
        assert!(rel_err(gx.data()[j], numeric) < 1e-6, "input [{j}]");
    }
    // forward_heads splits the two 1-wide heads in order.
    let mut tape = Tape::<f64>::new();
    let xv = tape.constant(x.clone());
    let heads = m.forward_heads(&mut tape, xv).unwrap();
    let y = m.infer(&x).unwrap();
    assert_eq!(heads.len(), 2);
    for b in 0..3 {
        assert_eq!(tape.tensor(heads[0]).get(b, 0), y.get(b, 0));
        assert_eq!(tape.tensor(heads[1]).get(b, 0), y.get(b, 1));
    }
}

#[test]
fn a_hybrid_model_fits_a_small_regression_with_adam() {
    // y = sin(x0) cos(x1) / 2 on 24 seeded points of [-1, 1]^2; 4 qubits x 3 layers.
    let x = uniform_tensor(24, 2, -1.0, 1.0, 21).cast::<f32>();
    let y = Tensor::from_fn(24, 1, |r, _| (x.get(r, 0).sin() * x.get(r, 1).cos()) / 2.0);
    let mut m = Model::<f32>::builder(2)
        .dense(4, Activation::Identity)
        .vqc(Vqc::reuploading(4, 3))
        .dense(1, Activation::Identity)
        .build(&mut rng(1))
        .unwrap()
        .with_parallelism(qsac_circuits::Parallelism::Serial);
    let losses = adam_mse_losses(&mut m, &x, &y, 0.03, 200);
    let (first, last) = (losses[0], *losses.last().unwrap());
    eprintln!("hybrid fit: loss {first} -> {last} ({}x)", first / last);
    assert!(first / last >= 10.0, "loss {first} -> {last}");
}

#[test]
fn build_errors_name_the_layer() {
    let e = Model::<f32>::builder(8)
        .dense(8, Activation::Relu)
        .vqc(Vqc::reuploading(6, 2))
        .build(&mut rng(0))
        .unwrap_err();
    assert!(
        matches!(
            e,
            ModelError::VqcWidth {
                layer: 1,
                qubits: 6,
                width: 8
            }
        ),
        "{e}"
    );
    assert!(
        e.to_string()
            .starts_with("layer 1 (vqc): 6 qubits fed 8 features"),
        "{e}"
    );
    let e = Model::<f32>::builder(4)
        .dense(0, Activation::Relu)
        .build(&mut rng(0))
        .unwrap_err();
    assert!(
        matches!(
            e,
            ModelError::ZeroUnits {
                layer: 0,
                kind: "dense"
            }
        ),
        "{e}"
    );
    let e = Model::<f32>::builder(4)
        .vqc(Vqc::reuploading(4, 0))
        .build(&mut rng(0))
        .unwrap_err();
    assert!(matches!(e, ModelError::ZeroLayers { layer: 0 }), "{e}");
    let e = Model::<f32>::builder(0)
        .dense(1, Activation::Relu)
        .build(&mut rng(0));
    assert!(matches!(e, Err(ModelError::ZeroInput)));
    let e = Model::<f32>::builder(21)
        .vqc(Vqc::reuploading(21, 1))
        .build(&mut rng(0))
        .unwrap_err();
    assert!(
        matches!(
            e,
            ModelError::TooManyQubits {
                qubits: 21,
                max: 20,
                ..
            }
        ),
        "{e}"
    );
    let e = Model::<f32>::builder(2)
        .dense(2, Activation::Relu)
        .heads(&[2, 0])
        .build(&mut rng(0))
        .unwrap_err();
    assert!(
        matches!(
            e,
            ModelError::ZeroUnits {
                layer: 1,
                kind: "heads"
            }
        ),
        "{e}"
    );
    let mut spec = Model::<f32>::builder(2)
        .vqc(Vqc::reuploading(2, 1))
        .into_spec();
    if let LayerSpec::Vqc(v) = &mut spec.layers[0] {
        v.template = VqcTemplate::Custom;
    }
    assert!(matches!(
        spec.build::<f32>(&mut rng(0)),
        Err(ModelError::MissingCircuit { layer: 0 })
    ));
    let e = Model::<f32>::builder(2)
        .vqc(Vqc::reuploading(2, 1).encoding(Encoding::Linear { lo: 1.0, hi: 1.0 }))
        .build(&mut rng(0))
        .unwrap_err();
    assert!(matches!(e, ModelError::BadEncoding { layer: 0, .. }), "{e}");
    // A wrong input width at run time is an error from try_forward, not a panic.
    let m = small_hybrid(0);
    let mut tape = Tape::<f64>::new();
    let x = tape.constant(Tensor::zeros(2, 5));
    assert!(matches!(
        m.try_forward(&mut tape, x),
        Err(ModelError::InputWidth {
            expected: 3,
            got: 5
        })
    ));
    assert!(m.infer(&Tensor::zeros(2, 4)).is_err());
}

#[test]
fn custom_circuits_read_their_inputs_and_round_trip_through_the_spec() {
    // RY(x0) on wire 0, RX(x1) RZ(θ) on wire 1, CZ: 2 qubits, 2 features, 1 parameter.
    let mut c = Circuit::new(2).unwrap();
    c.rot(Gate::Ry, &[0], Angle::Input(0)).unwrap();
    c.rot(Gate::Rx, &[1], Angle::Input(1)).unwrap();
    c.rot(Gate::Rz, &[1], Angle::Param(0)).unwrap();
    c.fixed(Gate::Cz, &[0, 1]).unwrap();
    let m = Model::<f64>::builder(2)
        .vqc(Vqc::custom(c.clone()))
        .build(&mut rng(0))
        .unwrap();
    assert_eq!(m.num_params(), 1);
    // <Z0> = cos x0, <Z1> = cos x1 (RZ and CZ are diagonal and leave <Z> unchanged).
    let x = Tensor::<f64>::from_rows(&[vec![0.3, -1.1], vec![2.0, 0.5]]).unwrap();
    let y = m.infer(&x).unwrap();
    for b in 0..2 {
        assert!((y.get(b, 0) - x.get(b, 0).cos()).abs() < 1e-12);
        assert!((y.get(b, 1) - x.get(b, 1).cos()).abs() < 1e-12);
    }
    let json = serde_json::to_string(m.spec()).unwrap();
    let back: ModelSpec = serde_json::from_str(&json).unwrap();
    assert_eq!(&back, m.spec());
    // With input scaling each use of a feature gets a weight (2 here).
    let ms = Model::<f64>::builder(2)
        .vqc(Vqc::custom(c).input_scaling(true))
        .build(&mut rng(0))
        .unwrap();
    assert_eq!(ms.num_params(), 3);
    assert_eq!(ms.infer(&x).unwrap(), y, "scaling initialised to 1");
}

#[test]
fn save_load_clone_and_inference() {
    let m = small_hybrid(9);
    let x = uniform_tensor(5, 3, -1.0, 1.0, 2);
    let dir = std::env::temp_dir().join(format!("qsac-hybrid-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("model.json");
    m.save(&path).unwrap();
    assert!(!dir.join("model.json.tmp").exists());
    let back = Model::<f64>::load(&path).unwrap();
    assert_eq!(back.spec(), m.spec());
    assert_eq!(back.infer(&x).unwrap(), m.infer(&x).unwrap());
    // The file is JSON with a checksum of its body: a changed digit is caught.
    let text = std::fs::read_to_string(&path).unwrap();
    let digit = text.rfind('7').expect("some digit 7 among the parameters");
    let mut damaged = text.clone();
    damaged.replace_range(digit..digit + 1, "8");
    std::fs::write(&path, damaged).unwrap();
    let e = Model::<f64>::load(&path).unwrap_err();
    assert!(matches!(e, ModelError::Integrity(_)), "{e}");
    assert!(e.to_string().contains("damaged"), "{e}");
    std::fs::write(&path, "{\"format\": 1}").unwrap();
    let e = Model::<f64>::load(&path).unwrap_err().to_string();
    assert!(e.contains("not a qsac model file"), "{e}");
    let v1 = r#"{"format":"qsac-model","version":1,"scalar":"f64","spec":{},"params":{}}"#;
    std::fs::write(&path, v1).unwrap();
    let e = Model::<f64>::load(&path).unwrap_err().to_string();
    assert!(
        e.contains("version 1") && e.contains("before model files had checksums"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();

    // A clone is an independent target network: its store has its own identity and values.
    let mut target = m.clone();
    assert_ne!(target.params().key(), m.params().key());
    let id = target.params().ids().next().unwrap();
    target.params_mut().get_mut(id).data_mut()[0] += 1.0;
    assert_ne!(target.infer(&x).unwrap(), m.infer(&x).unwrap());

    // Inference equals the recorded forward and stores no backward data.
    let mut tape = Tape::new();
    let xv = tape.constant(x.clone());
    let y = m.forward(&mut tape, xv);
    assert_eq!(tape.tensor(y), &m.infer(&x).unwrap());

    // Same seed, same model, bit for bit.
    assert_eq!(small_hybrid(9).infer(&x).unwrap(), m.infer(&x).unwrap());
}

#[test]
fn spec_toml_with_heads_and_options_builds() {
    let text = r#"
        input = 6
        layers = [
          { vqc = { qubits = 6, layers = 5, encoding = "atan", entangler = "linear" } },
          { dense = { units = 8, activation = "relu" } },
          { heads = { units = [2, 2] } },
        ]
    "#;
    let spec: ModelSpec = toml::from_str(text).unwrap();
    let m = spec.build::<f32>(&mut rng(0)).unwrap();
    assert_eq!(m.num_params(), 206);
    assert_eq!(m.output_dim(), 4);
    match &spec.layers[0] {
        LayerSpec::Vqc(v) => assert_eq!(v.readout, Readout::ZEach),
        _ => unreachable!(),
    }
}

/// Forward + backward of an 8-qubit critic VQC on the per-gate path (where every state lives
/// on the tape, so the tape's counter sees them); returns the tape's peak bytes. The fused
/// path keeps its two working states inside its node, outside this counter.
fn critic_peak(layers: usize, batch: usize) -> usize {
    let m = Model::<f32>::builder(8)
        .dense(8, Activation::Identity)
        .vqc(Vqc::reuploading(8, layers))
        .dense(8, Activation::Relu)
        .dense(1, Activation::Identity)
        .build(&mut rng(4))
        .unwrap()
        .with_parallelism(qsac_circuits::Parallelism::Serial)
        .with_gate_path(GatePath::PerGate);
    let mut tape = Tape::new();
    let x = tape.leaf_with_grad(uniform_tensor(batch, 8, -1.0, 1.0, 3).cast::<f32>());
    let q = m.forward(&mut tape, x);
    let l = tape.mean(q);
    tape.backward(l).unwrap();
    tape.stats().peak_bytes
}

#[test]
fn peak_memory_does_not_grow_with_circuit_depth() {
    // 8 qubits, batch 32: one f32 state is 2 * 256 * 32 * 4 = 64 KiB. 10x the gates must not
    // give 10x the memory: at most the per-layer scaling tensors and gradients grow
    // (a few KiB per encoding layer), the states stay at a handful.
    let batch = 32;
    let one_state = 2 * 256 * batch * 4;
    let (p2, p20) = (critic_peak(2, batch), critic_peak(20, batch));
    eprintln!("peak bytes, 8 qubits, batch {batch}: 2 layers {p2}, 20 layers {p20}");
    assert!(p2 < 4 * one_state + 64 * 1024, "{p2}");
    assert!(
        (p20 as f64) < 1.6 * p2 as f64,
        "2 layers {p2}, 20 layers {p20}"
    );
    // 18 more layers (720 more gate nodes) add less than one state's worth of bytes: no
    // gate keeps a state; only the small per-layer angle tensors accumulate.
    assert!(p20 - p2 < one_state, "2 layers {p2}, 20 layers {p20}");
}
