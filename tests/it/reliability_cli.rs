//! Reliability of the command line around files and settings (issue 34, round two): inputs
//! that are not regular files or are too large, results kept when a figure cannot be written,
//! temporary files cleaned up, a resumed run keeping its reference and refusing another
//! config's checkpoint, messages that say what is wrong, settings refused with a reason, and
//! read-only commands that write nothing next to their input by default.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use crate::cli_util::{fails_with, fresh_dir, qsac};
use std::time::{Duration, Instant};

fn dir(tag: &str) -> PathBuf {
    fresh_dir("rel", tag)
}

fn repo(rel: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(rel)
        .to_str()
        .unwrap()
        .to_string()
}

#[test]
fn a_device_or_an_oversized_file_given_as_input_is_refused_at_once() {
    let d = dir("devzero");
    let run = d.join("run");
    std::fs::create_dir_all(&run).unwrap();
    std::os::unix::fs::symlink("/dev/zero", run.join("checkpoint.qsac")).unwrap();
    let run = run.to_str().unwrap();
    let out = d.join("x");
    let out = out.to_str().unwrap();
    let cases: [&[&str]; 6] = [
        &["campaign", "status", "/dev/zero"],
        &["train", "--config", "/dev/zero"],
        &["circuit", "eval", "/dev/zero"],
        &["eval", "--checkpoint", "/dev/zero", "--histogram", out],
        &["train", "--resume", run],
        &["plot", "curve", "/dev/zero", "--out", out],
    ];
    for args in cases {
        let t0 = Instant::now();
        let named = if args[1] == "--resume" {
            "checkpoint.qsac"
        } else {
            "/dev/zero"
        };
        fails_with(args, &[named, "is a character device, not a regular file"]);
        // It grew to gigabytes within seconds before.
        assert!(t0.elapsed() < Duration::from_secs(20), "{args:?}");
    }
    fails_with(
        &["train", "--config", d.to_str().unwrap()],
        &["is a directory, not a regular file"],
    );
    // A sparse 65 MiB config: over the 64 MiB text cap, refused before it is read.
    let big = d.join("big.toml");
    std::fs::File::create(&big)
        .unwrap()
        .set_len(65 << 20)
        .unwrap();
    fails_with(
        &["train", "--config", big.to_str().unwrap()],
        &[
            "big.toml",
            "68157440 bytes",
            "limit of 67108864 bytes (64.0 MiB)",
        ],
    );
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn a_byte_order_mark_at_the_start_of_a_config_is_accepted() {
    let d = dir("bom");
    let text = std::fs::read_to_string(repo("configs/sac.toml")).unwrap();
    let cfg = d.join("sac.toml");
    std::fs::write(&cfg, format!("\u{feff}{text}")).unwrap();
    let out = qsac(&["models", "--config", cfg.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("Total params: 4801"));
    std::fs::remove_dir_all(&d).unwrap();
}

/// A committed campaign cell's policy copied under `<d>/results/.../seed0/`, as a user would
/// find it in a checkout.
fn committed_policy(d: &Path) -> PathBuf {
    let cell = d.join("results/campaigns/paper/sac/seed0");
    std::fs::create_dir_all(&cell).unwrap();
    let policy = cell.join("policy.qsacp");
    std::fs::copy(
        repo("results/campaigns/paper/sac/seed0/policy.qsacp"),
        &policy,
    )
    .unwrap();
    policy
}

#[test]
fn eval_prints_its_results_before_reporting_that_the_histogram_failed() {
    let d = dir("evalhist");
    let policy = committed_policy(&d);
    let blocker = d.join("a-file");
    std::fs::write(&blocker, "in the way").unwrap();
    let bad = blocker.join("h.png");
    for json in [false, true] {
        let mut args = vec![
            "eval",
            "--checkpoint",
            policy.to_str().unwrap(),
            "--episodes",
            "3",
            "--histogram",
            bad.to_str().unwrap(),
        ];
        if json {
            args.push("--json");
        }
        let out = qsac(&args);
        let (stdout, stderr) = (
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr),
        );
        assert_eq!(out.status.code(), Some(2), "{stderr}");
        assert!(
            stderr.contains("a-file") && stderr.contains("the evaluation is printed above"),
            "{stderr}"
        );
        if json {
            let v: serde_json::Value = serde_json::from_str(&stdout).expect("the JSON report");
            assert!(v["failed"].is_u64() && v["return"].is_object(), "{stdout}");
        } else {
            assert!(
                stdout.contains("3 episodes") && stdout.contains("failed"),
                "{stdout}"
            );
        }
    }
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn eval_of_a_committed_cell_writes_nothing_next_to_it_by_default() {
    let d = dir("evaldefault");
    let policy = committed_policy(&d);
    let cwd = d.join("elsewhere");
    std::fs::create_dir_all(&cwd).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_qsac"))
        .args([
            "eval",
            "--checkpoint",
            policy.to_str().unwrap(),
            "--episodes",
            "2",
        ])
        .current_dir(&cwd)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let cell = policy.parent().unwrap();
    let mut names: Vec<String> = std::fs::read_dir(cell)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["policy.qsacp"], "eval wrote into the cell");
    assert!(cwd.join("runs/eval/sac/eval_returns.png").is_file());
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("histogram: runs/eval/sac/eval_returns.png")
    );
    std::fs::remove_dir_all(&d).unwrap();
}

/// Classical SAC with a short warm-up and a small batch; a checkpoint after every episode.
fn tiny_config(d: &Path, name: &str, edit: impl Fn(String) -> String) -> PathBuf {
    let text = std::fs::read_to_string(repo("configs/sac.toml"))
        .unwrap()
        .replace("batch_size = 256", "batch_size = 16")
        .replace("warmup_steps = 1000", "warmup_steps = 100")
        .replace("episodes = 5000", "episodes = 3")
        .replace("checkpoint_every = 250", "checkpoint_every = 1");
    let path = d.join(name);
    std::fs::write(&path, edit(text)).unwrap();
    path
}

fn ok(args: &[&str]) -> String {
    let out = qsac(args);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{args:?}: {err}");
    err
}

#[test]
fn a_resumed_run_keeps_the_benchmark_reference_it_was_started_with() {
    let d = dir("reference");
    let cfg = tiny_config(&d, "tiny.toml", |t| t);
    let run = d.join("run");
    let (cfg, run) = (cfg.to_str().unwrap(), run.to_str().unwrap());
    let first = ok(&[
        "train",
        "--quiet",
        "--config",
        cfg,
        "--out",
        run,
        "--benchmark-episodes",
        "30",
    ]);
    assert!(first.contains("over 30 episodes"), "{first}");
    // Resumed without the flag: the recorded 30-episode reference, not the 8000 default.
    let resumed = ok(&["train", "--quiet", "--resume", run, "--episodes", "4"]);
    assert!(resumed.contains("over 30 episodes"), "{resumed}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("run/summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["reference"]["episodes"], 30);
    assert_eq!(summary["episodes"], 4);
    // Another reference named explicitly is refused, naming both.
    fails_with(
        &[
            "train",
            "--resume",
            run,
            "--episodes",
            "5",
            "--benchmark-episodes",
            "40",
        ],
        &["--benchmark-episodes 40", "over 30 episodes", "run.json"],
    );
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn resuming_a_checkpoint_of_another_config_is_refused() {
    let d = dir("swapped");
    let cfg = tiny_config(&d, "tiny.toml", |t| t);
    let other = tiny_config(&d, "other.toml", |t| {
        t.replace("gamma = 0.99", "gamma = 0.98")
    });
    let (a, b) = (d.join("a"), d.join("b"));
    for (c, out) in [(&cfg, &a), (&other, &b)] {
        ok(&[
            "train",
            "--quiet",
            "--config",
            c.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--benchmark-episodes",
            "20",
        ]);
    }
    let own = std::fs::read(a.join("checkpoint.qsac")).unwrap();
    std::fs::copy(b.join("checkpoint.qsac"), a.join("checkpoint.qsac")).unwrap();
    let log = std::fs::read(a.join("log.csv")).unwrap();
    fails_with(
        &["train", "--resume", a.to_str().unwrap(), "--episodes", "5"],
        &[
            "checkpoint.qsac",
            "run.json",
            "sac.gamma",
            "another run's checkpoint",
        ],
    );
    // Nothing of the run was touched.
    assert_eq!(std::fs::read(a.join("log.csv")).unwrap(), log);
    // With its own checkpoint back, it resumes.
    std::fs::write(a.join("checkpoint.qsac"), own).unwrap();
    ok(&[
        "train",
        "--quiet",
        "--resume",
        a.to_str().unwrap(),
        "--episodes",
        "4",
    ]);
    std::fs::remove_dir_all(&d).unwrap();
}

/// A one-arm campaign of classical SAC in `d` (`campaign.toml`), `episodes` long.
fn tiny_campaign(d: &Path, episodes: usize, extra: &str) -> PathBuf {
    let text = format!(
        r#"
name = "t"
episodes = {episodes}
seeds = [0]
eval_episodes = 2
reference_episodes = 20
[overrides]
sac = {{ batch_size = 16, warmup_steps = 100{extra} }}
[[arms]]
name = "sac"
config = "{sac}"
[[arms]]
name = "sac_3k"
config = "{sac3k}"
[[claims]]
id = "C"
statement = "sac solves more often than sac_3k"
tests = [{{ solves_more_often = {{ arm = "sac", than = "sac_3k" }} }}]
"#,
        sac = repo("configs/sac.toml"),
        sac3k = repo("configs/sac_3k.toml"),
    );
    let path = d.join("campaign.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn in_dir(d: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_qsac"))
        .args(args)
        .current_dir(d)
        .output()
        .unwrap()
}

#[test]
fn misleading_messages_now_say_what_is_wrong() {
    let d = dir("messages");
    // An override `lr = nan` was "invalid type: null".
    tiny_campaign(&d, 3, ", lr = nan");
    let out = in_dir(&d, &["campaign", "status", "campaign.toml"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("sac.lr = NaN: must be a finite number") && !err.contains("null"),
        "{err}"
    );
    // The job array asks for SIGTERM ahead of its time limit, delivered to qsac itself.
    tiny_campaign(&d, 3, "");
    let out = in_dir(&d, &["campaign", "slurm", "campaign.toml", "--time", "10"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let script = std::fs::read_to_string(d.join("runs/campaigns/t/slurm/cells.sbatch")).unwrap();
    assert!(
        script.contains("#SBATCH --array=0-1\n")
            && script.contains("\n#SBATCH --signal=B:TERM@300\n")
            && script.contains("\nexec "),
        "{script}"
    );
    std::fs::remove_dir_all(d.join("runs/campaigns/t/slurm")).unwrap();
    // A finished campaign: `slurm` wrote `#SBATCH --array=` (empty); now it refuses.
    let out = in_dir(&d, &["campaign", "run", "campaign.toml", "--jobs", "2"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = in_dir(&d, &["campaign", "slurm", "campaign.toml"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("all 2 cells are done") && err.contains("nothing was written"),
        "{err}"
    );
    assert!(!d.join("runs/campaigns/t/slurm/cells.sbatch").exists());
    // `status` exited 0 with a corrupt cell; now 1, the cell listed.
    let out = in_dir(&d, &["campaign", "status", "campaign.toml"]);
    assert_eq!(out.status.code(), Some(0));
    let episodes = d.join("results/campaigns/t/sac/seed0/episodes.csv");
    let mut bytes = std::fs::read(&episodes).unwrap();
    bytes[40] ^= 1;
    std::fs::write(&episodes, bytes).unwrap();
    let out = in_dir(&d, &["campaign", "status", "campaign.toml"]);
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    assert_eq!(out.status.code(), Some(1), "{stdout}{stderr}");
    assert!(
        stdout.contains("corrupt") && stderr.contains("1 corrupt cells"),
        "{stdout}{stderr}"
    );
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn robustness_at_strength_zero_names_only_the_csv_it_wrote() {
    let d = dir("robust0");
    let stem = d.join("sweep");
    let policy = format!(
        "fq={}",
        repo("results/campaigns/paper/full_qsac/seed0/policy.qsacp")
    );
    let out = qsac(&[
        "robustness",
        "--policy",
        &policy,
        "--noise",
        "depolarizing",
        "--strengths",
        "0",
        "--episodes",
        "2",
        "--out",
        stem.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("sweep.csv (no figure") && !stdout.contains(".png"),
        "{stdout}"
    );
    assert!(d.join("sweep.csv").is_file() && !d.join("sweep.png").exists());
    // A repeated --noise key is refused (the last value won silently).
    fails_with(
        &[
            "robustness",
            "--policy",
            &policy,
            "--noise",
            "depolarizing,depolarizing",
            "--strengths",
            "0.1",
            "--out",
            stem.to_str().unwrap(),
        ],
        &["\"depolarizing\" is given twice"],
    );
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn settings_that_did_nothing_are_refused_with_a_reason() {
    let d = dir("settings");
    for (edit, want) in [
        (
            ("updates_per_step = 1", "updates_per_step = 0"),
            "updates_per_step = 0",
        ),
        (
            ("batch_size = 256", "batch_size = 2000000"),
            "buffer_capacity",
        ),
    ] {
        let cfg = tiny_config(&d, "bad.toml", |t| {
            t.replace("batch_size = 16", "batch_size = 256")
                .replace(edit.0, edit.1)
        });
        fails_with(
            &[
                "train",
                "--config",
                cfg.to_str().unwrap(),
                "--out",
                "/nonexistent/x",
            ],
            &[want, "bad.toml"],
        );
    }
    // A campaign whose cells could never fill a batch is refused, naming the arithmetic.
    let text = std::fs::read_to_string(tiny_campaign(&d, 3, ""))
        .unwrap()
        .replace("batch_size = 16", "batch_size = 5000");
    std::fs::write(d.join("campaign.toml"), text).unwrap();
    let out = in_dir(&d, &["campaign", "status", "campaign.toml"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("sac.batch_size = 5000")
            && err.contains("3 episodes of at most 250 steps give at most 750"),
        "{err}"
    );
    // A `train` smoke run that is too short to learn is said, not refused.
    let cfg = tiny_config(&d, "short.toml", |t| {
        t.replace("batch_size = 16", "batch_size = 600")
    });
    let out = d.join("short");
    let err = ok(&[
        "train",
        "--quiet",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--episodes",
        "2",
        "--benchmark-episodes",
        "20",
    ]);
    assert!(err.contains("note: sac.batch_size = 600"), "{err}");
    // solves_more_often of an arm against itself could never hold.
    let text = std::fs::read_to_string(tiny_campaign(&d, 3, ""))
        .unwrap()
        .replace("than = \"sac_3k\"", "than = \"sac\"");
    std::fs::write(d.join("campaign.toml"), text).unwrap();
    let out = in_dir(&d, &["campaign", "status", "campaign.toml"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("compares the arm \"sac\" with itself"),
        "{err}"
    );
    // A repeated --noise key of eval and circuit eval.
    let circuit = d.join("c.json");
    std::fs::write(
        &circuit,
        r#"{"qubits": 1, "params": [0.3], "ops": [{"gate": "rx", "wires": [0], "param": 0}]}"#,
    )
    .unwrap();
    fails_with(
        &[
            "circuit",
            "eval",
            circuit.to_str().unwrap(),
            "--noise",
            "readout=0.1,readout_p01=0.2",
        ],
        &["\"readout_p01\" sets what \"readout\" already set"],
    );
    fails_with(
        &[
            "eval",
            "--checkpoint",
            "/nonexistent/c.qsac",
            "--noise",
            "depolarizing=0.1,depolarizing=0.2",
        ],
        &["\"depolarizing\" is given twice"],
    );
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn plot_curve_labels_by_arm_and_refuses_to_average_different_configs() {
    let d = dir("curve");
    let cell = |arm: &str| repo(&format!("results/campaigns/paper/{arm}/seed0/episodes.csv"));
    let (sac, fq) = (cell("sac"), cell("full_qsac"));
    let stem = d.join("curve.png");
    let out = qsac(&["plot", "curve", &sac, &fq, "--out", stem.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // Labelled by arm (it was "seed0: 2 run(s)", one curve of both), files named as written.
    assert!(
        stdout.contains("sac: 1 run(s)") && stdout.contains("full_qsac: 1 run(s)"),
        "{stdout}"
    );
    assert!(!stdout.contains("png.png"), "{stdout}");
    assert!(
        stdout.contains(&format!("{} and ", stem.display())),
        "{stdout}"
    );
    assert!(d.join("curve.png").is_file() && d.join("curve.svg").is_file());
    fails_with(
        &[
            "plot",
            "curve",
            &sac,
            &fq,
            "--label",
            "x",
            "--label",
            "x",
            "--out",
            stem.to_str().unwrap(),
        ],
        &[
            "runs of different configs",
            "summary.json",
            "different --label",
        ],
    );
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn sigterm_to_a_campaign_cell_checkpoints_it_and_the_cell_finishes_with_the_same_bits() {
    let (stopped, straight) = (dir("cellterm"), dir("cellstraight"));
    for d in [&stopped, &straight] {
        tiny_campaign(d, 40, "");
    }
    let cell = ["campaign", "cell", "campaign.toml", "--index", "0"];
    let out = in_dir(&straight, &cell);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let child = Command::new(env!("CARGO_BIN_EXE_qsac"))
        .args(cell)
        .current_dir(&stopped)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let log = stopped.join("runs/campaigns/t/sac/seed0/log.csv");
    let t0 = Instant::now();
    while std::fs::read_to_string(&log).map_or(0, |t| t.lines().count()) < 4 {
        assert!(t0.elapsed() < Duration::from_secs(60), "no episodes");
        std::thread::sleep(Duration::from_millis(20));
    }
    // SAFETY: kill(2) on the pid of a child this test spawned and has not reaped.
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGTERM) }, 0);
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(143), "{err}");
    assert!(err.contains("stopped at episode"), "{err}");
    assert!(
        stopped
            .join("runs/campaigns/t/sac/seed0/checkpoint.qsac")
            .is_file()
    );
    assert!(!stopped.join("results/campaigns/t/sac/seed0").exists());
    let out = in_dir(&stopped, &cell);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let policy = |d: &Path| std::fs::read(d.join("results/campaigns/t/sac/seed0/policy.qsacp"));
    assert_eq!(policy(&stopped).unwrap(), policy(&straight).unwrap());
    for d in [stopped, straight] {
        std::fs::remove_dir_all(&d).unwrap();
    }
}
