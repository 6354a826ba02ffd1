//! `qsac compare`: several finished `qsac reproduce` directories on one figure each, as the
//! paper sets its configurations side by side: the learning curves (`fig:qsac_criticquantum`,
//! `fig:fullqsac`) and the trained deterministic policies' return distributions against the
//! benchmark's (`fig:qsac_distr`, SAC against Full QSAC).
//!
//! Each directory must hold `run_<k>/checkpoint.qsac` files (the learning curves come from
//! their episode logs). Evaluation returns are read from `eval_returns.json` when `reproduce`
//! wrote one, and otherwise computed again from the checkpoints with the same seed (the
//! evaluation is deterministic, so the numbers are the same).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::experiments::plots::{curve_over_runs, learning_curve, return_distribution};
use crate::experiments::run::{CHECKPOINT, RunError, evaluate_checkpoint, io};
use crate::integrity::JsonKind;
use crate::plot::display_name;
use crate::rl::ik_policy::{DEFAULT_C1, DEFAULT_C2, Describe, IkPolicy, run_benchmark};
use crate::rl::train::{read_checkpoint_policy, write_atomic};

/// File name of the trained policies' evaluation returns in a reproduce directory.
pub const EVAL_RETURNS: &str = "eval_returns.json";

/// The envelope of [`EVAL_RETURNS`]: JSON with an XXH3 checksum of its body.
pub const EVAL_RETURNS_FILE: JsonKind = JsonKind {
    what: "reproduce evaluation-returns file",
    format: "qsac-eval-returns",
    version: 1,
    older: &[],
};

impl EvalReturns {
    /// The sealed text of [`EVAL_RETURNS`].
    pub fn sealed(&self) -> String {
        EVAL_RETURNS_FILE.seal(&serde_json::to_string(self).expect("serialisable"))
    }
}

/// The deterministic-policy returns of every trained run of one reproduce directory.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalReturns {
    /// Name of the config the runs trained.
    pub config: String,
    /// Evaluation episodes per run.
    pub episodes_per_run: usize,
    /// Seed of the evaluation episodes.
    pub seed: u64,
    /// All runs' returns, run after run.
    pub returns: Vec<f64>,
}

/// One compared directory.
#[derive(Clone, Debug, Serialize)]
pub struct ComparedConfig {
    /// The reproduce directory.
    pub dir: PathBuf,
    /// Name of its config.
    pub config: String,
    /// Trained runs found in it.
    pub runs: usize,
    /// Episodes in the shortest run (the curve's length).
    pub episodes: usize,
    /// Evaluation episodes over all its runs.
    pub eval_episodes: usize,
    /// Mean evaluation return.
    pub eval_return_mean: f64,
    /// Sample standard deviation, as in the benchmark's statistics table.
    pub eval_return_std: f64,
}

/// What `compare` wrote and read.
#[derive(Clone, Debug, Serialize)]
pub struct CompareSummary {
    /// One entry per directory, in the order given.
    pub configs: Vec<ComparedConfig>,
    /// The IK benchmark's mean return over its reference episodes (`mu`).
    pub benchmark_mu: f64,
    /// The IK benchmark's mean return over the compared evaluation episodes.
    pub benchmark_return_mean: f64,
}

fn bad(path: &Path, what: &str) -> RunError {
    RunError::Io {
        path: path.to_path_buf(),
        source: std::io::Error::new(std::io::ErrorKind::InvalidData, what.to_string()),
    }
}

/// `dir/run_0, dir/run_1, ...` that hold a checkpoint, in run order.
fn run_dirs(dir: &Path) -> Result<Vec<PathBuf>, RunError> {
    let mut runs: Vec<(usize, PathBuf)> = std::fs::read_dir(dir)
        .map_err(io(dir))?
        .filter_map(Result::ok)
        .filter_map(|e| {
            let name = e.file_name().into_string().ok()?;
            let k = name.strip_prefix("run_")?.parse().ok()?;
            e.path().join(CHECKPOINT).is_file().then(|| (k, e.path()))
        })
        .collect();
    runs.sort();
    if runs.is_empty() {
        return Err(bad(
            dir,
            "no run_<k>/checkpoint.qsac here (not a reproduce directory?)",
        ));
    }
    Ok(runs.into_iter().map(|(_, p)| p).collect())
}

/// The evaluation returns of `dir`: its `eval_returns.json`, or computed from the checkpoints.
fn eval_returns(dir: &Path, runs: &[PathBuf], episodes: usize) -> Result<EvalReturns, RunError> {
    let path = dir.join(EVAL_RETURNS);
    if path.is_file() {
        let text = crate::input::read_text(&path).map_err(io(&path))?;
        // A damaged cache is an error, not a silent recomputation: the file says what the
        // directory's runs did, and removing it recomputes it from the checkpoints.
        let body = EVAL_RETURNS_FILE.open(&path, &text).map_err(|e| {
            bad(
                &path,
                &format!("{e}; remove it to evaluate the checkpoints again"),
            )
        })?;
        return serde_json::from_str(body).map_err(|e| bad(&path, &e.to_string()));
    }
    let mut returns = Vec::new();
    let mut config = String::new();
    for r in runs {
        let ckpt = r.join(CHECKPOINT);
        let report = evaluate_checkpoint(&ckpt, episodes, 0)?;
        returns.extend(report.episodes.iter().map(|e| e.ret));
        if config.is_empty() {
            config = read_checkpoint_policy(&ckpt)?.0.name;
        }
    }
    Ok(EvalReturns {
        config,
        episodes_per_run: episodes,
        seed: 0,
        returns,
    })
}

/// Overlays `dirs` into `out`: `learning_curves.png/.svg`, `return_distribution.png`,
/// `compare.json`. `eval_episodes` is used only where a directory has no `eval_returns.json`.
pub fn compare(
    dirs: &[PathBuf],
    out: &Path,
    eval_episodes: usize,
) -> Result<CompareSummary, RunError> {
    std::fs::create_dir_all(out).map_err(io(out))?;
    let mut curves = Vec::new();
    let mut evals = Vec::new();
    let mut configs = Vec::new();
    let mut env = None;
    for dir in dirs {
        let runs = run_dirs(dir)?;
        let mut returns = Vec::new();
        let mut name = String::new();
        for r in &runs {
            let (config, _, log) = read_checkpoint_policy(&r.join(CHECKPOINT))?;
            returns.push(log.iter().map(|e| e.ret).collect::<Vec<f64>>());
            name = config.name.clone();
            match &env {
                None => env = Some(config.env.clone()),
                Some(e) if *e != config.env => {
                    return Err(bad(
                        r,
                        "a different arm environment than the first directory",
                    ));
                }
                Some(_) => {}
            }
        }
        let curve = curve_over_runs(&name, &returns, 20);
        let ev = eval_returns(dir, &runs, eval_episodes)?;
        let d = Describe::of(&ev.returns);
        configs.push(ComparedConfig {
            dir: dir.clone(),
            config: name,
            runs: runs.len(),
            episodes: curve.x.len(),
            eval_episodes: ev.returns.len(),
            eval_return_mean: d.mean,
            eval_return_std: d.std,
        });
        curves.push(curve);
        evals.push(ev);
    }
    let env = env.ok_or_else(|| bad(out, "no directories to compare"))?;
    let per_run = evals.iter().map(|e| e.episodes_per_run).max().unwrap_or(1);
    let policy = IkPolicy::new(&env, DEFAULT_C1, DEFAULT_C2)?;
    let bench = run_benchmark(&env, &policy, per_run, 0, &|_| {})?;
    let bench_returns: Vec<f64> = bench.episodes.iter().map(|e| e.ret).collect();
    let bench_mean = Describe::of(&bench_returns).mean;
    // The solved test's reference: the benchmark over the paper's 8000 episodes.
    let reference = crate::experiments::reference::benchmark_reference(
        &env,
        crate::experiments::reference::REFERENCE_EPISODES,
    )?;
    let names: Vec<String> = configs.iter().map(|c| display_name(&c.config)).collect();
    learning_curve(
        &out.join("learning_curves"),
        &format!("Learning curves: {}", names.join(" vs ")),
        &curves,
        reference.mu,
        reference.sigma,
    )?;
    let mut sets: Vec<(&str, &[f64])> = vec![("deterministic benchmark", &bench_returns)];
    sets.extend(
        configs
            .iter()
            .zip(&evals)
            .map(|(c, e)| (c.config.as_str(), e.returns.as_slice())),
    );
    return_distribution(
        &out.join("return_distribution.png"),
        &format!("Return distribution: {}", names.join(" vs ")),
        &sets,
        40,
    )?;
    let summary = CompareSummary {
        configs,
        benchmark_mu: reference.mu,
        benchmark_return_mean: bench_mean,
    };
    let text = serde_json::to_string_pretty(&summary).expect("serialisable");
    write_atomic(&out.join("compare.json"), text.as_bytes())?;
    Ok(summary)
}
