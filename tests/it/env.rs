//! The arm environment through the `Env` trait, the benchmark end to end, rendering to files,
//! and the `qsac benchmark` command line.

use std::process::Command;

use qsac::rl::env::render::EpisodeRecorder;
use qsac::rl::env::{ArmConfig, ArmEnv, Env};
use qsac::rl::ik_policy::{DEFAULT_C1, DEFAULT_C2, IkPolicy, run_benchmark};

fn tmp_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("qsac-it-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn env_works_as_a_trait_object() {
    let mut env: Box<dyn Env> = Box::new(ArmEnv::new(ArmConfig::default(), 1).unwrap());
    assert_eq!(env.observation_space().dim(), 6);
    assert_eq!(env.action_space().low, vec![-1.0, -1.0]);
    let obs = env.reset(Some(2));
    assert!(env.observation_space().contains(&obs));
    let s = env.step(&[0.3, -0.3]).unwrap();
    assert!(env.observation_space().contains(&s.obs));
}

#[test]
fn benchmark_reaches_every_sampled_target() {
    let cfg = ArmConfig::default();
    let p = IkPolicy::new(&cfg, DEFAULT_C1, DEFAULT_C2).unwrap();
    let r = run_benchmark(&cfg, &p, 300, 42, &|_| {}).unwrap();
    assert_eq!(r.failed, 0);
    assert!(r.episodes.iter().all(|e| e.solved));
    // The paper's maximum is 58 steps; the literal-phi trap gives 100+.
    assert!(r.steps.max <= 60.0, "max steps {}", r.steps.max);
    // Return = 5 - (sum of the distances of the steps before the last), so at most 5.
    assert!(r.ret.max <= 5.0);
}

#[test]
fn episode_renders_to_png_frames_and_gif() {
    let cfg = ArmConfig::default();
    let p = IkPolicy::new(&cfg, DEFAULT_C1, DEFAULT_C2).unwrap();
    let mut env = ArmEnv::new(cfg, 3).unwrap();
    let mut obs = env.reset(Some(3));
    let mut rec = EpisodeRecorder::new();
    rec.push(env.view());
    loop {
        let t = env.step_into(&p.act(&obs), &mut obs).unwrap();
        rec.push(env.view());
        if t.done() {
            break;
        }
    }
    let dir = tmp_dir("render");
    let frames = rec.write_pngs(&dir.join("frames"), (120, 120)).unwrap();
    assert_eq!(frames.len(), rec.frames.len());
    assert_eq!(&std::fs::read(&frames[0]).unwrap()[1..4], b"PNG");
    let gif = dir.join("episode.gif");
    rec.write_gif(&gif, (120, 120), 50.0).unwrap();
    assert_eq!(&std::fs::read(&gif).unwrap()[..6], b"GIF89a");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn cli_benchmark_json_shape() {
    let dir = tmp_dir("cli");
    let out = Command::new(env!("CARGO_BIN_EXE_qsac"))
        .args([
            "ik-benchmark",
            "--episodes",
            "40",
            "--seed",
            "5",
            "--json",
            "--plot",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in ["steps", "return"] {
        for field in ["count", "mean", "std", "min", "p25", "p50", "p75", "max"] {
            assert!(v[key][field].is_number(), "{key}.{field} in {v}");
        }
        assert_eq!(v[key]["count"], 40);
    }
    assert_eq!(v["failed"], 0);
    for f in ["benchmark_return.png", "benchmark_steps.png"] {
        assert_eq!(&std::fs::read(dir.join(f)).unwrap()[1..4], b"PNG");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn cli_benchmark_rejects_bad_arguments() {
    for args in [
        &["ik-benchmark", "--episodes", "0"][..],
        &["ik-benchmark", "--c1", "-1"],
        &["benchmark", "--c1", "-1"],
        &["benchmark", "--c2", "nan"],
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_qsac"))
            .args(args)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("error"), "{args:?}");
        // The old name still works and says what it is called now (once its flags parse).
        if args[2] != "-1" {
            let note = err.contains("now `qsac ik-benchmark`");
            assert_eq!(args[0] == "benchmark", note, "{err}");
        }
    }
}

#[test]
fn literal_phi_reading_falls_into_the_trap() {
    // Without the explicit tie-break, link 2 goes the long way round for theta* >= pi targets
    // of the inertia form: the paper's maximum of 58 steps is far exceeded.
    let cfg = ArmConfig::default();
    let p = IkPolicy {
        literal_phi: true,
        ..IkPolicy::new(&cfg, DEFAULT_C1, DEFAULT_C2).unwrap()
    };
    let r = run_benchmark(&cfg, &p, 300, 42, &|_| {}).unwrap();
    assert!(r.steps.max > 80.0, "max steps {}", r.steps.max);
}
