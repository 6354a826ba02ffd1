//! One training run on the arm into a directory: `log.csv` (one row per episode, appended as
//! the run goes), `checkpoint.qsac` (every `checkpoint_every` episodes and at the end, atomic),
//! `run.json` (config, seed, the benchmark reference of the solved test) and `summary.json`
//! (the outcome). A non-finite loss stops the run with an error that names the last good
//! checkpoint, which is left untouched.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, SeekFrom, Write};
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

use qsac_autodiff::nn::Module;
use qsac_circuits::NoiseModel;
use serde::{Deserialize, Serialize};

use crate::experiments::reference::{BenchmarkReference, ReferenceError};
use crate::models::{LayerSpec, Model};
use crate::plot::PlotError;
use crate::rl::env::{ArmEnv, EnvError};
use crate::rl::eval::evaluate_arm;
use crate::rl::sac::SquashedGaussian;
use crate::rl::train::{
    RunConfig, TMP_SUFFIX, TrainError, Trainer, check_finite, log_csv, read_checkpoint_policy,
    read_trained_actor, write_atomic,
};

/// The arm trainer with the networks the CLI uses.
pub type ArmTrainer = Trainer<ArmEnv>;

/// Errors of a run.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error("{source} (the last good checkpoint is {checkpoint}{})",
        .episode.map(|e| format!(", episode {e}")).unwrap_or_else(|| ", none written yet".into()))]
    /// Training failed after some episodes; the last good checkpoint is named.
    Stopped {
        /// The training error.
        source: TrainError,
        /// The last checkpoint written.
        checkpoint: PathBuf,
        /// Its episode (`None`: none was written yet).
        episode: Option<usize>,
    },
    /// Training failed before anything was written.
    #[error(transparent)]
    Train(#[from] TrainError),
    /// The arm could not be made.
    #[error(transparent)]
    Env(#[from] EnvError),
    /// The IK benchmark reference could not be computed.
    #[error(transparent)]
    Reference(#[from] ReferenceError),
    /// A figure could not be drawn.
    #[error(transparent)]
    Plot(#[from] PlotError),
    /// Reading or writing a run file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    #[error("{dir} is being trained into by {}; one process at a time",
        .holder.map(|p| format!("process {p}")).unwrap_or_else(|| "another process".into()))]
    /// Another process holds the run directory's lock.
    Busy {
        /// The run directory.
        dir: PathBuf,
        /// The holder's process id, if the lock file names it.
        holder: Option<u32>,
    },
    #[error(
        "{checkpoint}: the actor of config {config:?} has no quantum layer, so noise, shots \
         or trajectories have nothing to act on"
    )]
    /// Noise or sampling asked of an actor without a quantum layer.
    NoQuantumLayer {
        /// The checkpoint.
        checkpoint: PathBuf,
        /// Its config's name.
        config: String,
    },
    #[error(
        "{checkpoint} was written for config {found:?} and {run_json} records config \
         {recorded:?} for this run ({differs}); refusing to resume another run's checkpoint: \
         put the run's own checkpoint back, or train the other config into a new directory"
    )]
    /// A resume found a checkpoint of another config than the run's record.
    CheckpointOfAnotherRun {
        /// The checkpoint.
        checkpoint: PathBuf,
        /// The run's `run.json`.
        run_json: PathBuf,
        /// The checkpoint's config name.
        found: String,
        /// The config name `run.json` records.
        recorded: String,
        /// Which part of the configs differs.
        differs: String,
    },
    #[error(
        "{run_json} records the solved test's benchmark reference over {recorded} episodes \
         (mu = {recorded_mu}); resuming with another reference ({given} episodes, mu = \
         {given_mu}) would change the test in the middle of the run"
    )]
    /// A resume with another benchmark reference than the run started with.
    ReferenceChanged {
        /// The run's `run.json`.
        run_json: PathBuf,
        /// Reference episodes it records.
        recorded: usize,
        /// The `mu` it records.
        recorded_mu: f64,
        /// Reference episodes given now.
        given: usize,
        /// The `mu` given now.
        given_mu: f64,
    },
    /// A `run.json` that does not read as this run's record.
    #[error("{path} is not this run's record: {reason}")]
    BadRunRecord {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
}

pub(crate) fn io(path: &Path) -> impl FnOnce(std::io::Error) -> RunError + '_ {
    move |source| RunError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// What a finished run reports.
#[derive(Clone, Debug, Serialize)]
pub struct RunOutcome {
    /// The config's name.
    pub name: String,
    /// Training seed.
    pub seed: u64,
    /// Episodes trained.
    pub episodes: usize,
    /// Environment steps over all episodes.
    pub env_steps: u64,
    /// Wall seconds of training (resumed runs included).
    pub wall_s: f64,
    /// CPU seconds of the episodes (see `Trainer::cpu_s`).
    pub cpu_s: f64,
    /// Environment steps per wall second.
    pub env_steps_per_s: f64,
    /// First episode at which the paper's solved test held (by episode 5000).
    pub solved_at: Option<usize>,
    /// Mean return and failures of the last 1000 (or all, if fewer) episodes.
    pub last_window_mean_return: f64,
    /// Failed episodes in that window.
    pub last_window_failed: usize,
    /// Trainable scalars of actor and critics.
    pub num_params: usize,
    /// The IK benchmark reference of the solved test (`None`: not computed).
    pub reference: Option<BenchmarkReference>,
}

impl RunOutcome {
    /// Refuses an outcome whose floats JSON cannot hold (see [`check_finite`]).
    pub fn check_serialisable(&self) -> Result<(), TrainError> {
        check_finite("the run's wall seconds", self.wall_s)?;
        check_finite("the run's CPU seconds", self.cpu_s)?;
        check_finite("the run's env steps per second", self.env_steps_per_s)?;
        check_finite(
            "the last window's mean return",
            self.last_window_mean_return,
        )?;
        if let Some(r) = &self.reference {
            check_finite("the benchmark reference's mu", r.mu)?;
            check_finite("the benchmark reference's sigma", r.sigma)?;
            check_finite("the benchmark reference's mean steps", r.steps_mean)?;
        }
        Ok(())
    }

    fn of(tr: &ArmTrainer, reference: Option<&BenchmarkReference>) -> Self {
        let w = tr.log.len().min(1000);
        let tail = &tr.log[tr.log.len() - w..];
        let wall = tr.elapsed_s();
        Self {
            name: tr.config.name.clone(),
            seed: tr.config.train.seed,
            episodes: tr.log.len(),
            env_steps: tr.total_steps,
            wall_s: wall,
            cpu_s: tr.cpu_s(),
            env_steps_per_s: tr.total_steps as f64 / wall.max(1e-9),
            solved_at: tr.solved_at(),
            last_window_mean_return: tail.iter().map(|e| e.ret).sum::<f64>() / w.max(1) as f64,
            last_window_failed: tail.iter().filter(|e| !e.reached).count(),
            num_params: tr.sac.num_params(),
            reference: reference.cloned(),
        }
    }
}

/// What `run.json` records of a run and a resume reads back: the config the run was
/// started with and the benchmark reference of its solved test.
#[derive(Clone, Debug, Deserialize)]
pub struct RunRecord {
    /// The config the run started with.
    pub config: RunConfig,
    /// The benchmark reference of its solved test.
    pub reference: Option<BenchmarkReference>,
}

/// The file a run records its config and reference in.
pub const RUN_JSON: &str = "run.json";

/// `run.json` of the run in `dir`, or `None` when it has none (a run from before it was
/// written, or killed before it was).
pub fn read_run_record(dir: &Path) -> Result<Option<RunRecord>, RunError> {
    let path = dir.join(RUN_JSON);
    let text = match crate::input::read_text(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(io(&path)(e)),
    };
    serde_json::from_str(&text)
        .map(Some)
        .map_err(|e| RunError::BadRunRecord {
            path,
            reason: e.to_string(),
        })
}

/// The keys where two configs differ (`sac.lr`, `actor`, ...), at most a few, for messages.
fn config_differences(a: &RunConfig, b: &RunConfig) -> String {
    let (a, b) = (
        serde_json::to_value(a).expect("serialisable"),
        serde_json::to_value(b).expect("serialisable"),
    );
    let mut keys = Vec::new();
    if let (Some(a), Some(b)) = (a.as_object(), b.as_object()) {
        for (k, va) in a {
            let vb = b.get(k).unwrap_or(&serde_json::Value::Null);
            match (va.as_object(), vb.as_object()) {
                (Some(ta), Some(tb)) if k != "actor" && k != "critic" => {
                    for (kk, x) in ta {
                        if tb.get(kk) != Some(x) {
                            keys.push(format!("{k}.{kk}"));
                        }
                    }
                    for kk in tb.keys().filter(|kk| !ta.contains_key(*kk)) {
                        keys.push(format!("{k}.{kk}"));
                    }
                }
                _ if va != vb => keys.push(k.clone()),
                _ => {}
            }
        }
    }
    let n = keys.len();
    keys.truncate(5);
    let more = if n > 5 { ", ..." } else { "" };
    format!("they differ in {}{more}", keys.join(", "))
}

/// Refuses a checkpoint whose config is not the one `run.json` records for the run in
/// `dir` (a checkpoint copied in from another run). The length of the run (`train.episodes`,
/// `train.checkpoint_every`) may differ: those are what a resume changes.
fn check_checkpoint_is_this_runs(
    dir: &Path,
    checkpoint: &RunConfig,
    record: &RunRecord,
) -> Result<(), RunError> {
    let length_free = |c: &RunConfig| {
        let mut c = c.clone();
        c.train.episodes = 0;
        c.train.checkpoint_every = 0;
        c
    };
    let (found, recorded) = (length_free(checkpoint), length_free(&record.config));
    if found == recorded {
        return Ok(());
    }
    Err(RunError::CheckpointOfAnotherRun {
        checkpoint: dir.join(CHECKPOINT),
        run_json: dir.join(RUN_JSON),
        found: checkpoint.name.clone(),
        recorded: record.config.name.clone(),
        differs: config_differences(&found, &recorded),
    })
}

/// Removes what interrupted atomic writes of another process left in `dir`
/// (`checkpoint.qsac.tmp-<pid>`, `log.csv.tmp-<pid>`, ...). Called under the run's lock, so
/// no process that could still finish such a write is running.
fn remove_stale_temporaries(dir: &Path) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    let own = format!("{TMP_SUFFIX}{}", std::process::id());
    for entry in entries.flatten() {
        let name = entry.file_name();
        let name = name.to_string_lossy();
        let ours = [LOG, CHECKPOINT, RUN_JSON, RUN_OUTPUTS[0]].iter().any(|f| {
            name.strip_prefix(f)
                .and_then(|rest| rest.strip_prefix(TMP_SUFFIX))
                .is_some_and(|pid| !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit()))
        });
        if ours && !name.ends_with(&own) {
            // A leftover that cannot be removed is only clutter: it is never read.
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

#[derive(Serialize)]
struct RunInfo<'a> {
    config: &'a RunConfig,
    reference: Option<&'a BenchmarkReference>,
    solved_test: &'static str,
    truncation: &'static str,
}

/// The run directory's checkpoint, written every `checkpoint_every` episodes.
pub const CHECKPOINT: &str = "checkpoint.qsac";
/// The run directory's training log ([`EpisodeLog`](crate::rl::train::EpisodeLog) rows).
pub const LOG: &str = "log.csv";
/// The advisory lock a process holds on a run directory while it trains into it.
pub const RUN_LOCK: &str = "run.lock";

/// What a run leaves in its directory besides the log and the checkpoint: `--overwrite`
/// removes these too, so that nothing of the old run is mistaken for the new one's.
const RUN_OUTPUTS: [&str; 4] = [
    "summary.json",
    "run.json",
    "learning_curve.png",
    "learning_curve.svg",
];

/// The files of a run that `dir` already holds: `log.csv` with at least one episode, the
/// checkpoint, `summary.json`. Empty when `dir` is missing, empty, or holds only a run
/// killed before its first episode (a log of just the header, a lock).
pub fn existing_run(dir: &Path) -> Vec<&'static str> {
    let mut found = Vec::new();
    // A log that is there but unreadable (not a file, huge) counts as holding a run:
    // refused, never replaced.
    let path = dir.join(LOG);
    let log = match crate::input::read_text(&path) {
        Ok(text) => text.into_bytes(),
        Err(_) if std::fs::symlink_metadata(&path).is_err() => Vec::new(),
        Err(_) => b"?\n?".to_vec(),
    };
    // A row after the header line.
    if log
        .iter()
        .position(|&b| b == b'\n')
        .is_some_and(|i| i + 1 < log.len())
    {
        found.push(LOG);
    }
    for name in [CHECKPOINT, RUN_OUTPUTS[0]] {
        if dir.join(name).exists() {
            found.push(name);
        }
    }
    found
}

/// Removes the run in `dir` (log, checkpoint, summary, run info, learning curve), holding
/// its lock meanwhile, so a run that another process is training is never touched.
pub fn remove_run(dir: &Path) -> Result<(), RunError> {
    let _lock = RunDirLock::acquire(dir)?;
    for name in [LOG, CHECKPOINT].into_iter().chain(RUN_OUTPUTS) {
        let path = dir.join(name);
        match std::fs::remove_file(&path) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(io(&path)(e)),
        }
    }
    Ok(())
}

/// Builds the config's environment, networks and agent without training: what fails late
/// otherwise (a model that does not build, a wrong width) fails here, before any benchmark,
/// directory or file.
pub fn check_config_builds(config: &RunConfig) -> Result<(), RunError> {
    ArmTrainer::new(config.clone(), ArmEnv::new(config.env.clone(), 0)?)?;
    Ok(())
}

/// The lock of one run directory: one writer at a time. The kernel releases it when the
/// holder exits, however it exits; the holder's pid in the file only names it in messages.
pub struct RunDirLock {
    file: File,
}

impl RunDirLock {
    /// Takes the lock of `dir` (created if needed), or fails naming the process that holds it.
    pub fn acquire(dir: &Path) -> Result<Self, RunError> {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        let path = dir.join(RUN_LOCK);
        let mut file = OpenOptions::new()
            .create(true)
            .truncate(false)
            .read(true)
            .write(true)
            .open(&path)
            .map_err(io(&path))?;
        let mut holder = String::new();
        // An unreadable holder only loses the pid in the message.
        let _ = file.read_to_string(&mut holder);
        let holder = holder
            .trim()
            .strip_prefix("pid ")
            .and_then(|p| p.parse::<u32>().ok());
        match file.try_lock() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => {
                return Err(RunError::Busy {
                    dir: dir.to_path_buf(),
                    holder,
                });
            }
            Err(TryLockError::Error(e)) => return Err(io(&path)(e)),
        }
        if let Some(pid) = holder.filter(|&p| p != std::process::id()) {
            eprintln!(
                "note: {}: taking over the lock of process {pid}, which is no longer running",
                path.display()
            );
        }
        file.set_len(0).map_err(io(&path))?;
        file.seek(SeekFrom::Start(0)).map_err(io(&path))?;
        write!(file, "pid {}", std::process::id()).map_err(io(&path))?;
        file.flush().map_err(io(&path))?;
        Ok(Self { file })
    }
}

impl Drop for RunDirLock {
    fn drop(&mut self) {
        // A clean exit leaves no holder behind; the kernel drops the lock itself.
        let _ = self.file.set_len(0);
    }
}

/// How [`train_to_dir`] ended.
#[derive(Clone, Debug)]
pub enum Trained {
    /// All episodes played; `summary.json` written.
    Finished(RunOutcome),
    /// `on_episode` asked to stop: checkpointed after this many episodes, to be resumed.
    Paused {
        /// Episodes finished.
        episodes: usize,
    },
}

impl Trained {
    /// The outcome of a finished run (`None` if paused).
    pub fn finished(self) -> Option<RunOutcome> {
        match self {
            Trained::Finished(o) => Some(o),
            Trained::Paused { .. } => None,
        }
    }
}

/// Trains `config` (fresh) or continues the run in `out` (`resume`) up to `episodes`
/// episodes. `on_episode` sees the trainer after every episode (progress bars) and may ask to
/// stop early ([`ControlFlow::Break`]): the run is then checkpointed where it is.
pub fn train_to_dir(
    config: RunConfig,
    out: &Path,
    resume: bool,
    episodes: usize,
    reference: Option<&BenchmarkReference>,
    on_episode: &mut dyn FnMut(&ArmTrainer) -> ControlFlow<()>,
) -> Result<Trained, RunError> {
    // A reference the solved test cannot use, or that the checkpoint and summary could not
    // hold, fails before the directory is touched.
    if let Some(r) = reference {
        r.validate()?;
    }
    let _lock = RunDirLock::acquire(out)?;
    let ckpt = out.join(CHECKPOINT);
    let csv = out.join(LOG);
    let mut reference = reference.cloned();
    let mut tr = if resume {
        let env_cfg = read_checkpoint_policy(&ckpt)?.0.env;
        let tr = ArmTrainer::resume(&ckpt, ArmEnv::new(env_cfg, 0)?)?;
        if let Some(record) = read_run_record(out)? {
            check_checkpoint_is_this_runs(out, &tr.config, &record)?;
            reference = reuse_recorded_reference(out, &record, reference)?;
        }
        remove_stale_temporaries(out);
        // Rows after the checkpoint belong to the interrupted continuation: drop them.
        write_atomic(&csv, log_csv(&tr.log).as_bytes())?;
        tr
    } else {
        let seed = config.train.seed;
        let tr = ArmTrainer::new(config.clone(), ArmEnv::new(config.env.clone(), seed)?)?;
        remove_stale_temporaries(out);
        write_atomic(&csv, log_csv(&[]).as_bytes())?;
        tr
    };
    let reference = reference.as_ref();
    tr.solved = reference.map(BenchmarkReference::criterion);
    let info = RunInfo {
        config: &tr.config,
        reference,
        solved_test: "mean return of the last 1000 episodes >= mu - sigma of the deterministic \
                      benchmark (computed with run_benchmark, see reference) and at most 1% \
                      failed among them, by episode 5000",
        truncation: "time-limit truncation is not terminal: targets bootstrap through it",
    };
    let info = serde_json::to_string_pretty(&info).expect("serialisable");
    write_atomic(&out.join(RUN_JSON), info.as_bytes())?;

    let mut file = std::fs::OpenOptions::new()
        .append(true)
        .open(&csv)
        .map_err(io(&csv))?;
    let every = tr.config.train.checkpoint_every;
    let mut last_good = resume.then(|| tr.episodes_done());
    while tr.episodes_done() < episodes {
        if let Err(source) = tr.run_episode() {
            return Err(RunError::Stopped {
                source,
                checkpoint: ckpt,
                episode: last_good,
            });
        }
        let row = tr.log.last().expect("an episode was logged").csv_row();
        writeln!(file, "{row}").map_err(io(&csv))?;
        if on_episode(&tr).is_break() && tr.episodes_done() < episodes {
            file.flush().map_err(io(&csv))?;
            tr.save_checkpoint(&ckpt)?;
            return Ok(Trained::Paused {
                episodes: tr.episodes_done(),
            });
        }
        if every > 0 && tr.episodes_done() % every == 0 {
            tr.save_checkpoint(&ckpt)?;
            last_good = Some(tr.episodes_done());
        }
    }
    file.flush().map_err(io(&csv))?;
    tr.save_checkpoint(&ckpt)?;
    let outcome = RunOutcome::of(&tr, reference);
    outcome.check_serialisable()?;
    let text = serde_json::to_string_pretty(&outcome).expect("serialisable");
    write_atomic(&out.join("summary.json"), text.as_bytes())?;
    Ok(Trained::Finished(outcome))
}

/// The reference a resumed run goes on with: the one its `run.json` records (the solved
/// test must not change in the middle of a run). A different `given` one is refused.
fn reuse_recorded_reference(
    dir: &Path,
    record: &RunRecord,
    given: Option<BenchmarkReference>,
) -> Result<Option<BenchmarkReference>, RunError> {
    match (&record.reference, given) {
        (Some(r), Some(g)) if *r != g => Err(RunError::ReferenceChanged {
            run_json: dir.join(RUN_JSON),
            recorded: r.episodes,
            recorded_mu: r.mu,
            given: g.episodes,
            given_mu: g.mu,
        }),
        (Some(r), _) => Ok(Some(r.clone())),
        (None, g) => Ok(g),
    }
}

/// The actor and policy of a checkpoint, for evaluation.
pub fn load_policy(
    ckpt: &Path,
) -> Result<(RunConfig, Model<f32>, SquashedGaussian<f32>), RunError> {
    load_policy_with_noise(ckpt, None)
}

/// [`load_policy`], with `noise` (if given) on every quantum layer of the actor: the trained
/// parameters then run on the density-matrix backend. An actor without a quantum layer is
/// an error.
pub fn load_policy_with_noise(
    ckpt: &Path,
    noise: Option<&NoiseModel>,
) -> Result<(RunConfig, Model<f32>, SquashedGaussian<f32>), RunError> {
    load_policy_sampled(
        ckpt,
        &ActorReadout {
            noise: noise.copied(),
            ..ActorReadout::default()
        },
    )
}

/// How `qsac eval` reads a trained actor's quantum layers: under a noise model, and/or
/// sampled with shots (of the exact state) or trajectories (these need noise).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ActorReadout {
    /// Run the quantum layers under this noise (density-matrix backend).
    pub noise: Option<NoiseModel>,
    /// Sample each `<Z>` with this many shots.
    pub shots: Option<usize>,
    /// Sample the noisy layers with this many trajectories.
    pub trajectories: Option<usize>,
}

/// [`load_policy`] with `readout` on every quantum layer of the actor (its noise model,
/// shots and trajectories replace the layer's own). An actor without a quantum layer is an
/// error if `readout` asks for anything; a bad combination is the model build's error.
pub fn load_policy_sampled(
    ckpt: &Path,
    readout: &ActorReadout,
) -> Result<(RunConfig, Model<f32>, SquashedGaussian<f32>), RunError> {
    let (mut config, params) = read_trained_actor(ckpt)?;
    if *readout != ActorReadout::default() {
        let mut quantum = 0;
        for layer in &mut config.actor.layers {
            if let LayerSpec::Vqc(v) = layer {
                if readout.noise.is_some() {
                    v.noise = readout.noise;
                }
                if readout.shots.is_some() || readout.trajectories.is_some() {
                    v.shots = readout.shots;
                    v.trajectories = readout.trajectories;
                }
                quantum += 1;
            }
        }
        if quantum == 0 {
            return Err(RunError::NoQuantumLayer {
                checkpoint: ckpt.to_path_buf(),
                config: config.name.clone(),
            });
        }
    }
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
    let mut actor = config
        .actor
        .build::<f32>(&mut rng)
        .map_err(|e| TrainError::Build {
            net: "actor",
            source: Box::new(e),
        })?;
    actor
        .params_mut()
        .copy_from(&params)
        .map_err(TrainError::from)?;
    let env = ArmEnv::new(config.env.clone(), 0)?;
    let space = crate::rl::env::Env::action_space(&env);
    let policy = SquashedGaussian::new(
        &space.low,
        &space.high,
        config.sac.log_std_min,
        config.sac.log_std_max,
    );
    Ok((config, actor, policy))
}

/// Deterministic-policy returns of a checkpoint over `episodes` benchmark episodes.
pub fn evaluate_checkpoint(
    ckpt: &Path,
    episodes: usize,
    seed: u64,
) -> Result<crate::rl::ik_policy::BenchmarkReport, RunError> {
    evaluate_checkpoint_with_noise(ckpt, episodes, seed, None)
}

/// [`evaluate_checkpoint`] with `noise` on the actor's quantum layers
/// ([`load_policy_with_noise`]).
pub fn evaluate_checkpoint_with_noise(
    ckpt: &Path,
    episodes: usize,
    seed: u64,
    noise: Option<&NoiseModel>,
) -> Result<crate::rl::ik_policy::BenchmarkReport, RunError> {
    let readout = ActorReadout {
        noise: noise.copied(),
        ..ActorReadout::default()
    };
    evaluate_checkpoint_sampled(ckpt, episodes, seed, &readout)
}

/// [`evaluate_checkpoint`] with `readout` on the actor's quantum layers
/// ([`load_policy_sampled`]).
pub fn evaluate_checkpoint_sampled(
    ckpt: &Path,
    episodes: usize,
    seed: u64,
    readout: &ActorReadout,
) -> Result<crate::rl::ik_policy::BenchmarkReport, RunError> {
    let (config, actor, policy) = load_policy_sampled(ckpt, readout)?;
    Ok(evaluate_arm(&config.env, &actor, &policy, episodes, seed)?)
}
