//! `qsac ik-benchmark`: runs the paper's deterministic inverse-kinematics policy on the two-link
//! arm and prints its statistics table (the paper's table 2), optionally as JSON, with the
//! paper's two figures, or after a grid search over the gains.

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

use crate::plot::{Labels, scatter_colored};
use crate::rl::env::ArmConfig;
use crate::rl::ik_policy::{
    BenchmarkReport, DEFAULT_C1, DEFAULT_C2, GRID_C1, GRID_C2, GridPoint, IkPolicy, best_point,
    grid_search, run_benchmark,
};

/// Options of `qsac ik-benchmark`.
#[derive(Args, Debug)]
pub struct BenchmarkArgs {
    /// Number of episodes.
    #[arg(long, default_value_t = 8000)]
    pub episodes: usize,
    /// Seed of the target sequence (episode i uses a seed derived from it and i).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Gain on link 1's angle error.
    #[arg(long, default_value_t = DEFAULT_C1)]
    pub c1: f64,
    /// Gain on link 2's angle error.
    #[arg(long, default_value_t = DEFAULT_C2)]
    pub c2: f64,
    /// Grid-search c1 in {0.25, 0.5, 0.75, 1} and c2 in {0.5, 1, 2, 4} (on the same episodes),
    /// report every pair and the best (highest mean return, no failure), then the table of the
    /// best pair.
    #[arg(long)]
    pub grid: bool,
    /// Print one JSON object (`steps`, `return`, `failed`) instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Write the paper's figures (return and steps against the target position) as PNG here.
    #[arg(long, value_name = "DIR")]
    pub plot: Option<PathBuf>,
}

fn progress_bar(len: usize, what: &str, hidden: bool) -> ProgressBar {
    let pb = if hidden {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(len as u64)
    };
    pb.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} ({eta})")
            .expect("a valid template")
            .progress_chars("=> "),
    );
    pb.set_message(what.to_string());
    pb
}

/// Run `qsac ik-benchmark`: the IK policy's statistics table, figures, or gain grid.
pub fn run(args: BenchmarkArgs) -> anyhow::Result<()> {
    if args.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    for (name, v) in [("--c1", args.c1), ("--c2", args.c2)] {
        if !v.is_finite() || v <= 0.0 {
            bail!("{name} must be a finite positive number, got {v}");
        }
    }
    let config = ArmConfig::default();
    let (c1, c2, grid) = if args.grid {
        let pb = progress_bar(
            GRID_C1.len() * GRID_C2.len(),
            "grid",
            args.episodes * 16 < 50_000,
        );
        let points = grid_search(
            &config,
            &GRID_C1,
            &GRID_C2,
            args.episodes,
            args.seed,
            &|n| pb.set_position(n as u64),
        )?;
        pb.finish_and_clear();
        let best = best_point(&points).context("no pair of the grid solved every episode")?;
        (best.c1, best.c2, Some((points, best)))
    } else {
        (args.c1, args.c2, None)
    };

    let policy = IkPolicy::new(&config, c1, c2)?;
    let pb = progress_bar(args.episodes, "episodes", args.episodes < 2000);
    let report = run_benchmark(&config, &policy, args.episodes, args.seed, &|n| {
        pb.set_position(n as u64)
    })?;
    pb.finish_and_clear();

    if let Some(dir) = &args.plot {
        write_figures(&report, dir)?;
    }
    if args.json {
        let mut value = serde_json::to_value(&report)?;
        if let Some((points, best)) = &grid {
            value["grid"] = serde_json::to_value(points)?;
            value["best"] = serde_json::to_value(best)?;
        }
        println!("{}", serde_json::to_string_pretty(&value)?);
    } else {
        if let Some((points, best)) = &grid {
            print_grid(points, best);
        }
        println!(
            "deterministic benchmark: {} episodes, seed {}, c1 = {c1}, c2 = {c2}",
            args.episodes, args.seed
        );
        print!("{}", report.table());
        if let Some(dir) = &args.plot {
            println!("figures written to {}", dir.display());
        }
    }
    Ok(())
}

fn print_grid(points: &[GridPoint], best: &GridPoint) {
    println!(
        "{:>6} {:>6} {:>12} {:>12} {:>7}",
        "c1", "c2", "steps mean", "return mean", "failed"
    );
    for p in points {
        println!(
            "{:>6} {:>6} {:>12.3} {:>12.3} {:>7}",
            p.c1, p.c2, p.steps_mean, p.return_mean, p.failed
        );
    }
    println!(
        "best: c1 = {}, c2 = {} (mean return {:.3})\n",
        best.c1, best.c2, best.return_mean
    );
}

/// The paper's figure: return and number of steps as functions of the target position.
fn write_figures(report: &BenchmarkReport, dir: &std::path::Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let x: Vec<f64> = report.episodes.iter().map(|e| e.target[0] as f64).collect();
    let y: Vec<f64> = report.episodes.iter().map(|e| e.target[1] as f64).collect();
    let ret: Vec<f64> = report.episodes.iter().map(|e| e.ret).collect();
    let steps: Vec<f64> = report.episodes.iter().map(|e| e.steps as f64).collect();
    scatter_colored(
        &dir.join("benchmark_return.png"),
        &Labels {
            title: "Deterministic benchmark: return",
            x: "x_t",
            y: "y_t",
        },
        "return",
        &x,
        &y,
        &ret,
    )?;
    scatter_colored(
        &dir.join("benchmark_steps.png"),
        &Labels {
            title: "Deterministic benchmark: steps",
            x: "x_t",
            y: "y_t",
        },
        "steps",
        &x,
        &y,
        &steps,
    )?;
    Ok(())
}
