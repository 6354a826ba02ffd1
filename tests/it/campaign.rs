//! Campaigns end to end on tiny campaigns (a few short episodes with a short warm-up, so that
//! SAC updates run): the skip of finished cells, resume of a paused cell bit-identical to an
//! uninterrupted one, the per-cell lock, staleness under other numerics or another config,
//! damaged cells, the report's verdicts against hand-computed statistics, bad input on the
//! command line, and (ignored unless a Slurm runs here: `.ci/run` starts one) the Slurm round
//! trip.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::SystemTime;

use qsac::experiments::campaign::cell::{
    CELL_FORMAT, CellOptions, CellRecord, Provenance, read_cell, run_cell,
};
use qsac::experiments::campaign::report::{Verdict, judge};
use qsac::experiments::campaign::runner::{
    RunOptions, fingerprints, run_campaign, single_thread_pool, status,
};
use qsac::experiments::campaign::spec::{ClaimTest, Metric};
use qsac::experiments::campaign::{Campaign, CampaignDirs, CellRun, CellState};

pub(crate) fn configs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("configs")
}

pub(crate) fn tiny(name: &str, extra_sac: &str) -> String {
    let c = configs();
    format!(
        r#"
name = "{name}"
episodes = 3
seeds = [0, 1]
eval_episodes = 4
reference_episodes = 40
[overrides]
sac = {{ batch_size = 16, warmup_steps = 100{extra_sac} }}
[[arms]]
name = "sac"
config = "{sac}"
[[arms]]
name = "full_qsac"
config = "{fq}"
[[claims]]
id = "C"
statement = "full_qsac solves more often than sac"
tests = [{{ solves_more_often = {{ arm = "full_qsac", than = "sac" }} }}]
"#,
        sac = c.join("sac.toml").display(),
        fq = c.join("full_qsac.toml").display(),
    )
}

/// A fresh directory holding `campaign.toml` with `text`.
pub(crate) fn setup(tag: &str, text: &str) -> (PathBuf, Campaign, CampaignDirs) {
    let dir = std::env::temp_dir().join(format!("qsac-campaign-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("campaign.toml");
    std::fs::write(&file, text).unwrap();
    let c = Campaign::load(&file).unwrap();
    let dirs = CampaignDirs::new(
        &c,
        &dir.join("results/campaigns"),
        &dir.join("runs/campaigns"),
    );
    (dir, c, dirs)
}

/// Every arm, two cells at a time, no deadline.
pub(crate) fn all() -> RunOptions {
    RunOptions {
        jobs: 2,
        deadline: None,
        stop: None,
        arms: vec![],
        rerun_stale: false,
        start_any: false,
        tensorboard: None,
    }
}

/// The bytes of a cell's files that must not depend on timing or the machine: the episode
/// log, the policy, the evaluation, and the summary without its clocks and provenance.
fn cell_content(dir: &Path) -> (Vec<u8>, Vec<u8>, Vec<u8>, serde_json::Value) {
    let read = |f: &str| std::fs::read(dir.join(f)).unwrap();
    let mut summary: serde_json::Value = serde_json::from_slice(&read("summary.json")).unwrap();
    for key in [
        "wall_s",
        "cpu_s",
        "finished_unix_s",
        "commit",
        "cpu_model",
        "cpu_isa",
    ] {
        summary.as_object_mut().unwrap().remove(key);
    }
    (
        read("episodes.csv"),
        read("policy.qsacp"),
        read("eval_returns.json"),
        summary,
    )
}

#[test]
fn finished_cells_are_skipped_and_a_paused_cell_resumes_bit_identically() {
    let (_d1, c1, dirs1) = setup("straight", &tiny("t", ""));
    let r = run_campaign(&c1, &dirs1, &all()).unwrap();
    assert_eq!(r.finished.len(), 4, "{r:?}");
    assert!(r.failed.is_empty());
    let prints = fingerprints(&c1).unwrap();
    let (rows, _) = status(&c1, &dirs1, &prints);
    assert!(rows.iter().all(|r| r.done == 2 && r.todo == 0), "{rows:?}");
    let before: Vec<_> = c1
        .cells()
        .iter()
        .map(|&cell| std::fs::read(dirs1.cell(&c1, cell).join("summary.json")).unwrap())
        .collect();
    let again = run_campaign(&c1, &dirs1, &all()).unwrap();
    assert!(
        again.finished.is_empty() && again.failed.is_empty(),
        "{again:?}"
    );
    for (cell, b) in c1.cells().iter().zip(&before) {
        let now = std::fs::read(dirs1.cell(&c1, *cell).join("summary.json")).unwrap();
        assert_eq!(&now, b, "a finished cell was rewritten");
    }

    // The same campaign elsewhere, every cell paused after its first episode (a deadline in
    // the past), then resumed to the end.
    let (_d2, c2, dirs2) = setup("paused", &tiny("t", ""));
    let provenance = Provenance::detect();
    let pool = single_thread_pool();
    for cell in c2.cells() {
        let past = CellOptions {
            fingerprint: &prints[cell.arm],
            deadline: Some(SystemTime::UNIX_EPOCH),
            stop: None,
            rerun_stale: false,
            provenance: &provenance,
            threads: 1,
        };
        let r = pool.install(|| run_cell(&c2, &dirs2, cell, &past, &mut |_| {}).unwrap());
        assert!(matches!(r, CellRun::Paused(1)), "{r:?}");
        // Other tests of this binary spawn processes, and a child holds every open
        // descriptor of the parent (this cell's lock file included) from its fork to its
        // exec: for that moment the released lock still looks held. Look again briefly.
        let paused = (0..50).any(|_| {
            let state = &status(&c2, &dirs2, &prints).1[cell.index].1;
            let ok = matches!(state, CellState::Paused(_));
            if !ok {
                std::thread::sleep(std::time::Duration::from_millis(100));
            }
            ok
        });
        assert!(
            paused,
            "cell {} is not paused after its deadline",
            cell.index
        );
    }
    let r = run_campaign(&c2, &dirs2, &all()).unwrap();
    assert_eq!(r.finished.len(), 4, "{r:?}");
    for cell in c1.cells() {
        let a = cell_content(&dirs1.cell(&c1, cell));
        let b = cell_content(&dirs2.cell(&c2, cell));
        assert!(
            a == b,
            "cell {} differs after a pause and resume",
            cell.index
        );
    }
    // Different seeds give different cells (the comparison above is not vacuous).
    let s0 = cell_content(&dirs1.cell(&c1, c1.cell(0).unwrap()));
    let s1 = cell_content(&dirs1.cell(&c1, c1.cell(2).unwrap()));
    assert_ne!(s0.0, s1.0);
}

#[test]
fn a_locked_cell_is_skipped_and_shown_running() {
    let (_d, c, dirs) = setup("lock", &tiny("t", ""));
    let prints = fingerprints(&c).unwrap();
    let cell = c.cell(0).unwrap();
    let work = dirs.work_cell(&c, cell);
    std::fs::create_dir_all(&work).unwrap();
    let held = File::create(work.join("lock")).unwrap();
    held.lock().unwrap();
    let provenance = Provenance::detect();
    let opts = CellOptions {
        fingerprint: &prints[0],
        deadline: None,
        stop: None,
        rerun_stale: false,
        provenance: &provenance,
        threads: 1,
    };
    let r = run_cell(&c, &dirs, cell, &opts, &mut |_| {}).unwrap();
    assert!(matches!(r, CellRun::Locked), "{r:?}");
    assert!(matches!(
        status(&c, &dirs, &prints).1[0].1,
        CellState::Running(_)
    ));
    held.unlock().unwrap();
    let r = single_thread_pool().install(|| run_cell(&c, &dirs, cell, &opts, &mut |_| {}));
    assert!(matches!(r.unwrap(), CellRun::Finished(_)));
}

#[test]
fn other_numerics_or_another_config_make_a_cell_stale_and_damage_is_reported() {
    let text = tiny("t", "");
    let (dir, c, dirs) = setup("stale", &text);
    let prints = fingerprints(&c).unwrap();
    // Deterministic, and different per arm and per numerics-relevant config.
    assert_eq!(prints, fingerprints(&c).unwrap());
    assert_ne!(prints[0], prints[1]);
    let (_d, other, _) = setup("stale-lr", &tiny("t", ", lr = 1e-3"));
    let other_prints = fingerprints(&other).unwrap();
    assert_ne!(prints[0], other_prints[0]);
    assert_ne!(prints[1], other_prints[1]);

    let r = run_campaign(&c, &dirs, &all()).unwrap();
    assert_eq!(r.finished.len(), 4);
    let fake = vec!["xxh3:0000000000000000".to_string(); 2];
    let (rows, states) = status(&c, &dirs, &fake);
    assert!(rows.iter().all(|r| r.stale == 2 && r.done == 0), "{rows:?}");
    assert!(matches!(&states[0].1, CellState::Stale(_, why) if why.contains("fingerprint")));
    // Stale cells are not overwritten without --rerun-stale.
    let provenance = Provenance::detect();
    let opts = CellOptions {
        fingerprint: &fake[0],
        deadline: None,
        stop: None,
        rerun_stale: false,
        provenance: &provenance,
        threads: 1,
    };
    let r = run_cell(&c, &dirs, c.cell(0).unwrap(), &opts, &mut |_| {}).unwrap();
    assert!(matches!(r, CellRun::Stale(_)), "{r:?}");

    // The campaign file edited (another polyak factor): its cells no longer count.
    std::fs::write(
        dir.join("campaign.toml"),
        text.replace("warmup_steps = 100", "warmup_steps = 100, rho = 0.99"),
    )
    .unwrap();
    let edited = Campaign::load(&dir.join("campaign.toml")).unwrap();
    let (rows, _) = status(&edited, &dirs, &fingerprints(&edited).unwrap());
    assert!(rows.iter().all(|r| r.stale == 2), "{rows:?}");

    // One flipped byte or a truncated file: corrupt, named.
    let cell0 = dirs.cell(&c, c.cell(0).unwrap());
    let csv = cell0.join("episodes.csv");
    let mut bytes = std::fs::read(&csv).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 1;
    std::fs::write(&csv, &bytes).unwrap();
    let cell1 = dirs.cell(&c, c.cell(1).unwrap());
    let pol = cell1.join("policy.qsacp");
    let bytes = std::fs::read(&pol).unwrap();
    std::fs::write(&pol, &bytes[..bytes.len() - 3]).unwrap();
    let (rows, states) = status(&c, &dirs, &prints);
    assert_eq!(rows[0].corrupt + rows[1].corrupt, 2, "{rows:?}");
    assert!(matches!(&states[0].1, CellState::Corrupt(e) if e.contains("episodes.csv")));
    assert!(matches!(&states[1].1, CellState::Corrupt(e) if e.contains("policy.qsacp")));
    // A damaged cell is trained again; the damaged files are kept beside it.
    let r = run_campaign(&c, &dirs, &all()).unwrap();
    assert_eq!(r.finished.len(), 2, "{r:?}");
    assert!(read_cell(&cell0).is_ok() && read_cell(&cell1).is_ok());
    let kept = std::fs::read_dir(cell0.parent().unwrap())
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .file_name()
                .to_string_lossy()
                .contains("replaced")
        })
        .count();
    assert_eq!(kept, 1);
}

/// `n` copies of a real cell record with the solved flags and metric values set by hand.
pub(crate) fn records(base: &CellRecord, solved: &[bool], final_std: &[f64]) -> Vec<CellRecord> {
    solved
        .iter()
        .zip(final_std)
        .enumerate()
        .map(|(k, (&s, &v))| {
            let mut r = base.clone();
            r.summary.seed = k as u64;
            r.summary.solved_at = s.then_some(4000);
            r.summary.last1000_std_return = v;
            r
        })
        .collect()
}

#[test]
fn verdicts_follow_the_declared_rules_on_hand_computed_statistics() {
    let (_d, c, dirs) = setup("report", &tiny("t", ""));
    let opts = RunOptions {
        arms: vec![0],
        ..all()
    };
    run_campaign(&c, &dirs, &opts).unwrap();
    let base = read_cell(&dirs.cell(&c, c.cell(0).unwrap())).unwrap();
    assert_eq!(base.summary.format, CELL_FORMAT);
    let a = records(&base, &[true; 5], &[10.0, 11.0, 12.0, 13.0, 14.0]);
    let b = records(&base, &[false; 5], &[10.5, 11.5, 12.5, 13.5, 14.5]);
    let four = records(&base, &[true, true, true, true, false], &[1.0; 5]);
    let far = records(&base, &[false; 5], &[30.0, 31.0, 32.0, 33.0, 34.0]);
    let cells = |name: &str| match name {
        "a" => a.clone(),
        "b" => b.clone(),
        "four" => four.clone(),
        "far" => far.clone(),
        _ => Vec::new(),
    };
    let v = |t: ClaimTest| judge(&t, &cells, 2.0);
    let solves = |arm: &str| ClaimTest::Solves { arm: arm.into() };
    // 5/5: Wilson [0.5655, 1] lies above 1/2.
    let o = v(solves("a"));
    assert_eq!(o.verdict, Verdict::Supported, "{}", o.detail);
    assert!(o.detail.contains("[0.57, 1.00]"), "{}", o.detail);
    // 4/5: Wilson [0.3755, 0.9638] contains 1/2.
    assert_eq!(v(solves("four")).verdict, Verdict::Inconclusive);
    // 0/5: Wilson [0, 0.4345].
    assert_eq!(v(solves("b")).verdict, Verdict::Contradicted);
    assert_eq!(
        v(ClaimTest::DoesNotSolve { arm: "b".into() }).verdict,
        Verdict::Supported
    );
    assert_eq!(v(solves("nobody")).verdict, Verdict::NoData);
    // Fisher one-sided, 5/5 against 0/5: p = 1 / C(10, 5) = 1/252 = 0.0040.
    let more = |a: &str, b: &str| ClaimTest::SolvesMoreOften {
        arm: a.into(),
        than: b.into(),
    };
    let o = v(more("a", "b"));
    assert_eq!(o.verdict, Verdict::Supported);
    assert!(o.detail.contains("p = 0.0040"), "{}", o.detail);
    assert_eq!(v(more("b", "a")).verdict, Verdict::Contradicted);
    // 5/5 against 4/5: p = 1 - C(5,4) C(5,5) / C(10,9)... = 0.5: neither way significant.
    assert_eq!(v(more("a", "four")).verdict, Verdict::Inconclusive);
    // Welch on 10..14 against 10.5..14.5: difference -0.5, t = -0.5, p = 0.6305 (df = 8);
    // within the margin 2: supported. Against 30..34: p < 1e-6, difference 20: contradicted.
    let similar = |x: &str, y: &str| ClaimTest::Similar {
        arms: [x.into(), y.into()],
        metric: Metric::FinalStd,
        margin: None,
    };
    let o = v(similar("a", "b"));
    assert_eq!(o.verdict, Verdict::Supported, "{}", o.detail);
    assert!(o.detail.contains("p = 0.6305"), "{}", o.detail);
    assert_eq!(v(similar("a", "far")).verdict, Verdict::Contradicted);
    // A margin of 0.1 and no significant difference: inconclusive.
    let o = v(ClaimTest::Similar {
        arms: ["a".into(), "b".into()],
        metric: Metric::FinalStd,
        margin: Some(0.1),
    });
    assert_eq!(o.verdict, Verdict::Inconclusive);
    assert_eq!(
        Verdict::all(&[Verdict::Supported, Verdict::Contradicted]),
        Verdict::Contradicted
    );
    assert_eq!(
        Verdict::all(&[Verdict::Supported, Verdict::Supported]),
        Verdict::Supported
    );
    assert_eq!(
        Verdict::all(&[Verdict::Supported, Verdict::Inconclusive]),
        Verdict::Inconclusive
    );
}

pub(crate) fn qsac(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_qsac"))
        .current_dir(dir)
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn bad_campaign_files_fail_before_any_work_with_exit_2() {
    let dir = std::env::temp_dir().join(format!("qsac-campaign-bad-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let good = tiny("t", "");
    let cases = [
        (
            good.replace("episodes = 3", "episodes = 3\nepisodez = 4"),
            "episodez",
        ),
        (good.replace("sac.toml", "nope.toml"), "arms.sac.config"),
        (
            good.replace("name = \"full_qsac\"", "name = \"sac\""),
            "arms.sac",
        ),
        (good.replace("than = \"sac\"", "than = \"sak\""), "\"sak\""),
        (
            good.replace("warmup_steps = 100", "warmup_step = 100"),
            "warmup_step",
        ),
    ];
    for (text, key) in cases {
        std::fs::write(dir.join("bad.toml"), &text).unwrap();
        for cmd in ["status", "run", "report", "cells", "slurm"] {
            let out = qsac(&dir, &["campaign", cmd, "bad.toml"]);
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{cmd} {key}: {err}");
            assert!(
                err.contains(key) && err.contains("bad.toml"),
                "{cmd} {key}: {err}"
            );
        }
        assert!(!dir.join("results").exists() && !dir.join("runs").exists());
    }
    let out = qsac(&dir, &["campaign", "status", "missing.toml"]);
    assert_eq!(out.status.code(), Some(2));
    std::fs::write(dir.join("ok.toml"), &good).unwrap();
    let out = qsac(&dir, &["campaign", "cell", "ok.toml", "--index", "4"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.code() == Some(2) && err.contains("4 cells"),
        "{err}"
    );
    let out = qsac(&dir, &["campaign", "run", "ok.toml", "--until", "25:00"]);
    assert_eq!(out.status.code(), Some(2));
    let out = qsac(&dir, &["campaign", "run", "ok.toml", "--arms", "nope"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(!dir.join("results").exists() && !dir.join("runs").exists());
}

/// The TFRecords of one event file (payload lengths), framing and CRCs checked.
fn tfrecord_lengths(mut data: &[u8]) -> Vec<usize> {
    let mut out = Vec::new();
    while !data.is_empty() {
        let len = u64::from_le_bytes(data[..8].try_into().unwrap()) as usize;
        let crc = u32::from_le_bytes(data[8..12].try_into().unwrap());
        assert_eq!(crc, qsac::tensorboard::masked_crc32c(&data[..8]));
        let crc = u32::from_le_bytes(data[12 + len..16 + len].try_into().unwrap());
        assert_eq!(crc, qsac::tensorboard::masked_crc32c(&data[12..12 + len]));
        out.push(len);
        data = &data[16 + len..];
    }
    out
}

#[test]
fn tensorboard_events_are_written_per_trained_cell_and_not_for_skipped_ones() {
    let (dir, c, dirs) = setup("tensorboard", &tiny("tb", ""));
    let tb = dir.join("tb");
    let opts = RunOptions {
        arms: vec![0],
        tensorboard: Some(tb.clone()),
        ..all()
    };
    let files = |seed: u64| -> Vec<PathBuf> {
        let d = tb.join("tb").join("sac").join(format!("seed{seed}"));
        let mut v: Vec<PathBuf> = std::fs::read_dir(&d)
            .map(|r| r.map(|e| e.unwrap().path()).collect())
            .unwrap_or_default();
        v.sort();
        v
    };
    let r = run_campaign(&c, &dirs, &opts).unwrap();
    assert_eq!(r.finished.len(), 2, "{r:?}");
    for seed in [0, 1] {
        let f = files(seed);
        assert_eq!(f.len(), 1, "seed {seed}: {f:?}");
        // The version record, then one event per episode.
        assert_eq!(
            tfrecord_lengths(&std::fs::read(&f[0]).unwrap()).len(),
            1 + 3
        );
    }
    // Done cells are not run again: no new event file.
    let r = run_campaign(&c, &dirs, &opts).unwrap();
    assert!(r.finished.is_empty(), "{r:?}");
    assert_eq!((files(0).len(), files(1).len()), (1, 1));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_shipped_paper_campaigns_parse_and_cells_prints_one_command_per_cell() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    for (file, cells) in [
        ("campaigns/paper.toml", 80),
        ("campaigns/paper_b256.toml", 25),
    ] {
        let c = Campaign::load(&root.join(file)).unwrap();
        assert_eq!(c.cells().len(), cells, "{file}");
        let out = qsac(root, &["campaign", "cells", file]);
        assert!(out.status.success());
        let text = String::from_utf8_lossy(&out.stdout);
        assert_eq!(text.lines().count(), cells);
        assert!(text.lines().nth(3).unwrap().contains("--index 3"));
    }
    let paper = Campaign::load(&root.join("campaigns/paper.toml")).unwrap();
    assert!(paper.arms.iter().all(|a| a.config.sac.batch_size == 32));
    assert_eq!(paper.arms.len(), 8);
    assert_eq!(paper.claims.len(), 6);
}

/// Needs a running Slurm (`bash scripts/slurm-local.sh start`; `.ci/run` does it):
/// `cargo test --release --test integration campaign_slurm -- --ignored`.
#[test]
#[ignore]
fn campaign_slurm_round_trip_is_bit_identical_to_a_local_run() {
    let (slurm_dir, c, slurm_dirs) = setup("slurm", &tiny("t", ""));
    let out = qsac(
        &slurm_dir,
        &[
            "campaign",
            "slurm",
            "campaign.toml",
            "--time",
            "10",
            "--submit",
            "--wait",
        ],
    );
    assert!(
        out.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(slurm_dir.join("results/campaigns/t/README.md").exists());
    assert!(slurm_dir.join("results/campaigns/t/claims.json").exists());
    let (local_dir, c2, local_dirs) = setup("slurm-local", &tiny("t", ""));
    let out = qsac(&local_dir, &["campaign", "run", "campaign.toml"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for cell in c.cells() {
        let a = cell_content(&slurm_dirs.cell(&c, cell));
        let b = cell_content(&local_dirs.cell(&c2, cell));
        assert!(
            a == b,
            "cell {} differs between Slurm and a local run",
            cell.index
        );
    }
    // Submitted again with every cell done: refused (an empty `--array=` is a script sbatch
    // rejects), naming the command that aggregates.
    let out = qsac(
        &slurm_dir,
        &["campaign", "slurm", "campaign.toml", "--submit", "--wait"],
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("cells are done") && err.contains("campaign report"),
        "{err}"
    );
}

/// A campaign of one `sac` cell long enough to be stopped in the middle.
fn one_long_cell(name: &str) -> String {
    format!(
        r#"
name = "{name}"
episodes = 40
seeds = [0]
eval_episodes = 4
reference_episodes = 40
[overrides]
sac = {{ batch_size = 16, warmup_steps = 100 }}
[[arms]]
name = "sac"
config = "{sac}"
"#,
        sac = configs().join("sac.toml").display(),
    )
}

/// Slurm's time limit, as the array script asks for it (`--signal=B:TERM@...`: SIGTERM to
/// the batch shell, which is qsac): the task checkpoints after its episode and ends; the
/// report job, which can never run after a failed task, leaves the queue instead of waiting
/// forever; submitting again resumes the cell, which ends with the bits of a local run.
/// Needs a running Slurm, as the round trip above.
#[test]
#[ignore]
fn campaign_slurm_sigterm_checkpoints_the_cell_and_a_resubmission_resumes_it_bit_identically() {
    let text = one_long_cell("sig");
    let (slurm_dir, c, slurm_dirs) = setup("slurm-sigterm", &text);
    let cell = c.cells()[0];
    let work = slurm_dirs.work_cell(&c, cell);
    let child = Command::new(env!("CARGO_BIN_EXE_qsac"))
        .current_dir(&slurm_dir)
        .args(["campaign", "slurm", "campaign.toml", "--time", "10"])
        .args(["--submit", "--wait"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the task has trained a few episodes, then signal it as its time limit would.
    let t0 = std::time::Instant::now();
    loop {
        let episodes = std::fs::read_to_string(work.join("progress.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .and_then(|p| p["episodes"].as_u64())
            .unwrap_or(0);
        if episodes >= 3 {
            break;
        }
        assert!(
            t0.elapsed() < std::time::Duration::from_secs(120),
            "the Slurm task trained fewer than 3 episodes in two minutes"
        );
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let scancel = Command::new("scancel")
        .args(["--batch", "--signal=TERM", "--name=qsac-sig-cells"])
        .output()
        .unwrap();
    assert!(scancel.status.success(), "{scancel:?}");
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("submitting the campaign again resumes it"),
        "{err}"
    );
    let (_, states) = status(&c, &slurm_dirs, &fingerprints(&c).unwrap());
    assert!(
        matches!(states[0].1, CellState::Paused(_)),
        "after SIGTERM: {:?}",
        states[0].1
    );
    let out = qsac(
        &slurm_dir,
        &[
            "campaign",
            "slurm",
            "campaign.toml",
            "--time",
            "10",
            "--submit",
            "--wait",
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (local_dir, c2, local_dirs) = setup("slurm-sigterm-local", &text);
    let out = qsac(&local_dir, &["campaign", "run", "campaign.toml"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        cell_content(&slurm_dirs.cell(&c, cell))
            == cell_content(&local_dirs.cell(&c2, c2.cells()[0])),
        "the cell stopped by SIGTERM under Slurm and resumed differs from a local run"
    );
}
