//! The deterministic benchmark's return distribution `(mu, sigma)` that the paper's solved
//! test compares against, computed with [`run_benchmark`] (default gains, episode seeds
//! `episode_seed(0, i)`), once per process and arm config.

use std::sync::Mutex;

use serde::{Deserialize, Serialize};

use crate::rl::env::{ArmConfig, EnvError};
use crate::rl::ik_policy::{DEFAULT_C1, DEFAULT_C2, IkPolicy, run_benchmark};
use crate::rl::train::SolvedCriterion;

/// Episodes of the reference benchmark (the paper's table 2 uses 8000).
pub const REFERENCE_EPISODES: usize = 8000;

/// The fewest benchmark episodes that give a standard deviation (one episode's is NaN).
pub const MIN_REFERENCE_EPISODES: usize = 2;

/// Errors of the benchmark reference.
#[derive(Debug, thiserror::Error)]
pub enum ReferenceError {
    #[error(
        "the benchmark reference needs at least {MIN_REFERENCE_EPISODES} episodes for its \
         sigma, got {episodes}"
    )]
    /// A benchmark too short for its standard deviation.
    TooFewEpisodes {
        /// Episodes asked for.
        episodes: usize,
    },
    #[error(
        "the benchmark reference over {episodes} episodes is mu = {mu}, sigma = {sigma}: both \
         must be finite"
    )]
    /// The benchmark's statistics came out NaN or infinite.
    NonFinite {
        /// Episodes run.
        episodes: usize,
        /// Mean return.
        mu: f64,
        /// Standard deviation of the return.
        sigma: f64,
    },
    /// The arm could not be made or stepped.
    #[error(transparent)]
    Env(#[from] EnvError),
}

/// Refuses a benchmark length that cannot give a reference (fewer than
/// [`MIN_REFERENCE_EPISODES`]), before anything runs.
pub fn check_reference_episodes(episodes: usize) -> Result<(), ReferenceError> {
    if episodes < MIN_REFERENCE_EPISODES {
        return Err(ReferenceError::TooFewEpisodes { episodes });
    }
    Ok(())
}

/// The benchmark's return statistics and how they were computed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BenchmarkReference {
    /// Benchmark episodes run (the paper: 8000).
    pub episodes: usize,
    /// Seed of the benchmark's environment.
    pub seed: u64,
    /// The IK policy's gain `c1`.
    pub c1: f64,
    /// The IK policy's gain `c2`.
    pub c2: f64,
    /// Mean return of the benchmark, the solved test's `mu`.
    pub mu: f64,
    /// Sample standard deviation of its return, the solved test's `sigma`.
    pub sigma: f64,
    /// Mean steps per benchmark episode.
    pub steps_mean: f64,
}

impl BenchmarkReference {
    /// Refuses a reference that the solved test cannot use and a file cannot hold: too few
    /// episodes, or a mu or sigma that is not finite (JSON has no NaN: it would be written as
    /// `null` and never read back).
    pub fn validate(&self) -> Result<(), ReferenceError> {
        check_reference_episodes(self.episodes)?;
        if !(self.mu.is_finite() && self.sigma.is_finite()) {
            return Err(ReferenceError::NonFinite {
                episodes: self.episodes,
                mu: self.mu,
                sigma: self.sigma,
            });
        }
        Ok(())
    }

    /// The paper's solved test around this reference.
    pub fn criterion(&self) -> SolvedCriterion {
        SolvedCriterion::paper(self.mu, self.sigma)
    }
}

static CACHE: Mutex<Vec<(ArmConfig, usize, BenchmarkReference)>> = Mutex::new(Vec::new());

/// Runs (or returns the cached) benchmark of `episodes` episodes on `config`; a reference
/// that fails [`BenchmarkReference::validate`] is an error.
pub fn benchmark_reference(
    config: &ArmConfig,
    episodes: usize,
) -> Result<BenchmarkReference, ReferenceError> {
    check_reference_episodes(episodes)?;
    let mut cache = CACHE.lock().unwrap_or_else(|p| p.into_inner());
    if let Some((_, _, r)) = cache.iter().find(|(c, n, _)| c == config && *n == episodes) {
        return Ok(r.clone());
    }
    let policy = IkPolicy::new(config, DEFAULT_C1, DEFAULT_C2)?;
    let report = run_benchmark(config, &policy, episodes, 0, &|_| {})?;
    let r = BenchmarkReference {
        episodes,
        seed: 0,
        c1: DEFAULT_C1,
        c2: DEFAULT_C2,
        mu: report.ret.mean,
        sigma: report.ret.std,
        steps_mean: report.steps.mean,
    };
    r.validate()?;
    cache.push((config.clone(), episodes, r.clone()));
    Ok(r)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn references_of_fewer_than_two_episodes_are_refused_before_running() {
        for episodes in [0, 1] {
            let err = benchmark_reference(&ArmConfig::default(), episodes).unwrap_err();
            assert!(
                matches!(err, ReferenceError::TooFewEpisodes { episodes: e } if e == episodes),
                "{err}"
            );
            assert!(err.to_string().contains("at least 2 episodes"), "{err}");
        }
        let r = benchmark_reference(&ArmConfig::default(), 2).unwrap();
        assert!(r.mu.is_finite() && r.sigma.is_finite());
    }

    #[test]
    fn a_non_finite_reference_is_refused() {
        let r = BenchmarkReference {
            episodes: 10,
            seed: 0,
            c1: DEFAULT_C1,
            c2: DEFAULT_C2,
            mu: 1.0,
            sigma: f64::NAN,
            steps_mean: 1.0,
        };
        let err = r.validate().unwrap_err().to_string();
        assert!(
            err.contains("sigma = NaN") && err.contains("finite"),
            "{err}"
        );
    }
}
