//! `qsac reproduce`: independent runs of a config in parallel, the learning-curve figure, the
//! return distribution of the trained policies and a JSON summary with each run's solved
//! episode.

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

use crate::experiments::load_config;
use crate::experiments::reference::REFERENCE_EPISODES;
use crate::experiments::reproduce::{ReproduceOptions, reproduce};

/// Options of `qsac reproduce`.
#[derive(Args, Debug)]
pub struct ReproduceArgs {
    /// Experiment config (TOML).
    #[arg(long, default_value = "configs/full_qsac.toml")]
    pub config: PathBuf,
    /// Independent runs.
    #[arg(long, default_value_t = 10)]
    pub runs: usize,
    /// Episodes per run (default: the config's `train.episodes`).
    #[arg(long)]
    pub episodes: Option<usize>,
    /// Seed of the first run; run k uses seed + k.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output directory (default: `runs/reproduce_<config name>`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Deterministic-policy episodes per trained run for the return distribution.
    #[arg(long, default_value_t = 1000)]
    pub eval_episodes: usize,
    /// Episodes of the deterministic benchmark behind the solved test (at least 2).
    #[arg(long, default_value_t = REFERENCE_EPISODES)]
    pub benchmark_episodes: usize,
    /// Worker threads (default: all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// SAC minibatch size (default: the config's `sac.batch_size`; the paper's reference
    /// code used 32).
    #[arg(long)]
    pub batch_size: Option<usize>,
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
}

/// Run `qsac reproduce`: independent runs in parallel, then their figures and summary.
pub fn run(args: ReproduceArgs) -> anyhow::Result<()> {
    let mut config = load_config(&args.config)?;
    if let Some(b) = args.batch_size {
        config.sac.batch_size = b;
        config.sac.validate().context("--batch-size")?;
    }
    let episodes = args.episodes.unwrap_or(config.train.episodes);
    crate::experiments::reference::check_reference_episodes(args.benchmark_episodes)
        .context("--benchmark-episodes")?;
    if args.runs == 0 || episodes == 0 || args.eval_episodes == 0 {
        bail!("--runs, --episodes and --eval-episodes must be at least 1");
    }
    // Fail before the benchmark and before any directory is made.
    crate::experiments::run::check_config_builds(&config)?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(format!("reproduce_{}", config.name)));
    let opts = ReproduceOptions {
        runs: args.runs,
        episodes,
        seed: args.seed,
        eval_episodes: args.eval_episodes,
        reference_episodes: args.benchmark_episodes,
        threads: args.threads,
    };
    let pb = if args.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new((args.runs * episodes) as u64)
    };
    pb.set_style(
        ProgressStyle::with_template("episodes {pos}/{len} over all runs [{bar:30}] ({eta})")
            .expect("a valid template")
            .progress_chars("=> "),
    );
    let s = reproduce(&config, &opts, &out, &|n| pb.set_position(n as u64))?;
    pb.finish_and_clear();
    println!(
        "{}: {} runs x {} episodes; benchmark mu = {:.3}, sigma = {:.3}",
        s.config, args.runs, episodes, s.reference.mu, s.reference.sigma
    );
    println!(
        "{:>4} {:>6} {:>10} {:>12} {:>8} {:>10}",
        "run", "seed", "solved at", "mean(1000)", "failed", "steps/s"
    );
    for (k, r) in s.runs.iter().enumerate() {
        println!(
            "{k:>4} {:>6} {:>10} {:>12.3} {:>8} {:>10.0}",
            r.seed,
            r.solved_at.map_or("never".into(), |e| e.to_string()),
            r.last_window_mean_return,
            r.last_window_failed,
            r.env_steps_per_s
        );
    }
    println!(
        "solved {}/{}; trained policies: mean return {:.3} over {} episodes, {} failed",
        s.solved_runs, args.runs, s.eval_return_mean, s.eval_episodes, s.eval_failed
    );
    println!("figures and summary.json in {}", out.display());
    Ok(())
}
