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
//! - A claim is contradicted if any of its tests is, supported if all are, inconclusive
//!   otherwise; "no data" while one of its arms has no fresh cell.

use std::path::PathBuf;

use serde::Serialize;

use crate::experiments::campaign::cell::{CampaignDirs, CellRecord, CellState};
use crate::experiments::campaign::runner::{cpu_time, status};
use crate::experiments::campaign::spec::{Campaign, ClaimTest, EVAL_SEED, Metric};
use crate::experiments::plots::{curve_over_runs, learning_curve, return_distribution};
use crate::experiments::reference::{BenchmarkReference, benchmark_reference};
use crate::experiments::stats::{
    Z95, fisher_exact_greater, fisher_exact_less, mean_std, median, welch_t_test, wilson_interval,
};
use crate::plot::PlotError;
use crate::rl::benchmark::{DEFAULT_C1, DEFAULT_C2, IkPolicy, run_benchmark};
use crate::rl::env::EnvError;
use crate::rl::train::{TrainError, write_atomic};

/// The significance level of every test.
pub const ALPHA: f64 = 0.05;

/// Errors of writing a report.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error(transparent)]
    Env(#[from] EnvError),
    #[error(transparent)]
    Reference(#[from] crate::experiments::reference::ReferenceError),
    #[error(transparent)]
    Train(#[from] TrainError),
    #[error(transparent)]
    Plot(#[from] PlotError),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// A verdict on a test or a claim.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    Supported,
    Contradicted,
    Inconclusive,
    NoData,
}

impl Verdict {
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
    pub arm: String,
    pub description: String,
    pub num_params: Option<usize>,
    /// Fresh finished cells, and the declared seeds.
    pub n: usize,
    pub seeds_declared: usize,
    pub stale: usize,
    pub corrupt: usize,
    pub solved: usize,
    pub solved_wilson95: (f64, f64),
    pub solved_strict: usize,
    pub median_solved_episode: Option<f64>,
    /// Across seeds: mean and sample std of the last-1000 mean return.
    pub final_mean_return: (f64, f64),
    /// Failed episodes among every cell's last 1000, as a fraction.
    pub final_failure_rate: f64,
    /// Across seeds: mean and sample std of the final policy's evaluation mean return.
    pub eval_mean_return: (f64, f64),
    pub median_cell_cpu_s: Option<f64>,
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
    pub test: ClaimTest,
    pub verdict: Verdict,
    /// What the rule computed, in words and numbers.
    pub detail: String,
}

/// One claim's outcome.
#[derive(Clone, Debug, Serialize)]
pub struct ClaimOutcome {
    pub id: String,
    pub statement: String,
    pub verdict: Verdict,
    pub tests: Vec<TestOutcome>,
    pub figures: Vec<String>,
}

/// The whole report (`claims.json`).
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    pub campaign: String,
    pub description: String,
    pub episodes: usize,
    /// Fewer fresh cells than declared in some arm.
    pub partial: bool,
    pub cells_done: usize,
    pub cells_declared: usize,
    pub reference: BenchmarkReference,
    pub rules: &'static str,
    pub arms: Vec<ArmStats>,
    pub claims: Vec<ClaimOutcome>,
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
has no fresh cell. Solved means the paper's test: over the last 1000 of 5000 episodes, mean \
return >= mu - sigma of the deterministic benchmark and at most 1% failed.";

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
                "{}: {} {ma:.2} +- {sa:.2} (n = {}), {} {mb:.2} +- {sb:.2} (n = {}); margin {margin:.2}",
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
    fresh: &[CellRecord],
    stale: usize,
    corrupt: usize,
    print: &str,
) -> ArmStats {
    let arm = &campaign.arms[a];
    let generation = |r: &CellRecord| match campaign.accepted(a, &r.summary.fingerprint) {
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
        seeds_declared: campaign.seeds.len(),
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
        seeds: fresh.iter().map(|r| r.summary.seed).collect(),
        generations: tally(fresh.iter().map(generation)),
        cpus: tally(fresh.iter().map(cpu_of)),
    }
}

/// Builds the report from the cells on disk and writes `README.md`, `claims.json` and the
/// figures into `dirs.results`.
pub fn write_report(
    campaign: &Campaign,
    dirs: &CampaignDirs,
    prints: &[String],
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
    let env = &campaign.arms[0].config.env;
    let reference = match fresh.iter().flatten().next() {
        Some(r) => r.summary.reference.clone(),
        None => benchmark_reference(env, campaign.reference_episodes)?,
    };
    let arms: Vec<ArmStats> = (0..campaign.arms.len())
        .map(|a| arm_stats(campaign, a, &fresh[a], stale[a], corrupt[a], &prints[a]))
        .collect();
    let by_name = |name: &str| -> Vec<CellRecord> {
        campaign
            .arm_index(name)
            .map(|a| fresh[a].clone())
            .unwrap_or_default()
    };
    let figures = dirs.results.join("figures");
    std::fs::create_dir_all(&figures).map_err(|source| ReportError::Io {
        path: figures.clone(),
        source,
    })?;
    // The benchmark's own returns on the evaluation episodes, for the distributions.
    let policy = IkPolicy::new(env, DEFAULT_C1, DEFAULT_C2)?;
    let bench = run_benchmark(env, &policy, campaign.eval_episodes, EVAL_SEED, &|_| {})?;
    let bench_returns: Vec<f64> = bench.episodes.iter().map(|e| e.ret).collect();
    let mut claims = Vec::new();
    for claim in &campaign.claims {
        let tests: Vec<TestOutcome> = claim
            .tests
            .iter()
            .map(|t| judge(t, &by_name, reference.sigma))
            .collect();
        let verdict = Verdict::all(&tests.iter().map(|t| t.verdict).collect::<Vec<_>>());
        let mut names: Vec<&str> = Vec::new();
        for t in &claim.tests {
            for a in t.arms() {
                if !names.contains(&a) {
                    names.push(a);
                }
            }
        }
        let mut written = Vec::new();
        let with_data: Vec<&str> = names
            .iter()
            .copied()
            .filter(|a| !by_name(a).is_empty())
            .collect();
        if !with_data.is_empty() {
            let curves: Vec<_> = with_data
                .iter()
                .map(|a| {
                    let recs = by_name(a);
                    let returns: Vec<Vec<f64>> = recs.iter().map(|r| r.returns.clone()).collect();
                    curve_over_runs(&format!("{a} (n = {})", recs.len()), &returns, 20)
                })
                .collect();
            let stem = figures.join(format!("{}_curves", claim.id));
            learning_curve(
                &stem,
                &format!("{}: learning curves, mean and one std over seeds", claim.id),
                &curves,
                reference.mu,
            )?;
            written.push(format!("figures/{}_curves.png", claim.id));
            let pooled: Vec<(String, Vec<f64>)> = with_data
                .iter()
                .map(|a| {
                    let recs = by_name(a);
                    (
                        format!("{a} (n = {})", recs.len()),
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
            written.push(format!("figures/{}_returns.png", claim.id));
        }
        claims.push(ClaimOutcome {
            id: claim.id.clone(),
            statement: claim.statement.clone(),
            verdict,
            tests,
            figures: written,
        });
    }
    let cells_done = arms.iter().map(|a| a.n).sum();
    let report = Report {
        campaign: campaign.name.clone(),
        description: campaign.description.clone(),
        episodes: campaign.episodes,
        partial: arms.iter().any(|a| a.n < a.seeds_declared),
        cells_done,
        cells_declared: campaign.arms.len() * campaign.seeds.len(),
        reference,
        rules: RULES,
        arms,
        claims,
    };
    let json = serde_json::to_string_pretty(&report).expect("serialisable");
    write_atomic(&dirs.results.join("claims.json"), json.as_bytes())?;
    write_atomic(
        &dirs.results.join("README.md"),
        markdown(campaign, &report).as_bytes(),
    )?;
    Ok(report)
}

fn opt<T: std::fmt::Display>(v: Option<T>) -> String {
    v.map_or("-".to_string(), |v| v.to_string())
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
    for c in &r.claims {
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
    s += &format!("\nRules, fixed before the runs: {}\n\n", r.rules);
    s += "## Arms\n\n| arm | parameters | n | solved | 95% Wilson | solved (strict) | median \
          solved episode | last-1000 mean return (mean +- std over seeds) | failed (last 1000) | \
          final policy mean return | median CPU per cell | stale | corrupt |\n";
    s += "| --- | ---: | ---: | ---: | --- | ---: | ---: | --- | ---: | --- | ---: | ---: | ---: |\n";
    for a in &r.arms {
        let pm = |(m, sd): (f64, f64)| {
            if a.n == 0 {
                "-".to_string()
            } else {
                format!("{m:.2} +- {sd:.2}")
            }
        };
        s += &format!(
            "| {} | {} | {}/{} | {} | {} | {} | {} | {} | {:.2}% | {} | {} | {} | {} |\n",
            a.arm,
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
