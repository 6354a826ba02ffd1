//! Running a campaign's cells on this machine (`qsac campaign run`): N cells at a time, each
//! on a one-thread pool of its own, until every cell is done or the deadline; and where the
//! campaign stands (`qsac campaign status`), with the remaining time projected from the
//! measured CPU cost of finished cells.

use std::io::IsTerminal;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::SystemTime;

use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};

use crate::experiments::campaign::cell::{
    CampaignDirs, CellError, CellOptions, CellRun, CellState, Provenance, cell_state, run_cell,
};
use crate::experiments::campaign::spec::{Campaign, Cell};
use crate::experiments::run::ArmTrainer;
use crate::experiments::stats::median;
use crate::rl::env::ArmEnv;
use crate::rl::train::TrainError;
use crate::tensorboard::EpisodeLogger;

/// A one-thread pool: cells train single-threaded, so a cell's numbers do not depend on how
/// many run beside it.
pub fn single_thread_pool() -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("a one-thread pool")
}

/// Every arm's numerics fingerprint (`xxh3:<16 hex digits>`), each computed on a one-thread
/// pool as the cells train; the arms run side by side, one per core.
pub fn fingerprints(campaign: &Campaign) -> Result<Vec<String>, TrainError> {
    use rayon::prelude::*;
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let outer = rayon::ThreadPoolBuilder::new()
        .num_threads(cores.min(campaign.arms.len()).max(1))
        .build()
        .expect("a pool for the arms");
    outer.install(|| {
        campaign
            .arms
            .par_iter()
            .map(|arm| {
                single_thread_pool().install(|| {
                    let env = ArmEnv::new(arm.config.env.clone(), 0)?;
                    let h = ArmTrainer::numerics_fingerprint(arm.config.clone(), env)?;
                    Ok(format!("xxh3:{h:016x}"))
                })
            })
            .collect()
    })
}

/// How `run_campaign` runs.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Cells run at a time, each on its own one-thread pool.
    pub jobs: usize,
    /// Local time at which every running cell checkpoints and the runner returns.
    pub deadline: Option<SystemTime>,
    /// Only these arms (indices); all when empty.
    pub arms: Vec<usize>,
    /// Train again cells finished under other numerics or config.
    pub rerun_stale: bool,
    /// With a deadline, start a cell even when its projected CPU time does not fit before
    /// it. Off by default: a checkpoint left at the deadline is lost where `runs/` does not
    /// outlive the machine, so the runner takes the next cell that fits instead.
    pub start_any: bool,
    /// Set (by the CLI's SIGTERM / SIGINT handler): every running cell checkpoints after its
    /// episode, as at the deadline, and no new cell starts.
    pub stop: Option<Arc<AtomicBool>>,
    /// Also write each trained cell's episodes as TensorBoard events, into
    /// `<dir>/<campaign>/<arm>/seed<seed>` ([`tensorboard_dir`]).
    pub tensorboard: Option<PathBuf>,
}

/// Where a cell's TensorBoard events go under `root`: one directory per campaign, arm and
/// seed, so that `tensorboard --logdir root` shows every cell as a run.
pub fn tensorboard_dir(root: &Path, campaign: &Campaign, cell: Cell) -> PathBuf {
    root.join(&campaign.name)
        .join(&campaign.arms[cell.arm].name)
        .join(format!("seed{}", cell.seed))
}

/// The margin on a cell's projected CPU time before it counts as fitting before the
/// deadline: the cells run at nice 19 beside other work, so their wall time runs ahead of
/// their CPU time.
pub const FIT_MARGIN: f64 = 1.10;

/// The CPU seconds `state` still needs, from its arm's median finished cell (`cell_cpu_s`):
/// all of it for a cell not started, the rest for a checkpointed one; `None` when the arm
/// has no measured cell yet.
pub fn cpu_still_needed(state: &CellState, cell_cpu_s: Option<f64>) -> Option<f64> {
    let whole = cell_cpu_s?;
    let spent = match state {
        CellState::Paused(p) | CellState::Running(Some(p)) => p.cpu_s,
        _ => 0.0,
    };
    Some((whole - spent).max(0.0))
}

/// Takes the first cell of `queue` that fits in `left_s` seconds (projected CPU times
/// `FIT_MARGIN`; a cell with no projection always fits, as there is nothing to go by).
pub fn take_fitting(queue: &mut Vec<(Cell, Option<f64>)>, left_s: f64) -> Option<Cell> {
    let k = queue
        .iter()
        .position(|(_, need)| need.is_none_or(|n| n * FIT_MARGIN <= left_s))?;
    Some(queue.remove(k).0)
}

/// What a `run_campaign` call did, cell by cell.
#[derive(Debug, Default)]
pub struct RunReport {
    /// Cells trained to the end by this call.
    pub finished: Vec<usize>,
    /// Cells checkpointed at the deadline or on a signal.
    pub paused: Vec<usize>,
    /// Cells passed over: done, locked by another runner, or stale.
    pub skipped: Vec<usize>,
    /// Not started before the deadline: their projected CPU time did not fit, or it passed.
    pub deferred: Vec<usize>,
    /// Cells that failed, with the error.
    pub failed: Vec<(usize, String)>,
}

fn label(campaign: &Campaign, cell: Cell) -> String {
    format!(
        "cell {} ({} seed {})",
        cell.index, campaign.arms[cell.arm].name, cell.seed
    )
}

/// Runs the campaign's unfinished cells, `jobs` at a time, in the seed-major order. A cell
/// another process runs is skipped; a paused one resumes; at the deadline every running cell
/// checkpoints and no new one starts. With a deadline (and not `start_any`), a cell whose
/// projected CPU time does not fit in the time left is passed over for the next one that
/// does.
pub fn run_campaign(
    campaign: &Campaign,
    dirs: &CampaignDirs,
    opts: &RunOptions,
) -> Result<RunReport, TrainError> {
    let prints = fingerprints(campaign)?;
    let provenance = Provenance::detect();
    let (rows, states) = status(campaign, dirs, &prints);
    let todo: Vec<(Cell, Option<f64>)> = states
        .into_iter()
        .filter(|(c, _)| opts.arms.is_empty() || opts.arms.contains(&c.arm))
        .filter(|(_, s)| !s.is_done())
        .map(|(c, s)| (c, cpu_still_needed(&s, rows[c.arm].cell_cpu_s)))
        .collect();
    let todo_count = todo.len();
    let tty = std::io::stderr().is_terminal();
    let multi = MultiProgress::new();
    let say = |line: String| {
        if tty {
            multi.suspend(|| eprintln!("{line}"));
        } else {
            eprintln!("{line}");
        }
    };
    say(format!(
        "campaign {}: {} cells to run, {} at a time{}",
        campaign.name,
        todo_count,
        opts.jobs.min(todo_count).max(1),
        match opts.deadline {
            Some(d) => format!(
                ", until {}",
                chrono::DateTime::<chrono::Local>::from(d).format("%Y-%m-%d %H:%M")
            ),
            None => String::new(),
        }
    ));
    let queue = Mutex::new(todo);
    let report = Mutex::new(RunReport::default());
    let style = ProgressStyle::with_template("{prefix:28} [{bar:25}] {pos}/{len} {msg}")
        .expect("a valid template")
        .progress_chars("=> ");
    std::thread::scope(|scope| {
        for _ in 0..opts.jobs.min(todo_count).max(1) {
            scope.spawn(|| {
                let pool = single_thread_pool();
                loop {
                    if stopped(opts.stop.as_deref()) {
                        break;
                    }
                    let left_s = match opts.deadline {
                        Some(d) => match d.duration_since(SystemTime::now()) {
                            Ok(left) => left.as_secs_f64(),
                            Err(_) => break,
                        },
                        None => f64::INFINITY,
                    };
                    // `start_any`: every cell fits, so the queue's order alone decides.
                    let budget_s = if opts.start_any {
                        f64::INFINITY
                    } else {
                        left_s
                    };
                    let taken = take_fitting(
                        &mut queue.lock().unwrap_or_else(|p| p.into_inner()),
                        budget_s,
                    );
                    let Some(cell) = taken else { break };
                    let name = label(campaign, cell);
                    let bar = if tty {
                        multi.add(ProgressBar::new(campaign.arms[cell.arm].episodes as u64))
                    } else {
                        ProgressBar::hidden()
                    };
                    bar.set_style(style.clone());
                    bar.set_prefix(name.clone());
                    let cell_opts = CellOptions {
                        fingerprint: &prints[cell.arm],
                        deadline: opts.deadline,
                        stop: opts.stop.as_deref(),
                        rerun_stale: opts.rerun_stale,
                        provenance: &provenance,
                        threads: 1,
                    };
                    let mut tb = EpisodeLogger::lazy(
                        opts.tensorboard
                            .as_deref()
                            .map(|root| tensorboard_dir(root, campaign, cell)),
                    );
                    let result = pool.install(|| {
                        run_cell(campaign, dirs, cell, &cell_opts, &mut |tr| {
                            tb.episode(tr);
                            bar.set_position(tr.episodes_done() as u64);
                            let last = &tr.log[tr.log.len().saturating_sub(20)..];
                            let mean =
                                last.iter().map(|e| e.ret).sum::<f64>() / last.len().max(1) as f64;
                            bar.set_message(format!("return(20) {mean:8.2}"));
                        })
                    });
                    bar.finish_and_clear();
                    multi.remove(&bar);
                    let mut r = report.lock().unwrap_or_else(|p| p.into_inner());
                    match result {
                        Ok(CellRun::Finished(s)) => {
                            say(format!(
                                "{name}: finished, {} episodes in {:.0} CPU s, solved: {}",
                                s.episodes,
                                s.cpu_s,
                                s.solved_at
                                    .map_or("no".to_string(), |e| format!("at episode {e}"))
                            ));
                            r.finished.push(cell.index);
                        }
                        Ok(CellRun::Paused(e)) => {
                            say(format!("{name}: paused at episode {e} (checkpointed)"));
                            r.paused.push(cell.index);
                        }
                        Ok(CellRun::AlreadyDone) => r.skipped.push(cell.index),
                        Ok(CellRun::Locked) => {
                            say(format!("{name}: another process runs it, skipped"));
                            r.skipped.push(cell.index);
                        }
                        Ok(CellRun::Stale(why)) => {
                            say(format!(
                                "{name}: finished under {why}; kept (--rerun-stale replaces it)"
                            ));
                            r.skipped.push(cell.index);
                        }
                        Err(e) => {
                            say(format!("{name}: failed: {e}"));
                            r.failed.push((cell.index, e.to_string()));
                        }
                    }
                }
            });
        }
    });
    let mut report = report.into_inner().unwrap_or_else(|p| p.into_inner());
    // What is still queued did not start before the deadline: it did not fit, or the
    // deadline passed (without a deadline every cell is taken).
    let left = queue.into_inner().unwrap_or_else(|p| p.into_inner());
    if let Some((cell, need)) = left.first() {
        say(format!(
            "{} cells not started: they do not fit before the deadline (the first, {}{}; \
             --start-any starts them anyway)",
            left.len(),
            label(campaign, *cell),
            need.map_or(String::new(), |n| format!(
                ", needs about {} CPU",
                cpu_time(n)
            ))
        ));
    }
    report.deferred = left.iter().map(|(c, _)| c.index).collect();
    Ok(report)
}

/// Whether `stop` is set.
fn stopped(stop: Option<&AtomicBool>) -> bool {
    stop.is_some_and(|s| s.load(Ordering::SeqCst))
}

/// Runs exactly one cell (what a cluster task runs), on one thread; `stop` (when set)
/// pauses it after its episode, checkpointed.
pub fn run_one_cell(
    campaign: &Campaign,
    dirs: &CampaignDirs,
    cell: Cell,
    deadline: Option<SystemTime>,
    stop: Option<&AtomicBool>,
    tensorboard: Option<&Path>,
) -> Result<CellRun, CellError> {
    let prints = fingerprints(campaign).map_err(crate::experiments::run::RunError::from)?;
    let provenance = Provenance::detect();
    let opts = CellOptions {
        fingerprint: &prints[cell.arm],
        deadline,
        stop,
        rerun_stale: false,
        provenance: &provenance,
        threads: 1,
    };
    let mut tb = EpisodeLogger::lazy(tensorboard.map(|root| tensorboard_dir(root, campaign, cell)));
    single_thread_pool().install(|| run_cell(campaign, dirs, cell, &opts, &mut |tr| tb.episode(tr)))
}

/// One arm's row of the status table.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ArmStatus {
    /// Name of the arm.
    pub arm: String,
    /// Cells of the arm (its seeds).
    pub cells: usize,
    /// Finished under the current numerics and config.
    pub done: usize,
    /// Held by a running process.
    pub running: usize,
    /// Checkpointed, nobody running them.
    pub paused: usize,
    /// Finished under other numerics or config.
    pub stale: usize,
    /// Present but failing their checksums.
    pub corrupt: usize,
    /// Not started.
    pub todo: usize,
    /// Median CPU seconds of a finished cell (or a partial cell's pace scaled up).
    pub cell_cpu_s: Option<f64>,
    /// CPU seconds still needed for the arm's unfinished cells.
    pub remaining_cpu_s: Option<f64>,
}

/// The status of every arm, and every cell's state in the campaign's order.
pub fn status(
    campaign: &Campaign,
    dirs: &CampaignDirs,
    prints: &[String],
) -> (Vec<ArmStatus>, Vec<(Cell, CellState)>) {
    let states: Vec<(Cell, CellState)> = campaign
        .cells()
        .into_iter()
        .map(|c| (c, cell_state(campaign, dirs, c, &prints[c.arm])))
        .collect();
    let rows = campaign
        .arms
        .iter()
        .enumerate()
        .map(|(a, arm)| {
            let mine: Vec<&CellState> = states
                .iter()
                .filter(|(c, _)| c.arm == a)
                .map(|(_, s)| s)
                .collect();
            let mut row = ArmStatus {
                arm: match &arm.lender {
                    Some(l) => format!("{} (from {})", arm.name, l.campaign.name),
                    None => arm.name.clone(),
                },
                cells: mine.len(),
                ..Default::default()
            };
            let mut costs = Vec::new();
            let mut partial_pace = Vec::new();
            let mut spent_partial = 0.0;
            for s in &mine {
                match s {
                    CellState::Done(r) => {
                        row.done += 1;
                        costs.push(r.summary.cpu_s);
                    }
                    CellState::Stale(..) => row.stale += 1,
                    CellState::Corrupt(_) => row.corrupt += 1,
                    CellState::Running(p) => {
                        row.running += 1;
                        if let Some(p) = p.as_ref().filter(|p| p.episodes > 0) {
                            partial_pace.push(p.cpu_s / p.episodes as f64);
                            spent_partial += p.cpu_s;
                        }
                    }
                    CellState::Paused(p) => {
                        row.paused += 1;
                        if p.episodes > 0 {
                            partial_pace.push(p.cpu_s / p.episodes as f64);
                            spent_partial += p.cpu_s;
                        }
                    }
                    // A checkpoint of another config cannot resume: all of it is to do.
                    CellState::ToDo | CellState::Restart(_) => row.todo += 1,
                }
            }
            row.cell_cpu_s =
                median(&costs).or_else(|| median(&partial_pace).map(|p| p * arm.episodes as f64));
            let unfinished = row.cells - row.done;
            row.remaining_cpu_s = row
                .cell_cpu_s
                .map(|c| (c * unfinished as f64 - spent_partial).max(0.0));
            row
        })
        .collect();
    (rows, states)
}

/// CPU seconds as minutes below two hours, as hours above.
pub fn cpu_time(s: f64) -> String {
    if s < 7200.0 {
        format!("{:.0} min", s / 60.0)
    } else {
        format!("{:.1} h", s / 3600.0)
    }
}

/// The status table as text: one row per arm, then the totals and the projection on `jobs`
/// cores.
pub fn format_status(campaign: &Campaign, rows: &[ArmStatus], jobs: usize) -> String {
    let longer: Vec<String> = campaign
        .arms
        .iter()
        .filter(|a| a.episodes != campaign.episodes)
        .map(|a| format!("{} {}", a.name, a.episodes))
        .collect();
    let mut out = format!(
        "campaign {} ({}): {} arms, {} cells, {} episodes each{} (verdicts at {}), cells in {} \
         order\n\n",
        campaign.name,
        campaign.path.display(),
        campaign.arms.len(),
        campaign.cells_declared(),
        campaign.episodes,
        if longer.is_empty() {
            String::new()
        } else {
            format!(" ({})", longer.join(", "))
        },
        campaign.episodes,
        match campaign.order {
            crate::experiments::campaign::spec::CellOrder::Seeds => "seed-major",
            crate::experiments::campaign::spec::CellOrder::Arms => "arm-major",
        }
    );
    out += &format!(
        "{:<36} {:>5} {:>5} {:>7} {:>6} {:>5} {:>7} {:>5}  {:>12}  {:>12}\n",
        "arm",
        "cells",
        "done",
        "running",
        "paused",
        "stale",
        "corrupt",
        "to do",
        "CPU per cell",
        "CPU to go"
    );
    let (mut total, mut unknown) = (0.0, Vec::new());
    for r in rows {
        out += &format!(
            "{:<36} {:>5} {:>5} {:>7} {:>6} {:>5} {:>7} {:>5}  {:>12}  {:>12}\n",
            r.arm,
            r.cells,
            r.done,
            r.running,
            r.paused,
            r.stale,
            r.corrupt,
            r.todo,
            r.cell_cpu_s.map_or("?".to_string(), cpu_time),
            r.remaining_cpu_s.map_or("?".to_string(), cpu_time),
        );
        match r.remaining_cpu_s {
            Some(s) => total += s,
            None if r.done < r.cells => unknown.push(r.arm.as_str()),
            None => {}
        }
    }
    let done: usize = rows.iter().map(|r| r.done).sum();
    let cells: usize = rows.iter().map(|r| r.cells).sum();
    out += &format!(
        "\n{done}/{cells} cells done; measured CPU still to go {} (about {} on {jobs} cores)",
        cpu_time(total),
        cpu_time(total / jobs.max(1) as f64)
    );
    if !unknown.is_empty() {
        out += &format!(
            ", plus the arms with no measured cell yet: {}",
            unknown.join(", ")
        );
    }
    out.push('\n');
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiments::campaign::cell::Progress;

    fn cell(index: usize) -> Cell {
        Cell {
            index,
            arm: 0,
            seed: index as u64,
        }
    }

    #[test]
    fn a_checkpointed_cell_needs_only_the_rest_of_its_arms_cost() {
        let paused = CellState::Paused(Progress {
            episodes: 300,
            env_steps: 1000,
            cpu_s: 400.0,
            wall_s: 450.0,
        });
        assert_eq!(cpu_still_needed(&paused, Some(1000.0)), Some(600.0));
        assert_eq!(
            cpu_still_needed(&CellState::ToDo, Some(1000.0)),
            Some(1000.0)
        );
        assert_eq!(
            cpu_still_needed(&CellState::Running(None), Some(1000.0)),
            Some(1000.0)
        );
        // Ahead of the arm's median: nothing negative.
        assert_eq!(cpu_still_needed(&paused, Some(300.0)), Some(0.0));
        assert_eq!(cpu_still_needed(&CellState::ToDo, None), None);
    }

    #[test]
    fn the_first_cell_that_fits_is_taken_in_order_and_the_rest_wait() {
        let mut q = vec![
            (cell(0), Some(2000.0)),
            (cell(1), Some(100.0)),
            (cell(2), Some(95.0)),
            (cell(3), None),
        ];
        // 100 s left: 100 * 1.1 does not fit, 95 * 1.1 = 104.5 does not, the unmeasured does.
        assert_eq!(take_fitting(&mut q, 100.0), Some(cell(3)));
        assert_eq!(take_fitting(&mut q, 111.0), Some(cell(1)));
        assert_eq!(take_fitting(&mut q, 111.0), Some(cell(2)));
        assert_eq!(take_fitting(&mut q, 111.0), None);
        assert_eq!(q, vec![(cell(0), Some(2000.0))]);
        assert_eq!(take_fitting(&mut q, f64::INFINITY), Some(cell(0)));
        assert!(q.is_empty());
    }
}
