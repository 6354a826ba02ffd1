//! `qsac compare DIR...`: finished `qsac reproduce` directories on shared figures (learning
//! curves, return distributions; see `experiments::compare`).

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::Args;

use crate::experiments::compare::compare;

/// Options of `qsac compare`.
#[derive(Args, Debug)]
pub struct CompareArgs {
    /// `qsac reproduce` output directories (e.g. runs/reproduce_sac runs/reproduce_full_qsac).
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// Output directory of the figures and `summary.json`.
    #[arg(long, default_value = "runs/compare")]
    pub out: PathBuf,
    /// Deterministic-policy episodes per run where a directory has no eval_returns.json.
    #[arg(long, default_value_t = 1000)]
    pub eval_episodes: usize,
}

/// Run `qsac compare`: shared learning curves and return distributions.
pub fn run(args: CompareArgs) -> anyhow::Result<()> {
    if args.eval_episodes == 0 {
        bail!("--eval-episodes must be at least 1");
    }
    let s = compare(&args.dirs, &args.out, args.eval_episodes)
        .with_context(|| format!("comparing into {}", args.out.display()))?;
    println!(
        "{:<28} {:>5} {:>9} {:>12} {:>10}",
        "config", "runs", "episodes", "eval mean", "eval std"
    );
    for c in &s.configs {
        println!(
            "{:<28} {:>5} {:>9} {:>12.3} {:>10.3}",
            c.config, c.runs, c.episodes, c.eval_return_mean, c.eval_return_std
        );
    }
    println!(
        "deterministic benchmark: mu = {:.3} (solved-test reference), mean over the same \
         evaluation episodes {:.3}",
        s.benchmark_mu, s.benchmark_return_mean
    );
    println!(
        "learning_curves.png/.svg, return_distribution.png and compare.json in {}",
        args.out.display()
    );
    Ok(())
}
