//! `qsac reproduce`: independent runs of one config (seeds `seed, seed + 1, ...`) in parallel,
//! one run per core and each run single-threaded, then the paper's figures and a summary:
//!
//! - `learning_curve.png` / `.svg`: mean over runs of the 20-episode average return, one
//!   standard deviation band, the deterministic benchmark's mean as a line (`fig:hybridplot`);
//! - `return_distribution.png`: returns of the trained deterministic policies against the
//!   benchmark's on the same episodes (`fig:qsac_distr`);
//! - `summary.json`: each run's outcome (solved episode or `null`), the benchmark reference;
//! - `eval_returns.json`: the trained policies' evaluation returns (for `qsac compare`).

use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use serde::Serialize;

use crate::experiments::compare::{EVAL_RETURNS, EvalReturns};
use crate::experiments::plots::{curve_over_runs, learning_curve, return_distribution};
use crate::experiments::reference::{BenchmarkReference, REFERENCE_EPISODES, benchmark_reference};
use crate::experiments::run::{
    CHECKPOINT, RunError, RunOutcome, evaluate_checkpoint, train_to_dir,
};
use crate::plot::display_name;
use crate::rl::ik_policy::{DEFAULT_C1, DEFAULT_C2, IkPolicy, run_benchmark};
use crate::rl::train::{RunConfig, write_atomic};

/// What `reproduce` runs.
#[derive(Clone, Debug)]
pub struct ReproduceOptions {
    /// Independent runs.
    pub runs: usize,
    /// Episodes per run.
    pub episodes: usize,
    /// Seed of the first run; run `k` trains with `seed + k`.
    pub seed: u64,
    /// Deterministic-policy episodes per trained run for the return distribution.
    pub eval_episodes: usize,
    /// Episodes of the benchmark reference (the paper: 8000).
    pub reference_episodes: usize,
    /// Worker threads (0: all cores).
    pub threads: usize,
}

impl Default for ReproduceOptions {
    fn default() -> Self {
        Self {
            runs: 10,
            episodes: 5000,
            seed: 0,
            eval_episodes: 1000,
            reference_episodes: REFERENCE_EPISODES,
            threads: 0,
        }
    }
}

/// The summary written to `summary.json`.
#[derive(Clone, Debug, Serialize)]
pub struct ReproduceSummary {
    /// Name of the config.
    pub config: String,
    /// Each run's outcome, in seed order.
    pub runs: Vec<RunOutcome>,
    /// Runs that passed the solved test.
    pub solved_runs: usize,
    /// The IK benchmark reference of the solved test.
    pub reference: BenchmarkReference,
    /// Mean deterministic-policy return over all runs' evaluation episodes.
    pub eval_return_mean: f64,
    /// Evaluation episodes that failed.
    pub eval_failed: usize,
    /// Evaluation episodes over all runs.
    pub eval_episodes: usize,
}

/// Runs everything into `out` (`out/run_<k>` per run). `progress` is called with the number of
/// episodes finished over all runs.
pub fn reproduce(
    config: &RunConfig,
    opts: &ReproduceOptions,
    out: &Path,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<ReproduceSummary, RunError> {
    std::fs::create_dir_all(out).map_err(|source| RunError::Io {
        path: out.to_path_buf(),
        source,
    })?;
    let reference = benchmark_reference(&config.env, opts.reference_episodes)?;
    let threads = if opts.threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        opts.threads
    };
    let dirs: Vec<PathBuf> = (0..opts.runs)
        .map(|k| out.join(format!("run_{k}")))
        .collect();
    let outcomes = train_runs(config, opts, threads, &dirs, &reference, progress)?;

    let returns: Vec<Vec<f64>> = dirs
        .iter()
        .map(|d| {
            let (_, _, log) = crate::rl::train::read_checkpoint_policy(&d.join(CHECKPOINT))?;
            Ok(log.iter().map(|e| e.ret).collect())
        })
        .collect::<Result<_, RunError>>()?;
    let curve = curve_over_runs(&config.name, &returns, 20);
    let title = format!("{} ({} runs)", display_name(&config.name), opts.runs);
    learning_curve(
        &out.join("learning_curve"),
        &title,
        &[curve],
        reference.mu,
        reference.sigma,
    )?;

    let mut trained = Vec::new();
    let mut failed = 0;
    for d in &dirs {
        let r = pool(threads)
            .install(|| evaluate_checkpoint(&d.join(CHECKPOINT), opts.eval_episodes, 0))?;
        failed += r.failed;
        trained.extend(r.episodes.iter().map(|e| e.ret));
    }
    let eval = EvalReturns {
        config: config.name.clone(),
        episodes_per_run: opts.eval_episodes,
        seed: 0,
        returns: trained.clone(),
    };
    write_atomic(&out.join(EVAL_RETURNS), eval.sealed().as_bytes())?;
    let policy = IkPolicy::new(&config.env, DEFAULT_C1, DEFAULT_C2)?;
    let bench = run_benchmark(&config.env, &policy, opts.eval_episodes, 0, &|_| {})?;
    let bench_returns: Vec<f64> = bench.episodes.iter().map(|e| e.ret).collect();
    return_distribution(
        &out.join("return_distribution.png"),
        &format!(
            "Return distribution: {} vs deterministic benchmark",
            config.name
        ),
        &[
            ("deterministic benchmark", &bench_returns),
            (&config.name, &trained),
        ],
        40,
    )?;
    let summary = ReproduceSummary {
        config: config.name.clone(),
        solved_runs: outcomes.iter().filter(|o| o.solved_at.is_some()).count(),
        runs: outcomes,
        reference,
        eval_return_mean: trained.iter().sum::<f64>() / trained.len().max(1) as f64,
        eval_failed: failed,
        eval_episodes: trained.len(),
    };
    crate::rl::train::check_finite("the mean evaluation return", summary.eval_return_mean)?;
    let text = serde_json::to_string_pretty(&summary).expect("serialisable");
    write_atomic(&out.join("summary.json"), text.as_bytes())?;
    Ok(summary)
}

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("a thread pool")
}

/// Train run `k` into `dirs[k]` (seed `opts.seed + k`) for every `k`, `threads` split between
/// them: `min(runs, threads)` runs at a time, each on a pool of its own with an equal share of
/// the cores. Separate pools keep a run that waits in a `rayon::join` from picking up a whole
/// other run, and give a single run every core. The outcomes are in run order.
fn train_runs(
    config: &RunConfig,
    opts: &ReproduceOptions,
    threads: usize,
    dirs: &[PathBuf],
    reference: &BenchmarkReference,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<Vec<RunOutcome>, RunError> {
    let parallel = threads.min(dirs.len()).max(1);
    let per_run = (threads / parallel).max(1);
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let results: Vec<std::sync::Mutex<Option<Result<RunOutcome, RunError>>>> =
        dirs.iter().map(|_| Default::default()).collect();
    std::thread::scope(|scope| {
        for _ in 0..parallel {
            scope.spawn(|| {
                let pool = pool(per_run);
                loop {
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    let Some(dir) = dirs.get(k) else { break };
                    let mut c = config.clone();
                    c.train.seed = opts.seed + k as u64;
                    c.train.episodes = opts.episodes;
                    let r = pool
                        .install(|| {
                            train_to_dir(c, dir, false, opts.episodes, Some(reference), &mut |_| {
                                progress(done.fetch_add(1, Ordering::Relaxed) + 1);
                                ControlFlow::Continue(())
                            })
                        })
                        .map(|t| {
                            t.finished()
                                .expect("a run that is never asked to stop finishes")
                        });
                    *results[k].lock().expect("no run panicked") = Some(r);
                }
            });
        }
    });
    results
        .into_iter()
        .map(|r| {
            r.into_inner()
                .expect("no run panicked")
                .expect("every run was trained")
        })
        .collect()
}
