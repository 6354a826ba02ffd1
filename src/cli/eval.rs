//! `qsac eval`: the deterministic (mean) policy of a checkpoint on the benchmark's episodes:
//! the statistics table of the deterministic benchmark and a return histogram.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::Args;
use qsac_circuits::NoiseModel;

use crate::experiments::run::{ActorReadout, evaluate_checkpoint_sampled};
use crate::plot::{Labels, histogram};
use crate::rl::ik_policy::BenchmarkReport;
use crate::rl::train::read_trained_actor;

/// Options of `qsac eval`.
#[derive(Args, Debug)]
pub struct EvalArgs {
    /// A checkpoint (runs/NAME/checkpoint.qsac) or a campaign cell's policy file
    /// (results/campaigns/CAMPAIGN/ARM/seedS/policy.qsacp).
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// Deterministic-policy episodes to run.
    #[arg(long, default_value_t = 1000)]
    pub episodes: usize,
    /// Seed of the episode targets (0: the benchmark's episodes).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Return histogram PNG (default: `runs/eval/<config name>/eval_returns.png` under the
    /// current directory; never next to the checkpoint, which may be a committed result).
    #[arg(long)]
    pub histogram: Option<PathBuf>,
    /// Print JSON instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Noise on every quantum layer of the actor, e.g. `depolarizing=0.01,depolarizing2=0.02,readout=0.02`
    /// (the keys of `qsac circuit eval --noise`): the trained policy on the exact
    /// density-matrix backend.
    #[arg(long)]
    pub noise: Option<String>,
    /// Read the actor's quantum layers with this many shots per evaluation (of the exact
    /// density matrix with --noise, of the statevector without).
    #[arg(long)]
    pub shots: Option<usize>,
    /// Read the actor's noisy quantum layers as the mean of this many Monte Carlo
    /// trajectories (needs --noise; not with --shots).
    #[arg(long)]
    pub trajectories: Option<usize>,
}

/// Run `qsac eval`: the statistics table and return histogram of a trained policy.
pub fn run(args: EvalArgs) -> anyhow::Result<()> {
    if args.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let noise: Option<NoiseModel> = match &args.noise {
        Some(text) => Some(
            crate::cli::noise_arg::parse(text)
                .map_err(anyhow::Error::msg)
                .with_context(|| format!("--noise {text:?}"))?,
        ),
        None => None,
    };
    if let Some(s) = args.shots {
        crate::cli::limits::check_shots("--shots", s)?;
    }
    if let Some(n) = args.trajectories {
        crate::cli::limits::check_trajectories("--trajectories", n)?;
    }
    match (args.shots, args.trajectories) {
        (Some(_), Some(_)) => bail!("--shots and --trajectories are two ways to sample; give one"),
        (Some(0), _) => bail!("--shots must be at least 1"),
        (_, Some(0)) => bail!("--trajectories must be at least 1"),
        (_, Some(_)) if noise.is_none() => bail!(
            "--trajectories needs --noise (a noiseless circuit has one trajectory, its statevector)"
        ),
        _ => {}
    }
    let readout = ActorReadout {
        noise,
        shots: args.shots,
        trajectories: args.trajectories,
    };
    let hist = match &args.histogram {
        Some(h) => h.clone(),
        None => {
            let (config, _) = read_trained_actor(&args.checkpoint)?;
            Path::new("runs/eval")
                .join(&config.name)
                .join("eval_returns.png")
        }
    };
    let report = evaluate_checkpoint_sampled(&args.checkpoint, args.episodes, args.seed, &readout)?;
    // What was computed is printed first: a figure that cannot be written loses nothing.
    print_report(&args, &report, &hist)?;
    let returns: Vec<f64> = report.episodes.iter().map(|e| e.ret).collect();
    if let Some(dir) = hist.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| {
            format!(
                "creating the histogram's directory {} (the evaluation is printed above)",
                dir.display()
            )
        })?;
    }
    histogram(
        &hist,
        &Labels {
            title: "Deterministic policy: return distribution",
            x: "return",
            y: "episodes",
        },
        &returns,
        40,
    )
    .with_context(|| {
        format!(
            "writing the histogram {} (the evaluation is printed above)",
            hist.display()
        )
    })?;
    Ok(())
}

/// The statistics table (or the JSON report) on stdout.
fn print_report(args: &EvalArgs, report: &BenchmarkReport, hist: &Path) -> anyhow::Result<()> {
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "deterministic policy of {}: {} episodes, seed {}{}",
            args.checkpoint.display(),
            args.episodes,
            args.seed,
            match (&args.noise, args.shots, args.trajectories) {
                (None, None, None) => String::new(),
                (noise, shots, traj) => {
                    let mut what = Vec::new();
                    if let Some(n) = noise {
                        what.push(format!("noise {n}"));
                    }
                    if let Some(s) = shots {
                        what.push(format!("{s} shots"));
                    }
                    if let Some(t) = traj {
                        what.push(format!("{t} trajectories"));
                    }
                    format!(", {} on the actor's quantum layers", what.join(", "))
                }
            }
        );
        print!("{}", report.table());
        println!("histogram: {}", hist.display());
    }
    // Flushed now, so that it is out before any error about the figure.
    std::io::Write::flush(&mut std::io::stdout()).context("writing to stdout")?;
    Ok(())
}
