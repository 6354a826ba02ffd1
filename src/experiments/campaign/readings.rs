//! A finished cell read at the campaign's verdict horizon, and the two readings of "solved".
//!
//! - **First passing window** (what the cells record, `summary.solved_at`): the first episode
//!   `n <= 5000` at which the 1000 episodes ending at `n` have a mean return of at least
//!   `mu - sigma` and at most 1% failed, after the paper's "both criteria have to be satisfied
//!   before 5000 episodes are reached" (`rl::train::SolvedCriterion::first_solved`).
//! - **Final window**: the same test on episodes `horizon - 999 ..= horizon` only (the text
//!   "over the last 1000 of 5000 episodes", read literally).
//!
//! An arm that trains past the horizon (`episodes` in its `[[arms]]` entry) is judged on its
//! first `horizon` episodes like every other arm; [`first_pass_after`] says when it first
//! passes after that.

use crate::experiments::campaign::cell::CellRecord;
use crate::experiments::stats::mean_std;
use crate::rl::train::SolvedCriterion;

/// Which reading of "solved" the verdicts use.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reading {
    /// Solved at the first episode where the test passes on the window ending there (the
    /// paper's reading).
    FirstWindow,
    /// Solved only if the test passes on the final window, the last `window` episodes before
    /// the horizon.
    FinalWindow,
}

/// Whether the solved test holds for the `crit.window` episodes ending at episode `end`
/// (1-based): the same arithmetic, in the same order, as `SolvedCriterion::holds` on the log
/// cut at `end`.
pub fn window_passes(rec: &CellRecord, crit: &SolvedCriterion, end: usize) -> bool {
    if end < crit.window || end > rec.returns.len() || crit.window == 0 {
        return false;
    }
    let start = end - crit.window;
    let mean = rec.returns[start..end].iter().sum::<f64>() / crit.window as f64;
    let failed = rec.reached[start..end].iter().filter(|r| !**r).count();
    mean >= crit.mu - crit.sigma && failed as f64 <= crit.max_failed_fraction * crit.window as f64
}

/// The first episode after `horizon` at which the test passes, if any (an arm trained past
/// the verdict horizon).
pub fn first_pass_after(rec: &CellRecord, horizon: usize) -> Option<usize> {
    let crit = rec.summary.reference.criterion();
    (horizon + 1..=rec.returns.len()).find(|&n| window_passes(rec, &crit, n))
}

/// Whether the final window (the last 1000 of the first `horizon` episodes) passes.
pub fn final_window_passes(rec: &CellRecord, horizon: usize) -> bool {
    let crit = rec.summary.reference.criterion();
    window_passes(rec, &crit, horizon.min(rec.returns.len()))
}

/// The cell as of episode `horizon`: its per-episode statistics (last-1000 mean, std and
/// failures, the mean over all episodes, both solved episodes) over its first `horizon`
/// episodes, and the solved episode of `reading`. A cell of exactly `horizon` episodes keeps
/// its recorded statistics; the final policy's evaluation is always the cell's own.
pub fn at_horizon(rec: &CellRecord, horizon: usize, reading: Reading) -> CellRecord {
    let mut r = rec.clone();
    let crit = rec.summary.reference.criterion();
    if rec.returns.len() > horizon {
        r.returns.truncate(horizon);
        r.reached.truncate(horizon);
        let tail = horizon.saturating_sub(crit.window)..horizon;
        let (m, sd) = mean_std(&r.returns[tail.clone()]);
        let upto = horizon.min(crit.deadline);
        let solved_at = (crit.window..=upto).find(|&n| window_passes(&r, &crit, n));
        let solved_at_strict = (crit.window..=upto).find(|&n| {
            window_passes(&r, &crit, n)
                && r.returns[n - crit.window..n].iter().sum::<f64>() / crit.window as f64 <= crit.mu
        });
        let last1000_failed = r.reached[tail].iter().filter(|x| !**x).count();
        let failed_total = r.reached.iter().filter(|x| !**x).count();
        let mean_return_all = mean_std(&r.returns).0;
        let s = &mut r.summary;
        s.episodes = horizon;
        s.last1000_mean_return = m;
        s.last1000_std_return = sd;
        s.last1000_failed = last1000_failed;
        s.failed_total = failed_total;
        s.mean_return_all = mean_return_all;
        s.solved_at = solved_at;
        s.solved_at_strict = solved_at_strict;
    }
    if reading == Reading::FinalWindow {
        r.summary.solved_at = final_window_passes(&r, horizon).then_some(horizon);
    }
    r
}
