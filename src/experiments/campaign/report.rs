//! A campaign's report (`qsac campaign report`): per arm the solve counts with a 95% Wilson
//! interval, the median solved episode and the return statistics across seeds; per declared
//! claim a verdict by the rules below, fixed before any cell ran; the paper's figures per
//! claim. Written as `README.md`, `claims.json` and `figures/` in the campaign's results
//! directory. Only fresh cells count: stale and damaged ones are listed, never mixed in.
//!
//! # Verdict rules
//! - `solves A`: supported when the 95% Wilson interval of A's solve rate lies above 1/2 (most
//!   runs solve), contradicted when it lies below 1/2, inconclusive otherwise.
//! - `does_not_solve A`: the mirror image.
//! - `solves_more_often A than B`: supported when the one-sided Fisher exact test of "A's
//!   solve rate is greater than B's" gives p < 0.05; contradicted when the opposite one-sided
//!   test gives p < 0.05; inconclusive otherwise.
//! - `similar A B metric margin`: one value of `metric` per seed and arm; Welch's two-sided
//!   t-test. Supported when p >= 0.05 and |mean difference| <= margin; contradicted when
//!   p < 0.05 and |mean difference| > margin; inconclusive otherwise (also with fewer than two
//!   seeds in an arm). The margin defaults to the deterministic benchmark's sigma.
//! - `not_lower A B metric` (for post hoc claims): contradicted when the one-sided Welch test
//!   of "A's metric is lower than B's" gives p < 0.05, supported otherwise (inconclusive with
//!   fewer than two seeds in an arm).
//! - A claim is contradicted if any of its tests is, supported if all are, inconclusive
//!   otherwise; "no data" while one of its arms has no fresh cell.
//!
//! Beside the verdicts: both readings of "solved" ([`readings`](super::readings)) and the
//! verdicts the final-window reading changes, the post hoc claims, rliable's statistics
//! ([`rliable`](super::rliable)), the verdicts with each variant in its base arm's place, and
//! the follow-up rules. Every arm is read at the campaign's `episodes` (an arm may train
//! longer).

use std::path::PathBuf;

use serde::Serialize;

use crate::experiments::campaign::cell::{CampaignDirs, CellRecord, CellState};
use crate::experiments::campaign::readings::{Reading, at_horizon, first_pass_after};
use crate::experiments::campaign::rliable::{
    Estimate, improvement_estimate, iqm_estimate, performance_profile, profile_thresholds,
};
use crate::experiments::campaign::runner::{cpu_time, status};
use crate::experiments::campaign::spec::{Campaign, Claim, ClaimTest, EVAL_SEED, Metric};
use crate::experiments::plots::{curve_over_runs, learning_curve, return_distribution};
use crate::experiments::reference::{BenchmarkReference, benchmark_reference};
use crate::experiments::stats::{
    Z95, fisher_exact_greater, fisher_exact_less, mean_std, median, welch_t_test, wilson_interval,
};
use crate::plot::PlotError;
use crate::plot::{Labels, Series, display_name, line_chart_png_svg};
use crate::rl::env::EnvError;
use crate::rl::ik_policy::{DEFAULT_C1, DEFAULT_C2, IkPolicy, run_benchmark};
use crate::rl::train::{TrainError, write_atomic};

/// The significance level of every test.
pub const ALPHA: f64 = 0.05;

/// Errors of writing a report.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// An environment could not be made (for the benchmark reference).
    #[error(transparent)]
    Env(#[from] EnvError),
    /// The IK benchmark reference could not be computed.
    #[error(transparent)]
    Reference(#[from] crate::experiments::reference::ReferenceError),
    /// Reading a cell's files failed.
    #[error(transparent)]
    Train(#[from] TrainError),
    /// A figure could not be drawn.
    #[error(transparent)]
    Plot(#[from] PlotError),
    /// Writing a report file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    #[error(
        "{path} counts {before} fresh cells and this report would count {now}: the cells \
         here look stale or missing (another build or machine?); nothing written. \
         `qsac campaign status` says why; --force replaces the report anyway"
    )]
    /// The report would count fewer fresh cells than the one on disk (see `--force`).
    WouldLoseCells {
        /// The existing `claims.json`.
        path: PathBuf,
        /// Fresh cells it counts.
        before: usize,
        /// Fresh cells found now.
        now: usize,
    },
}

/// A verdict on a test or a claim.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// The rule decides for the claim (see the module docs for each rule).
    Supported,
    /// The rule decides against the claim.
    Contradicted,
    /// The rule decides neither way (too few cells, or an interval across the line).
    Inconclusive,
    /// An arm the rule needs has no fresh finished cell.
    NoData,
}

impl Verdict {
    /// The verdict as written in the report ("supported", "no data", ...).
    pub fn word(self) -> &'static str {
        match self {
            Verdict::Supported => "supported",
            Verdict::Contradicted => "contradicted",
            Verdict::Inconclusive => "inconclusive",
            Verdict::NoData => "no data",
        }
    }

    /// The conjunction of a claim's tests (see the module docs).
    pub fn all(tests: &[Verdict]) -> Verdict {
        if tests.contains(&Verdict::NoData) {
            Verdict::NoData
        } else if tests.contains(&Verdict::Contradicted) {
            Verdict::Contradicted
        } else if tests.iter().all(|v| *v == Verdict::Supported) {
            Verdict::Supported
        } else {
            Verdict::Inconclusive
        }
    }
}

/// One arm's statistics over its fresh cells.
#[derive(Clone, Debug, Serialize)]
pub struct ArmStats {
    /// Name of the arm.
    pub arm: String,
    /// The arm's description from the campaign file.
    pub description: String,
    /// Trainable scalars of actor and critics (`None` without a cell).
    pub num_params: Option<usize>,
    /// Fresh finished cells, and the declared seeds.
    pub n: usize,
    /// Seeds the campaign declares for the arm.
    pub seeds_declared: usize,
    /// Cells finished under other numerics or config (not counted).
    pub stale: usize,
    /// Cells that fail their checksums (not counted).
    pub corrupt: usize,
    /// Fresh cells that solved (first-window reading).
    pub solved: usize,
    /// Wilson 95% interval of the solved fraction.
    pub solved_wilson95: (f64, f64),
    /// Fresh cells that solved with the mean within `[mu - sigma, mu]`.
    pub solved_strict: usize,
    /// Median episode at which the solved cells solved.
    pub median_solved_episode: Option<f64>,
    /// Across seeds: mean and sample std of the last-1000 mean return.
    pub final_mean_return: (f64, f64),
    /// Failed episodes among every cell's last 1000, as a fraction.
    pub final_failure_rate: f64,
    /// Across seeds: mean and sample std of the final policy's evaluation mean return.
    pub eval_mean_return: (f64, f64),
    /// Median CPU seconds of a cell.
    pub median_cell_cpu_s: Option<f64>,
    /// Cells whose final window (the last 1000 of the verdict horizon) passes the test.
    pub solved_final_window: usize,
    /// Episodes a cell of this arm trains (more than the verdict horizon for some arms).
    pub episodes: usize,
    /// Per seed, for an arm trained past the verdict horizon: the first episode after it at
    /// which the test passes.
    pub first_pass_after_horizon: Vec<(u64, Option<usize>)>,
    /// Interquartile mean over seeds of the last-1000 mean return, 95% bootstrap interval.
    pub final_mean_iqm: Option<Estimate>,
    /// The campaign this arm's cells are borrowed from.
    pub borrowed_from: Option<String>,
    /// The seeds of the counted cells.
    pub seeds: Vec<u64>,
    /// Counted cells per numerics generation ("current", or the accepted earlier one).
    pub generations: Vec<(String, usize)>,
    /// Counted cells per CPU that ran them (model and vector extension): provenance only.
    pub cpus: Vec<(String, usize)>,
}

/// `(label, count)` of `labels` in first-seen order.
fn tally(labels: impl Iterator<Item = String>) -> Vec<(String, usize)> {
    let mut out: Vec<(String, usize)> = Vec::new();
    for l in labels {
        match out.iter_mut().find(|(k, _)| *k == l) {
            Some((_, n)) => *n += 1,
            None => out.push((l, 1)),
        }
    }
    out
}

/// One test's outcome.
#[derive(Clone, Debug, Serialize)]
pub struct TestOutcome {
    /// The test, as declared.
    pub test: ClaimTest,
    /// Its verdict.
    pub verdict: Verdict,
    /// What the rule computed, in words and numbers.
    pub detail: String,
}

/// One claim's outcome.
#[derive(Clone, Debug, Serialize)]
pub struct ClaimOutcome {
    /// The claim's id (`C1`, ...).
    pub id: String,
    /// The claim in words.
    pub statement: String,
    /// The conjunction of its tests' verdicts ([`Verdict::all`]).
    pub verdict: Verdict,
    /// Each test's outcome.
    pub tests: Vec<TestOutcome>,
    /// Figures drawn for it, relative to the report's directory.
    pub figures: Vec<String>,
}

/// The whole report (`claims.json`).
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    /// Name of the campaign.
    pub campaign: String,
    /// The campaign's description.
    pub description: String,
    /// The verdict horizon: episodes per cell the rules read.
    pub episodes: usize,
    /// Fewer fresh cells than declared in some arm.
    pub partial: bool,
    /// Fresh finished cells over all arms.
    pub cells_done: usize,
    /// Cells the campaign declares.
    pub cells_declared: usize,
    /// The IK benchmark's `mu` and `sigma` of the solved test.
    pub reference: BenchmarkReference,
    /// The decision rules in words (the module docs' summary).
    pub rules: &'static str,
    /// One entry per arm, in the campaign's order.
    pub arms: Vec<ArmStats>,
    /// The declared claims' outcomes.
    pub claims: Vec<ClaimOutcome>,
    /// Claims added after the runs, judged by the same rules, never mixed with `claims`.
    pub post_hoc: Vec<ClaimOutcome>,
    /// The claims (declared and post hoc) whose verdict the final-window reading of
    /// "solved" changes: `(id, first-window verdict, final-window verdict)`.
    pub final_window_changes: Vec<(String, Verdict, Verdict)>,
    /// Per variant arm (an arm with a `base`), each declared claim's verdict with the
    /// variant in its base arm's place (`None` where the claim does not name the base).
    pub depends_on: Vec<DependsOn>,
    /// Each arm with a declared classical counterpart: P(its run beats the counterpart's).
    pub improvement: Vec<Improvement>,
    /// Where each follow-up rule stands.
    pub follow_ups: Vec<FollowUpOutcome>,
    /// The performance profile figure, if any arm has a cell.
    pub profile_figure: Option<String>,
}

/// One row of the "what the verdicts depend on" table.
#[derive(Clone, Debug, Serialize)]
pub struct DependsOn {
    /// The variant arm.
    pub variant: String,
    /// Its base arm.
    pub base: String,
    /// `(claim id, verdict with the variant in the base's place)`.
    pub verdicts: Vec<(String, Option<Verdict>)>,
}

/// The probability of improvement of `arm` over `counterpart` on the last-1000 mean return.
#[derive(Clone, Debug, Serialize)]
pub struct Improvement {
    /// The arm.
    pub arm: String,
    /// Its classical counterpart.
    pub counterpart: String,
    /// P(improvement) with its 95% bootstrap interval (`None` without cells).
    pub estimate: Option<Estimate>,
}

/// Where a follow-up rule stands.
#[derive(Clone, Debug, Serialize)]
pub struct FollowUpOutcome {
    /// The rule's id.
    pub id: String,
    /// The rule in words.
    pub rule: String,
    /// The watched arms the rule now triggers.
    pub triggered: Vec<String>,
    /// One line per watched arm.
    pub lines: Vec<String>,
}

/// The verdict rules as the report prints them.
pub const RULES: &str = "solves A: supported when the 95% Wilson interval of A's solve rate \
lies above 1/2, contradicted when it lies below 1/2, inconclusive otherwise. does_not_solve A: \
the mirror image. solves_more_often A than B: supported when the one-sided Fisher exact test \
(A's solve rate greater than B's) gives p < 0.05, contradicted when the opposite one-sided test \
gives p < 0.05, inconclusive otherwise. similar A B (metric, margin): Welch's two-sided t-test \
on one value per seed; supported when p >= 0.05 and |mean difference| <= margin, contradicted \
when p < 0.05 and |mean difference| > margin, inconclusive otherwise or with fewer than two \
seeds; the margin defaults to the deterministic benchmark's sigma. A claim is contradicted if \
any test is, supported if all are, inconclusive otherwise, and 'no data' while an arm it names \
has no fresh cell. Solved means the paper's test as the cells compute it: the first 1000-episode \
window, ending at any episode up to 5000 (\"both criteria have to be satisfied before 5000 \
episodes are reached\"), whose mean return is >= mu - sigma of the deterministic benchmark with \
at most 1% of its episodes failed. The final-window reading asks the same of episodes 4001-5000 \
only; the report shows both and which verdicts the second changes. An arm trained past 5000 \
episodes is judged on its first 5000.";

fn metric_value(rec: &CellRecord, metric: Metric) -> f64 {
    let s = &rec.summary;
    match metric {
        Metric::CurveMean => s.mean_return_all,
        Metric::FinalMean => s.last1000_mean_return,
        Metric::FinalStd => s.last1000_std_return,
        Metric::EvalMean => s.eval.mean,
        Metric::EvalStd => s.eval.std,
    }
}

fn fmt_interval((lo, hi): (f64, f64)) -> String {
    format!("[{lo:.2}, {hi:.2}]")
}

/// The verdict of one test on the arms' fresh cells (see the module docs for the rules).
pub fn judge(test: &ClaimTest, cells: &dyn Fn(&str) -> Vec<CellRecord>, sigma: f64) -> TestOutcome {
    let solved = |recs: &[CellRecord]| {
        recs.iter()
            .filter(|r| r.summary.solved_at.is_some())
            .count()
    };
    let out = |verdict, detail: String| TestOutcome {
        test: test.clone(),
        verdict,
        detail,
    };
    let empty = |arms: &[&str]| -> Option<TestOutcome> {
        let missing: Vec<&str> = arms
            .iter()
            .copied()
            .filter(|a| cells(a).is_empty())
            .collect();
        (!missing.is_empty()).then(|| {
            out(
                Verdict::NoData,
                format!("no finished cell of {}", missing.join(", ")),
            )
        })
    };
    if let Some(o) = empty(&test.arms()) {
        return o;
    }
    match test {
        ClaimTest::Solves { arm } | ClaimTest::DoesNotSolve { arm } => {
            let recs = cells(arm);
            let (k, n) = (solved(&recs), recs.len());
            let (lo, hi) = wilson_interval(k, n, Z95);
            let above = lo > 0.5;
            let below = hi < 0.5;
            let want_solves = matches!(test, ClaimTest::Solves { .. });
            let verdict = match (above, below, want_solves) {
                (true, _, true) | (_, true, false) => Verdict::Supported,
                (_, true, true) | (true, _, false) => Verdict::Contradicted,
                _ => Verdict::Inconclusive,
            };
            out(
                verdict,
                format!(
                    "{arm} solved {k}/{n}, 95% Wilson interval {}",
                    fmt_interval((lo, hi))
                ),
            )
        }
        ClaimTest::SolvesMoreOften { arm, than } => {
            let (a, b) = (cells(arm), cells(than));
            let (ka, na, kb, nb) = (solved(&a), a.len(), solved(&b), b.len());
            let p_greater = fisher_exact_greater(ka, na, kb, nb);
            let p_less = fisher_exact_less(ka, na, kb, nb);
            let verdict = if p_greater < ALPHA {
                Verdict::Supported
            } else if p_less < ALPHA {
                Verdict::Contradicted
            } else {
                Verdict::Inconclusive
            };
            out(
                verdict,
                format!(
                    "{arm} solved {ka}/{na}, {than} {kb}/{nb}; one-sided Fisher exact p = \
                     {p_greater:.4} ({arm} more often), {p_less:.4} ({than} more often)"
                ),
            )
        }
        ClaimTest::NotLower { arm, than, metric } => {
            let a: Vec<f64> = cells(arm)
                .iter()
                .map(|r| metric_value(r, *metric))
                .collect();
            let b: Vec<f64> = cells(than)
                .iter()
                .map(|r| metric_value(r, *metric))
                .collect();
            let (ma, sa) = mean_std(&a);
            let (mb, sb) = mean_std(&b);
            let head = format!(
                "{}: {arm} {ma:.2} ± {sa:.2} (n = {}), {than} {mb:.2} ± {sb:.2} (n = {})",
                metric.describe(),
                a.len(),
                b.len()
            );
            match welch_t_test(&a, &b) {
                None => out(
                    Verdict::Inconclusive,
                    format!("{head}; fewer than two seeds in an arm"),
                ),
                Some(w) => {
                    let p_lower = one_sided_lower(w.t, w.df);
                    let verdict = if p_lower < ALPHA {
                        Verdict::Contradicted
                    } else {
                        Verdict::Supported
                    };
                    out(
                        verdict,
                        format!(
                            "{head}; one-sided Welch test of {arm} lower: t = {:.2}, df = {:.1}, \
                             p = {p_lower:.4}",
                            w.t, w.df
                        ),
                    )
                }
            }
        }
        ClaimTest::Similar {
            arms,
            metric,
            margin,
        } => {
            let margin = margin.unwrap_or(sigma);
            let a: Vec<f64> = cells(&arms[0])
                .iter()
                .map(|r| metric_value(r, *metric))
                .collect();
            let b: Vec<f64> = cells(&arms[1])
                .iter()
                .map(|r| metric_value(r, *metric))
                .collect();
            let (ma, sa) = mean_std(&a);
            let (mb, sb) = mean_std(&b);
            let head = format!(
                "{}: {} {ma:.2} ± {sa:.2} (n = {}), {} {mb:.2} ± {sb:.2} (n = {}); margin {margin:.2}",
                metric.describe(),
                arms[0],
                a.len(),
                arms[1],
                b.len()
            );
            match welch_t_test(&a, &b) {
                None => out(
                    Verdict::Inconclusive,
                    format!("{head}; fewer than two seeds in an arm"),
                ),
                Some(w) => {
                    let close = w.mean_diff.abs() <= margin;
                    let differ = w.p_two_sided < ALPHA;
                    let verdict = match (differ, close) {
                        (false, true) => Verdict::Supported,
                        (true, false) => Verdict::Contradicted,
                        _ => Verdict::Inconclusive,
                    };
                    out(
                        verdict,
                        format!(
                            "{head}; difference {:.2}, Welch t = {:.2}, df = {:.1}, p = {:.4}",
                            w.mean_diff, w.t, w.df, w.p_two_sided
                        ),
                    )
                }
            }
        }
    }
}

/// `P(T_df <= t)`: the one-sided p-value of "the first sample's mean is lower". Both samples
/// constant (`df` undefined): 0 when the first is lower, 1 otherwise.
fn one_sided_lower(t: f64, df: f64) -> f64 {
    use statrs::distribution::{ContinuousCDF, StudentsT};
    if df.is_nan() {
        return if t < 0.0 { 0.0 } else { 1.0 };
    }
    match StudentsT::new(0.0, 1.0, df) {
        Ok(d) if !t.is_nan() => d.cdf(t).clamp(0.0, 1.0),
        _ => f64::NAN,
    }
}

/// `actor + 4 x critic` (the paper's count), from building the networks.
fn total_params(config: &crate::rl::train::RunConfig) -> Option<usize> {
    use qsac_autodiff::nn::Module;
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
    let actor = config.actor.build::<f32>(&mut rng).ok()?;
    let critic = config.critic.build::<f32>(&mut rng).ok()?;
    Some(actor.num_params() + 4 * critic.num_params())
}

fn arm_stats(
    campaign: &Campaign,
    a: usize,
    cells: &ArmCells,
    stale: usize,
    corrupt: usize,
    print: &str,
) -> ArmStats {
    let arm = &campaign.arms[a];
    let fresh = &cells.first[a];
    // An accepted earlier generation is the lender's to accept, for a borrowed arm.
    let (owner, owner_arm) = match &arm.lender {
        Some(l) => (&*l.campaign, l.arm),
        None => (campaign, a),
    };
    let generation = |r: &CellRecord| match owner.accepted(owner_arm, &r.summary.fingerprint) {
        Some(acc) if r.summary.fingerprint != print => format!(
            "earlier numerics {} (replayed by {} on {})",
            acc.fingerprint, acc.commit, acc.cpu
        ),
        _ => "current".to_string(),
    };
    let cpu_of = |r: &CellRecord| {
        let isa = if r.summary.cpu_isa.is_empty() {
            "ISA not recorded"
        } else {
            &r.summary.cpu_isa
        };
        format!("{} ({isa})", r.summary.cpu_model)
    };
    let k = fresh
        .iter()
        .filter(|r| r.summary.solved_at.is_some())
        .count();
    let solved_eps: Vec<f64> = fresh
        .iter()
        .filter_map(|r| r.summary.solved_at.map(|e| e as f64))
        .collect();
    let finals: Vec<f64> = fresh
        .iter()
        .map(|r| r.summary.last1000_mean_return)
        .collect();
    let evals: Vec<f64> = fresh.iter().map(|r| r.summary.eval.mean).collect();
    let window: usize = fresh.iter().map(|r| r.summary.episodes.min(1000)).sum();
    let failed: usize = fresh.iter().map(|r| r.summary.last1000_failed).sum();
    let cpu: Vec<f64> = fresh.iter().map(|r| r.summary.cpu_s).collect();
    ArmStats {
        arm: arm.name.clone(),
        description: arm.description.clone(),
        num_params: fresh
            .first()
            .map(|r| r.summary.num_params)
            .or_else(|| total_params(&arm.config)),
        n: fresh.len(),
        seeds_declared: arm.seeds.len(),
        stale,
        corrupt,
        solved: k,
        solved_wilson95: wilson_interval(k, fresh.len(), Z95),
        solved_strict: fresh
            .iter()
            .filter(|r| r.summary.solved_at_strict.is_some())
            .count(),
        median_solved_episode: median(&solved_eps),
        final_mean_return: mean_std(&finals),
        final_failure_rate: failed as f64 / window.max(1) as f64,
        eval_mean_return: mean_std(&evals),
        median_cell_cpu_s: median(&cpu),
        solved_final_window: cells.last[a]
            .iter()
            .filter(|r| r.summary.solved_at.is_some())
            .count(),
        episodes: arm.episodes,
        first_pass_after_horizon: if arm.episodes > campaign.episodes {
            cells.raw[a]
                .iter()
                .map(|r| (r.summary.seed, first_pass_after(r, campaign.episodes)))
                .collect()
        } else {
            Vec::new()
        },
        final_mean_iqm: iqm_estimate(&finals),
        borrowed_from: arm.lender.as_ref().map(|l| l.campaign.name.clone()),
        seeds: fresh.iter().map(|r| r.summary.seed).collect(),
        generations: tally(fresh.iter().map(generation)),
        cpus: tally(fresh.iter().map(cpu_of)),
    }
}

/// Per arm, the fresh cells read three ways: as recorded (`raw`), at the verdict horizon with
/// the first-window reading of "solved" (`first`, what the verdicts use) and with the
/// final-window reading (`last`).
struct ArmCells {
    raw: Vec<Vec<CellRecord>>,
    first: Vec<Vec<CellRecord>>,
    last: Vec<Vec<CellRecord>>,
}

impl ArmCells {
    fn new(campaign: &Campaign, raw: Vec<Vec<CellRecord>>) -> Self {
        let read = |reading| {
            raw.iter()
                .map(|recs| {
                    recs.iter()
                        .map(|r| at_horizon(r, campaign.episodes, reading))
                        .collect()
                })
                .collect()
        };
        Self {
            first: read(Reading::FirstWindow),
            last: read(Reading::FinalWindow),
            raw,
        }
    }
}

fn by_name<'a>(
    campaign: &'a Campaign,
    cells: &'a [Vec<CellRecord>],
) -> impl Fn(&str) -> Vec<CellRecord> + 'a {
    move |name: &str| {
        campaign
            .arm_index(name)
            .map(|a| cells[a].clone())
            .unwrap_or_default()
    }
}

/// Judges every claim of `claims` (no figures yet).
fn judge_claims(
    claims: &[Claim],
    cells: &dyn Fn(&str) -> Vec<CellRecord>,
    sigma: f64,
) -> Vec<ClaimOutcome> {
    claims
        .iter()
        .map(|claim| {
            let tests: Vec<TestOutcome> =
                claim.tests.iter().map(|t| judge(t, cells, sigma)).collect();
            ClaimOutcome {
                id: claim.id.clone(),
                statement: claim.statement.clone(),
                verdict: Verdict::all(&tests.iter().map(|t| t.verdict).collect::<Vec<_>>()),
                tests,
                figures: Vec::new(),
            }
        })
        .collect()
}

/// Per variant (an arm with a `base`), every declared claim that names the base and no
/// variant, judged with the variant in the base's place.
pub fn depends_on(
    campaign: &Campaign,
    cells: &dyn Fn(&str) -> Vec<CellRecord>,
    sigma: f64,
) -> Vec<DependsOn> {
    campaign
        .arms
        .iter()
        .filter_map(|arm| {
            let base = arm.base.as_deref()?;
            let verdicts = campaign
                .claims
                .iter()
                .map(|c| {
                    let names: Vec<&str> = c.tests.iter().flat_map(|t| t.arms()).collect();
                    // A claim that names a variant (S1, C6) compares variants with their
                    // bases already: substituting into it would compare two variants.
                    let names_a_variant = names.iter().any(|n| {
                        campaign
                            .arm_index(n)
                            .is_some_and(|i| campaign.arms[i].base.is_some())
                    });
                    let applies = names.contains(&base) && !names_a_variant;
                    let v = applies.then(|| {
                        let tests: Vec<Verdict> = c
                            .tests
                            .iter()
                            .map(|t| judge(&t.substituted(base, &arm.name), cells, sigma).verdict)
                            .collect();
                        Verdict::all(&tests)
                    });
                    (c.id.clone(), v)
                })
                .collect();
            Some(DependsOn {
                variant: arm.name.clone(),
                base: base.to_string(),
                verdicts,
            })
        })
        .collect()
}

/// Where each follow-up rule stands on the fresh cells (`cells`: at the verdict horizon).
pub fn follow_up_outcomes(
    campaign: &Campaign,
    cells: &dyn Fn(&str) -> Vec<CellRecord>,
) -> Vec<FollowUpOutcome> {
    campaign
        .follow_ups
        .iter()
        .map(|f| {
            let mut triggered = Vec::new();
            let lines = f
                .arms
                .iter()
                .map(|name| {
                    let recs = cells(name);
                    let declared = campaign
                        .arm_index(name)
                        .map_or(0, |a| campaign.arms[a].seeds.len());
                    let k = recs
                        .iter()
                        .filter(|r| r.summary.solved_at.is_some())
                        .count();
                    let open = declared.saturating_sub(recs.len());
                    let head = format!(
                        "{name}: solved {k} of {} finished ({declared} declared)",
                        recs.len()
                    );
                    if k >= f.min_solved {
                        triggered.push(name.clone());
                        let seeds: Vec<String> =
                            f.add_seeds.iter().map(|s| s.to_string()).collect();
                        let mut what = Vec::new();
                        if !seeds.is_empty() {
                            what.push(format!("seeds {} of {name}", seeds.join(", ")));
                        }
                        if !f.also.is_empty() {
                            what.push(f.also.clone());
                        }
                        format!("{head}: **triggered**: {}", what.join("; "))
                    } else if k + open < f.min_solved {
                        format!("{head}: not triggered (at most {} can solve)", k + open)
                    } else {
                        format!("{head}: not yet decided (needs {})", f.min_solved)
                    }
                })
                .collect();
            FollowUpOutcome {
                id: f.id.clone(),
                rule: f.rule.clone(),
                triggered,
                lines,
            }
        })
        .collect()
}

/// The fresh cells a committed `claims.json` counted, if there is one that reads.
fn committed_cells_done(path: &std::path::Path) -> Option<usize> {
    let text = std::fs::read(path).ok()?;
    let v: serde_json::Value = serde_json::from_slice(&text).ok()?;
    v.get("cells_done")?.as_u64().map(|n| n as usize)
}

/// Builds the report from the cells on disk and writes `README.md`, `claims.json` and the
/// figures into `dirs.results`. A report there that counted more fresh cells than this one
/// would is kept, unless `force` (its cells look stale here: another build, another machine).
pub fn write_report(
    campaign: &Campaign,
    dirs: &CampaignDirs,
    prints: &[String],
    force: bool,
) -> Result<Report, ReportError> {
    let (_, states) = status(campaign, dirs, prints);
    let mut fresh: Vec<Vec<CellRecord>> = vec![Vec::new(); campaign.arms.len()];
    let mut stale = vec![0; campaign.arms.len()];
    let mut corrupt = vec![0; campaign.arms.len()];
    for (cell, s) in states {
        match s {
            CellState::Done(r) => fresh[cell.arm].push(*r),
            CellState::Stale(..) => stale[cell.arm] += 1,
            CellState::Corrupt(_) => corrupt[cell.arm] += 1,
            _ => {}
        }
    }
    let cells_done: usize = fresh.iter().map(Vec::len).sum();
    let claims_path = dirs.results.join("claims.json");
    if let Some(before) = committed_cells_done(&claims_path).filter(|b| *b > cells_done)
        && !force
    {
        return Err(ReportError::WouldLoseCells {
            path: claims_path,
            before,
            now: cells_done,
        });
    }
    let cells = ArmCells::new(campaign, fresh);
    let env = &campaign.arms[0].config.env;
    let reference = match cells.raw.iter().flatten().next() {
        Some(r) => r.summary.reference.clone(),
        None => benchmark_reference(env, campaign.reference_episodes)?,
    };
    let arms: Vec<ArmStats> = (0..campaign.arms.len())
        .map(|a| arm_stats(campaign, a, &cells, stale[a], corrupt[a], &prints[a]))
        .collect();
    let first = by_name(campaign, &cells.first);
    let last = by_name(campaign, &cells.last);
    let figures = dirs.results.join("figures");
    std::fs::create_dir_all(&figures).map_err(|source| ReportError::Io {
        path: figures.clone(),
        source,
    })?;
    let mut claims = judge_claims(&campaign.claims, &first, reference.sigma);
    for (claim, outcome) in campaign.claims.iter().zip(&mut claims) {
        outcome.figures = claim_figures(campaign, claim, &first, &figures, &reference)?;
    }
    let post_hoc = judge_claims(&campaign.post_hoc, &first, reference.sigma);
    let final_window_changes = judge_claims(&campaign.claims, &last, reference.sigma)
        .into_iter()
        .chain(judge_claims(&campaign.post_hoc, &last, reference.sigma))
        .zip(claims.iter().chain(&post_hoc))
        .filter(|(l, f)| l.verdict != f.verdict)
        .map(|(l, f)| (f.id.clone(), f.verdict, l.verdict))
        .collect();
    let improvement = campaign
        .arms
        .iter()
        .filter_map(|arm| {
            let counterpart = arm.counterpart.clone()?;
            let score = |name: &str| -> Vec<f64> {
                first(name)
                    .iter()
                    .map(|r| r.summary.last1000_mean_return)
                    .collect()
            };
            Some(Improvement {
                arm: arm.name.clone(),
                estimate: improvement_estimate(&score(&arm.name), &score(&counterpart)),
                counterpart,
            })
        })
        .collect();
    let profile_figure = profile_figure(campaign, &cells.first, &figures, &reference)?;
    let report = Report {
        campaign: campaign.name.clone(),
        description: campaign.description.clone(),
        episodes: campaign.episodes,
        partial: arms.iter().any(|a| a.n < a.seeds_declared),
        cells_done,
        cells_declared: campaign.cells_declared(),
        rules: RULES,
        depends_on: depends_on(campaign, &first, reference.sigma),
        follow_ups: follow_up_outcomes(campaign, &first),
        reference,
        arms,
        claims,
        post_hoc,
        final_window_changes,
        improvement,
        profile_figure,
    };
    let json = serde_json::to_string_pretty(&report).expect("serialisable");
    write_atomic(&claims_path, json.as_bytes())?;
    write_atomic(
        &dirs.results.join("README.md"),
        markdown(campaign, &report).as_bytes(),
    )?;
    Ok(report)
}

/// A claim's learning curves and return distributions (the paper's figures), over the arms it
/// names that have cells.
fn claim_figures(
    campaign: &Campaign,
    claim: &Claim,
    cells: &dyn Fn(&str) -> Vec<CellRecord>,
    figures: &std::path::Path,
    reference: &BenchmarkReference,
) -> Result<Vec<String>, ReportError> {
    let mut names: Vec<&str> = Vec::new();
    for t in &claim.tests {
        for a in t.arms() {
            if !names.contains(&a) {
                names.push(a);
            }
        }
    }
    let with_data: Vec<&str> = names
        .iter()
        .copied()
        .filter(|a| !cells(a).is_empty())
        .collect();
    if with_data.is_empty() {
        return Ok(Vec::new());
    }
    let curves: Vec<_> = with_data
        .iter()
        .map(|a| {
            let recs = cells(a);
            let returns: Vec<Vec<f64>> = recs.iter().map(|r| r.returns.clone()).collect();
            curve_over_runs(
                &format!("{} (n = {})", display_name(a), recs.len()),
                &returns,
                20,
            )
        })
        .collect();
    let stem = figures.join(format!("{}_curves", claim.id));
    learning_curve(
        &stem,
        &format!("{}: learning curves, mean and one std over seeds", claim.id),
        &curves,
        reference.mu,
        reference.sigma,
    )?;
    // The benchmark's own returns on the evaluation episodes, for the distributions.
    let env = &campaign.arms[0].config.env;
    let policy = IkPolicy::new(env, DEFAULT_C1, DEFAULT_C2)?;
    let bench = run_benchmark(env, &policy, campaign.eval_episodes, EVAL_SEED, &|_| {})?;
    let bench_returns: Vec<f64> = bench.episodes.iter().map(|e| e.ret).collect();
    let pooled: Vec<(String, Vec<f64>)> = with_data
        .iter()
        .map(|a| {
            let recs = cells(a);
            (
                format!("{} (n = {})", display_name(a), recs.len()),
                recs.iter().flat_map(|r| r.eval_returns.clone()).collect(),
            )
        })
        .collect();
    let mut sets: Vec<(&str, &[f64])> = vec![("deterministic benchmark", &bench_returns)];
    sets.extend(pooled.iter().map(|(l, v)| (l.as_str(), v.as_slice())));
    let path = figures.join(format!("{}_returns.png", claim.id));
    return_distribution(
        &path,
        &format!(
            "{}: final deterministic policies, {} episodes per seed",
            claim.id, campaign.eval_episodes
        ),
        &sets,
        40,
    )?;
    Ok(vec![
        format!("figures/{}_curves.png", claim.id),
        format!("figures/{}_returns.png", claim.id),
    ])
}

/// The performance profile (rliable): per arm, the fraction of its runs whose last-1000 mean
/// return exceeds tau, over tau; with the solved threshold `mu - sigma` as a vertical line.
fn profile_figure(
    campaign: &Campaign,
    cells: &[Vec<CellRecord>],
    figures: &std::path::Path,
    reference: &BenchmarkReference,
) -> Result<Option<String>, ReportError> {
    let scores: Vec<(String, Vec<f64>)> = campaign
        .arms
        .iter()
        .zip(cells)
        .filter(|(_, recs)| !recs.is_empty())
        .map(|(arm, recs)| {
            (
                format!("{} (n = {})", display_name(&arm.name), recs.len()),
                recs.iter()
                    .map(|r| r.summary.last1000_mean_return)
                    .collect(),
            )
        })
        .collect();
    let mut all: Vec<f64> = scores.iter().flat_map(|(_, s)| s.clone()).collect();
    all.push(reference.mu - reference.sigma);
    let taus = profile_thresholds(&all, 400);
    if scores.is_empty() || taus.is_empty() {
        return Ok(None);
    }
    let profiles: Vec<Vec<f64>> = scores
        .iter()
        .map(|(_, s)| performance_profile(s, &taus))
        .collect();
    let threshold_x = [reference.mu - reference.sigma; 2];
    let threshold_y = [0.0, 1.0];
    let mut series: Vec<Series> = scores
        .iter()
        .zip(&profiles)
        .map(|((label, _), y)| Series {
            label,
            x: &taus,
            y,
            band: None,
        })
        .collect();
    series.push(Series {
        label: "solved threshold, benchmark μ − σ",
        x: &threshold_x,
        y: &threshold_y,
        band: None,
    });
    let labels = Labels {
        title: "Performance profiles: runs whose last-1000 mean return exceeds τ",
        x: "τ (last-1000 mean return)",
        y: "fraction of runs",
    };
    line_chart_png_svg(&figures.join("performance_profile"), &labels, &series)?;
    Ok(Some("figures/performance_profile.png".into()))
}

fn opt<T: std::fmt::Display>(v: Option<T>) -> String {
    v.map_or("-".to_string(), |v| v.to_string())
}

/// The rows of a claims table.
fn claims_rows(claims: &[ClaimOutcome]) -> String {
    let mut s = String::new();
    for c in claims {
        let evidence: Vec<String> = c
            .tests
            .iter()
            .map(|t| format!("{}: {}", t.verdict.word(), t.detail))
            .collect();
        s += &format!(
            "| {} | {} | **{}** | {} |\n",
            c.id,
            c.statement,
            c.verdict.word(),
            evidence.join("<br>")
        );
    }
    s
}

fn fmt_estimate(e: &Option<Estimate>, digits: usize) -> String {
    match e {
        Some(e) => format!("{:.d$} [{:.d$}, {:.d$}]", e.value, e.lo, e.hi, d = digits),
        None => "-".into(),
    }
}

/// rliable's statistics: the IQM per arm, the probability of improvement, the profile.
fn rliable_section(r: &Report) -> String {
    let mut s = format!(
        "## RL reporting conventions (rliable)\n\nAfter Agarwal et al. (NeurIPS 2021), on one \
         score per run, its last-1000 mean return (over the first {} episodes). The \
         interquartile mean (IQM) is the mean of the middle half of the runs' scores (nothing is \
         cut below 4 runs); its interval is the 95% percentile interval of {} stratified \
         bootstrap resamples (each arm's runs resampled on their own, seed {}).\n\n\
         | arm | n | IQM of last-1000 mean return [95% CI] |\n| --- | ---: | --- |\n",
        r.episodes,
        crate::experiments::campaign::rliable::RESAMPLES,
        crate::experiments::campaign::rliable::BOOTSTRAP_SEED
    );
    for a in &r.arms {
        s += &format!(
            "| {} | {} | {} |\n",
            a.arm,
            a.n,
            fmt_estimate(&a.final_mean_iqm, 2)
        );
    }
    if !r.improvement.is_empty() {
        s += "\nProbability of improvement: P(a run of the arm has a higher last-1000 mean \
              return than a run of its classical counterpart), ties counting one half, with its \
              95% stratified-bootstrap interval; 0.5 is no difference.\n\n\
              | arm | classical counterpart | P(improvement) [95% CI] |\n| --- | --- | --- |\n";
        for i in &r.improvement {
            s += &format!(
                "| {} | {} | {} |\n",
                i.arm,
                i.counterpart,
                fmt_estimate(&i.estimate, 3)
            );
        }
    }
    if let Some(f) = &r.profile_figure {
        s += &format!(
            "\nPerformance profiles: the fraction of each arm's runs whose last-1000 mean \
             return exceeds tau, over tau ([SVG]({})).\n\n![performance profiles]({f})\n",
            f.replace(".png", ".svg")
        );
    }
    s.push('\n');
    s
}

/// "What the verdicts depend on": per variant, each claim with the variant in its base's
/// place.
fn depends_on_section(r: &Report) -> String {
    if r.depends_on.is_empty() {
        return String::new();
    }
    let ids: Vec<&str> = r.claims.iter().map(|c| c.id.as_str()).collect();
    let mut s = "## What the verdicts depend on\n\nEach declared claim judged again with a \
                 variant arm in its base arm's place (same rules, same seeds); \"-\" where the \
                 claim does not name the variant's base, or names a variant itself.\n\n"
        .to_string();
    s += &format!("| arm | in place of | {} |\n", ids.join(" | "));
    s += &format!("| --- | --- |{}\n", " --- |".repeat(ids.len()));
    let declared: Vec<String> = r
        .claims
        .iter()
        .map(|c| format!("**{}**", c.verdict.word()))
        .collect();
    s += &format!("| as declared | | {} |\n", declared.join(" | "));
    for d in &r.depends_on {
        let cells: Vec<String> = d
            .verdicts
            .iter()
            .map(|(_, v)| v.map_or("-".to_string(), |v| v.word().to_string()))
            .collect();
        s += &format!("| {} | {} | {} |\n", d.variant, d.base, cells.join(" | "));
    }
    s.push('\n');
    s
}

/// The report as Markdown.
pub fn markdown(campaign: &Campaign, r: &Report) -> String {
    let mut s = format!("# Campaign `{}`\n\n{}\n\n", r.campaign, r.description);
    s += &format!(
        "{} of {} declared cells are finished under the current numerics{}; {} episodes per \
         cell. Made by `qsac campaign report {}` from the cell directories beside this file; \
         `qsac campaign status {}` shows what is still running.\n\n",
        r.cells_done,
        r.cells_declared,
        if r.partial {
            " (a **partial** campaign: n per arm below)"
        } else {
            ""
        },
        r.episodes,
        campaign.path.display(),
        campaign.path.display()
    );
    s += &format!(
        "Deterministic benchmark (solved test): mu = {:.3}, sigma = {:.3} over {} episodes.\n\n",
        r.reference.mu, r.reference.sigma, r.reference.episodes
    );
    s += "## Claims\n\n| claim | statement | verdict | evidence |\n| --- | --- | --- | --- |\n";
    s += &claims_rows(&r.claims);
    s += &format!("\nRules, fixed before the runs: {}\n\n", r.rules);
    if !r.post_hoc.is_empty() {
        s += "## Post hoc\n\nClaims added after the runs, judged by the same rules: they read \
              the paper's wording and never replace a declared verdict above. `not_lower A B`: \
              contradicted when the one-sided Welch test of \"A's metric is lower than B's\" \
              gives p < 0.05, supported otherwise (inconclusive with fewer than two seeds).\n\n\
              | claim (post hoc) | statement | verdict | evidence |\n| --- | --- | --- | --- |\n";
        s += &claims_rows(&r.post_hoc);
        s.push('\n');
    }
    s += "## Solved: both readings\n\nThe verdicts read \"solved\" as the cells compute it: \
          the **first passing window**, any 1000 consecutive episodes ending at or before \
          episode 5000 with a mean return >= mu - sigma and at most 1% failed. The **final \
          window** reads the same test on the last 1000 of those episodes only.\n\n\
          | arm | n | solved (first passing window) | solved (final window) |\n\
          | --- | ---: | ---: | ---: |\n";
    for a in &r.arms {
        s += &format!(
            "| {} | {} | {}/{} | {}/{} |\n",
            a.arm, a.n, a.solved, a.n, a.solved_final_window, a.n
        );
    }
    s += &if r.final_window_changes.is_empty() {
        "\nThe final-window reading changes no verdict.\n\n".to_string()
    } else {
        let changes: Vec<String> = r
            .final_window_changes
            .iter()
            .map(|(id, f, l)| format!("{id}: {} -> **{}**", f.word(), l.word()))
            .collect();
        format!(
            "\nThe final-window reading changes: {}.\n\n",
            changes.join("; ")
        )
    };
    let longer: Vec<&ArmStats> = r
        .arms
        .iter()
        .filter(|a| !a.first_pass_after_horizon.is_empty())
        .collect();
    if !longer.is_empty() {
        s += &format!(
            "## Past the verdict horizon\n\nArms trained past episode {}: the verdicts read \
             their first {} episodes; here, per seed, the first episode after that at which \
             the solved test passes.\n\n| arm | episodes | seed: first passing episode after \
             {} |\n| --- | ---: | --- |\n",
            r.episodes, r.episodes, r.episodes
        );
        for a in longer {
            let seeds: Vec<String> = a
                .first_pass_after_horizon
                .iter()
                .map(|(seed, e)| format!("{seed}: {}", opt(*e)))
                .collect();
            s += &format!("| {} | {} | {} |\n", a.arm, a.episodes, seeds.join(", "));
        }
        s.push('\n');
    }
    s += "## Arms\n\n| arm | parameters | n | solved | 95% Wilson | solved (strict) | median \
          solved episode | last-1000 mean return (mean ± std over seeds) | failed (last 1000) | \
          final policy mean return | median CPU per cell | stale | corrupt |\n";
    s += "| --- | ---: | ---: | ---: | --- | ---: | ---: | --- | ---: | --- | ---: | ---: | ---: |\n";
    for a in &r.arms {
        let pm = |(m, sd): (f64, f64)| {
            if a.n == 0 {
                "-".to_string()
            } else {
                format!("{m:.2} ± {sd:.2}")
            }
        };
        let name = match &a.borrowed_from {
            Some(c) => format!("{} (from `{c}`)", a.arm),
            None => a.arm.clone(),
        };
        s += &format!(
            "| {} | {} | {}/{} | {} | {} | {} | {} | {} | {:.2}% | {} | {} | {} | {} |\n",
            name,
            opt(a.num_params),
            a.n,
            a.seeds_declared,
            a.solved,
            fmt_interval(a.solved_wilson95),
            a.solved_strict,
            opt(a.median_solved_episode),
            pm(a.final_mean_return),
            100.0 * a.final_failure_rate,
            pm(a.eval_mean_return),
            a.median_cell_cpu_s.map_or("-".to_string(), cpu_time),
            a.stale,
            a.corrupt
        );
    }
    s += "\n\"solved (strict)\" reads the paper's test literally (mean within [mu - sigma, mu]); \
          \"final policy\" is the deterministic policy after the last episode on the benchmark's \
          first evaluation episodes. CPU is the cell's own thread time, one thread per cell.\n\n";
    s += &rliable_section(r);
    s += &depends_on_section(r);
    if !r.follow_ups.is_empty() {
        s += "## Follow-up rules\n\nDeclared with the campaign; a triggered rule's cells are \
              added to the campaign file by hand.\n\n";
        for f in &r.follow_ups {
            s += &format!("- **{}**: {}\n", f.id, f.rule);
            for line in &f.lines {
                s += &format!("  - {line}\n");
            }
        }
        s.push('\n');
    }
    s += "## Provenance\n\nThe cells each arm counts, by numerics generation and by the CPU that \
          ran them. A cell's bits do not depend on the CPU (every x86-64 CPU with AVX2 + FMA gives \
          the same, `docs/campaigns.md`); the CPU is recorded as provenance. Cells of an earlier \
          generation count because the campaign file accepts it (`accepted_numerics`, with the \
          measured reason); `qsac campaign verify` replays the current ones.\n\n\
          | arm | numerics generation | cells | CPU | cells |\n| --- | --- | ---: | --- | ---: |\n";
    for a in &r.arms {
        let rows = a.generations.len().max(a.cpus.len()).max(1);
        for i in 0..rows {
            let (g, gn) = a
                .generations
                .get(i)
                .map_or((String::new(), String::new()), |(g, n)| {
                    (g.clone(), n.to_string())
                });
            let (c, cn) = a
                .cpus
                .get(i)
                .map_or((String::new(), String::new()), |(c, n)| {
                    (c.clone(), n.to_string())
                });
            let name = if i == 0 { a.arm.as_str() } else { "" };
            s += &format!("| {name} | {g} | {gn} | {c} | {cn} |\n");
        }
    }
    s += "\n## Figures\n\n";
    for c in &r.claims {
        for f in &c.figures {
            s += &format!("![{}]({f})\n\n", c.id);
        }
    }
    s
}

/// Where the report of `dirs` is.
pub fn report_path(dirs: &CampaignDirs) -> PathBuf {
    dirs.results.join("README.md")
}
