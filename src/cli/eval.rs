//! `qsac eval`: the deterministic (mean) policy of a checkpoint on the benchmark's episodes:
//! the statistics table of the deterministic benchmark and a return histogram.

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::Args;
use qsac_circuits::NoiseModel;

use crate::experiments::run::{ActorReadout, evaluate_checkpoint_sampled};
use crate::plot::{Labels, histogram};

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// A checkpoint (runs/NAME/checkpoint.qsac) or a campaign cell's policy file
    /// (results/campaigns/CAMPAIGN/ARM/seedS/policy.qsacp).
    #[arg(long)]
    pub checkpoint: PathBuf,
    #[arg(long, default_value_t = 1000)]
    pub episodes: usize,
    /// Seed of the episode targets (0: the benchmark's episodes).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Return histogram PNG (default: eval_returns.png next to the checkpoint).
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

pub fn run(args: EvalArgs) -> anyhow::Result<()> {
    if args.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let noise: Option<NoiseModel> = match &args.noise {
        Some(text) => Some(text.parse().with_context(|| format!("--noise {text:?}"))?),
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
    let report = evaluate_checkpoint_sampled(&args.checkpoint, args.episodes, args.seed, &readout)?;
    let hist = args.histogram.clone().unwrap_or_else(|| {
        args.checkpoint
            .parent()
            .unwrap_or(std::path::Path::new("."))
            .join("eval_returns.png")
    });
    let returns: Vec<f64> = report.episodes.iter().map(|e| e.ret).collect();
    histogram(
        &hist,
        &Labels {
            title: "Deterministic policy: return distribution",
            x: "return",
            y: "episodes",
        },
        &returns,
        40,
    )?;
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
    Ok(())
}
