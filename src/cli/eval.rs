//! `qsac eval`: the deterministic (mean) policy of a checkpoint on the benchmark's episodes:
//! the statistics table of the deterministic benchmark and a return histogram.

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::Args;
use qsac_circuits::NoiseModel;

use crate::experiments::run::evaluate_checkpoint_with_noise;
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
}

pub fn run(args: EvalArgs) -> anyhow::Result<()> {
    if args.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let noise: Option<NoiseModel> = match &args.noise {
        Some(text) => Some(text.parse().with_context(|| format!("--noise {text:?}"))?),
        None => None,
    };
    let report =
        evaluate_checkpoint_with_noise(&args.checkpoint, args.episodes, args.seed, noise.as_ref())?;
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
            match &args.noise {
                Some(n) => format!(", noise {n} on the actor's quantum layers"),
                None => String::new(),
            }
        );
        print!("{}", report.table());
        println!("histogram: {}", hist.display());
    }
    Ok(())
}
