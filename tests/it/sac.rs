//! SAC against PyTorch and on a task it must learn: two consecutive updates equal
//! `scripts/sac_torch_reference.py`'s float64 results within 1e-10 (fixed and learned alpha);
//! the 1-D point mass is learned in seconds; same seed, same log; resume equals uninterrupted;
//! config errors name the key and file.

use qsac::models::Model;
use qsac::models::{LayerSpec, ModelSpec};
use qsac::rl::env::{Env, PointMass};
use qsac::rl::replay::Batch;
use qsac::rl::sac::{Sac, SacConfig, UpdateNoise};
use qsac::rl::train::{RunConfig, TrainConfig, Trainer};
use qsac_autodiff::nn::{Activation, Module};
use qsac_autodiff::{ParamId, Tensor};
use rand::SeedableRng;
use serde::Deserialize;

#[derive(Deserialize)]
struct Layer {
    w: Vec<Vec<f64>>,
    b: Vec<Vec<f64>>,
}

#[derive(Deserialize)]
struct Nets {
    actor: Vec<Layer>,
    critics: Vec<Vec<Layer>>,
    targets: Vec<Vec<Layer>>,
}

#[derive(Deserialize)]
struct Step {
    noise_next: Vec<Vec<f64>>,
    noise_current: Vec<Vec<f64>>,
    critic_loss: f64,
    actor_loss: f64,
    actor: Vec<Layer>,
    critics: Vec<Vec<Layer>>,
    targets: Vec<Vec<Layer>>,
    log_alpha: f64,
}

#[derive(Deserialize)]
struct Cfg {
    gamma: f64,
    alpha: f64,
    lr: f64,
    rho: f64,
}

#[derive(Deserialize)]
struct BatchJson {
    obs: Vec<Vec<f64>>,
    act: Vec<Vec<f64>>,
    rew: Vec<Vec<f64>>,
    next_obs: Vec<Vec<f64>>,
    terminated: Vec<Vec<f64>>,
}

#[derive(Deserialize)]
struct Case {
    name: String,
    auto_alpha: bool,
    config: Cfg,
    low: Vec<f32>,
    high: Vec<f32>,
    actor_activations: Vec<Activation>,
    critic_activations: Vec<Activation>,
    initial: Nets,
    batch: BatchJson,
    steps: Vec<Step>,
}

#[derive(Deserialize)]
struct File {
    cases: Vec<Case>,
}

fn t(rows: &[Vec<f64>]) -> Tensor<f64> {
    Tensor::from_rows(rows).expect("rectangular")
}

fn spec(layers: &[Layer], acts: &[Activation]) -> ModelSpec {
    ModelSpec {
        input: layers[0].w.len(),
        layers: layers
            .iter()
            .zip(acts)
            .map(|(l, &activation)| LayerSpec::Dense {
                units: l.w[0].len(),
                activation,
            })
            .collect(),
    }
}

fn set(model: &mut Model<f64>, layers: &[Layer]) {
    for (i, l) in layers.iter().enumerate() {
        let p = model.params_mut();
        let w = p.id(&format!("layer{i}.weight")).expect("weight");
        let b = p.id(&format!("layer{i}.bias")).expect("bias");
        *p.get_mut(w) = t(&l.w);
        *p.get_mut(b) = t(&l.b);
    }
}

fn max_dev(model: &Model<f64>, layers: &[Layer]) -> f64 {
    let mut worst = 0.0f64;
    for (i, l) in layers.iter().enumerate() {
        let p = model.params();
        let w = p.get(p.id(&format!("layer{i}.weight")).unwrap());
        let b = p.get(p.id(&format!("layer{i}.bias")).unwrap());
        worst = worst.max(w.max_abs_diff(&t(&l.w)));
        worst = worst.max(b.max_abs_diff(&t(&l.b)));
    }
    worst
}

#[test]
fn two_updates_equal_torch_float64_within_1e_10() {
    let file: File =
        serde_json::from_str(include_str!("../../testdata/sac_update_torch.json")).unwrap();
    assert_eq!(file.cases.len(), 2);
    for case in &file.cases {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let build = |layers: &[Layer], acts: &[Activation], rng: &mut rand_chacha::ChaCha8Rng| {
            let mut m = spec(layers, acts).build::<f64>(rng).unwrap();
            set(&mut m, layers);
            m
        };
        let init = &case.initial;
        let actor = build(&init.actor, &case.actor_activations, &mut rng);
        let critics = [0, 1].map(|i| build(&init.critics[i], &case.critic_activations, &mut rng));
        let config = SacConfig {
            gamma: case.config.gamma,
            alpha: case.config.alpha,
            lr: case.config.lr,
            rho: case.config.rho,
            batch_size: 5,
            buffer_capacity: 5,
            auto_alpha: case.auto_alpha,
            ..SacConfig::default()
        };
        let obs_dim = init.actor[0].w.len();
        let mut sac = Sac::new(config, actor, critics, obs_dim, &case.low, &case.high).unwrap();
        for i in 0..2 {
            set(&mut sac.targets[i], &init.targets[i]);
        }
        let b = &case.batch;
        let batch = Batch {
            obs: t(&b.obs),
            act: t(&b.act),
            rew: t(&b.rew),
            next_obs: t(&b.next_obs),
            terminated: t(&b.terminated),
        };
        for (k, step) in case.steps.iter().enumerate() {
            let noise = UpdateNoise {
                next: t(&step.noise_next),
                current: t(&step.noise_current),
            };
            let stats = sac.update_with_noise(&batch, &noise).unwrap();
            let mut worst = max_dev(&sac.actor, &step.actor);
            for i in 0..2 {
                worst = worst.max(max_dev(&sac.critics[i], &step.critics[i]));
                worst = worst.max(max_dev(&sac.targets[i], &step.targets[i]));
            }
            let la = sac.alpha().ln();
            eprintln!(
                "{} step {k}: max parameter deviation from torch {worst:e}, losses {} {}",
                case.name, stats.critic_loss, stats.actor_loss
            );
            assert!(worst < 1e-10, "{} step {k}: deviation {worst:e}", case.name);
            assert!((stats.critic_loss - step.critic_loss).abs() < 1e-10);
            assert!((stats.actor_loss - step.actor_loss).abs() < 1e-10);
            assert!(
                (la - step.log_alpha).abs() < 1e-12,
                "{la} vs {}",
                step.log_alpha
            );
            if !case.auto_alpha {
                assert_eq!(la, case.config.alpha.ln());
            }
        }
        // The clamp was active: the first log-std head's bias sits at 2.5 > 2 (no gradient
        // reaches it through the clamp on rows where it stays clamped).
        let p = sac.actor.params();
        let b1 = p.get(p.id("layer1.bias").unwrap());
        assert!(b1.get(0, 2) > 2.0);
        let _ = ParamId(0);
    }
}

fn point_mass_config(seed: u64, episodes: usize) -> RunConfig {
    let dense = |units, activation| LayerSpec::Dense { units, activation };
    RunConfig {
        name: "point_mass".into(),
        description: String::new(),
        sac: SacConfig {
            batch_size: 64,
            warmup_steps: 300,
            buffer_capacity: 20_000,
            lr: 1e-3,
            ..SacConfig::default()
        },
        train: TrainConfig {
            episodes,
            checkpoint_every: 0,
            seed,
        },
        env: Default::default(),
        actor: ModelSpec {
            input: 2,
            layers: vec![
                dense(32, Activation::Relu),
                dense(32, Activation::Relu),
                dense(2, Activation::Identity),
            ],
        },
        critic: ModelSpec {
            input: 3,
            layers: vec![
                dense(32, Activation::Relu),
                dense(32, Activation::Relu),
                dense(1, Activation::Identity),
            ],
        },
    }
}

type PmTrainer = Trainer<PointMass>;

fn train(seed: u64, episodes: usize) -> PmTrainer {
    let mut tr = PmTrainer::new(point_mass_config(seed, episodes), PointMass::new(seed)).unwrap();
    for _ in 0..episodes {
        tr.run_episode().unwrap();
    }
    tr
}

/// Mean return and success rate of the deterministic policy on 100 fresh episodes.
fn greedy_eval(tr: &PmTrainer) -> (f64, f64) {
    let mut env = PointMass::new(999);
    let (mut total, mut reached) = (0.0, 0);
    for i in 0..100 {
        let mut obs = [0.0f32; 2];
        env.reset_into(Some(10_000 + i), &mut obs).unwrap();
        loop {
            let a = tr
                .sac
                .act(&Tensor::from_vec(1, 2, obs.to_vec()).unwrap(), None);
            let s = env.step_into(a.data(), &mut obs).unwrap();
            total += s.reward as f64;
            if s.done() {
                reached += s.terminated as usize;
                break;
            }
        }
    }
    (total / 100.0, reached as f64 / 100.0)
}

#[test]
fn point_mass_is_learned_and_runs_are_deterministic() {
    let a = train(7, 120);
    let (ret, success) = greedy_eval(&a);
    // Straight to the target: mean distance to go ~0.67, about 3 steps of mean -0.4, then +1:
    // an optimal policy scores near 0; a random walk almost never reaches within 30 steps
    // (mean return about -15).
    eprintln!("point mass after 120 episodes: greedy return {ret:.3}, success {success}");
    assert!(success >= 0.95, "success rate {success}");
    assert!(ret > -1.5, "greedy mean return {ret}");
    let b = train(7, 120);
    let strip = |t: &PmTrainer| t.log.iter().map(|e| e.without_time()).collect::<Vec<_>>();
    assert_eq!(strip(&a), strip(&b));
}

#[test]
fn resume_equals_uninterrupted() {
    let full = train(5, 30);
    let dir = std::env::temp_dir().join(format!("qsac-sac-resume-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("ckpt.qsac");
    let mut first = PmTrainer::new(point_mass_config(5, 30), PointMass::new(5)).unwrap();
    for _ in 0..17 {
        first.run_episode().unwrap();
    }
    first.save_checkpoint(&path).unwrap();
    drop(first);
    let mut resumed = PmTrainer::resume(&path, PointMass::new(12345)).unwrap();
    assert_eq!(resumed.episodes_done(), 17);
    for _ in 17..30 {
        resumed.run_episode().unwrap();
    }
    let strip = |t: &PmTrainer| t.log.iter().map(|e| e.without_time()).collect::<Vec<_>>();
    assert_eq!(strip(&full), strip(&resumed));
    assert_eq!(
        full.sac.actor.params().to_json(),
        resumed.sac.actor.params().to_json()
    );
    assert_eq!(
        full.sac.targets[1].params().to_json(),
        resumed.sac.targets[1].params().to_json()
    );
    std::fs::write(&path, b"not a checkpoint").unwrap();
    let err = PmTrainer::resume(&path, PointMass::new(0)).err().unwrap();
    assert!(err.to_string().contains("not a qsac checkpoint"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_checkpoint_reads_back_as_written_and_one_that_could_not_is_never_written() {
    use qsac::rl::train::{SolvedCriterion, read_checkpoint_policy};
    let dir = std::env::temp_dir().join(format!("qsac-sac-readback-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("ckpt.qsac");
    let mut tr = PmTrainer::new(point_mass_config(3, 4), PointMass::new(3)).unwrap();
    for _ in 0..4 {
        tr.run_episode().unwrap();
    }
    tr.solved = Some(SolvedCriterion::paper(-3.5, 0.25));
    tr.save_checkpoint(&path).unwrap();
    // Write, then read: the same config, actor, log and solved test.
    let (config, actor, log) = read_checkpoint_policy(&path).unwrap();
    assert_eq!(config, tr.config);
    assert_eq!(actor.to_json(), tr.sac.actor.params().to_json());
    assert_eq!(log, tr.log);
    let back = PmTrainer::resume(&path, PointMass::new(0)).unwrap();
    assert_eq!(back.solved, tr.solved);
    assert_eq!(back.total_steps, tr.total_steps);
    // A NaN sigma (a one-episode benchmark) would be written as `null`: refused, named, and
    // the checkpoint on disk is left as it was.
    let before = std::fs::read(&path).unwrap();
    for (mu, sigma, name) in [(f64::NAN, 1.0, "mu"), (0.0, f64::NAN, "sigma")] {
        tr.solved = Some(SolvedCriterion::paper(mu, sigma));
        let err = tr.save_checkpoint(&path).unwrap_err().to_string();
        assert!(err.contains(name) && err.contains("NaN"), "{err}");
        assert_eq!(std::fs::read(&path).unwrap(), before);
    }
    // A non-finite parameter is caught by the read-back, before anything is written.
    tr.solved = None;
    let id = tr.sac.actor.params().ids().next().unwrap();
    tr.sac.actor.params_mut().get_mut(id).data_mut()[0] = f32::INFINITY;
    let err = tr.save_checkpoint(&path).unwrap_err().to_string();
    assert!(err.contains("would not read back"), "{err}");
    assert_eq!(std::fs::read(&path).unwrap(), before);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn table_examples_quick_mode_runs_the_classical_columns() {
    use qsac::experiments::tables::{Size, TABLE1, TABLE2, run_comparison};
    let dir = std::env::temp_dir().join(format!("qsac-tables-{}", std::process::id()));
    let configs = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
    // The classical columns of both tables (the quantum ones need the hybrid builder).
    let names: Vec<&str> = TABLE1
        .iter()
        .chain(&TABLE2)
        .copied()
        .filter(|n| n.starts_with("sac"))
        .collect();
    assert_eq!(names, ["sac", "sac_3k", "sac_270k"]);
    let rows = run_comparison(&names, &configs, &dir, Size::Quick);
    for r in &rows {
        assert!(r.error.is_none(), "{}: {:?}", r.config, r.error);
        assert_eq!(r.runs, 2);
        assert!(dir.join(&r.config).join("learning_curve.svg").exists());
    }
    // Parameters with biases, actor + 4 critics: 149 + 4 (8*64+64 + 64*64+64 + 64+1).
    assert_eq!(rows[0].num_params, 149 + 4 * (576 + 4160 + 65));
    // Two reproduced columns on shared figures; the evaluation returns come from the
    // eval_returns.json reproduce wrote (2 runs x 4 episodes).
    let out = dir.join("compare");
    let s = qsac::experiments::compare::compare(&[dir.join("sac"), dir.join("sac_270k")], &out, 4)
        .unwrap();
    let got: Vec<(&str, usize, usize, usize)> = s
        .configs
        .iter()
        .map(|c| (c.config.as_str(), c.runs, c.episodes, c.eval_episodes))
        .collect();
    assert_eq!(got, [("sac", 2, 3, 8), ("sac_270k", 2, 3, 8)]);
    for f in [
        "learning_curves.png",
        "learning_curves.svg",
        "return_distribution.png",
        "compare.json",
    ] {
        assert!(out.join(f).exists(), "{f}");
    }
    let err = qsac::experiments::compare::compare(std::slice::from_ref(&dir), &out, 4).unwrap_err();
    assert!(
        err.to_string().contains("not a reproduce directory"),
        "{err}"
    );
    // The cached evaluation returns carry a checksum: a changed digit is refused, naming the
    // file and the way out; without the file they are evaluated again.
    let cache = dir.join("sac").join("eval_returns.json");
    let text = std::fs::read_to_string(&cache).unwrap();
    let at = text.rfind(|c: char| ('1'..='8').contains(&c)).unwrap();
    let mut damaged = text.clone();
    let digit = (text.as_bytes()[at] + 1) as char;
    damaged.replace_range(at..at + 1, &digit.to_string());
    std::fs::write(&cache, damaged).unwrap();
    let both = [dir.join("sac"), dir.join("sac_270k")];
    let err = qsac::experiments::compare::compare(&both, &out, 4)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("eval_returns.json") && err.contains("damaged") && err.contains("remove it"),
        "{err}"
    );
    std::fs::remove_file(&cache).unwrap();
    let again = qsac::experiments::compare::compare(&both, &out, 4).unwrap();
    assert_eq!(
        again.configs[0].eval_return_mean,
        s.configs[0].eval_return_mean
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn train_cli_rejects_unknown_config_keys_naming_key_and_file() {
    let dir = std::env::temp_dir().join(format!("qsac-cfg-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/sac.toml"),
    )
    .unwrap();
    let bad = dir.join("typo.toml");
    std::fs::write(&bad, text.replace("batch_size = 256", "bach_size = 256")).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_qsac"))
        .args(["train", "--quiet", "--config"])
        .arg(&bad)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("bach_size") && err.contains("typo.toml"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A 2-observation, 1-action actor (2 -> 4 relu -> 2) and its critic (3 -> 4 relu -> 1).
fn tiny_specs() -> (ModelSpec, ModelSpec) {
    let dense = |units, activation| LayerSpec::Dense { units, activation };
    let actor = ModelSpec {
        input: 2,
        layers: vec![dense(4, Activation::Relu), dense(2, Activation::Identity)],
    };
    let critic = ModelSpec {
        input: 3,
        layers: vec![dense(4, Activation::Relu), dense(1, Activation::Identity)],
    };
    (actor, critic)
}

#[test]
fn non_finite_loss_stops_before_any_step() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let (actor_spec, critic_spec) = tiny_specs();
    let actor = actor_spec.build::<f64>(&mut rng).unwrap();
    let critics = [0, 1].map(|_| critic_spec.build::<f64>(&mut rng).unwrap());
    let config = SacConfig {
        batch_size: 3,
        ..SacConfig::default()
    };
    let mut sac = Sac::new(config, actor, critics, 2, &[-1.0], &[1.0]).unwrap();
    let mut batch = Batch::<f64>::zeros(3, 2, 1);
    batch.rew.set(1, 0, f64::NAN);
    let before = sac.critics[0].params().to_json();
    let err = sac.update(&batch, &mut rng).unwrap_err();
    assert!(err.to_string().contains("non-finite critic loss"), "{err}");
    assert_eq!(sac.critics[0].params().to_json(), before);
    assert_eq!(sac.updates, 0);
    // The actor's output must be mean and log-std for every action.
    let wrong = critic_spec.build::<f64>(&mut rng).unwrap();
    let critics = [0, 1].map(|_| critic_spec.build::<f64>(&mut rng).unwrap());
    let e = Sac::new(SacConfig::default(), wrong, critics, 3, &[-1.0], &[1.0]).unwrap_err();
    assert!(e.to_string().contains("outputs 1 columns"), "{e}");
}

/// An actor that gives NaN for observations whose first value is above 1000 (and is the
/// wrapped MLP otherwise): poisons the actor loss (on `obs`) but not the target (`next_obs`)
/// nor the critics' regression (which does not run the actor on `obs`).
#[derive(Clone)]
struct PoisonedActor(Model<f64>);

impl Module<f64> for PoisonedActor {
    fn params(&self) -> &qsac_autodiff::ParamStore<f64> {
        self.0.params()
    }
    fn params_mut(&mut self) -> &mut qsac_autodiff::ParamStore<f64> {
        self.0.params_mut()
    }
    fn forward(
        &self,
        tape: &mut qsac_autodiff::Tape<f64>,
        x: qsac_autodiff::Var,
    ) -> qsac_autodiff::Var {
        let poisoned = tape.tensor(x).get(0, 0) > 1000.0;
        let y = self.0.forward(tape, x);
        if !poisoned {
            return y;
        }
        let (r, c) = tape.shape(y);
        let nan = tape.constant(Tensor::full(r, c, f64::NAN));
        tape.add(y, nan)
    }
}

fn small_sac(auto_alpha: bool) -> (Sac<f64, PoisonedActor, Model<f64>>, rand_chacha::ChaCha8Rng) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let (actor_spec, critic_spec) = tiny_specs();
    let actor = PoisonedActor(actor_spec.build::<f64>(&mut rng).unwrap());
    let critics = [0, 1].map(|_| critic_spec.build::<f64>(&mut rng).unwrap());
    let config = SacConfig {
        batch_size: 3,
        auto_alpha,
        ..SacConfig::default()
    };
    (
        Sac::new(config, actor, critics, 2, &[-1.0], &[1.0]).unwrap(),
        rng,
    )
}

#[test]
fn non_finite_actor_and_temperature_losses_stop_before_their_network_steps() {
    // The actor loss: the critics have stepped (documented), the actor has not.
    let (mut sac, mut rng) = small_sac(false);
    let mut batch = Batch::<f64>::zeros(3, 2, 1);
    batch.obs.set(0, 0, 5000.0);
    let actor_before = sac.actor.params().to_json();
    let critic_before = sac.critics[0].params().to_json();
    let err = sac.update(&batch, &mut rng).unwrap_err();
    assert!(err.to_string().contains("non-finite actor loss"), "{err}");
    assert_eq!(sac.actor.params().to_json(), actor_before);
    assert_ne!(sac.critics[0].params().to_json(), critic_before);
    assert_eq!(sac.updates, 0);

    // The temperature loss (a non-finite target entropy): log alpha has not stepped.
    let (mut sac, mut rng) = small_sac(true);
    sac.entropy.as_mut().unwrap().target_entropy = f64::INFINITY;
    let alpha_before = sac.entropy.as_ref().unwrap().log_alpha.to_json();
    let batch = Batch::<f64>::zeros(3, 2, 1);
    let err = sac.update(&batch, &mut rng).unwrap_err();
    assert!(err.to_string().contains("non-finite alpha loss"), "{err}");
    assert_eq!(
        sac.entropy.as_ref().unwrap().log_alpha.to_json(),
        alpha_before
    );
    assert_eq!(sac.updates, 0);

    // Finite values everywhere: the same agent steps normally.
    let (mut sac, mut rng) = small_sac(true);
    sac.update(&batch, &mut rng).unwrap();
    assert_eq!(sac.updates, 1);
}

#[test]
fn train_then_eval_cli_writes_log_checkpoint_table_and_histogram() {
    let dir = std::env::temp_dir().join(format!("qsac-train-eval-{}", std::process::id()));
    let run = |args: &[&str]| {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_qsac"))
            .args(args)
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout).into_owned();
        assert!(
            out.status.success(),
            "{text}{}",
            String::from_utf8_lossy(&out.stderr)
        );
        text
    };
    let config = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/sac.toml");
    let d = dir.to_str().unwrap();
    run(&[
        "train",
        "--quiet",
        "--config",
        config.to_str().unwrap(),
        "--episodes",
        "2",
        "--benchmark-episodes",
        "16",
        "--out",
        d,
    ]);
    let log = std::fs::read_to_string(dir.join("log.csv")).unwrap();
    let lines: Vec<&str> = log.lines().collect();
    assert_eq!(
        lines[0],
        "episode,steps,return,reached,wall_s,critic_loss,actor_loss"
    );
    assert_eq!(lines.len(), 3);
    assert!(dir.join("learning_curve.png").exists());
    let ckpt = dir.join("checkpoint.qsac");
    let hist = dir.join("eval_returns.png");
    let table = run(&[
        "eval",
        "--checkpoint",
        ckpt.to_str().unwrap(),
        "--episodes",
        "4",
        "--histogram",
        hist.to_str().unwrap(),
    ]);
    assert!(
        table.contains("count") && table.contains("failed"),
        "{table}"
    );
    assert!(dir.join("eval_returns.png").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}
