//! Statistics behind a campaign report's verdicts on the paper's claims: the Wilson score
//! interval for a success rate ([`wilson_interval`]), one-sided Fisher exact tests comparing two
//! arms' success rates ([`fisher_exact_greater`], [`fisher_exact_less`]), Welch's unequal-variance
//! t-test on per-seed scores ([`welch_t_test`]), and "across seeds" summaries ([`mean_std`],
//! [`median`]).
//!
//! These are library functions: bad input (empty samples, counts above their totals) gives a
//! documented value (`NaN`, `None`, or a fixed interval) rather than a panic. Distribution CDFs
//! and log binomial coefficients come from `statrs`.

use statrs::distribution::{ContinuousCDF, StudentsT};
use statrs::function::factorial::ln_binomial;

/// The two-sided 95% standard normal quantile, `Φ⁻¹(0.975)`, for [`wilson_interval`].
pub const Z95: f64 = 1.959963984540054;

/// Wilson score interval for a binomial proportion with `successes` out of `n` trials.
///
/// With `p̂ = k / n`:
///
/// ```text
/// centre    = (p̂ + z²/(2n)) / (1 + z²/n)
/// halfwidth = z / (1 + z²/n) · sqrt(p̂(1 - p̂)/n + z²/(4n²))
/// interval  = (centre - halfwidth, centre + halfwidth)
/// ```
///
/// `z` is the two-sided normal quantile ([`Z95`] for 95%); its sign is ignored. The bounds are
/// clamped to `[0, 1]`; the lower bound is exactly `0` when `successes == 0` and the upper bound
/// exactly `1` when `successes == n` (as the formula gives in exact arithmetic).
///
/// Edge cases: `n == 0` gives `(0.0, 1.0)` (no information); `successes > n` gives
/// `(NaN, NaN)`; a `NaN` `z` gives `NaN` bounds.
pub fn wilson_interval(successes: usize, n: usize, z: f64) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    if successes > n {
        return (f64::NAN, f64::NAN);
    }
    let nf = n as f64;
    let p = successes as f64 / nf;
    let z2 = z * z;
    let denom = 1.0 + z2 / nf;
    let centre = (p + z2 / (2.0 * nf)) / denom;
    let half = z.abs() / denom * (p * (1.0 - p) / nf + z2 / (4.0 * nf * nf)).sqrt();
    let lo = if successes == 0 {
        0.0
    } else {
        (centre - half).clamp(0.0, 1.0)
    };
    let hi = if successes == n {
        1.0
    } else {
        (centre + half).clamp(0.0, 1.0)
    };
    (lo, hi)
}

/// Which tail of the hypergeometric distribution to sum.
#[derive(Clone, Copy)]
enum Tail {
    /// `P(X >= a_succ)`.
    Upper,
    /// `P(X <= a_succ)`.
    Lower,
}

/// One-sided Fisher exact test p-value for H1 "arm A's success rate is greater than arm B's".
///
/// The 2x2 table is `[[a_succ, a_n - a_succ], [b_succ, b_n - b_succ]]`. With the margins fixed
/// (`N = a_n + b_n` trials, `K = a_succ + b_succ` successes), the number of successes `X` in arm
/// A is hypergeometric:
///
/// ```text
/// P(X = x) = C(a_n, x) · C(b_n, K - x) / C(N, K),   max(0, K - b_n) <= x <= min(a_n, K)
/// p        = P(X >= a_succ)
/// ```
///
/// The terms are computed in log space (`ln_binomial`) and summed with log-sum-exp; the result is
/// clamped to `[0, 1]`. This matches `scipy.stats.fisher_exact(table, alternative='greater')`.
///
/// Edge cases: `p = 1` exactly when `a_succ` is the smallest value `X` can take (including
/// `a_n == 0`, `b_n == 0` or empty tables); `a_succ > a_n` or `b_succ > b_n` gives `NaN`.
pub fn fisher_exact_greater(a_succ: usize, a_n: usize, b_succ: usize, b_n: usize) -> f64 {
    fisher_one_sided(a_succ, a_n, b_succ, b_n, Tail::Upper)
}

/// One-sided Fisher exact test p-value for H1 "arm A's success rate is less than arm B's".
///
/// Same table and hypergeometric `X` as [`fisher_exact_greater`], but the lower tail:
///
/// ```text
/// p = P(X <= a_succ)
/// ```
///
/// This matches `scipy.stats.fisher_exact(table, alternative='less')`, and equals
/// `fisher_exact_greater(b_succ, b_n, a_succ, a_n)` (swapping the arms). It is **not**
/// `1 - fisher_exact_greater(..)`: both tails include `X = a_succ`.
///
/// Edge cases: `p = 1` exactly when `a_succ` is the largest value `X` can take; `a_succ > a_n`
/// or `b_succ > b_n` gives `NaN`.
pub fn fisher_exact_less(a_succ: usize, a_n: usize, b_succ: usize, b_n: usize) -> f64 {
    fisher_one_sided(a_succ, a_n, b_succ, b_n, Tail::Lower)
}

fn fisher_one_sided(a_succ: usize, a_n: usize, b_succ: usize, b_n: usize, tail: Tail) -> f64 {
    if a_succ > a_n || b_succ > b_n {
        return f64::NAN;
    }
    let (a_n, b_n) = (a_n as u64, b_n as u64);
    let a = a_succ as u64;
    let k = a + b_succ as u64;
    let x_min = k.saturating_sub(b_n);
    let x_max = a_n.min(k);
    let range = match tail {
        Tail::Upper if a <= x_min => return 1.0,
        Tail::Lower if a >= x_max => return 1.0,
        Tail::Upper => a..=x_max,
        Tail::Lower => x_min..=a,
    };
    let ln_total = ln_binomial(a_n + b_n, k);
    let ln_terms: Vec<f64> = range
        .map(|x| ln_binomial(a_n, x) + ln_binomial(b_n, k - x) - ln_total)
        .collect();
    let max = ln_terms.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let sum: f64 = ln_terms.iter().map(|t| (t - max).exp()).sum();
    (max + sum.ln()).exp().clamp(0.0, 1.0)
}

/// Result of [`welch_t_test`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WelchTest {
    /// The t statistic, `mean_diff / sqrt(s_a²/n_a + s_b²/n_b)`.
    pub t: f64,
    /// Welch–Satterthwaite degrees of freedom.
    pub df: f64,
    /// Two-sided p-value, `2 · P(T_df <= -|t|)`.
    pub p_two_sided: f64,
    /// `mean(a) - mean(b)`.
    pub mean_diff: f64,
}

/// Welch's unequal-variance two-sample t-test of "mean(a) = mean(b)".
///
/// With sample variances `s²` (divisor `n - 1`) and `v_a = s_a²/n_a`, `v_b = s_b²/n_b`:
///
/// ```text
/// t  = (mean(a) - mean(b)) / sqrt(v_a + v_b)
/// df = (v_a + v_b)² / (v_a²/(n_a - 1) + v_b²/(n_b - 1))
/// p  = 2 · P(T_df <= -|t|)        (Student's t CDF from statrs)
/// ```
///
/// This matches `scipy.stats.ttest_ind(a, b, equal_var=False)`.
///
/// Edge cases:
/// - `None` when either sample has fewer than 2 values.
/// - One sample constant (zero variance), the other not: the formula applies unchanged (`df`
///   becomes the other sample's `n - 1`).
/// - Both samples constant (both variances zero; a sample counts as constant when all its values
///   are `==`): `df` is `NaN` (undefined, 0/0). If the means are equal, `t = 0` and `p = 1`;
///   otherwise `t = ±∞` (the sign of `mean_diff`) and `p = 0`.
/// - `NaN` or infinite values in the input give `NaN` in the result.
pub fn welch_t_test(a: &[f64], b: &[f64]) -> Option<WelchTest> {
    if a.len() < 2 || b.len() < 2 {
        return None;
    }
    let (mean_a, var_a) = mean_var(a);
    let (mean_b, var_b) = mean_var(b);
    let mean_diff = mean_a - mean_b;
    if var_a == 0.0 && var_b == 0.0 {
        let (t, p_two_sided) = if mean_diff == 0.0 {
            (0.0, 1.0)
        } else {
            (f64::INFINITY.copysign(mean_diff), 0.0)
        };
        return Some(WelchTest {
            t,
            df: f64::NAN,
            p_two_sided,
            mean_diff,
        });
    }
    let (na, nb) = (a.len() as f64, b.len() as f64);
    let (va, vb) = (var_a / na, var_b / nb);
    let t = mean_diff / (va + vb).sqrt();
    let df = (va + vb).powi(2) / (va * va / (na - 1.0) + vb * vb / (nb - 1.0));
    let p_two_sided = match StudentsT::new(0.0, 1.0, df) {
        Ok(dist) if !t.is_nan() => (2.0 * dist.cdf(-t.abs())).clamp(0.0, 1.0),
        _ => f64::NAN,
    };
    Some(WelchTest {
        t,
        df,
        p_two_sided,
        mean_diff,
    })
}

/// Mean and sample standard deviation (divisor `n - 1`), for "across seeds" summaries.
///
/// ```text
/// mean = Σ x / n
/// std  = sqrt(Σ (x - mean)² / (n - 1))
/// ```
///
/// Edge cases: `n == 0` gives `(NaN, 0.0)`; `n == 1` gives `(x, 0.0)`; identical values give
/// exactly that value and `0.0`.
pub fn mean_std(values: &[f64]) -> (f64, f64) {
    let (mean, var) = mean_var(values);
    (mean, var.sqrt())
}

/// Mean and sample variance (divisor `n - 1`; `0` for `n < 2`; mean `NaN` for `n == 0`). A
/// constant sample gets its value as the mean and exactly zero variance, free of rounding.
fn mean_var(values: &[f64]) -> (f64, f64) {
    let Some(&first) = values.first() else {
        return (f64::NAN, 0.0);
    };
    if values.iter().all(|&x| x == first) {
        return (first, 0.0);
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let ss: f64 = values.iter().map(|x| (x - mean).powi(2)).sum();
    (mean, ss / (n - 1.0))
}

/// Median: the middle value after sorting, or the average of the two middle values for even `n`.
///
/// ```text
/// median = x_(n/2)                          (n odd, 0-based sorted index (n-1)/2)
///        = (x_(n/2 - 1) + x_(n/2)) / 2      (n even)
/// ```
///
/// `None` for an empty slice. No value is skipped: sorting uses [`f64::total_cmp`], so `NaN`s
/// take part (positive `NaN` sorts above `+∞`, negative `NaN` below `-∞`) and may be returned.
pub fn median(values: &[f64]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let mid = sorted.len() / 2;
    Some(if sorted.len() % 2 == 1 {
        sorted[mid]
    } else {
        f64::midpoint(sorted[mid - 1], sorted[mid])
    })
}

#[cfg(test)]
mod tests {
    //! Reference values come from scipy 1.17.1 / statsmodels 0.15.0 / numpy 2.4.6, computed
    //! independently of this code.

    use super::*;

    /// `|actual - expected| <= rel · |expected|` (so exact equality when `expected == 0`).
    fn assert_rel(actual: f64, expected: f64, rel: f64) {
        let tol = rel * expected.abs();
        assert!(
            (actual - expected).abs() <= tol,
            "actual {actual:e} vs expected {expected:e} (rel tol {rel:e})"
        );
    }

    const EXACT: f64 = 1e-10;
    const T_DIST: f64 = 1e-8;

    #[test]
    fn z95_is_normal_quantile() {
        // scipy 1.17.1: norm.ppf(0.975) -> 1.959963984540054
        assert_rel(Z95, 1.959963984540054, 1e-15);
    }

    #[test]
    fn fisher_greater_matches_scipy() {
        // scipy 1.17.1: fisher_exact([[5,0],[0,5]], alternative='greater') -> 0.003968253968253969
        assert_rel(
            fisher_exact_greater(5, 5, 0, 5),
            0.003968253968253969,
            EXACT,
        );
        // scipy 1.17.1: fisher_exact([[4,1],[0,5]], alternative='greater') -> 0.023809523809523808
        assert_rel(
            fisher_exact_greater(4, 5, 0, 5),
            0.023809523809523808,
            EXACT,
        );
        // scipy 1.17.1: fisher_exact([[3,2],[2,3]], alternative='greater') -> 0.5000000000000001
        assert_rel(fisher_exact_greater(3, 5, 2, 5), 0.5000000000000001, EXACT);
        // scipy 1.17.1: fisher_exact([[0,5],[5,0]], alternative='greater') -> 1.0
        assert_eq!(fisher_exact_greater(0, 5, 5, 5), 1.0);
        // scipy 1.17.1: fisher_exact([[2,8],[1,2]], alternative='greater') -> 0.8916083916083917
        assert_rel(fisher_exact_greater(2, 10, 1, 3), 0.8916083916083917, EXACT);
        // scipy 1.17.1: fisher_exact([[1,2],[2,8]], alternative='greater') -> 0.5804195804195804
        assert_rel(fisher_exact_greater(1, 3, 2, 10), 0.5804195804195804, EXACT);
        // scipy 1.17.1: fisher_exact([[7,33],[15,25]], alternative='greater') -> 0.9885041492060113
        assert_rel(
            fisher_exact_greater(7, 40, 15, 40),
            0.9885041492060113,
            EXACT,
        );
        // scipy 1.17.1: fisher_exact([[0,5],[0,5]], alternative='greater') -> 1.0
        assert_eq!(fisher_exact_greater(0, 5, 0, 5), 1.0);
    }

    #[test]
    fn fisher_less_matches_scipy() {
        // scipy 1.17.1: fisher_exact([[5,0],[0,5]], alternative='less') -> 1.0
        assert_eq!(fisher_exact_less(5, 5, 0, 5), 1.0);
        // scipy 1.17.1: fisher_exact([[4,1],[0,5]], alternative='less') -> 1.0
        assert_eq!(fisher_exact_less(4, 5, 0, 5), 1.0);
        // scipy 1.17.1: fisher_exact([[3,2],[2,3]], alternative='less') -> 0.8968253968253967
        assert_rel(fisher_exact_less(3, 5, 2, 5), 0.8968253968253967, EXACT);
        // scipy 1.17.1: fisher_exact([[0,5],[5,0]], alternative='less') -> 0.003968253968253969
        assert_rel(fisher_exact_less(0, 5, 5, 5), 0.003968253968253969, EXACT);
        // scipy 1.17.1: fisher_exact([[2,8],[1,2]], alternative='less') -> 0.5804195804195804
        assert_rel(fisher_exact_less(2, 10, 1, 3), 0.5804195804195804, EXACT);
        // scipy 1.17.1: fisher_exact([[7,33],[15,25]], alternative='less') -> 0.03918050352767892
        assert_rel(fisher_exact_less(7, 40, 15, 40), 0.03918050352767892, EXACT);
    }

    #[test]
    fn fisher_less_is_greater_with_arms_swapped() {
        for &(a, an, b, bn) in &[(5, 5, 0, 5), (3, 5, 2, 5), (2, 10, 1, 3), (7, 40, 15, 40)] {
            assert_rel(
                fisher_exact_less(a, an, b, bn),
                fisher_exact_greater(b, bn, a, an),
                EXACT,
            );
        }
    }

    #[test]
    fn fisher_edge_cases() {
        assert_eq!(fisher_exact_greater(0, 0, 0, 0), 1.0);
        assert_eq!(fisher_exact_less(0, 0, 0, 0), 1.0);
        assert_eq!(fisher_exact_greater(3, 5, 0, 0), 1.0);
        assert!(fisher_exact_greater(6, 5, 0, 5).is_nan());
        assert!(fisher_exact_less(0, 5, 6, 5).is_nan());
    }

    #[test]
    fn wilson_matches_statsmodels() {
        // statsmodels 0.15.0: proportion_confint(k, n, alpha=0.05, method='wilson')
        let cases = [
            (5, 5, 0.5655175352168252, 1.0),
            (4, 5, 0.3755346297625252, 0.9637758913675698),
            (0, 5, 0.0, 0.43448246478317487),
            (3, 5, 0.2307242812760129, 0.8823792257673522),
            (1, 20, 0.008881448800795402, 0.2361311934467421),
            (37, 100, 0.2818236053432453, 0.46779470419057095),
        ];
        for (k, n, lo, hi) in cases {
            let (l, h) = wilson_interval(k, n, Z95);
            assert_rel(l, lo, EXACT);
            assert_rel(h, hi, EXACT);
        }
    }

    #[test]
    fn wilson_edge_cases() {
        assert_eq!(wilson_interval(0, 0, Z95), (0.0, 1.0));
        let (l, h) = wilson_interval(6, 5, Z95);
        assert!(l.is_nan() && h.is_nan());
        // Sign of z is ignored.
        assert_eq!(wilson_interval(3, 5, -Z95), wilson_interval(3, 5, Z95));
    }

    fn check_welch(a: &[f64], b: &[f64], t: f64, df: f64, p: f64, diff: f64) {
        let w = welch_t_test(a, b).expect("two samples of size >= 2");
        assert_rel(w.t, t, T_DIST);
        assert_rel(w.df, df, T_DIST);
        assert_rel(w.p_two_sided, p, T_DIST);
        assert_rel(w.mean_diff, diff, EXACT);
    }

    const A5: [f64; 5] = [-25.3, -23.9, -26.8, -24.1, -27.2];
    const B5: [f64; 5] = [-22.0, -24.5, -21.3, -23.8, -22.9];
    const C3: [f64; 3] = [-25.1, -26.4, -24.7];

    #[test]
    fn welch_matches_scipy() {
        // scipy 1.17.1: ttest_ind(A5, B5, equal_var=False)
        //   -> t -2.8736848324284012, df 7.822337571233714, p 0.021202792925420454
        check_welch(
            &A5,
            &B5,
            -2.8736848324284012,
            7.822337571233714,
            0.021202792925420454,
            -2.5600000000000023,
        );
        // scipy 1.17.1: ttest_ind(C3, B5, equal_var=False)
        //   -> t -3.2265899712955646, df 5.7147883493127205, p 0.019264823927530927
        check_welch(
            &C3,
            &B5,
            -3.2265899712955646,
            5.7147883493127205,
            0.019264823927530927,
            -2.5000000000000036,
        );
        check_welch(
            &B5,
            &C3,
            3.2265899712955646,
            5.7147883493127205,
            0.019264823927530927,
            2.5000000000000036,
        );
        // One constant sample. scipy 1.17.1: ttest_ind([-25.0]*3, B5, equal_var=False)
        //   -> t -3.617465053385164, df 4.0, p 0.022407548132030917
        check_welch(
            &[-25.0, -25.0, -25.0],
            &B5,
            -3.617465053385164,
            4.0,
            0.022407548132030917,
            -2.1000000000000014,
        );
    }

    #[test]
    fn welch_edge_cases() {
        assert_eq!(welch_t_test(&[1.0], &B5), None);
        assert_eq!(welch_t_test(&A5, &[]), None);
        // Both constant, equal means: p = 1.
        let w = welch_t_test(&[0.1, 0.1, 0.1], &[0.1; 5]).unwrap();
        assert_eq!((w.t, w.p_two_sided, w.mean_diff), (0.0, 1.0, 0.0));
        assert!(w.df.is_nan());
        // Both constant, different means: p = 0, t = ±inf.
        let w = welch_t_test(&[-20.0; 4], &[-25.0; 3]).unwrap();
        assert_eq!((w.t, w.p_two_sided, w.mean_diff), (f64::INFINITY, 0.0, 5.0));
        let w = welch_t_test(&[-25.0; 4], &[-20.0; 3]).unwrap();
        assert_eq!((w.t, w.p_two_sided), (f64::NEG_INFINITY, 0.0));
        // NaN input propagates.
        let w = welch_t_test(&[1.0, f64::NAN], &B5).unwrap();
        assert!(w.p_two_sided.is_nan());
    }

    #[test]
    fn mean_std_matches_numpy() {
        // numpy 2.4.6: mean(A5) -> -25.46, std(A5, ddof=1) -> 1.5109599597606813
        let (m, s) = mean_std(&A5);
        assert_rel(m, -25.46, EXACT);
        assert_rel(s, 1.5109599597606813, EXACT);
        // numpy 2.4.6: mean(C3) -> -25.400000000000002, std(C3, ddof=1) -> 0.8888194417315581
        let (m, s) = mean_std(&C3);
        assert_rel(m, -25.400000000000002, EXACT);
        assert_rel(s, 0.8888194417315581, EXACT);
    }

    #[test]
    fn mean_std_edge_cases() {
        let (m, s) = mean_std(&[]);
        assert!(m.is_nan());
        assert_eq!(s, 0.0);
        assert_eq!(mean_std(&[3.0]), (3.0, 0.0));
        assert_eq!(mean_std(&[0.1; 7]), (0.1, 0.0));
    }

    #[test]
    fn median_matches_numpy() {
        // numpy 2.4.6: median(A5) -> -25.3, median(C3) -> -25.1
        assert_eq!(median(&A5), Some(-25.3));
        assert_eq!(median(&C3), Some(-25.1));
        // numpy 2.4.6: median(B5 + C3) -> -24.15
        let both: Vec<f64> = B5.iter().chain(&C3).copied().collect();
        assert_rel(median(&both).unwrap(), -24.15, EXACT);
        // numpy 2.4.6: median([4, 1, 3, 2]) -> 2.5
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), Some(2.5));
    }

    #[test]
    fn median_edge_cases() {
        assert_eq!(median(&[]), None);
        assert_eq!(median(&[7.0]), Some(7.0));
        // NaN sorts last with total_cmp.
        assert_eq!(median(&[f64::NAN, 1.0, 2.0]), Some(2.0));
    }
}
