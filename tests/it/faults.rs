//! Faults injected into training: `qsac train` killed with SIGKILL at many moments (the
//! checkpoint is written after every episode, so kills land in writes too) and resumed each
//! time, against an uninterrupted run; a crash's half-written temporary files (removed by the
//! next resume); a disk that is full when the checkpoint is written (no temporary file left); two processes on one run directory; a damaged
//! checkpoint; and what `--resume` refuses.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;

use qsac::experiments::load_config;
use qsac::experiments::run::{CHECKPOINT, LOG, RunDirLock, train_to_dir};
use qsac::rl::train::read_checkpoint_policy;

fn qsac() -> Command {
    Command::new(env!("CARGO_BIN_EXE_qsac"))
}

fn run(args: &[&str]) -> Output {
    qsac().args(args).output().unwrap()
}

/// `qsac train --quiet --config CONFIG --out OUT` with a short benchmark, expected to succeed.
fn train_ok(config: &str, out: &Path) {
    let out = run(&[
        "train",
        "--quiet",
        "--config",
        config,
        "--out",
        out.to_str().unwrap(),
        "--benchmark-episodes",
        "20",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn fresh_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("qsac-faults-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Classical SAC with a short warm-up and a small batch, so that updates (and their Adam
/// states) are part of what a checkpoint must carry; a checkpoint after every episode.
fn tiny_config(dir: &Path, episodes: usize) -> PathBuf {
    let text =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/sac.toml"))
            .unwrap()
            .replace("batch_size = 256", "batch_size = 16")
            .replace("warmup_steps = 1000", "warmup_steps = 100")
            .replace("episodes = 5000", &format!("episodes = {episodes}"))
            .replace("checkpoint_every = 250", "checkpoint_every = 1");
    let path = dir.join("tiny.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// The log without its wall-clock column.
fn log_rows(dir: &Path) -> Vec<String> {
    std::fs::read_to_string(dir.join(LOG))
        .unwrap()
        .lines()
        .map(|l| {
            let mut f: Vec<&str> = l.split(',').collect();
            f.remove(4);
            f.join(",")
        })
        .collect()
}

fn final_state(dir: &Path) -> (String, usize) {
    let (_, actor, log) = read_checkpoint_policy(&dir.join(CHECKPOINT)).unwrap();
    (actor.to_json(), log.len())
}

#[test]
fn sigkill_at_random_moments_then_resume_equals_an_uninterrupted_run() {
    let dir = fresh_dir("kill");
    let episodes = 30;
    let cfg = tiny_config(&dir, episodes);
    let cfg = cfg.to_str().unwrap();
    let straight = dir.join("straight");
    train_ok(cfg, &straight);

    let killed = dir.join("killed");
    let k = killed.to_str().unwrap();
    // A fixed sequence of kill delays (an LCG), 20-600 ms: some land before the first
    // checkpoint, some in the middle of writes.
    let mut x: u64 = 12345;
    let (mut kills, mut finished) = (0, false);
    for _ in 0..40 {
        let mut cmd = qsac();
        if killed.join(CHECKPOINT).exists() {
            cmd.args([
                "train",
                "--quiet",
                "--resume",
                k,
                "--benchmark-episodes",
                "20",
            ]);
        } else {
            // Killed before its first checkpoint: nothing to resume, so start it again
            // (a log with episodes in it is refused without `--overwrite`).
            cmd.args([
                "train",
                "--quiet",
                "--config",
                cfg,
                "--out",
                k,
                "--benchmark-episodes",
                "20",
                "--overwrite",
            ]);
        }
        let mut child = cmd
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        std::thread::sleep(Duration::from_millis(20 + (x >> 33) % 580));
        if child.try_wait().unwrap().is_some() {
            finished = true;
            break;
        }
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        kills += 1;
        // Whatever the moment, the checkpoint in place is whole (or not yet written).
        if killed.join(CHECKPOINT).exists() {
            read_checkpoint_policy(&killed.join(CHECKPOINT)).expect("a whole checkpoint");
        }
    }
    if !finished {
        let out = run(&[
            "train",
            "--quiet",
            "--resume",
            k,
            "--benchmark-episodes",
            "20",
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    assert!(
        kills >= 3,
        "only {kills} kills: the run is too short to test anything"
    );
    assert_eq!(
        log_rows(&killed),
        log_rows(&straight),
        "after {kills} kills"
    );
    assert_eq!(final_state(&killed), final_state(&straight));
    assert_eq!(final_state(&killed).1, episodes);
    // A finished run is not resumed silently.
    let out = run(&["train", "--quiet", "--resume", k]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.code() == Some(2) && err.contains("is finished"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_full_disk_at_checkpoint_time_is_a_clear_error_and_the_last_checkpoint_survives() {
    let dir = fresh_dir("full");
    let cfg = load_config(&tiny_config(&dir, 2)).unwrap();
    let run_dir = dir.join("run");
    train_to_dir(cfg.clone(), &run_dir, false, 2, None, &mut |_| {
        std::ops::ControlFlow::Continue(())
    })
    .unwrap();
    let before = std::fs::read(run_dir.join(CHECKPOINT)).unwrap();
    // What a crash in the middle of a write leaves: a partial temporary file of another
    // process. It is never read.
    let leftovers = [
        run_dir.join(format!("{CHECKPOINT}.tmp-999999")),
        run_dir.join(format!("{LOG}.tmp-999998")),
    ];
    for f in &leftovers {
        std::fs::write(f, &before[..100]).unwrap();
    }
    // The next checkpoint's temporary file goes to a full disk.
    let tmp = run_dir.join(format!("{CHECKPOINT}.tmp-{}", std::process::id()));
    std::os::unix::fs::symlink("/dev/full", &tmp).unwrap();
    let err = train_to_dir(cfg.clone(), &run_dir, true, 4, None, &mut |_| {
        std::ops::ControlFlow::Continue(())
    })
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("No space left") && err.contains(CHECKPOINT),
        "{err}"
    );
    assert_eq!(std::fs::read(run_dir.join(CHECKPOINT)).unwrap(), before);
    // The failed write removed its temporary file (here the link to the full disk).
    assert!(
        std::fs::symlink_metadata(&tmp).is_err(),
        "{} left behind",
        tmp.display()
    );
    // With space again, the run resumes from the surviving checkpoint to the end, and the
    // leftovers of the crashed process are gone.
    train_to_dir(cfg, &run_dir, true, 4, None, &mut |_| {
        std::ops::ControlFlow::Continue(())
    })
    .unwrap();
    assert_eq!(final_state(&run_dir).1, 4);
    for f in &leftovers {
        assert!(!f.exists(), "{} left behind", f.display());
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn an_output_that_cannot_be_made_fails_before_the_benchmark() {
    // Root ignores permission bits, so the unwritable places are a regular file in the way and
    // sysfs, which refuses new directories to everyone.
    let dir = fresh_dir("unwritable");
    let cfg = tiny_config(&dir, 2);
    let blocker = dir.join("a-file");
    std::fs::write(&blocker, "not a directory").unwrap();
    let mut places = vec![blocker.join("run")];
    if Path::new("/sys/kernel").is_dir() {
        places.push(PathBuf::from("/sys/qsac-faults-run"));
    }
    for out in &places {
        let o = run(&[
            "train",
            "--quiet",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(
            err.contains(&format!("creating the run directory {}", out.display())),
            "{err}"
        );
        assert!(
            !err.contains("deterministic benchmark"),
            "the benchmark ran first: {err}"
        );
        assert!(!out.exists());
    }
    assert_eq!(
        std::fs::read_to_string(&blocker).unwrap(),
        "not a directory"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn one_writer_per_run_directory_and_damaged_checkpoints_are_refused() {
    let dir = fresh_dir("lock");
    let cfg_path = tiny_config(&dir, 2);
    let run_dir = dir.join("run");
    let held = RunDirLock::acquire(&run_dir).unwrap();
    let out = run(&[
        "train",
        "--quiet",
        "--config",
        cfg_path.to_str().unwrap(),
        "--out",
        run_dir.to_str().unwrap(),
        "--benchmark-episodes",
        "20",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains(&format!("process {}", std::process::id())),
        "{err}"
    );
    drop(held);
    train_ok(cfg_path.to_str().unwrap(), &run_dir);

    // One flipped byte in the middle of the checkpoint: refused, named, exit 2.
    let ckpt = run_dir.join(CHECKPOINT);
    let mut bytes = std::fs::read(&ckpt).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x10;
    std::fs::write(&ckpt, &bytes).unwrap();
    let r = run_dir.to_str().unwrap();
    let out = run(&["train", "--quiet", "--resume", r, "--episodes", "4"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("checkpoint.qsac") && err.contains("damaged"),
        "{err}"
    );
    let out = run(&[
        "eval",
        "--checkpoint",
        ckpt.to_str().unwrap(),
        "--episodes",
        "2",
    ]);
    assert_eq!(out.status.code(), Some(2));
    // --resume with a config is a contradiction.
    let out = run(&[
        "train",
        "--resume",
        r,
        "--config",
        cfg_path.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_fresh_run_into_a_directory_that_holds_a_run_is_refused_unless_overwrite() {
    let dir = fresh_dir("existing");
    let cfg = tiny_config(&dir, 3);
    let cfg = cfg.to_str().unwrap();
    let run_dir = dir.join("run");
    let r = run_dir.to_str().unwrap();
    train_ok(cfg, &run_dir);
    let files = ["log.csv", CHECKPOINT, "summary.json", "run.json"];
    let before: Vec<Vec<u8>> = files
        .iter()
        .map(|f| std::fs::read(run_dir.join(f)).unwrap())
        .collect();
    let train = |extra: &[&str]| {
        let mut args = vec![
            "train",
            "--quiet",
            "--config",
            cfg,
            "--out",
            r,
            "--benchmark-episodes",
            "20",
        ];
        args.extend_from_slice(extra);
        run(&args)
    };
    // Refused before any work, naming the directory and the three ways out; nothing changed.
    let out = train(&["--episodes", "2"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    for needle in [r, "already holds a run", "--resume", "--out", "--overwrite"] {
        assert!(err.contains(needle), "{needle}: {err}");
    }
    assert!(!err.contains("deterministic benchmark"), "{err}");
    for (f, b) in files.iter().zip(&before) {
        assert_eq!(&std::fs::read(run_dir.join(f)).unwrap(), b, "{f} changed");
    }
    // --resume continues it.
    let out = run(&["train", "--quiet", "--resume", r, "--episodes", "5"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(final_state(&run_dir).1, 5);
    assert_eq!(log_rows(&run_dir).len(), 1 + 5);
    // --overwrite replaces it: a fresh two-episode run, nothing of the old one left.
    let out = train(&["--episodes", "2", "--overwrite"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(final_state(&run_dir).1, 2);
    assert_eq!(log_rows(&run_dir).len(), 1 + 2);
    // and equals a fresh run of two episodes elsewhere.
    let fresh = dir.join("fresh");
    let out = run(&[
        "train",
        "--quiet",
        "--config",
        cfg,
        "--out",
        fresh.to_str().unwrap(),
        "--benchmark-episodes",
        "20",
        "--episodes",
        "2",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(log_rows(&run_dir), log_rows(&fresh));
    assert_eq!(final_state(&run_dir), final_state(&fresh));
    // --overwrite and --resume contradict each other.
    let out = run(&["train", "--resume", r, "--overwrite"]);
    assert_eq!(out.status.code(), Some(2));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_benchmark_reference_of_fewer_than_two_episodes_is_refused_up_front() {
    // One episode has no sigma (NaN), which no checkpoint could hold.
    let dir = fresh_dir("reference");
    let cfg = tiny_config(&dir, 2);
    let cfg = cfg.to_str().unwrap();
    for n in ["0", "1"] {
        let out_dir = dir.join(format!("run{n}"));
        let o = out_dir.to_str().unwrap();
        let runs = [
            vec!["train", "--quiet", "--config", cfg, "--out", o],
            vec![
                "reproduce",
                "--quiet",
                "--config",
                cfg,
                "--out",
                o,
                "--runs",
                "1",
            ],
        ];
        for mut args in runs {
            args.extend(["--benchmark-episodes", n]);
            let out = run(&args);
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
            assert!(
                err.contains("--benchmark-episodes") && err.contains("at least 2"),
                "{args:?}: {err}"
            );
            assert!(!out_dir.exists(), "{args:?} made {o}");
        }
    }
    // Two episodes: a finite reference, a checkpoint that reads back, a summary holding it.
    let run_dir = dir.join("run2");
    let out = run(&[
        "train",
        "--quiet",
        "--config",
        cfg,
        "--out",
        run_dir.to_str().unwrap(),
        "--benchmark-episodes",
        "2",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json = |f: &str| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(run_dir.join(f)).unwrap()).unwrap()
    };
    let (summary, info) = (json("summary.json"), json("run.json"));
    for key in ["mu", "sigma"] {
        let v = summary["reference"][key].as_f64().expect("a number");
        assert!(v.is_finite());
        assert_eq!(info["reference"][key].as_f64(), Some(v));
    }
    assert_eq!(summary["episodes"].as_u64(), Some(2));
    assert_eq!(final_state(&run_dir).1, 2);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Rows of `dir`'s log (header excluded), waiting up to a minute for at least `n`.
fn wait_for_rows(dir: &Path, n: usize) {
    let t0 = std::time::Instant::now();
    while t0.elapsed() < Duration::from_secs(60) {
        let rows = std::fs::read_to_string(dir.join(LOG)).map_or(0, |t| t.lines().count());
        if rows > n {
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    panic!("{}: fewer than {n} episodes after a minute", dir.display());
}

#[test]
fn sigterm_and_sigint_checkpoint_after_the_episode_and_resume_to_the_same_bits() {
    let dir = fresh_dir("signal");
    let episodes = 40;
    // No periodic checkpoint: what the signal writes is the only one.
    let text = std::fs::read_to_string(tiny_config(&dir, episodes))
        .unwrap()
        .replace("checkpoint_every = 1", "checkpoint_every = 0");
    let cfg = dir.join("signal.toml");
    std::fs::write(&cfg, text).unwrap();
    let cfg = cfg.to_str().unwrap();
    let straight = dir.join("straight");
    train_ok(cfg, &straight);

    let stopped = dir.join("stopped");
    let s = stopped.to_str().unwrap();
    let fresh = [
        "train",
        "--quiet",
        "--config",
        cfg,
        "--out",
        s,
        "--benchmark-episodes",
        "20",
    ];
    let resume = ["train", "--quiet", "--resume", s];
    for (args, signal, status, after) in [
        (&fresh[..], libc::SIGTERM, 143, 3),
        (&resume[..], libc::SIGINT, 130, 12),
    ] {
        let child = qsac()
            .args(args)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        wait_for_rows(&stopped, after);
        // SAFETY: kill(2) on the pid of a child this test spawned and has not reaped.
        assert_eq!(unsafe { libc::kill(child.id() as i32, signal) }, 0);
        let out = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(status), "{err}");
        assert!(
            err.contains("stopped after episode") && err.contains("--resume"),
            "{err}"
        );
        let (_, done) = final_state(&stopped);
        assert!(done >= after && done < episodes, "{done} episodes: {err}");
        // The log ends where the checkpoint does, and the lock is free.
        assert_eq!(log_rows(&stopped).len(), done + 1);
        RunDirLock::acquire(&stopped).expect("the lock was released");
    }
    let out = run(&resume);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(log_rows(&stopped), log_rows(&straight));
    assert_eq!(final_state(&stopped), final_state(&straight));
    std::fs::remove_dir_all(&dir).unwrap();
}
