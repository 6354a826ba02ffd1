//! `qsac train`: one SAC run on the arm from a config file, with a progress bar, the CSV log,
//! checkpoints and the paper's solved test; `--resume` continues a run bit-identically.
//! SIGTERM / SIGINT stop it after the current episode with a checkpoint (exit 143 / 130).

use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

use crate::cli::eta;
use crate::cli::signals::{Interrupted, StopSignal};
use crate::experiments::load_config;
use crate::experiments::plots::{curve_over_runs, learning_curve};
use crate::experiments::reference::{
    BenchmarkReference, REFERENCE_EPISODES, benchmark_reference, check_reference_episodes,
};
use crate::experiments::run::{
    ArmTrainer, CHECKPOINT, RUN_JSON, Trained, check_config_builds, existing_run, read_run_record,
    remove_run, train_to_dir,
};
use crate::plot::display_name;
use crate::rl::train::{RunConfig, never_updates, read_checkpoint_policy};
use crate::tensorboard::{EpisodeLogger, EventWriter};

/// Options of `qsac train`.
#[derive(Args, Debug)]
pub struct TrainArgs {
    /// Experiment config (TOML; default configs/full_qsac.toml).
    #[arg(long, conflicts_with = "resume")]
    pub config: Option<PathBuf>,
    /// Episodes to train (default: the config's `train.episodes`).
    #[arg(long)]
    pub episodes: Option<usize>,
    /// Seed (default: the config's `train.seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Run directory (default: `runs/<config name>`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Replace the run that the output directory already holds (its log, checkpoint and
    /// summary are removed when training starts); without it such a directory is refused.
    #[arg(long, conflicts_with = "resume")]
    pub overwrite: bool,
    /// Continue the run in this directory from its checkpoint.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["out", "seed"])]
    pub resume: Option<PathBuf>,
    /// Checkpoint every this many episodes (default: the config's `train.checkpoint_every`;
    /// 0: only at the end, and on SIGTERM / SIGINT).
    #[arg(long)]
    pub checkpoint_every: Option<usize>,
    /// SAC minibatch size (default: the config's `sac.batch_size`; the paper's reference
    /// code used 32).
    #[arg(long, conflicts_with = "resume")]
    pub batch_size: Option<usize>,
    /// Episodes of the deterministic benchmark behind the solved test (at least 2; default
    /// 8000). A resumed run keeps the reference its run.json records.
    #[arg(long)]
    pub benchmark_episodes: Option<usize>,
    /// No progress bar (logs still written).
    #[arg(long)]
    pub quiet: bool,
    /// Also write TensorBoard event files, into `DIR/<config name>_seed<seed>` (a resumed run
    /// adds a file there): per episode its return, steps, failed, the failed fraction of the
    /// last 100, the critic and actor losses, alpha and env steps/s. Off by default; watch
    /// with `tensorboard --logdir DIR`.
    #[arg(long, value_name = "DIR")]
    pub tensorboard: Option<PathBuf>,
}

/// A fresh run never lands on top of another: a directory that holds a run is refused
/// (naming the ways out) unless `overwrite`.
fn refuse_existing_run(out: &Path, overwrite: bool) -> anyhow::Result<()> {
    let found = existing_run(out);
    if found.is_empty() || overwrite {
        return Ok(());
    }
    bail!(
        "{dir} already holds a run ({files}); nothing was changed. Continue it with \
         `qsac train --resume {dir}`, train into a new directory with `--out DIR`, or replace \
         it with `--overwrite`",
        dir = out.display(),
        files = found.join(", ")
    )
}

fn bar_message(tr: &ArmTrainer, rate: f64, episodes: usize) -> String {
    let n = tr.log.len();
    let last = &tr.log[n.saturating_sub(20)..];
    let mean20 = last.iter().map(|e| e.ret).sum::<f64>() / last.len().max(1) as f64;
    let last100 = &tr.log[n.saturating_sub(100)..];
    let fail = last100.iter().filter(|e| !e.reached).count() as f64 / last100.len().max(1) as f64;
    // The pace of the last 20 episodes, not since the start: the warm-up's cheap steps would
    // otherwise show a rate that falls for hundreds of episodes.
    let rate = match n {
        0 | 1 => rate,
        _ => {
            let w = 20.min(n - 1);
            let seconds = tr.log[n - 1].wall_s - tr.log[n - 1 - w].wall_s;
            let steps: usize = tr.log[n - w..].iter().map(|e| e.steps).sum();
            if seconds > 0.0 {
                steps as f64 / seconds
            } else {
                rate
            }
        }
    };
    let eta = eta::estimate(&tr.log, episodes, tr.config.env.max_steps);
    format!(
        "return(20) {mean20:8.2} | failed(100) {:5.1}% | {rate:7.0} steps/s(20) | {}",
        100.0 * fail,
        eta::describe(eta)
    )
}

/// The benchmark reference of the solved test: a resumed run's own (what its `run.json`
/// records; another `--benchmark-episodes` is refused), else computed over `episodes`
/// (default [`REFERENCE_EPISODES`]).
fn solved_test_reference(
    config: &RunConfig,
    out: &Path,
    resume: bool,
    episodes: Option<usize>,
) -> anyhow::Result<BenchmarkReference> {
    if resume && let Some(recorded) = read_run_record(out)?.and_then(|r| r.reference) {
        if let Some(n) = episodes.filter(|&n| n != recorded.episodes) {
            bail!(
                "--benchmark-episodes {n}: the run in {} was started with a reference over {} \
                 episodes (its {RUN_JSON}), and a resumed run keeps its solved test; leave the \
                 flag out",
                out.display(),
                recorded.episodes
            );
        }
        return Ok(recorded);
    }
    Ok(benchmark_reference(
        &config.env,
        episodes.unwrap_or(REFERENCE_EPISODES),
    )?)
}

/// Run `qsac train`: train (or resume) a config into its run directory.
pub fn run(args: TrainArgs) -> anyhow::Result<()> {
    if let Some(n) = args.benchmark_episodes {
        check_reference_episodes(n).context("--benchmark-episodes")?;
    }
    let (mut config, out, resume) = match &args.resume {
        Some(dir) => {
            let ckpt = dir.join(CHECKPOINT);
            if !ckpt.exists() && dir.is_dir() {
                bail!(
                    "cannot resume the run in {}: it has no {CHECKPOINT} (none was written \
                     before it stopped); start it again with `--config CONFIG --out {} \
                     --overwrite`",
                    dir.display(),
                    dir.display()
                );
            }
            let (c, _, _) = read_checkpoint_policy(&ckpt)
                .with_context(|| format!("resuming the run in {}", dir.display()))?;
            (c, dir.clone(), true)
        }
        None => {
            // The default stays the paper's headline model; a newcomer who ran the bare
            // command is told, before hours of training, what finishes in a minute.
            let path = args.config.clone().unwrap_or_else(|| {
                eprintln!(
                    "no --config: training the paper's Full QSAC (configs/full_qsac.toml), \
                     hours on a 2-core machine. A first run that finishes in about a \
                     minute: `qsac train --config configs/qsac_actor.toml --batch-size 32 \
                     --episodes 2500`"
                );
                PathBuf::from("configs/full_qsac.toml")
            });
            let mut c = load_config(&path)?;
            if let Some(s) = args.seed {
                c.train.seed = s;
            }
            if let Some(b) = args.batch_size {
                c.sac.batch_size = b;
                c.sac.validate().context("--batch-size")?;
            }
            let out = args
                .out
                .clone()
                .unwrap_or_else(|| PathBuf::from("runs").join(&c.name));
            refuse_existing_run(&out, args.overwrite)?;
            (c, out, false)
        }
    };
    if let Some(e) = args.episodes {
        config.train.episodes = e;
    }
    if let Some(e) = args.checkpoint_every {
        config.train.checkpoint_every = e;
    }
    let episodes = config.train.episodes;
    if episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    if resume {
        let (_, _, log) = read_checkpoint_policy(&out.join(CHECKPOINT))?;
        if log.len() >= episodes {
            bail!(
                "the run in {} is finished: it has {} episodes{}; pass --episodes with more to \
                 train it further",
                out.display(),
                log.len(),
                if log.len() > episodes {
                    format!(", more than the {episodes} asked for")
                } else {
                    String::new()
                }
            );
        }
    }
    // A smoke run may be too short to learn (it still tests the pipeline): said, not refused.
    // A campaign refuses it (its cells are experiments).
    if let Some(why) = never_updates(&config, episodes) {
        eprintln!("note: {why}");
    }
    // Everything that can fail before training fails here, before the benchmark runs and
    // before any directory or file is made.
    check_config_builds(&config)?;
    // An output that cannot be made (a file in the way, a read-only place) fails now, not
    // after the benchmark; the directory is the first thing the run leaves on disk.
    std::fs::create_dir_all(&out)
        .with_context(|| format!("creating the run directory {}", out.display()))?;
    let tb_writer = match &args.tensorboard {
        Some(dir) => {
            let w = EventWriter::create(
                &dir.join(format!("{}_seed{}", config.name, config.train.seed)),
            )?;
            eprintln!("tensorboard: {}", w.path().display());
            Some(w)
        }
        None => None,
    };
    let mut tb = EpisodeLogger::new(tb_writer);
    let reference = solved_test_reference(&config, &out, resume, args.benchmark_episodes)?;
    eprintln!(
        "{}: {} episodes, seed {}, into {}\nsolved test: deterministic benchmark over {} \
         episodes (run_benchmark, c1 = {}, c2 = {}): return mu = {:.3}, sigma = {:.3}",
        config.name,
        episodes,
        config.train.seed,
        out.display(),
        reference.episodes,
        reference.c1,
        reference.c2,
        reference.mu,
        reference.sigma
    );
    if args.overwrite && !existing_run(&out).is_empty() {
        remove_run(&out)
            .with_context(|| format!("--overwrite: removing the run in {}", out.display()))?;
        eprintln!("--overwrite: removed the earlier run in {}", out.display());
    }
    let pb = if args.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(episodes as u64)
    };
    pb.set_style(
        ProgressStyle::with_template("episode {pos}/{len} [{bar:30}] {msg}")
            .expect("a valid template")
            .progress_chars("=> "),
    );
    let start = std::time::Instant::now();
    let mut steps0 = None;
    // Train on a thread of the pool (`RAYON_NUM_THREADS`, default one per core), so that the
    // update's `rayon::join`s run inline with one thread, instead of every join waking a
    // worker from outside the pool and moving the work to another core. From outside, the
    // `sac_270k` updates were 25-40% slower than `qsac bench update` measures.
    let pool = rayon::ThreadPoolBuilder::new()
        .build()
        .context("starting the thread pool")?;
    let signals = StopSignal::install()?;
    let trained = pool.install(|| {
        train_to_dir(
            config,
            &out,
            resume,
            episodes,
            Some(&reference),
            &mut |tr| {
                let s0 = *steps0.get_or_insert(tr.total_steps);
                let rate = (tr.total_steps - s0) as f64 / start.elapsed().as_secs_f64().max(1e-9);
                pb.set_position(tr.episodes_done() as u64);
                pb.set_message(bar_message(tr, rate, episodes));
                tb.episode(tr);
                // A signal stops the run after this episode, checkpointed.
                match signals.caught() {
                    Some(_) => ControlFlow::Break(()),
                    None => ControlFlow::Continue(()),
                }
            },
        )
    })?;
    pb.finish_and_clear();
    let outcome = match trained {
        Trained::Finished(outcome) => outcome,
        Trained::Paused { episodes: done } => {
            let signal = signals.caught().unwrap_or(signal_hook::consts::SIGTERM);
            return Err(Interrupted {
                signal,
                message: format!(
                    "stopped after episode {done} of {episodes}, checkpointed in {}; continue \
                     with `qsac train --resume {}`",
                    out.join(CHECKPOINT).display(),
                    out.display()
                ),
            }
            .into());
        }
    };
    println!(
        "{}: {} episodes, {} env steps in {:.1} s ({:.0} steps/s), {} parameters",
        outcome.name,
        outcome.episodes,
        outcome.env_steps,
        outcome.wall_s,
        outcome.env_steps_per_s,
        outcome.num_params
    );
    println!(
        "last {} episodes: mean return {:.3}, {} failed; solved: {}",
        outcome.episodes.min(1000),
        outcome.last_window_mean_return,
        outcome.last_window_failed,
        match outcome.solved_at {
            Some(e) => format!("at episode {e}"),
            None => "not (yet)".into(),
        }
    );
    // The run's learning curve (20-episode average) against the benchmark's mean.
    let (_, _, log) = read_checkpoint_policy(&out.join(CHECKPOINT))?;
    let returns: Vec<f64> = log.iter().map(|e| e.ret).collect();
    let curve = curve_over_runs(&outcome.name, &[returns], 20);
    learning_curve(
        &out.join("learning_curve"),
        &format!("{} (seed {})", display_name(&outcome.name), outcome.seed),
        &[curve],
        reference.mu,
        reference.sigma,
    )
    .context("writing the learning curve")?;
    println!(
        "log, checkpoint, summary and learning_curve.png/.svg in {}",
        out.display()
    );
    Ok(())
}
