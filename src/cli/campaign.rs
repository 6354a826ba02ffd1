//! `qsac campaign`: the paper's protocol as resumable cells (see `experiments::campaign`):
//! `status`, `run`, `cell`, `cells`, `slurm` and `report` on a campaign file.

use std::path::{Path, PathBuf};
use std::time::SystemTime;

use anyhow::{Context, bail};
use clap::{Args, Subcommand};

use crate::cli::signals::{Interrupted, StopSignal};
use crate::experiments::campaign::cell::CampaignDirs;
use crate::experiments::campaign::report::{report_path, write_report};
use crate::experiments::campaign::runner::{
    RunOptions, fingerprints, format_status, run_campaign, run_one_cell, status,
};
use crate::experiments::campaign::slurm::{SlurmOptions, submit, wait, write_scripts};
use crate::experiments::campaign::{Campaign, CellRun};

/// Where a campaign's files go (both relative to the working directory).
#[derive(Args, Debug, Clone)]
pub struct Roots {
    /// Root of the committed cell directories and reports.
    #[arg(long, default_value = "results/campaigns")]
    pub results: PathBuf,
    /// Root of the checkpoints, locks and Slurm scripts (not committed).
    #[arg(long, default_value = "runs/campaigns")]
    pub runs: PathBuf,
}

/// `qsac campaign`'s subcommands; each reads a campaign file (TOML, `campaigns/*.toml`).
#[derive(Subcommand, Debug)]
pub enum CampaignCommand {
    /// A table per arm: cells done / running / paused / stale / corrupt / to do, and the CPU
    /// time still needed, projected from the measured cost of finished cells.
    Status {
        /// Campaign file (TOML).
        file: PathBuf,
        /// Cores the projection divides by (default: this machine's).
        #[arg(long)]
        jobs: Option<usize>,
        /// Also print every arm's numerics fingerprint (compare before and after a change
        /// that must not alter training numerics).
        #[arg(long)]
        fingerprints: bool,
        /// Where the results and the checkpoints live.
        #[command(flatten)]
        roots: Roots,
    },
    /// Run the cells that are not done, N at a time, each single-threaded, resuming
    /// checkpointed ones; at --until every running cell checkpoints and the runner exits.
    /// Safe to start twice: a cell another runner holds is skipped.
    Run {
        /// Campaign file (TOML).
        file: PathBuf,
        /// Cells at a time (default: one per core).
        #[arg(long)]
        jobs: Option<usize>,
        /// Local time HH:MM (the next one from now, at most 20 h away) at which to checkpoint and
        /// stop.
        #[arg(long, value_name = "HH:MM")]
        until: Option<String>,
        /// Only these arms (comma-separated names).
        #[arg(long, value_delimiter = ',')]
        arms: Vec<String>,
        /// Train again the cells finished under other numerics or another config (the old
        /// cell directory is kept beside the new one).
        #[arg(long)]
        rerun_stale: bool,
        /// With --until, also start the cells whose projected CPU time (from their arm's
        /// finished cells, plus 10%) does not fit before it. By default the runner passes
        /// over them for the next cell that fits, as their checkpoint would be lost where
        /// `runs/` does not outlive the machine.
        #[arg(long)]
        start_any: bool,
        /// Also write TensorBoard event files of every cell trained, into
        /// `DIR/<campaign>/<arm>/seed<seed>` (off by default; `tensorboard --logdir DIR`).
        #[arg(long, value_name = "DIR")]
        tensorboard: Option<PathBuf>,
        /// Where the results and the checkpoints live.
        #[command(flatten)]
        roots: Roots,
    },
    /// Run exactly cell K (what a cluster task runs); a finished cell is skipped.
    Cell {
        /// Campaign file (TOML).
        file: PathBuf,
        /// Index of the cell (`qsac campaign cells` lists them).
        #[arg(long)]
        index: usize,
        /// Local time HH:MM at which to checkpoint and stop.
        #[arg(long, value_name = "HH:MM")]
        until: Option<String>,
        /// Also write TensorBoard event files of every cell trained, into
        /// `DIR/<campaign>/<arm>/seed<seed>` (off by default; `tensorboard --logdir DIR`).
        #[arg(long, value_name = "DIR")]
        tensorboard: Option<PathBuf>,
        /// Where the results and the checkpoints live.
        #[command(flatten)]
        roots: Roots,
    },
    /// Replay finished cells from scratch (their first E episodes, one thread each) and
    /// compare every column of `episodes.csv` bit for bit: prints `identical` or the first
    /// differing row per cell, and exits 1 on any difference. Cells of an accepted earlier
    /// numerics generation are named with the commit and CPU kind that replay them.
    Verify {
        /// Campaign file (TOML).
        file: PathBuf,
        /// Only cell K (its index, as `campaign cell --index`).
        #[arg(long, conflicts_with = "random")]
        cell: Option<usize>,
        /// N finished cells drawn at random among those this code can replay (default: all).
        #[arg(long)]
        random: Option<usize>,
        /// Seed of the --random draw (default: from the clock; printed).
        #[arg(long)]
        draw_seed: Option<u64>,
        /// Episodes replayed per cell.
        #[arg(long, default_value_t = 50)]
        episodes: usize,
        /// Where the results and the checkpoints live.
        #[command(flatten)]
        roots: Roots,
    },
    /// Write `README.md`, `claims.json` and the figures of the finished cells: solve counts
    /// with Wilson intervals, each declared claim's verdict by the stated rule. A report that
    /// counted more fresh cells than this one would is kept unless --force.
    Report {
        /// Campaign file (TOML).
        file: PathBuf,
        /// Replace the report even where it counted more fresh cells than are found now (the
        /// cells look stale or missing here: another build, another machine).
        #[arg(long)]
        force: bool,
        /// Where the results and the checkpoints live.
        #[command(flatten)]
        roots: Roots,
    },
    /// Write a Slurm batch script (a job array over the cells not done, one CPU each) and an
    /// aggregation job (`afterok`) that runs `report`; --submit calls sbatch, --wait waits
    /// for both.
    Slurm {
        /// Campaign file (TOML).
        file: PathBuf,
        /// Slurm partition (default: the cluster's).
        #[arg(long)]
        partition: Option<String>,
        /// Per-task time limit (Slurm's D-HH:MM:SS; default: from the measured cell cost).
        #[arg(long)]
        time: Option<String>,
        /// Submit both jobs with sbatch (default: only write the scripts).
        #[arg(long)]
        submit: bool,
        /// Wait until both jobs have finished and check they succeeded.
        #[arg(long, requires = "submit")]
        wait: bool,
        /// Where the results and the checkpoints live.
        #[command(flatten)]
        roots: Roots,
    },
    /// Print one `qsac campaign cell` command per cell, for GNU parallel, HTCondor or
    /// Kubernetes indexed jobs.
    Cells {
        /// Campaign file (TOML).
        file: PathBuf,
        /// Only the cells that are not done.
        #[arg(long)]
        todo: bool,
        /// Where the results and the checkpoints live.
        #[command(flatten)]
        roots: Roots,
    },
}

fn load(file: &Path) -> anyhow::Result<Campaign> {
    Ok(Campaign::load(file)?)
}

/// The next local `HH:MM` from now, as a deadline.
pub fn parse_until(text: &str) -> anyhow::Result<SystemTime> {
    Ok(deadline_after(text, chrono::Local::now())?.into())
}

/// Deadlines further away than this are refused: they are almost always a time that passed a
/// moment ago (a second campaign chained after a first with the same `--until`), which would
/// otherwise mean the same time tomorrow.
const MAX_UNTIL_HOURS: i64 = 20;

/// The first local `HH:MM` after `now`, refused when it is more than [`MAX_UNTIL_HOURS`] away.
fn deadline_after(
    text: &str,
    now: chrono::DateTime<chrono::Local>,
) -> anyhow::Result<chrono::DateTime<chrono::Local>> {
    use chrono::{Local, NaiveTime, TimeDelta};
    let t = NaiveTime::parse_from_str(text, "%H:%M")
        .with_context(|| format!("--until {text:?}: expected local time as HH:MM"))?;
    let mut when = now
        .date_naive()
        .and_time(t)
        .and_local_timezone(Local)
        .earliest()
        .context("--until: that time does not exist today in the local time zone")?;
    if when <= now {
        when += TimeDelta::days(1);
    }
    let ahead = when - now;
    if ahead > TimeDelta::hours(MAX_UNTIL_HOURS) {
        bail!(
            "--until {text}: the next {text} is {} h {:02} min from now ({text} today has passed); \
             deadlines more than {MAX_UNTIL_HOURS} h away are refused as a likely mistake",
            ahead.num_hours(),
            ahead.num_minutes() % 60
        );
    }
    Ok(when)
}

fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Runs one `qsac campaign` subcommand: each has its own function below.
pub fn run(cmd: CampaignCommand) -> anyhow::Result<()> {
    match cmd {
        CampaignCommand::Status {
            file,
            jobs,
            fingerprints: show,
            roots,
        } => campaign_status(file, jobs, show, roots),
        run @ CampaignCommand::Run { .. } => campaign_run(run),
        CampaignCommand::Cell {
            file,
            index,
            until,
            tensorboard,
            roots,
        } => campaign_cell(file, index, until, tensorboard, roots),
        CampaignCommand::Verify {
            file,
            cell,
            random,
            draw_seed,
            episodes,
            roots,
        } => verify(&file, cell, random, draw_seed, episodes, &roots),
        CampaignCommand::Report { file, force, roots } => campaign_report(file, force, roots),
        CampaignCommand::Slurm {
            file,
            partition,
            time,
            submit: do_submit,
            wait: do_wait,
            roots,
        } => campaign_slurm(file, partition, time, do_submit, do_wait, roots),
        CampaignCommand::Cells { file, todo, roots } => campaign_cells(file, todo, roots),
    }
}

/// `qsac campaign status` (see [`CampaignCommand::Status`]).
fn campaign_status(
    file: PathBuf,
    jobs: Option<usize>,
    show: bool,
    roots: Roots,
) -> anyhow::Result<()> {
    let c = load(&file)?;
    let dirs = CampaignDirs::new(&c, &roots.results, &roots.runs);
    let prints = fingerprints(&c)?;
    let (rows, states) = status(&c, &dirs, &prints);
    print!("{}", format_status(&c, &rows, jobs.unwrap_or_else(cores)));
    if show {
        println!();
        for (arm, p) in c.arms.iter().zip(&prints) {
            println!("fingerprint {:<26} {p}", arm.name);
        }
    }
    for (cell, s) in &states {
        use crate::experiments::campaign::CellState;
        let what = match s {
            CellState::Stale(_, why) => format!("stale: {why}"),
            CellState::Corrupt(why) => format!("corrupt: {why}"),
            CellState::Restart(p) => format!(
                "checkpointed at episode {} under another config: cannot resume; \
                 `run` moves the checkpoint aside and starts the cell again",
                p.episodes
            ),
            _ => continue,
        };
        println!(
            "  cell {} ({} seed {}): {what}",
            cell.index, c.arms[cell.arm].name, cell.seed
        );
    }
    print_follow_ups(&c, &states);
    let corrupt = states
        .iter()
        .filter(|(_, s)| matches!(s, crate::experiments::campaign::CellState::Corrupt(_)))
        .count();
    if corrupt > 0 {
        // A status is a check too (scripts and CI read the exit status): as `verify`,
        // exit 1 when the results are not whole.
        eprintln!(
            "campaign {}: {corrupt} corrupt cells (listed above); they are trained \
             again by `qsac campaign run`, their files kept beside the new ones",
            c.name
        );
        std::process::exit(1);
    }
    Ok(())
}

/// `qsac campaign run` (see [`CampaignCommand::Run`]).
fn campaign_run(run: CampaignCommand) -> anyhow::Result<()> {
    let CampaignCommand::Run {
        file,
        jobs,
        until,
        arms,
        rerun_stale,
        start_any,
        tensorboard,
        roots,
    } = run
    else {
        unreachable!("campaign_run is called with `campaign run`'s arguments")
    };
    let c = load(&file)?;
    let deadline = until.as_deref().map(parse_until).transpose()?;
    let arms = arms
        .iter()
        .map(|a| {
            c.arm_index(a)
                .with_context(|| format!("--arms: {} has no arm {a:?}", file.display()))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let jobs = jobs.unwrap_or_else(cores);
    if jobs == 0 {
        bail!("--jobs must be at least 1");
    }
    let dirs = CampaignDirs::new(&c, &roots.results, &roots.runs);
    let signals = StopSignal::install()?;
    let report = run_campaign(
        &c,
        &dirs,
        &RunOptions {
            jobs,
            deadline,
            arms,
            rerun_stale,
            start_any,
            stop: Some(signals.flag().clone()),
            tensorboard,
        },
    )?;
    eprintln!(
        "campaign {}: {} cells finished, {} paused, {} skipped, {} not started (do not \
         fit before --until), {} failed",
        c.name,
        report.finished.len(),
        report.paused.len(),
        report.skipped.len(),
        report.deferred.len(),
        report.failed.len()
    );
    if let Some(signal) = signals.caught() {
        return Err(Interrupted {
            signal,
            message: format!(
                "stopped: {} running cells checkpointed, no new cell started; `qsac \
                 campaign run {}` continues them",
                report.paused.len(),
                file.display()
            ),
        }
        .into());
    }
    if !report.failed.is_empty() {
        bail!(
            "{} cells failed: {}",
            report.failed.len(),
            report
                .failed
                .iter()
                .map(|(k, e)| format!("cell {k}: {e}"))
                .collect::<Vec<_>>()
                .join("; ")
        );
    }
    Ok(())
}

/// `qsac campaign cell` (see [`CampaignCommand::Cell`]).
fn campaign_cell(
    file: PathBuf,
    index: usize,
    until: Option<String>,
    tensorboard: Option<PathBuf>,
    roots: Roots,
) -> anyhow::Result<()> {
    let c = load(&file)?;
    let n = c.cells().len();
    let cell = c.cell(index).with_context(|| {
        format!(
            "--index {index}: {} has {n} cells (0..{})",
            file.display(),
            n.max(1) - 1
        )
    })?;
    let deadline = until.as_deref().map(parse_until).transpose()?;
    let dirs = CampaignDirs::new(&c, &roots.results, &roots.runs);
    let name = format!(
        "cell {index} ({} seed {})",
        c.arms[cell.arm].name, cell.seed
    );
    let signals = StopSignal::install()?;
    let ran = run_one_cell(
        &c,
        &dirs,
        cell,
        deadline,
        Some(signals.flag()),
        tensorboard.as_deref(),
    )?;
    if let (CellRun::Paused(e), Some(signal)) = (&ran, signals.caught()) {
        return Err(Interrupted {
            signal,
            message: format!(
                "{name}: stopped at episode {e}, checkpointed; the same `qsac campaign \
                 cell` continues it"
            ),
        }
        .into());
    }
    match ran {
        CellRun::Finished(s) => eprintln!(
            "{name}: finished, {} episodes in {:.0} CPU s",
            s.episodes, s.cpu_s
        ),
        CellRun::Paused(e) => eprintln!("{name}: paused at episode {e}"),
        CellRun::AlreadyDone => eprintln!("{name}: already done"),
        CellRun::Locked => eprintln!("{name}: another process runs it, skipped"),
        CellRun::Stale(why) => {
            bail!("{name}: finished under {why}; `qsac campaign run --rerun-stale` replaces it")
        }
    }
    Ok(())
}

/// `qsac campaign report` (see [`CampaignCommand::Report`]).
fn campaign_report(file: PathBuf, force: bool, roots: Roots) -> anyhow::Result<()> {
    let c = load(&file)?;
    let dirs = CampaignDirs::new(&c, &roots.results, &roots.runs);
    let prints = fingerprints(&c)?;
    let r = write_report(&c, &dirs, &prints, force)?;
    for claim in &r.claims {
        println!("{}: {}", claim.id, claim.verdict.word());
    }
    for claim in &r.post_hoc {
        println!("{} (post hoc): {}", claim.id, claim.verdict.word());
    }
    for f in &r.follow_ups {
        if !f.triggered.is_empty() {
            println!("follow-up {} triggered by {}", f.id, f.triggered.join(", "));
        }
    }
    println!(
        "{} of {} cells; report in {}",
        r.cells_done,
        r.cells_declared,
        report_path(&dirs).display()
    );
    Ok(())
}

/// `qsac campaign slurm` (see [`CampaignCommand::Slurm`]).
fn campaign_slurm(
    file: PathBuf,
    partition: Option<String>,
    time: Option<String>,
    do_submit: bool,
    do_wait: bool,
    roots: Roots,
) -> anyhow::Result<()> {
    let c = load(&file)?;
    let dirs = CampaignDirs::new(&c, &roots.results, &roots.runs);
    let prints = fingerprints(&c)?;
    let cwd = std::env::current_dir().context("the working directory")?;
    let abs = |p: &Path| {
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            cwd.join(p)
        }
    };
    let opts = SlurmOptions {
        partition,
        time,
        exe: std::env::current_exe().context("the qsac binary's path")?,
        workdir: cwd.clone(),
        campaign_file: abs(&file),
        results_root: abs(&roots.results),
        runs_root: abs(&roots.runs),
    };
    let scripts = write_scripts(&c, &dirs, &prints, &opts)?;
    println!(
        "{}: array of {} cells, time limit {} ({})
{}: the report after it",
        scripts.cells.display(),
        scripts.indices.len(),
        scripts.time,
        scripts.time_reason,
        scripts.report.display()
    );
    if do_submit {
        let sub = submit(&scripts)?;
        println!(
            "submitted: cells job {}, report job {}",
            sub.cells.as_deref().unwrap_or("(none: every cell is done)"),
            sub.report
        );
        if do_wait {
            wait(&sub, &scripts.logs, std::time::Duration::from_secs(2))?;
            println!(
                "both jobs completed; report in {}",
                report_path(&dirs).display()
            );
        }
    }
    Ok(())
}

/// `qsac campaign cells` (see [`CampaignCommand::Cells`]).
fn campaign_cells(file: PathBuf, todo: bool, roots: Roots) -> anyhow::Result<()> {
    let c = load(&file)?;
    let dirs = CampaignDirs::new(&c, &roots.results, &roots.runs);
    let prints = if todo { fingerprints(&c)? } else { Vec::new() };
    let exe = std::env::current_exe()
        .map(|p| p.display().to_string())
        .unwrap_or_else(|_| "qsac".into());
    for cell in c.cells() {
        if todo
            && crate::experiments::campaign::cell::cell_state(&c, &dirs, cell, &prints[cell.arm])
                .is_done()
        {
            continue;
        }
        println!(
            "{exe} campaign cell {} --index {} --results {} --runs {}",
            file.display(),
            cell.index,
            roots.results.display(),
            roots.runs.display()
        );
    }
    Ok(())
}

/// The declared follow-up rules and what the finished cells now trigger.
fn print_follow_ups(
    c: &Campaign,
    states: &[(
        crate::experiments::campaign::Cell,
        crate::experiments::campaign::CellState,
    )],
) {
    use crate::experiments::campaign::CellState;
    use crate::experiments::campaign::readings::{Reading, at_horizon};
    use crate::experiments::campaign::report::follow_up_outcomes;
    if c.follow_ups.is_empty() {
        return;
    }
    let cells = |name: &str| {
        states
            .iter()
            .filter(|(cell, _)| c.arms[cell.arm].name == name)
            .filter_map(|(_, s)| match s {
                CellState::Done(r) => Some(at_horizon(r, c.episodes, Reading::FirstWindow)),
                _ => None,
            })
            .collect()
    };
    println!();
    for f in follow_up_outcomes(c, &cells) {
        println!("follow-up {}: {}", f.id, f.rule);
        for line in &f.lines {
            println!("  {}", line.replace("**", ""));
        }
    }
}

/// `qsac campaign verify` (see [`CampaignCommand::Verify`]).
fn verify(
    file: &Path,
    cell: Option<usize>,
    random: Option<usize>,
    draw_seed: Option<u64>,
    episodes: usize,
    roots: &Roots,
) -> anyhow::Result<()> {
    use crate::experiments::campaign::verify::{Replay, finished_cells, replay_cell};
    use rand::SeedableRng;
    use rand::seq::SliceRandom;
    if episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let c = load(file)?;
    let dirs = CampaignDirs::new(&c, &roots.results, &roots.runs);
    let prints = fingerprints(&c)?;
    let (_, states) = status(&c, &dirs, &prints);
    let finished = finished_cells(&states, &prints);
    let mut chosen: Vec<_> = match (cell, random) {
        (Some(k), _) => {
            let Some(f) = finished.iter().find(|(cl, _, _)| cl.index == k) else {
                let n = c.cells().len();
                bail!(
                    "cell {k} is not a finished cell of {} (cells 0..{n}; `qsac campaign \
                     status` shows which are done)",
                    file.display()
                );
            };
            vec![*f]
        }
        (None, Some(n)) => {
            let seed = draw_seed.unwrap_or_else(|| {
                SystemTime::now()
                    .duration_since(SystemTime::UNIX_EPOCH)
                    .map_or(0, |d| d.as_secs())
            });
            println!("drawing {n} cells with --draw-seed {seed}");
            let mut pool: Vec<_> = finished.iter().copied().filter(|f| f.2).collect();
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            pool.shuffle(&mut rng);
            pool.truncate(n);
            pool.sort_by_key(|(cl, _, _)| cl.index);
            pool
        }
        (None, None) => finished.clone(),
    };
    if chosen.is_empty() {
        bail!("no finished cell to replay in {}", file.display());
    }
    let isa = crate::experiments::campaign::cell::cpu_isa();
    println!(
        "replaying {} cell(s), first {episodes} episodes each, on {} ({isa})",
        chosen.len(),
        crate::experiments::campaign::cell::Provenance::detect().cpu_model
    );
    let mut differ = 0;
    for (cl, rec, current) in chosen.drain(..) {
        let s = &rec.summary;
        let name = format!(
            "cell {} ({} seed {}, made on {} {} at {})",
            cl.index,
            c.arms[cl.arm].name,
            cl.seed,
            s.cpu_model,
            if s.cpu_isa.is_empty() {
                "(ISA not recorded)"
            } else {
                &s.cpu_isa
            },
            s.commit
        );
        match replay_cell(&c, &dirs, cl, rec, current, episodes)? {
            Replay::Identical { episodes } => println!("{name}: identical ({episodes} episodes)"),
            Replay::Differs {
                episode,
                committed,
                replayed,
            } => {
                differ += 1;
                println!(
                    "{name}: DIFFERS at episode {episode}\n  committed {committed}\n  replayed  {replayed}"
                );
            }
            Replay::EarlierNumerics {
                fingerprint,
                commit,
                cpu,
            } => println!(
                "{name}: earlier numerics {fingerprint} (accepted): not replayable by this code; \
                 commit {commit} on {cpu} replays it"
            ),
        }
    }
    if differ > 0 {
        eprintln!("{differ} cell(s) differ");
        std::process::exit(1);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::deadline_after;
    use chrono::{Local, TimeZone};

    #[test]
    fn until_is_the_next_time_of_day_and_refuses_one_that_just_passed() {
        let now = Local.with_ymd_and_hms(2026, 12, 23, 21, 40, 0).unwrap();
        let later = deadline_after("23:15", now).unwrap();
        assert_eq!(
            later,
            Local.with_ymd_and_hms(2026, 12, 23, 23, 15, 0).unwrap()
        );
        // After midnight: tomorrow, 2 h 32 min away.
        let early = deadline_after("00:12", now).unwrap();
        assert_eq!(
            early,
            Local.with_ymd_and_hms(2026, 12, 24, 0, 12, 0).unwrap()
        );
        // Five minutes ago means almost a day from now: refused, saying why.
        let err = deadline_after("21:35", now).unwrap_err().to_string();
        assert!(
            err.contains("23 h 55 min") && err.contains("has passed"),
            "{err}"
        );
        assert!(deadline_after("25:00", now).is_err());
    }
}
