//! `qsac robustness`: trained policies' returns under noise of growing strength (the sweep of
//! [`crate::experiments::robustness`]), as a CSV and a figure.

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::Args;

use crate::experiments::robustness::{SweepSpec, benchmark_mean, run_sweep, write_sweep};

/// Options of `qsac robustness`.
#[derive(Args, Debug)]
pub struct RobustnessArgs {
    /// `LABEL=PATH` of a checkpoint or a campaign cell's policy file; repeat for more.
    #[arg(long = "policy", required = true, value_name = "LABEL=PATH")]
    pub policies: Vec<String>,
    /// The noise keys (those of `qsac eval --noise`, comma-separated) that each strength is
    /// given to, e.g. `depolarizing,depolarizing2`.
    #[arg(long, value_name = "KEYS")]
    pub noise: String,
    /// Strengths, comma-separated probabilities in [0, 1]; 0 is the noiseless policy.
    #[arg(long, value_delimiter = ',', required = true)]
    pub strengths: Vec<f64>,
    /// Shots per `<Z>` readout, comma-separated; 0 is the exact expectation.
    #[arg(long, value_delimiter = ',', default_value = "0")]
    pub shots: Vec<usize>,
    /// Evaluation episodes per point.
    #[arg(long, default_value_t = 200)]
    pub episodes: usize,
    /// Seed of the episode targets (0: the benchmark's episodes).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output stem: writes STEM.csv, STEM.png and STEM.svg.
    #[arg(long, value_name = "STEM")]
    pub out: PathBuf,
}

/// Run `qsac robustness`: every policy at every strength and shot count (CSV, figure).
pub fn run(args: RobustnessArgs) -> anyhow::Result<()> {
    for &s in &args.shots {
        crate::cli::limits::check_shots("--shots", s)?;
    }
    let mut policies = Vec::new();
    for p in &args.policies {
        let Some((label, path)) = p.split_once('=') else {
            bail!("--policy {p:?}: expected LABEL=PATH");
        };
        if label.is_empty() || label.contains(',') {
            bail!("--policy {p:?}: the label must be non-empty and without commas");
        }
        policies.push((label.to_string(), PathBuf::from(path)));
    }
    let spec = SweepSpec {
        policies,
        keys: args
            .noise
            .split(',')
            .map(|k| k.trim().to_string())
            .collect(),
        strengths: args.strengths.clone(),
        shots: args.shots.clone(),
        episodes: args.episodes,
        seed: args.seed,
    };
    spec.validate()?;
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("creating the output directory {}", dir.display()))?;
    }
    let total = spec.policies.len() * spec.strengths.len() * spec.shots.len();
    let mut done = 0;
    let t0 = std::time::Instant::now();
    let points = run_sweep(&spec, &mut |p| {
        done += 1;
        eprintln!(
            "[{done}/{total}] {} at {}{}: mean return {:.2} ± {:.2}, {} failed ({:.0} s)",
            p.label,
            p.strength,
            p.shots.map_or(String::new(), |s| format!(", {s} shots")),
            p.mean_return,
            p.sem_return(),
            p.failed,
            t0.elapsed().as_secs_f64()
        );
    })?;
    let bench = benchmark_mean(&spec)?;
    let drew = write_sweep(&args.out, &spec, &points, bench)?;
    println!("policy              strength   shots  mean return   s.e.  failed");
    for p in &points {
        println!(
            "{:<18} {:>9} {:>7} {:>12.2} {:>6.2} {:>7}",
            p.label,
            p.strength,
            p.shots.map_or("exact".to_string(), |s| s.to_string()),
            p.mean_return,
            p.sem_return(),
            p.failed
        );
    }
    println!("IK benchmark on the same episodes: mean return {bench:.2}");
    if drew {
        println!("wrote {}.csv, .png, .svg", args.out.display());
    } else {
        println!(
            "wrote {}.csv (no figure: every strength is 0, which a log axis cannot show)",
            args.out.display()
        );
    }
    Ok(())
}
