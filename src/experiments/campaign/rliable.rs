//! Reinforcement learning's reporting conventions (rliable; Agarwal et al., "Deep RL at the
//! Edge of the Statistical Precipice", NeurIPS 2021) on one score per run, computed here
//! rather than in Python: the interquartile mean with a stratified-bootstrap interval, the
//! performance profile, and the probability of improvement with its interval.
//!
//! A campaign has one task (the arm), so a stratified bootstrap resamples each arm's runs
//! with replacement on their own. Every interval is the percentile interval of
//! [`RESAMPLES`] resamples from the fixed seed [`BOOTSTRAP_SEED`]: the report is
//! deterministic.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Bootstrap resamples per interval.
pub const RESAMPLES: usize = 10_000;
/// Seed of every bootstrap (a report made twice is the same report).
pub const BOOTSTRAP_SEED: u64 = 0;

/// A point estimate and its 95% interval.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Estimate {
    /// The point estimate.
    pub value: f64,
    /// Lower end of the 95% interval.
    pub lo: f64,
    /// Upper end of the 95% interval.
    pub hi: f64,
}

/// The interquartile mean: the mean of the values left after cutting `floor(n / 4)` from each
/// end of the sorted sample (as `scipy.stats.trim_mean(x, 0.25)`, which rliable uses). `NaN`
/// for an empty sample.
pub fn iqm(values: &[f64]) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let cut = v.len() / 4;
    let mid = &v[cut..v.len() - cut];
    mid.iter().sum::<f64>() / mid.len() as f64
}

/// The `q` quantile of a sorted sample by linear interpolation between order statistics
/// (numpy's default): position `q (n - 1)`.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    let pos = q * (sorted.len() - 1) as f64;
    let (i, frac) = (pos.floor() as usize, pos.fract());
    match sorted.get(i + 1) {
        Some(next) => sorted[i] + frac * (next - sorted[i]),
        None => sorted[i],
    }
}

/// The 2.5% and 97.5% quantiles of `stats`.
fn percentile_interval(mut stats: Vec<f64>) -> (f64, f64) {
    stats.sort_by(f64::total_cmp);
    (quantile(&stats, 0.025), quantile(&stats, 0.975))
}

fn resample(values: &[f64], rng: &mut ChaCha8Rng) -> Vec<f64> {
    (0..values.len())
        .map(|_| values[rng.random_range(0..values.len())])
        .collect()
}

/// The interquartile mean of `scores` with its 95% bootstrap interval; `None` when empty.
pub fn iqm_estimate(scores: &[f64]) -> Option<Estimate> {
    if scores.is_empty() {
        return None;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(BOOTSTRAP_SEED);
    let stats = (0..RESAMPLES)
        .map(|_| iqm(&resample(scores, &mut rng)))
        .collect();
    let (lo, hi) = percentile_interval(stats);
    Some(Estimate {
        value: iqm(scores),
        lo,
        hi,
    })
}

/// `P(X > Y)` for one run of each arm drawn at random, ties counting one half: the
/// Mann-Whitney U statistic over `|x| |y|`.
pub fn probability_of_improvement(x: &[f64], y: &[f64]) -> f64 {
    let mut wins = 0.0;
    for a in x {
        for b in y {
            wins += if a > b {
                1.0
            } else if a == b {
                0.5
            } else {
                0.0
            };
        }
    }
    wins / (x.len() * y.len()) as f64
}

/// [`probability_of_improvement`] with its 95% stratified-bootstrap interval (each arm's runs
/// resampled on their own); `None` when either arm has no run.
pub fn improvement_estimate(x: &[f64], y: &[f64]) -> Option<Estimate> {
    if x.is_empty() || y.is_empty() {
        return None;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(BOOTSTRAP_SEED);
    let stats = (0..RESAMPLES)
        .map(|_| {
            let (rx, ry) = (resample(x, &mut rng), resample(y, &mut rng));
            probability_of_improvement(&rx, &ry)
        })
        .collect();
    let (lo, hi) = percentile_interval(stats);
    Some(Estimate {
        value: probability_of_improvement(x, y),
        lo,
        hi,
    })
}

/// The performance profile of `scores` at each threshold of `taus`: the fraction of runs
/// whose score exceeds it.
pub fn performance_profile(scores: &[f64], taus: &[f64]) -> Vec<f64> {
    taus.iter()
        .map(|t| scores.iter().filter(|s| *s > t).count() as f64 / scores.len().max(1) as f64)
        .collect()
}

/// `n` evenly spaced thresholds from just below the lowest score to the highest (so that every
/// profile starts at 1 and ends at 0).
pub fn profile_thresholds(all_scores: &[f64], n: usize) -> Vec<f64> {
    let lo = all_scores.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = all_scores.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !(lo.is_finite() && hi.is_finite()) || n < 2 {
        return Vec::new();
    }
    let (lo, hi) = if hi > lo {
        (lo - 1e-9 * (hi - lo), hi)
    } else {
        (lo - 1.0, hi + 1.0)
    };
    (0..n)
        .map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iqm_cuts_a_quarter_from_each_end() {
        // n = 8, sorted -50, 1, 2, 3, 4, 5, 6, 100: cut 2 each side, mean of 2, 3, 4, 5 = 3.5,
        // whatever the outliers.
        assert_eq!(iqm(&[1.0, 100.0, 3.0, 4.0, -50.0, 5.0, 6.0, 2.0]), 3.5);
        // n = 3: nothing is cut (floor(3 / 4) = 0): the mean.
        assert_eq!(iqm(&[1.0, 2.0, 6.0]), 3.0);
        // n = 5: one each side: mean of 2, 3, 4.
        assert_eq!(iqm(&[5.0, 1.0, 4.0, 2.0, 3.0]), 3.0);
    }

    #[test]
    fn quantiles_interpolate_like_numpy() {
        let s = [1.0, 2.0, 3.0, 4.0];
        // numpy.quantile([1, 2, 3, 4], [0.025, 0.5, 0.975]) = 1.075, 2.5, 3.925.
        assert!((quantile(&s, 0.025) - 1.075).abs() < 1e-12);
        assert!((quantile(&s, 0.5) - 2.5).abs() < 1e-12);
        assert!((quantile(&s, 0.975) - 3.925).abs() < 1e-12);
    }

    #[test]
    fn the_bootstrap_interval_is_deterministic_and_holds_the_estimate() {
        let scores = [-40.0, -35.5, -20.0, -18.0, -60.0, -22.0];
        let a = iqm_estimate(&scores).unwrap();
        let b = iqm_estimate(&scores).unwrap();
        assert_eq!(a, b);
        assert!(a.lo <= a.value && a.value <= a.hi, "{a:?}");
        // Every resample's IQM lies within the sample's range.
        assert!(a.lo >= -60.0 && a.hi <= -18.0, "{a:?}");
        // A constant sample has a point interval.
        let c = iqm_estimate(&[2.0; 4]).unwrap();
        assert_eq!((c.value, c.lo, c.hi), (2.0, 2.0, 2.0));
        assert!(iqm_estimate(&[]).is_none());
    }

    #[test]
    fn probability_of_improvement_counts_pairs_and_ties_as_half() {
        // Pairs (x, y): 3 > 1, 3 > 2, 1 = 1 (1/2), 1 < 2: (1 + 1 + 0.5 + 0) / 4.
        assert_eq!(probability_of_improvement(&[3.0, 1.0], &[1.0, 2.0]), 0.625);
        let all_better = improvement_estimate(&[5.0, 6.0, 7.0], &[1.0, 2.0]).unwrap();
        assert_eq!(
            (all_better.value, all_better.lo, all_better.hi),
            (1.0, 1.0, 1.0)
        );
        let e = improvement_estimate(&[3.0, 1.0, 2.5], &[1.0, 2.0, 0.0]).unwrap();
        assert!(e.lo <= e.value && e.value <= e.hi && e.lo >= 0.0 && e.hi <= 1.0);
    }

    #[test]
    fn a_profile_falls_from_one_to_zero_over_its_thresholds() {
        let scores = [-40.0, -20.0, -10.0, -30.0];
        let taus = profile_thresholds(&scores, 5);
        let p = performance_profile(&scores, &taus);
        assert_eq!(p.first(), Some(&1.0));
        assert_eq!(p.last(), Some(&0.0));
        assert!(p.windows(2).all(|w| w[1] <= w[0]));
        // At tau = -25: -20 and -10 exceed it.
        assert_eq!(performance_profile(&scores, &[-25.0]), vec![0.5]);
    }
}
