//! The paper's two comparisons (`table:configurations1`, `table:configurations2`): each
//! column's config reproduced with [`reproduce`], then one row per column (parameters, runs
//! solved, mean solved episode, wall time). `examples/table1.rs` and `examples/table2.rs` run
//! them; [`Size::Quick`] is the seconds-long smoke version that tests run.

use std::path::Path;

use serde::Serialize;

use crate::experiments::config::load_config;
use crate::experiments::reproduce::{ReproduceOptions, reproduce};

/// The configs of table 1 (columns in the paper's order).
pub const TABLE1: [&str; 4] = [
    "sac",
    "qsac_actor",
    "qsac_actor_small_critic",
    "qsac_critic",
];
/// The configs of table 2.
pub const TABLE2: [&str; 3] = ["sac_3k", "sac_270k", "full_qsac"];

/// How long to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Size {
    /// The paper's protocol: 10 runs of 5000 episodes, 1000 evaluation episodes per run.
    Full,
    /// 2 runs of 3 episodes with a small batch and warm-up (a smoke test, seconds).
    Quick,
}

/// One column's result.
#[derive(Clone, Debug, Serialize)]
pub struct ComparisonRow {
    /// Name of the config.
    pub config: String,
    /// `Some` if the column could not run (e.g. a quantum layer the builder lacks).
    pub error: Option<String>,
    /// Trainable scalars of actor and critics.
    pub num_params: usize,
    /// Runs trained.
    pub runs: usize,
    /// Runs that passed the solved test.
    pub solved_runs: usize,
    /// Mean episode at which the solved runs solved.
    pub mean_solved_episode: Option<f64>,
    /// Mean wall seconds per run.
    pub mean_wall_s: f64,
    /// Mean environment steps per wall second.
    pub mean_env_steps_per_s: f64,
    /// Mean deterministic-policy evaluation return.
    pub eval_return_mean: f64,
}

/// Runs each config of `names` from `configs_dir` into `out/<name>`.
pub fn run_comparison(
    names: &[&str],
    configs_dir: &Path,
    out: &Path,
    size: Size,
) -> Vec<ComparisonRow> {
    names
        .iter()
        .map(|name| {
            let path = configs_dir.join(format!("{name}.toml"));
            let failed = |e: String| ComparisonRow {
                config: name.to_string(),
                error: Some(e),
                num_params: 0,
                runs: 0,
                solved_runs: 0,
                mean_solved_episode: None,
                mean_wall_s: f64::NAN,
                mean_env_steps_per_s: f64::NAN,
                eval_return_mean: f64::NAN,
            };
            let mut config = match load_config(&path) {
                Ok(c) => c,
                Err(e) => return failed(e.to_string()),
            };
            let opts = match size {
                Size::Full => ReproduceOptions::default(),
                Size::Quick => {
                    config.sac.batch_size = 16;
                    config.sac.warmup_steps = 100;
                    config.sac.buffer_capacity = 10_000;
                    ReproduceOptions {
                        runs: 2,
                        episodes: 3,
                        eval_episodes: 4,
                        reference_episodes: 64,
                        ..ReproduceOptions::default()
                    }
                }
            };
            match reproduce(&config, &opts, &out.join(name), &|_| {}) {
                Err(e) => {
                    let mut msg = e.to_string();
                    let mut src = std::error::Error::source(&e);
                    while let Some(s) = src {
                        msg += &format!(": {s}");
                        src = s.source();
                    }
                    failed(msg)
                }
                Ok(s) => {
                    let solved: Vec<f64> = s
                        .runs
                        .iter()
                        .filter_map(|r| r.solved_at.map(|e| e as f64))
                        .collect();
                    let n = s.runs.len().max(1) as f64;
                    ComparisonRow {
                        config: name.to_string(),
                        error: None,
                        num_params: s.runs.first().map_or(0, |r| r.num_params),
                        runs: s.runs.len(),
                        solved_runs: s.solved_runs,
                        mean_solved_episode: (!solved.is_empty())
                            .then(|| solved.iter().sum::<f64>() / solved.len() as f64),
                        mean_wall_s: s.runs.iter().map(|r| r.wall_s).sum::<f64>() / n,
                        mean_env_steps_per_s: s.runs.iter().map(|r| r.env_steps_per_s).sum::<f64>()
                            / n,
                        eval_return_mean: s.eval_return_mean,
                    }
                }
            }
        })
        .collect()
}

/// The rows as a text table.
pub fn format_rows(rows: &[ComparisonRow]) -> String {
    let mut s = format!(
        "{:<26} {:>8} {:>7} {:>10} {:>10} {:>10} {:>12}\n",
        "config", "params", "solved", "solved at", "wall s", "steps/s", "eval return"
    );
    for r in rows {
        match &r.error {
            Some(e) => s += &format!("{:<26} not run: {e}\n", r.config),
            None => {
                s += &format!(
                    "{:<26} {:>8} {:>7} {:>10} {:>10.1} {:>10.0} {:>12.3}\n",
                    r.config,
                    r.num_params,
                    format!("{}/{}", r.solved_runs, r.runs),
                    r.mean_solved_episode
                        .map_or("-".into(), |e| format!("{e:.0}")),
                    r.mean_wall_s,
                    r.mean_env_steps_per_s,
                    r.eval_return_mean
                )
            }
        }
    }
    s
}
