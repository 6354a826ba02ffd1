//! One campaign cell (an arm and a seed): training it resumably under a lock, and its two
//! directories.
//!
//! - The work directory `runs/campaigns/<campaign>/<arm>/seed<k>/` (not committed): the
//!   checkpoint with the replay memory, the running log, `progress.json`, `started.json` (the
//!   fingerprint the run started under) and `lock`, an advisory lock held while a process
//!   trains the cell (released by the kernel when the process dies, so no lock goes stale).
//! - The cell directory `results/campaigns/<campaign>/<arm>/seed<k>/` (committed, small):
//!   `summary.json`, `episodes.csv`, `policy.qsacp` (the final actor, sealed),
//!   `eval_returns.json` and `checksums.txt` over the four. It is written as a temporary
//!   directory and renamed into place, so it is either complete or absent; [`read_cell`]
//!   verifies every checksum.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::Write;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::SystemTime;

use serde::{Deserialize, Serialize};

use crate::experiments::campaign::spec::{Campaign, Cell, EVAL_SEED, Overrides};
use crate::experiments::compare::EvalReturns;
use crate::experiments::reference::{BenchmarkReference, benchmark_reference};
use crate::experiments::run::{
    ArmTrainer, CHECKPOINT, RunError, RunOutcome, Trained, evaluate_checkpoint, train_to_dir,
};
use crate::experiments::stats::mean_std;
use crate::integrity::{IntegrityError, xxh3_hex};
use crate::rl::ik_policy::BenchmarkReport;
use crate::rl::train::{
    EpisodeLog, POLICY_FILE, RunConfig, read_checkpoint_policy, seal_policy, write_atomic,
};

/// A finished cell's summary ([`CellSummary`]), in its results directory.
pub const SUMMARY: &str = "summary.json";
/// A finished cell's training log, one row per episode.
pub const EPISODES: &str = "episodes.csv";
/// A finished cell's final policy (sealed, checksummed).
pub const POLICY: &str = "policy.qsacp";
/// A finished cell's evaluation returns of the deterministic policy.
pub const EVAL: &str = "eval_returns.json";
/// The xxh3 checksums of the other files of a finished cell.
pub const CHECKSUMS: &str = "checksums.txt";
const CELL_FILES: [&str; 4] = [SUMMARY, EPISODES, POLICY, EVAL];
const PROGRESS: &str = "progress.json";
const STARTED: &str = "started.json";
const LOCK: &str = "lock";

/// Format version of a cell directory's `summary.json`.
pub const CELL_FORMAT: u32 = 1;

/// Errors of a cell.
#[derive(Debug, thiserror::Error)]
pub enum CellError {
    /// Reading or writing a cell's file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A cell file that exists but does not read (bad JSON, a missing column, ...).
    #[error("{path}: {reason}")]
    Damaged {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A cell file failed its checksum.
    #[error(transparent)]
    Integrity(#[from] IntegrityError),
    /// Training the cell failed.
    #[error(transparent)]
    Run(#[from] RunError),
    #[error(
        "{path} was written for another config than this cell's; move the work directory \
         away to start the cell again"
    )]
    /// A checkpoint written for another config than the cell's.
    CheckpointMismatch {
        /// The checkpoint.
        path: PathBuf,
    },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> CellError + '_ {
    move |source| CellError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Where a campaign's cells live.
#[derive(Clone, Debug)]
pub struct CampaignDirs {
    /// `results/campaigns/<campaign>`: the committed cells and the report.
    pub results: PathBuf,
    /// `runs/campaigns/<campaign>`: checkpoints, locks, Slurm scripts.
    pub work: PathBuf,
}

impl CampaignDirs {
    /// `results_root/<name>` and `work_root/<name>`.
    pub fn new(campaign: &Campaign, results_root: &Path, work_root: &Path) -> Self {
        Self {
            results: results_root.join(&campaign.name),
            work: work_root.join(&campaign.name),
        }
    }

    /// The directories of `other` beside this campaign's (same roots): where a borrowed
    /// arm's cells are.
    pub fn for_campaign(&self, other: &Campaign) -> Self {
        let root = |p: &Path| {
            p.parent()
                .map_or_else(|| PathBuf::from("."), Path::to_path_buf)
        };
        Self {
            results: root(&self.results).join(&other.name),
            work: root(&self.work).join(&other.name),
        }
    }

    /// `results/<campaign>/<arm>/seed<seed>`: where the finished cell's files go.
    pub fn cell(&self, campaign: &Campaign, cell: Cell) -> PathBuf {
        self.results
            .join(&campaign.arms[cell.arm].name)
            .join(format!("seed{}", cell.seed))
    }

    /// `runs/<campaign>/<arm>/seed<seed>`: the cell's checkpoint, lock and progress.
    pub fn work_cell(&self, campaign: &Campaign, cell: Cell) -> PathBuf {
        self.work
            .join(&campaign.arms[cell.arm].name)
            .join(format!("seed{}", cell.seed))
    }
}

/// The final policy's evaluation, as `summary.json` gives it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalSummary {
    /// Evaluation episodes.
    pub episodes: usize,
    /// Seed of the evaluation's environment.
    pub seed: u64,
    /// Mean return.
    pub mean: f64,
    /// Standard deviation of the return.
    pub std: f64,
    /// Episodes that did not reach the target.
    pub failed: usize,
}

/// A finished cell's `summary.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CellSummary {
    /// Format version ([`CELL_FORMAT`]).
    pub format: u32,
    /// Name of the campaign.
    pub campaign: String,
    /// Name of the arm.
    pub arm: String,
    /// Index of the cell in the campaign (as `campaign cell --index`).
    pub index: usize,
    /// Training seed.
    pub seed: u64,
    /// The arm's config file.
    pub config_file: PathBuf,
    /// The arm's changes to that config.
    pub overrides: Overrides,
    /// The config trained, overrides applied.
    pub config: RunConfig,
    /// Episodes trained.
    pub episodes: usize,
    /// Environment steps over all episodes.
    pub env_steps: u64,
    /// Trainable scalars of the actor and critics.
    pub num_params: usize,
    /// First episode at which the paper's test held (mean >= mu - sigma, <= 1% failed).
    pub solved_at: Option<usize>,
    /// The same with the paper's literal reading, mean within `[mu - sigma, mu]`.
    pub solved_at_strict: Option<usize>,
    /// Mean return of the last 1000 episodes.
    pub last1000_mean_return: f64,
    /// Standard deviation of the return over the last 1000 episodes.
    pub last1000_std_return: f64,
    /// Failed episodes among the last 1000.
    pub last1000_failed: usize,
    /// Failed episodes over the whole run.
    pub failed_total: usize,
    /// Mean return over the whole run.
    pub mean_return_all: f64,
    /// The final policy's evaluation.
    pub eval: EvalSummary,
    /// The IK benchmark's `mu` and `sigma` the solved test used.
    pub reference: BenchmarkReference,
    /// Wall seconds of training (resumed runs included).
    pub wall_s: f64,
    /// CPU seconds of training.
    pub cpu_s: f64,
    /// Threads of the pool the cell ran on.
    pub threads: usize,
    /// The CPU's model name (`/proc/cpuinfo`).
    pub cpu_model: String,
    /// The widest vector extension of the CPU that ran the cell ("AVX-512", "AVX2+FMA"),
    /// provenance only: the numerics are the same on both; empty in cells from before.
    #[serde(default)]
    pub cpu_isa: String,
    /// `git describe` of the code that trained the cell.
    pub commit: String,
    /// The crate version that trained the cell.
    pub qsac_version: String,
    /// The arm's numerics fingerprint when the cell was trained (`xxh3:...`).
    pub fingerprint: String,
    /// Seconds since the Unix epoch when the cell was written.
    pub finished_unix_s: u64,
}

/// A finished cell read back: its summary and the per-episode and evaluation returns.
#[derive(Clone, Debug)]
pub struct CellRecord {
    /// The cell's `summary.json`.
    pub summary: CellSummary,
    /// Return of each training episode (`episodes.csv`).
    pub returns: Vec<f64>,
    /// Per episode: the target was reached (`episodes.csv`'s last column).
    pub reached: Vec<bool>,
    /// Returns of the evaluation episodes.
    pub eval_returns: Vec<f64>,
}

/// Reads a cell directory and checks every file against `checksums.txt`.
pub fn read_cell(dir: &Path) -> Result<CellRecord, CellError> {
    let damaged = |file: &str, reason: String| CellError::Damaged {
        path: dir.join(file),
        reason,
    };
    let sums_path = dir.join(CHECKSUMS);
    let sums = crate::input::read_text(&sums_path).map_err(io(&sums_path))?;
    let mut listed = Vec::new();
    for line in sums.lines() {
        let (hash, name) = line
            .split_once("  ")
            .ok_or_else(|| damaged(CHECKSUMS, format!("malformed line {line:?}")))?;
        listed.push((hash.to_string(), name.to_string()));
    }
    let mut bytes = std::collections::BTreeMap::new();
    for file in CELL_FILES {
        let Some((hash, _)) = listed.iter().find(|(_, n)| n == file) else {
            return Err(damaged(CHECKSUMS, format!("does not list {file}")));
        };
        let path = dir.join(file);
        let b = crate::input::read_binary(&path).map_err(io(&path))?;
        let got = xxh3_hex(&b);
        if &got != hash {
            return Err(damaged(
                file,
                format!("content hashes to {got}, checksums.txt says {hash} (damaged or edited)"),
            ));
        }
        bytes.insert(file, b);
    }
    let summary: CellSummary =
        serde_json::from_slice(&bytes[SUMMARY]).map_err(|e| damaged(SUMMARY, e.to_string()))?;
    if summary.format != CELL_FORMAT {
        return Err(damaged(
            SUMMARY,
            format!(
                "cell format {}, this build reads {CELL_FORMAT}",
                summary.format
            ),
        ));
    }
    POLICY_FILE.open(&dir.join(POLICY), &bytes[POLICY])?;
    let eval: EvalReturns =
        serde_json::from_slice(&bytes[EVAL]).map_err(|e| damaged(EVAL, e.to_string()))?;
    let text =
        std::str::from_utf8(&bytes[EPISODES]).map_err(|e| damaged(EPISODES, e.to_string()))?;
    let mut returns = Vec::with_capacity(summary.episodes);
    let mut reached = Vec::with_capacity(summary.episodes);
    for (i, line) in text.lines().skip(1).enumerate() {
        let malformed = || damaged(EPISODES, format!("row {} is malformed: {line:?}", i + 1));
        let mut cols = line.split(',').skip(2);
        let ret = cols
            .next()
            .and_then(|r| r.parse::<f64>().ok())
            .ok_or_else(malformed)?;
        let hit = match cols.next() {
            Some("1") => true,
            Some("0") => false,
            _ => return Err(malformed()),
        };
        returns.push(ret);
        reached.push(hit);
    }
    if returns.len() != summary.episodes || eval.returns.len() != summary.eval.episodes {
        return Err(damaged(
            SUMMARY,
            format!(
                "{} episodes and {} evaluation returns on disk, the summary says {} and {}",
                returns.len(),
                eval.returns.len(),
                summary.episodes,
                summary.eval.episodes
            ),
        ));
    }
    Ok(CellRecord {
        summary,
        returns,
        reached,
        eval_returns: eval.returns,
    })
}

/// A running or paused cell's progress (`progress.json` in its work directory).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Progress {
    /// Episodes finished.
    pub episodes: usize,
    /// Environment steps so far.
    pub env_steps: u64,
    /// CPU seconds so far.
    pub cpu_s: f64,
    /// Wall seconds so far.
    pub wall_s: f64,
}

#[derive(Serialize, Deserialize)]
struct Started {
    fingerprint: String,
    /// The config the run started with; absent in work directories from before it was
    /// recorded (then the checkpoint itself says).
    #[serde(default)]
    config: Option<RunConfig>,
}

/// Where a cell stands.
#[derive(Clone, Debug)]
pub enum CellState {
    /// Finished under the current numerics and config.
    Done(Box<CellRecord>),
    /// Finished, but under other numerics or another config: not counted.
    Stale(Box<CellRecord>, String),
    /// The cell directory exists but does not verify.
    Corrupt(String),
    /// A process holds its lock.
    Running(Option<Progress>),
    /// Started and checkpointed, nobody running it.
    Paused(Progress),
    /// Checkpointed under another config than the cell's (the campaign or config file was
    /// edited since): it cannot resume; `run` moves the checkpoint aside and starts again.
    Restart(Progress),
    /// Not started.
    ToDo,
}

impl CellState {
    /// Whether the cell is finished under the current numerics and config.
    pub fn is_done(&self) -> bool {
        matches!(self, CellState::Done(_))
    }
}

/// Why a finished cell of `arm` does not count under `fingerprint` and `config`, if it does
/// not. A cell of an accepted earlier numerics generation counts (the campaign file says why).
pub fn staleness(
    campaign: &Campaign,
    arm: usize,
    summary: &CellSummary,
    fingerprint: &str,
    config: &RunConfig,
) -> Option<String> {
    if summary.fingerprint != fingerprint && campaign.accepted(arm, &summary.fingerprint).is_none()
    {
        return Some(format!(
            "numerics fingerprint {} (current {fingerprint})",
            summary.fingerprint
        ));
    }
    if &summary.config != config {
        return Some("its config differs from the campaign's".into());
    }
    // The settings outside the config that change a cell's numbers, all recorded in its
    // summary (every cell format has them): the evaluation and the solved test's reference.
    if summary.eval.episodes != campaign.eval_episodes || summary.eval.seed != EVAL_SEED {
        return Some(format!(
            "evaluated over {} episodes from seed {} (the campaign: {} from seed {EVAL_SEED})",
            summary.eval.episodes, summary.eval.seed, campaign.eval_episodes
        ));
    }
    if summary.reference.episodes != campaign.reference_episodes {
        return Some(format!(
            "its solved test's reference has {} episodes (the campaign: {})",
            summary.reference.episodes, campaign.reference_episodes
        ));
    }
    None
}

/// Whether the checkpoint in `work` was written for another config than `config`: from
/// `started.json` where it records the config, else from the checkpoint itself.
fn checkpoint_for_other_config(work: &Path, config: &RunConfig) -> Result<bool, CellError> {
    let started = std::fs::read(work.join(STARTED))
        .ok()
        .and_then(|b| serde_json::from_slice::<Started>(&b).ok());
    if let Some(saved) = started.and_then(|s| s.config) {
        return Ok(&saved != config);
    }
    let (saved, _, _) = read_checkpoint_policy(&work.join(CHECKPOINT)).map_err(RunError::from)?;
    Ok(&saved != config)
}

/// Moves the work directory's checkpoint and run state aside (`<name>.other-config-<stamp>`),
/// so that the cell starts again and nothing is deleted.
fn move_checkpoint_aside(work: &Path) -> Result<(), CellError> {
    for name in [CHECKPOINT, STARTED, PROGRESS] {
        let from = work.join(name);
        if from.exists() {
            let to = unused_aside_name(work, &format!("{name}.other-config"));
            std::fs::rename(&from, &to).map_err(io(&from))?;
        }
    }
    Ok(())
}

fn lock_held(work: &Path) -> bool {
    let Ok(f) = File::open(work.join(LOCK)) else {
        return false;
    };
    matches!(f.try_lock_shared(), Err(TryLockError::WouldBlock))
}

fn read_progress(work: &Path) -> Option<Progress> {
    let text = crate::input::read_text(&work.join(PROGRESS)).ok()?;
    serde_json::from_str(&text).ok()
}

/// The state of `cell` (reads its directories; takes no lock).
pub fn cell_state(
    campaign: &Campaign,
    dirs: &CampaignDirs,
    cell: Cell,
    fingerprint: &str,
) -> CellState {
    if let Some((lender, there)) = campaign.lent_cell(cell) {
        return cell_state(lender, &dirs.for_campaign(lender), there, fingerprint);
    }
    let dir = dirs.cell(campaign, cell);
    let work = dirs.work_cell(campaign, cell);
    if dir.exists() {
        return match read_cell(&dir) {
            Ok(rec) => match staleness(
                campaign,
                cell.arm,
                &rec.summary,
                fingerprint,
                &campaign.cell_config(cell),
            ) {
                None => CellState::Done(Box::new(rec)),
                Some(why) => CellState::Stale(Box::new(rec), why),
            },
            Err(e) => CellState::Corrupt(e.to_string()),
        };
    }
    if lock_held(&work) {
        return CellState::Running(read_progress(&work));
    }
    match read_progress(&work) {
        Some(p) if work.join(CHECKPOINT).exists() => {
            match checkpoint_for_other_config(&work, &campaign.cell_config(cell)) {
                Ok(false) => CellState::Paused(p),
                Ok(true) => CellState::Restart(p),
                Err(e) => CellState::Corrupt(format!("its checkpoint does not read: {e}")),
            }
        }
        _ => CellState::ToDo,
    }
}

/// What one call of [`run_cell`] did.
#[derive(Clone, Debug)]
pub enum CellRun {
    /// Trained to the end; its summary.
    Finished(Box<CellSummary>),
    /// Stopped at the deadline after this many episodes, checkpointed.
    Paused(usize),
    /// Already finished under the current numerics: nothing was run.
    AlreadyDone,
    /// Another process holds the cell's lock.
    Locked,
    /// Finished under other numerics; left alone (`rerun_stale` replaces it).
    Stale(String),
}

/// The machine facts a cell records.
#[derive(Clone, Debug)]
pub struct Provenance {
    /// `git describe --always --dirty` of the working directory.
    pub commit: String,
    /// The CPU's model name.
    pub cpu_model: String,
    /// The widest vector extension, [`cpu_isa`].
    pub cpu_isa: String,
}

impl Provenance {
    /// The git commit of the working directory (`git describe --always --dirty`) and the
    /// CPU's model name (`/proc/cpuinfo`); "unknown" where they cannot be read.
    pub fn detect() -> Self {
        let commit = std::process::Command::new("git")
            .args(["describe", "--always", "--dirty", "--abbrev=12"])
            .output()
            .ok()
            .filter(|o| o.status.success())
            .and_then(|o| String::from_utf8(o.stdout).ok())
            .map(|s| s.trim().to_string())
            .unwrap_or_else(|| "unknown".into());
        let cpu_model = std::fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|t| {
                t.lines()
                    .find(|l| l.starts_with("model name"))
                    .and_then(|l| l.split_once(':'))
                    .map(|(_, m)| m.trim().to_string())
            })
            .unwrap_or_else(|| "unknown".into());
        Self {
            commit,
            cpu_model,
            cpu_isa: cpu_isa().into(),
        }
    }
}

/// The widest vector extension this CPU has, by name.
pub fn cpu_isa() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            return "AVX-512";
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            return "AVX2+FMA";
        }
    }
    "no AVX2+FMA"
}

/// How [`run_cell`] runs.
pub struct CellOptions<'a> {
    /// The arm's current numerics fingerprint (stale cells differ).
    pub fingerprint: &'a str,
    /// Checkpoint and pause at this time.
    pub deadline: Option<SystemTime>,
    /// When set (a signal caught by the CLI), the cell pauses after its episode, as at the
    /// deadline.
    pub stop: Option<&'a AtomicBool>,
    /// Train again a cell finished under other numerics or config.
    pub rerun_stale: bool,
    /// The machine facts recorded in the summary.
    pub provenance: &'a Provenance,
    /// Threads of the pool the cell runs on (recorded; the caller installs the pool).
    pub threads: usize,
}

/// Trains `cell` to its end (or to the deadline) on the current rayon pool and writes its
/// cell directory. A finished cell is skipped; a checkpointed one resumes bit-identically;
/// one whose lock another process holds is skipped. `on_episode` sees every episode.
pub fn run_cell(
    campaign: &Campaign,
    dirs: &CampaignDirs,
    cell: Cell,
    opts: &CellOptions,
    on_episode: &mut dyn FnMut(&ArmTrainer),
) -> Result<CellRun, CellError> {
    // A borrowed cell is its own campaign's cell, run (where not done) as that one.
    if let Some((lender, there)) = campaign.lent_cell(cell) {
        return run_cell(lender, &dirs.for_campaign(lender), there, opts, on_episode);
    }
    let work = dirs.work_cell(campaign, cell);
    // Held (named, not `_`) until this function returns; the kernel releases it with the file.
    let Some(_lock) = lock_cell(&work)? else {
        return Ok(CellRun::Locked);
    };
    let config = campaign.cell_config(cell);
    let dir = dirs.cell(campaign, cell);
    if let Some(skipped) = finished_before(campaign, cell, &dir, opts, &config) {
        return Ok(skipped);
    }
    let resume = prepare_resume(&work, &config, opts.fingerprint)?;
    let reference =
        benchmark_reference(&config.env, campaign.reference_episodes).map_err(RunError::from)?;
    let episodes = campaign.arms[cell.arm].episodes;
    let trained = train_cell(
        &work, &config, resume, episodes, &reference, opts, on_episode,
    )?;
    let outcome = match trained {
        Trained::Paused { episodes } => return Ok(CellRun::Paused(episodes)),
        Trained::Finished(o) => o,
    };
    let ckpt = work.join(CHECKPOINT);
    let (_, actor, log) = read_checkpoint_policy(&ckpt).map_err(RunError::from)?;
    let eval = evaluate_checkpoint(&ckpt, campaign.eval_episodes, EVAL_SEED)?;
    let finished = FinishedCell {
        config: &config,
        outcome: &outcome,
        log: &log,
        eval: &eval,
        reference: &reference,
    };
    let summary = cell_summary(campaign, cell, opts, &finished);
    let eval_file = EvalReturns {
        config: summary.arm.clone(),
        episodes_per_run: eval.episodes.len(),
        seed: EVAL_SEED,
        returns: eval.episodes.iter().map(|e| e.ret).collect(),
    };
    let files: [(&str, Vec<u8>); 4] = [
        (
            SUMMARY,
            serde_json::to_vec_pretty(&summary).expect("serialisable"),
        ),
        (EPISODES, episodes_csv(&log).into_bytes()),
        (POLICY, seal_policy(config, actor)),
        (EVAL, serde_json::to_vec(&eval_file).expect("serialisable")),
    ];
    write_cell_dir(&dir, &files)?;
    Ok(CellRun::Finished(Box::new(summary)))
}

/// Takes the cell's advisory lock in `work` (created if missing) and writes this process's id
/// into it; `None` when another process holds it.
fn lock_cell(work: &Path) -> Result<Option<File>, CellError> {
    std::fs::create_dir_all(work).map_err(io(work))?;
    let lock_path = work.join(LOCK);
    let mut lock = OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&lock_path)
        .map_err(io(&lock_path))?;
    match lock.try_lock() {
        Ok(()) => {}
        Err(TryLockError::WouldBlock) => return Ok(None),
        Err(TryLockError::Error(e)) => return Err(io(&lock_path)(e)),
    }
    lock.set_len(0).map_err(io(&lock_path))?;
    writeln!(lock, "pid {}", std::process::id()).map_err(io(&lock_path))?;
    Ok(Some(lock))
}

/// What a cell directory finished earlier says about running the cell again: done under these
/// numerics and config (skip), stale without `rerun_stale` (skip, with the reason), or `None`:
/// train it (stale and asked to rerun, or no readable directory: a damaged cell directory is
/// trained again, its files kept beside the new one).
fn finished_before(
    campaign: &Campaign,
    cell: Cell,
    dir: &Path,
    opts: &CellOptions,
    config: &RunConfig,
) -> Option<CellRun> {
    let rec = read_cell(dir).ok()?;
    match staleness(campaign, cell.arm, &rec.summary, opts.fingerprint, config) {
        None => Some(CellRun::AlreadyDone),
        Some(why) if !opts.rerun_stale => Some(CellRun::Stale(why)),
        Some(_) => None,
    }
}

/// Whether the run in `work` resumes from its checkpoint: only one written for `config` and
/// begun under `fingerprint`. A checkpoint that cannot resume is moved aside, not deleted.
/// A fresh start records `started.json` (the fingerprint and config it starts under).
fn prepare_resume(work: &Path, config: &RunConfig, fingerprint: &str) -> Result<bool, CellError> {
    let ckpt = work.join(CHECKPOINT);
    let started = work.join(STARTED);
    if ckpt.exists() && checkpoint_for_other_config(work, config)? {
        // Written for another config (the files were edited since, or the finished run's
        // checkpoint of a stale cell): it can never resume this cell. Start again, keeping
        // it beside the new run.
        move_checkpoint_aside(work)?;
    }
    let mut resume = ckpt.exists();
    if resume {
        let (saved, _, _) = read_checkpoint_policy(&ckpt).map_err(RunError::from)?;
        if saved != *config {
            return Err(CellError::CheckpointMismatch { path: ckpt });
        }
        let same_numerics = crate::input::read_text(&started)
            .ok()
            .and_then(|b| serde_json::from_str::<Started>(&b).ok())
            .is_some_and(|s| s.fingerprint == fingerprint);
        if !same_numerics {
            // Begun under other numerics: a continuation would mix two codes. Start again,
            // keeping the old checkpoint beside it.
            let aside = work.join(format!("{CHECKPOINT}.other-numerics"));
            std::fs::rename(&ckpt, &aside).map_err(io(&ckpt))?;
            resume = false;
        }
    }
    if !resume {
        let s = serde_json::to_vec(&Started {
            fingerprint: fingerprint.to_string(),
            config: Some(config.clone()),
        })
        .expect("serialisable");
        write_atomic(&started, &s).map_err(RunError::from)?;
    }
    Ok(resume)
}

/// Trains the cell in `work` to `episodes` (resuming if `resume`), writing `progress.json`
/// every 25 episodes and when it stops early: at the deadline or on a caught signal, after
/// the episode, checkpointed.
fn train_cell(
    work: &Path,
    config: &RunConfig,
    resume: bool,
    episodes: usize,
    reference: &BenchmarkReference,
    opts: &CellOptions,
    on_episode: &mut dyn FnMut(&ArmTrainer),
) -> Result<Trained, CellError> {
    let progress_path = work.join(PROGRESS);
    let write_progress = |tr: &ArmTrainer| {
        let p = Progress {
            episodes: tr.episodes_done(),
            env_steps: tr.total_steps,
            cpu_s: tr.cpu_s(),
            wall_s: tr.elapsed_s(),
        };
        // Progress is advisory (status only): a failed write is not worth stopping a run.
        let _ = write_atomic(
            &progress_path,
            &serde_json::to_vec(&p).expect("serialisable"),
        );
    };
    let trained = train_to_dir(
        config.clone(),
        work,
        resume,
        episodes,
        Some(reference),
        &mut |tr| {
            on_episode(tr);
            let past = opts.deadline.is_some_and(|d| SystemTime::now() >= d)
                || opts.stop.is_some_and(|s| s.load(Ordering::SeqCst));
            if past || tr.episodes_done() % 25 == 0 {
                write_progress(tr);
            }
            if past {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        },
    )?;
    Ok(trained)
}

/// What a finished cell's training and evaluation produced: the inputs of its summary.
struct FinishedCell<'a> {
    config: &'a RunConfig,
    outcome: &'a RunOutcome,
    /// Every training episode, in order.
    log: &'a [EpisodeLog],
    /// The final policy's evaluation episodes (seed [`EVAL_SEED`]).
    eval: &'a BenchmarkReport,
    reference: &'a BenchmarkReference,
}

/// The cell's `summary.json`: what ran (campaign, arm, seed, config, where and under which
/// numerics), how training went (solved episodes, the last 1000 episodes' returns and
/// failures), and the final policy's evaluation.
fn cell_summary(
    campaign: &Campaign,
    cell: Cell,
    opts: &CellOptions,
    done: &FinishedCell,
) -> CellSummary {
    let log = done.log;
    let eval_returns: Vec<f64> = done.eval.episodes.iter().map(|e| e.ret).collect();
    let criterion = done.reference.criterion();
    let n = log.len();
    let tail = &log[n.saturating_sub(1000)..];
    let all_returns: Vec<f64> = log.iter().map(|e| e.ret).collect();
    let (mean_tail, std_tail) = mean_std(&all_returns[n.saturating_sub(1000)..]);
    let (eval_mean, eval_std) = mean_std(&eval_returns);
    CellSummary {
        format: CELL_FORMAT,
        campaign: campaign.name.clone(),
        arm: campaign.arms[cell.arm].name.clone(),
        index: cell.index,
        seed: cell.seed,
        config_file: campaign.arms[cell.arm].config_file.clone(),
        overrides: campaign.arms[cell.arm].overrides.clone(),
        config: done.config.clone(),
        episodes: n,
        env_steps: done.outcome.env_steps,
        num_params: done.outcome.num_params,
        solved_at: criterion.first_solved(log),
        solved_at_strict: criterion.first_solved_strict(log),
        last1000_mean_return: mean_tail,
        last1000_std_return: std_tail,
        last1000_failed: tail.iter().filter(|e| !e.reached).count(),
        failed_total: log.iter().filter(|e| !e.reached).count(),
        mean_return_all: mean_std(&all_returns).0,
        eval: EvalSummary {
            episodes: eval_returns.len(),
            seed: EVAL_SEED,
            mean: eval_mean,
            std: eval_std,
            failed: done.eval.failed,
        },
        reference: done.reference.clone(),
        wall_s: done.outcome.wall_s,
        cpu_s: done.outcome.cpu_s,
        threads: opts.threads,
        cpu_model: opts.provenance.cpu_model.clone(),
        cpu_isa: opts.provenance.cpu_isa.clone(),
        commit: opts.provenance.commit.clone(),
        qsac_version: env!("CARGO_PKG_VERSION").into(),
        fingerprint: opts.fingerprint.to_string(),
        finished_unix_s: SystemTime::now()
            .duration_since(SystemTime::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs()),
    }
}

/// `episode,steps,return,reached`, one row per episode.
pub fn episodes_csv(log: &[EpisodeLog]) -> String {
    let mut s = String::from("episode,steps,return,reached\n");
    for e in log {
        s += &format!("{},{},{},{}\n", e.episode, e.steps, e.ret, e.reached as u8);
    }
    s
}

/// `<dir>/<base>-<unix s>`, with `-<k>` added when that name is taken: something was already
/// moved aside in the same second, and renaming onto it would fail (a directory) or overwrite
/// it (a file).
fn unused_aside_name(dir: &Path, base: &str) -> PathBuf {
    let stamp = SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let first = dir.join(format!("{base}-{stamp}"));
    if !first.exists() {
        return first;
    }
    (1u32..)
        .map(|k| dir.join(format!("{base}-{stamp}-{k}")))
        .find(|p| !p.exists())
        .expect("some suffix is unused")
}

/// Writes the files and their `checksums.txt` into a temporary sibling of `dir`, then renames
/// it into place; a previous `dir` (stale or damaged) is moved aside first, not deleted.
fn write_cell_dir(dir: &Path, files: &[(&str, Vec<u8>)]) -> Result<(), CellError> {
    let parent = dir.parent().expect("a cell directory has a parent");
    std::fs::create_dir_all(parent).map_err(io(parent))?;
    let name = dir
        .file_name()
        .expect("seed<k>")
        .to_string_lossy()
        .into_owned();
    let tmp = parent.join(format!(".{name}.tmp-{}", std::process::id()));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(io(&tmp))?;
    }
    std::fs::create_dir(&tmp).map_err(io(&tmp))?;
    let mut sums = String::new();
    for (file, bytes) in files {
        write_atomic(&tmp.join(file), bytes).map_err(RunError::from)?;
        sums += &format!("{}  {file}\n", xxh3_hex(bytes));
    }
    write_atomic(&tmp.join(CHECKSUMS), sums.as_bytes()).map_err(RunError::from)?;
    if dir.exists() {
        let aside = unused_aside_name(parent, &format!(".{name}.replaced"));
        std::fs::rename(dir, &aside).map_err(io(dir))?;
    }
    std::fs::rename(&tmp, dir).map_err(io(dir))
}

#[cfg(test)]
mod tests {
    use super::write_cell_dir;

    #[test]
    fn a_cell_replaced_twice_in_one_second_keeps_both_earlier_directories() {
        let root = std::env::temp_dir().join(format!("qsac-replace-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let dir = root.join("seed0");
        // Three writes well inside a second: the second and third each move a non-empty
        // directory aside, and the names they choose must differ.
        for k in 0..3u8 {
            write_cell_dir(&dir, &[("a.txt", vec![b'0' + k])]).unwrap();
        }
        let mut kept: Vec<Vec<u8>> = std::fs::read_dir(&root)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| {
                p.file_name()
                    .unwrap()
                    .to_string_lossy()
                    .starts_with(".seed0.replaced-")
            })
            .map(|p| std::fs::read(p.join("a.txt")).unwrap())
            .collect();
        kept.sort();
        assert_eq!(kept, vec![b"0".to_vec(), b"1".to_vec()]);
        assert_eq!(std::fs::read(dir.join("a.txt")).unwrap(), b"2");
        std::fs::remove_dir_all(&root).unwrap();
    }
}
