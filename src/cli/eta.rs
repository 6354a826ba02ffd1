//! The time-to-go shown by `qsac train`: a model of the episodes left, not the average time
//! per episode since the start.
//!
//! An episode's cost is its steps times the time per step, and both change during a run: the
//! warm-up steps (no SAC update) are several times cheaper than the steps after it, and early
//! episodes are long failures (every step up to the arm's limit) that shorten as the agent
//! learns. indicatif's per-position estimate averages over all of that, and on Full QSAC it
//! climbed from 84 s to 19 h within 16 episodes. Here the estimate waits until `WINDOW`
//! episodes have run with updates, then prices each episode left at the mean length and the
//! time per step of those last `WINDOW` episodes. Since lengths mostly fall as the agent
//! learns, that is usually pessimistic; the bound prices every episode left at the step limit
//! (every one a failure), so it holds unless the time per step itself grows.

use crate::rl::train::EpisodeLog;

/// Episodes with updates that the estimate is taken over (and waits for).
pub const WINDOW: usize = 50;

/// Seconds to go: `expected` at the recent episode length, `at_most` with every episode left
/// running to the step limit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Eta {
    /// Seconds to go at the recent episode length.
    pub expected: f64,
    /// Seconds to go with every episode left running to the step limit.
    pub at_most: f64,
}

/// The estimate after `log` (oldest first) for a run of `episodes` episodes of at most
/// `max_steps` steps, or `None` while fewer than [`WINDOW`] episodes have run with SAC
/// updates (the recent pace is not yet the pace of the rest of the run).
pub fn estimate(log: &[EpisodeLog], episodes: usize, max_steps: usize) -> Option<Eta> {
    let left = episodes.saturating_sub(log.len());
    if log.len() <= WINDOW {
        return None;
    }
    // The window and the episode before it (whose wall_s is the window's start) must all
    // have updated: a warm-up episode in the window would make steps look cheap.
    let recent = &log[log.len() - WINDOW - 1..];
    if recent[1..].iter().any(|e| e.critic_loss.is_none()) {
        return None;
    }
    let seconds = recent[WINDOW].wall_s - recent[0].wall_s;
    let steps: usize = recent[1..].iter().map(|e| e.steps).sum();
    if steps == 0 || !seconds.is_finite() || seconds < 0.0 {
        return None;
    }
    let per_step = seconds / steps as f64;
    let mean_len = steps as f64 / WINDOW as f64;
    Some(Eta {
        expected: left as f64 * mean_len * per_step,
        at_most: left as f64 * max_steps as f64 * per_step,
    })
}

/// `seconds` as the progress line shows it: `42s`, `7m05s`, `3h12m`.
pub fn human(seconds: f64) -> String {
    let s = seconds.max(0.0).round() as u64;
    match s {
        0..60 => format!("{s}s"),
        60..3600 => format!("{}m{:02}s", s / 60, s % 60),
        _ => format!("{}h{:02}m", s / 3600, (s % 3600) / 60),
    }
}

/// The progress line's ETA field.
pub fn describe(eta: Option<Eta>) -> String {
    match eta {
        None => format!("ETA after {WINDOW} learning episodes"),
        Some(e) => format!("ETA {} (at most {})", human(e.expected), human(e.at_most)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ep(episode: usize, steps: usize, wall_s: f64, learning: bool) -> EpisodeLog {
        EpisodeLog {
            episode,
            steps,
            ret: 0.0,
            reached: steps < 250,
            wall_s,
            critic_loss: learning.then_some(1.0),
            actor_loss: learning.then_some(1.0),
        }
    }

    /// `n` episodes of `steps` steps at `per_step` seconds, learning from episode `from`.
    fn run(
        n: usize,
        steps: impl Fn(usize) -> usize,
        per_step: f64,
        from: usize,
    ) -> Vec<EpisodeLog> {
        let mut wall = 0.0;
        (1..=n)
            .map(|i| {
                let s = steps(i);
                // Warm-up steps cost a tenth: the estimate must not average them in.
                wall += s as f64 * if i >= from { per_step } else { per_step / 10.0 };
                ep(i, s, wall, i >= from)
            })
            .collect()
    }

    #[test]
    fn waits_for_a_window_of_learning_episodes() {
        assert_eq!(estimate(&run(WINDOW, |_| 250, 0.01, 1), 1000, 250), None);
        // Learning started 10 episodes ago: not yet.
        assert_eq!(estimate(&run(200, |_| 250, 0.01, 191), 1000, 250), None);
        assert!(estimate(&run(200, |_| 250, 0.01, 150), 1000, 250).is_some());
    }

    #[test]
    fn prices_the_episodes_left_at_the_recent_length_and_pace() {
        // 100 steps an episode at 10 ms a step after a cheap warm-up: 1 s an episode.
        let log = run(300, |_| 100, 0.01, 20);
        let e = estimate(&log, 1000, 250).expect("learning for 280 episodes");
        assert!((e.expected - 700.0).abs() < 1e-6, "{e:?}");
        assert!((e.at_most - 700.0 * 2.5).abs() < 1e-6, "{e:?}");
    }

    #[test]
    fn follows_episodes_that_shorten() {
        // Long failures, then 40-step successes: the estimate uses the recent length only.
        let log = run(400, |i| if i < 300 { 250 } else { 40 }, 0.01, 5);
        let e = estimate(&log, 1400, 250).expect("learning");
        assert!((e.expected - 1000.0 * 40.0 * 0.01).abs() < 1e-6, "{e:?}");
        assert!(e.at_most > e.expected);
    }

    #[test]
    fn a_finished_run_has_nothing_to_go() {
        let log = run(100, |_| 100, 0.01, 1);
        assert_eq!(estimate(&log, 100, 250).map(|e| e.expected), Some(0.0));
    }

    #[test]
    fn human_durations() {
        assert_eq!(human(42.4), "42s");
        assert_eq!(human(425.0), "7m05s");
        assert_eq!(human(3.0 * 3600.0 + 12.0 * 60.0 + 5.0), "3h12m");
        assert_eq!(human(-1.0), "0s");
        assert_eq!(
            describe(None),
            format!("ETA after {WINDOW} learning episodes")
        );
    }
}
