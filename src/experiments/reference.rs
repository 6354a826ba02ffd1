//! The deterministic benchmark's return distribution `(mu, sigma)` that the paper's solved
//! test compares against, computed with [`run_benchmark`] (default gains, episode seeds
//! `episode_seed(0, i)`), once per process and arm config.

use std::sync::Mutex;

use serde::{Deserialize, Serialize};

use crate::rl::benchmark::{DEFAULT_C1, DEFAULT_C2, IkPolicy, run_benchmark};
use crate::rl::env::{ArmConfig, EnvError};
use crate::rl::train::SolvedCriterion;

/// Episodes of the reference benchmark (the paper's table 2 uses 8000).
pub const REFERENCE_EPISODES: usize = 8000;

/// The benchmark's return statistics and how they were computed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BenchmarkReference {
    pub episodes: usize,
    pub seed: u64,
    pub c1: f64,
    pub c2: f64,
    pub mu: f64,
    pub sigma: f64,
    pub steps_mean: f64,
}

impl BenchmarkReference {
    /// The paper's solved test around this reference.
    pub fn criterion(&self) -> SolvedCriterion {
        SolvedCriterion::paper(self.mu, self.sigma)
    }
}

static CACHE: Mutex<Vec<(ArmConfig, usize, BenchmarkReference)>> = Mutex::new(Vec::new());

/// Runs (or returns the cached) benchmark of `episodes` episodes on `config`.
pub fn benchmark_reference(
    config: &ArmConfig,
    episodes: usize,
) -> Result<BenchmarkReference, EnvError> {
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
    cache.push((config.clone(), episodes, r.clone()));
    Ok(r)
}
