//! A campaign file (`campaigns/*.toml`) read into a [`Campaign`]: its arms (a config file
//! plus overrides of `[sac]` / `[train]` keys), its seeds, the claims declared before any cell
//! runs, and the cells (arms x seeds, seed-major). Everything is checked here, before any
//! work: unknown keys, arms whose config is missing or does not build, duplicate names,
//! claims that name unknown arms; an error names the file and the key.
//!
//! ```toml
//! name = "paper"
//! episodes = 5000
//! seeds = [0, 1, 2, 3, 4]
//! [overrides]                 # applied to every arm, before the arm's own
//! sac = { batch_size = 32 }
//! [[arms]]
//! name = "sac"
//! config = "../configs/sac.toml"   # relative to the campaign file
//! [[claims]]
//! id = "C4"
//! statement = "Full QSAC solves; classical SAC with about 3k parameters does not"
//! tests = [{ solves_more_often = { arm = "full_qsac", than = "sac_3k" } }]
//! ```

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::experiments::config::{ConfigError, load_config};
use crate::experiments::reference::REFERENCE_EPISODES;
use crate::experiments::run::check_config_builds;
use crate::rl::train::RunConfig;

/// Errors of reading a campaign file.
#[derive(Debug, thiserror::Error)]
pub enum SpecError {
    /// The campaign file could not be read.
    #[error("reading campaign {path}: {source}")]
    Read {
        /// The campaign file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The campaign file is not valid TOML of a campaign.
    #[error("campaign {path}: {message}")]
    Parse {
        /// The campaign file.
        path: PathBuf,
        /// The parser's message.
        message: String,
    },
    /// A key's value breaks a rule of campaigns (an unknown arm, a duplicate seed, ...).
    #[error("campaign {path}: {key}: {reason}")]
    Invalid {
        /// The campaign file.
        path: PathBuf,
        /// The key at fault, dotted (`arms.sac.seeds`).
        key: String,
        /// What is wrong.
        reason: String,
    },
    /// An arm's config file failed to load or to take the overrides.
    #[error("campaign {path}: arms.{arm}.config: {source}")]
    Config {
        /// The campaign file.
        path: PathBuf,
        /// The arm.
        arm: String,
        /// The config error.
        source: Box<ConfigError>,
    },
}

/// Overrides of a config's `[sac]` and `[train]` keys (checked against those tables).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Overrides {
    /// Keys of `[sac]` to replace.
    #[serde(default)]
    pub sac: toml::Table,
    /// Keys of `[train]` to replace.
    #[serde(default)]
    pub train: toml::Table,
}

impl Overrides {
    fn is_empty(&self) -> bool {
        self.sac.is_empty() && self.train.is_empty()
    }
}

/// The statistic a [`ClaimTest::Similar`] compares, one value per seed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Metric {
    /// Mean return over all episodes (the learning curve's average height).
    CurveMean,
    /// Mean return of the last 1000 episodes.
    FinalMean,
    /// Standard deviation of the last 1000 episodes' returns.
    FinalStd,
    /// Mean return of the final deterministic policy over the evaluation episodes.
    EvalMean,
    /// Standard deviation of the final deterministic policy's evaluation returns.
    EvalStd,
}

impl Metric {
    /// The metric in words, for reports.
    pub fn describe(self) -> &'static str {
        match self {
            Metric::CurveMean => "mean return over all episodes",
            Metric::FinalMean => "mean return of the last 1000 episodes",
            Metric::FinalStd => "std of the last 1000 episodes' returns",
            Metric::EvalMean => "mean return of the final deterministic policy",
            Metric::EvalStd => "std of the final deterministic policy's returns",
        }
    }
}

/// One testable part of a claim; its verdict rule is in `report`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum ClaimTest {
    /// Most runs of `arm` solve the arm (the paper's test).
    Solves {
        /// The arm.
        arm: String,
    },
    /// Most runs of `arm` do not solve it.
    DoesNotSolve {
        /// The arm.
        arm: String,
    },
    /// `arm` solves more often than `than`.
    SolvesMoreOften {
        /// The arm claimed to solve more often.
        arm: String,
        /// The arm it is compared with.
        than: String,
    },
    /// `arm`'s `metric` is not lower than `than`'s (a one-sided Welch test finds no
    /// decrease): e.g. "Full QSAC is not more stable than SAC" on a spread metric.
    NotLower {
        /// The arm claimed not to be lower.
        arm: String,
        /// The arm it is compared with.
        than: String,
        /// The per-seed statistic compared.
        metric: Metric,
    },
    /// The two arms' `metric` is the same within `margin` (default: the benchmark's sigma).
    Similar {
        /// The two arms.
        arms: [String; 2],
        /// The per-seed statistic compared.
        metric: Metric,
        /// Largest difference of means still called the same, in return units.
        #[serde(default)]
        margin: Option<f64>,
    },
}

impl ClaimTest {
    /// The arms this test reads.
    pub fn arms(&self) -> Vec<&str> {
        match self {
            ClaimTest::Solves { arm } | ClaimTest::DoesNotSolve { arm } => vec![arm],
            ClaimTest::SolvesMoreOften { arm, than } | ClaimTest::NotLower { arm, than, .. } => {
                vec![arm, than]
            }
            ClaimTest::Similar { arms, .. } => vec![&arms[0], &arms[1]],
        }
    }

    /// The same test with every mention of arm `from` replaced by `to` (the "what the
    /// verdicts depend on" table: a claim judged with a variant in its base arm's place).
    pub fn substituted(&self, from: &str, to: &str) -> ClaimTest {
        let sub = |a: &String| if a == from { to.to_string() } else { a.clone() };
        match self {
            ClaimTest::Solves { arm } => ClaimTest::Solves { arm: sub(arm) },
            ClaimTest::DoesNotSolve { arm } => ClaimTest::DoesNotSolve { arm: sub(arm) },
            ClaimTest::SolvesMoreOften { arm, than } => ClaimTest::SolvesMoreOften {
                arm: sub(arm),
                than: sub(than),
            },
            ClaimTest::NotLower { arm, than, metric } => ClaimTest::NotLower {
                arm: sub(arm),
                than: sub(than),
                metric: *metric,
            },
            ClaimTest::Similar {
                arms,
                metric,
                margin,
            } => ClaimTest::Similar {
                arms: [sub(&arms[0]), sub(&arms[1])],
                metric: *metric,
                margin: *margin,
            },
        }
    }
}

/// A claim of the paper, declared before the runs, with the tests that decide it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Claim {
    /// Short id (`C1`, ...).
    pub id: String,
    /// The claim in words.
    pub statement: String,
    /// The tests; the claim is supported when all of them are.
    pub tests: Vec<ClaimTest>,
}

/// An earlier numerics generation whose finished cells of one arm still count
/// (`[[accepted_numerics]]`): allowed only where the change since is rounding-level, which
/// `reason` states with its measurement. Cells of such a generation do not replay under the
/// current code; `commit` on a CPU like `cpu` replays them (`qsac campaign verify` says so).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AcceptedNumerics {
    /// The arm whose cells these are.
    pub arm: String,
    /// The cells' `summary.json` fingerprint, `xxh3:<16 hex digits>`.
    pub fingerprint: String,
    /// A commit whose code trains these numerics.
    pub commit: String,
    /// The CPU kind on which that commit replays the cells bit for bit.
    pub cpu: String,
    /// Why the change from these numerics to the current ones is rounding-level only.
    pub reason: String,
}

/// A rule declared with the campaign for cells to add once some arms' results are in
/// (`[[follow_ups]]`): every arm of `arms` that solves at least `min_solved` of its seeds gets
/// `add_seeds`, and `also` (in words). `status` and `report` say which arms it triggers; the
/// cells are added to the file by hand, so that what ran stays declared.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FollowUp {
    /// Short id of the rule.
    pub id: String,
    /// The rule in words, as declared.
    pub rule: String,
    /// The arms the rule watches.
    pub arms: Vec<String>,
    /// Solved seeds an arm needs to trigger the rule.
    pub min_solved: usize,
    /// Seeds a triggered arm gets.
    #[serde(default)]
    pub add_seeds: Vec<u64>,
    /// What else the rule adds, in words (e.g. "Full QSAC with that critic, seeds 0-2").
    #[serde(default)]
    pub also: String,
}

/// The order of a campaign's cells (`order`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CellOrder {
    /// Every arm's first seed, then every arm's second seed, ...: a campaign stopped part way
    /// is balanced across arms.
    #[default]
    Seeds,
    /// Every seed of the first arm, then of the second, ...: the arms run in the file's order
    /// (cheapest first, where that is how they are listed).
    Arms,
}

/// `from = { campaign = "paper.toml", arm = "qsac_critic" }`: an arm of another campaign,
/// counted here with its cells there.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LenderFile {
    campaign: PathBuf,
    /// Defaults to the arm's own name.
    #[serde(default)]
    arm: Option<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ArmFile {
    name: String,
    #[serde(default)]
    config: Option<PathBuf>,
    #[serde(default)]
    from: Option<LenderFile>,
    #[serde(default)]
    description: String,
    #[serde(default)]
    sac: toml::Table,
    #[serde(default)]
    train: toml::Table,
    #[serde(default)]
    episodes: Option<usize>,
    #[serde(default)]
    seeds: Option<Vec<u64>>,
    #[serde(default)]
    base: Option<String>,
    #[serde(default)]
    counterpart: Option<String>,
}

fn default_eval_episodes() -> usize {
    1000
}

fn default_reference_episodes() -> usize {
    REFERENCE_EPISODES
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CampaignFile {
    name: String,
    #[serde(default)]
    description: String,
    episodes: usize,
    seeds: Vec<u64>,
    #[serde(default = "default_eval_episodes")]
    eval_episodes: usize,
    #[serde(default = "default_reference_episodes")]
    reference_episodes: usize,
    #[serde(default)]
    order: CellOrder,
    #[serde(default)]
    overrides: Overrides,
    arms: Vec<ArmFile>,
    #[serde(default)]
    claims: Vec<Claim>,
    #[serde(default)]
    post_hoc: Vec<Claim>,
    #[serde(default)]
    follow_ups: Vec<FollowUp>,
    #[serde(default)]
    accepted_numerics: Vec<AcceptedNumerics>,
}

/// One arm: a config with the campaign's and the arm's overrides applied.
#[derive(Clone, Debug)]
pub struct Arm {
    /// Name of the arm (its results directory).
    pub name: String,
    /// What the arm tests, in words.
    pub description: String,
    /// As written in the campaign file (relative to it), or the lender's.
    pub config_file: PathBuf,
    /// The campaign's overrides merged with the arm's (the arm's win).
    pub overrides: Overrides,
    /// The resolved config; `train.episodes` is the arm's, `train.seed` its first seed.
    pub config: RunConfig,
    /// Episodes a cell trains: the campaign's `episodes` unless the arm sets more. Verdicts
    /// and statistics read the first `Campaign::episodes` of them.
    pub episodes: usize,
    /// The arm's seeds: the campaign's unless the arm lists its own.
    pub seeds: Vec<u64>,
    /// The arm this one is a variant of (compared at the same seeds).
    pub base: Option<String>,
    /// The classical arm the probability of improvement compares this one with.
    pub counterpart: Option<String>,
    /// Where the arm is borrowed from: its cells are the other campaign's, read (and, where
    /// not done, run) as that campaign's cells.
    pub lender: Option<Lender>,
}

/// An arm of another campaign counted as this campaign's own.
#[derive(Clone, Debug)]
pub struct Lender {
    /// As written in this campaign's file (relative to it).
    pub file: PathBuf,
    /// The lending campaign.
    pub campaign: Box<Campaign>,
    /// The arm's index in `campaign`.
    pub arm: usize,
}

/// One unit of work: an arm and a seed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Cell {
    /// Position in the seed-major order (`qsac campaign cell --index`).
    pub index: usize,
    /// Index of the arm in [`Campaign::arms`].
    pub arm: usize,
    /// The training seed.
    pub seed: u64,
}

/// A validated campaign.
#[derive(Clone, Debug)]
pub struct Campaign {
    /// The campaign file.
    pub path: PathBuf,
    /// Name of the campaign (its results directory).
    pub name: String,
    /// What the campaign tests, in words.
    pub description: String,
    /// The verdict horizon: episodes per cell that verdicts read.
    pub episodes: usize,
    /// Seeds of every arm that lists none of its own.
    pub seeds: Vec<u64>,
    /// Final-policy evaluation episodes per cell (fixed episodes, seed [`EVAL_SEED`]).
    pub eval_episodes: usize,
    /// Episodes of the deterministic benchmark behind the solved test.
    pub reference_episodes: usize,
    /// The order in which cells are numbered and run.
    pub order: CellOrder,
    /// The arms, in the file's order.
    pub arms: Vec<Arm>,
    /// The claims declared before the runs.
    pub claims: Vec<Claim>,
    /// Claims added after the runs (labelled *post hoc* in the report, never mixed with the
    /// declared ones).
    pub post_hoc: Vec<Claim>,
    /// Rules for cells to add once results are in.
    pub follow_ups: Vec<FollowUp>,
    /// Earlier numerics generations whose cells still count, per arm.
    pub accepted_numerics: Vec<AcceptedNumerics>,
}

/// Seed of the evaluation episodes: the deterministic benchmark's own episodes, so that the
/// trained policies' return distributions compare with the benchmark's on the same targets.
pub const EVAL_SEED: u64 = 0;

fn is_dir_name(s: &str) -> bool {
    !s.is_empty()
        && s.len() <= 64
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
}

/// Merges `tables` (later ones win) into the `[sac]` / `[train]` tables of `config`; unknown
/// keys and wrong types are errors from the tables' own deserialisers (`deny_unknown_fields`).
fn apply(config: &RunConfig, over: &Overrides) -> Result<RunConfig, String> {
    let mut value = serde_json::to_value(config).map_err(|e| e.to_string())?;
    for (table, keys) in [("sac", &over.sac), ("train", &over.train)] {
        let target = value[table]
            .as_object_mut()
            .ok_or_else(|| format!("the config has no [{table}] table"))?;
        for (k, v) in keys {
            // JSON (the merge's medium) has no NaN or infinity: it would turn `nan` into
            // `null`, reported as "invalid type: null".
            if let toml::Value::Float(f) = v
                && !f.is_finite()
            {
                return Err(format!("{table}.{k} = {f}: must be a finite number"));
            }
            let v = serde_json::to_value(v).map_err(|e| e.to_string())?;
            target.insert(k.clone(), v);
        }
    }
    serde_json::from_value(value).map_err(|e| e.to_string())
}

fn merged(base: &Overrides, arm: &ArmFile) -> Overrides {
    let mut o = base.clone();
    o.sac.extend(arm.sac.clone());
    o.train.extend(arm.train.clone());
    o
}

fn invalid_at(path: &Path, key: String, reason: String) -> SpecError {
    SpecError::Invalid {
        path: path.to_path_buf(),
        key,
        reason,
    }
}

/// The arm's seeds (its own list, or the campaign's), checked.
fn arm_seeds(file: &CampaignFile, a: &ArmFile, path: &Path) -> Result<Vec<u64>, SpecError> {
    let Some(seeds) = &a.seeds else {
        return Ok(file.seeds.clone());
    };
    let key = format!("arms.{}.seeds", a.name);
    if seeds.is_empty() {
        return Err(invalid_at(path, key, "no seeds".into()));
    }
    let mut seen = BTreeSet::new();
    if let Some(s) = seeds.iter().find(|s| !seen.insert(**s)) {
        return Err(invalid_at(path, key, format!("seed {s} is listed twice")));
    }
    Ok(seeds.clone())
}

/// An arm trained here: its config file with the campaign's and the arm's overrides.
fn own_arm(
    file: &CampaignFile,
    a: &ArmFile,
    config_file: &Path,
    base_dir: &Path,
    path: &Path,
) -> Result<Arm, SpecError> {
    let invalid = |key: String, reason: String| invalid_at(path, key, reason);
    for key in ["episodes", "seed"] {
        if a.train.contains_key(key) {
            return Err(invalid(
                format!("arms.{}.train.{key}", a.name),
                "is set by the campaign (episodes, seeds)".into(),
            ));
        }
    }
    let episodes = a.episodes.unwrap_or(file.episodes);
    if episodes < file.episodes {
        return Err(invalid(
            format!("arms.{}.episodes", a.name),
            format!(
                "{episodes} is fewer than the campaign's {} episodes, which the verdicts read",
                file.episodes
            ),
        ));
    }
    let seeds = arm_seeds(file, a, path)?;
    let base = load_config(&base_dir.join(config_file)).map_err(|source| SpecError::Config {
        path: path.to_path_buf(),
        arm: a.name.clone(),
        source: Box::new(source),
    })?;
    let overrides = merged(&file.overrides, a);
    let mut config =
        apply(&base, &overrides).map_err(|e| invalid(format!("arms.{} overrides", a.name), e))?;
    config.train.episodes = episodes;
    config.train.seed = seeds[0];
    config
        .sac
        .validate()
        .map_err(|e| invalid(format!("arms.{} overrides", a.name), e.to_string()))?;
    if let Some(why) = crate::rl::train::batch_never_fills(&config, episodes) {
        return Err(invalid(format!("arms.{} overrides", a.name), why));
    }
    // Build the networks and the agent once: a config that does not build fails here, not
    // hours later in a cell.
    check_config_builds(&config)
        .map_err(|e| invalid(format!("arms.{}.config", a.name), e.to_string()))?;
    Ok(Arm {
        name: a.name.clone(),
        description: a.description.clone(),
        config_file: config_file.to_path_buf(),
        overrides,
        config,
        episodes,
        seeds,
        base: a.base.clone(),
        counterpart: a.counterpart.clone(),
        lender: None,
    })
}

/// An arm of another campaign (`from`): its config, overrides and episodes are the lender's;
/// its seeds (this campaign's, or the arm's own list) must be seeds the lender declares; the
/// two campaigns must read their cells alike (episodes, evaluation, reference).
fn borrowed_arm(
    file: &CampaignFile,
    a: &ArmFile,
    from: &LenderFile,
    base_dir: &Path,
    path: &Path,
) -> Result<Arm, SpecError> {
    let key = format!("arms.{}.from", a.name);
    let invalid = |reason: String| invalid_at(path, key.clone(), reason);
    if !a.sac.is_empty() || !a.train.is_empty() || a.episodes.is_some() {
        return Err(invalid(
            "a borrowed arm takes its config, overrides and episodes from its campaign; \
             declare an arm with config to change them"
                .into(),
        ));
    }
    let lender_path = base_dir.join(&from.campaign);
    // Borrowing is one level deep: a lender that borrows would allow circles.
    let text = std::fs::read_to_string(&lender_path).map_err(|source| SpecError::Read {
        path: lender_path.clone(),
        source,
    })?;
    let peek: CampaignFile = toml::from_str(&text).map_err(|e| SpecError::Parse {
        path: lender_path.clone(),
        message: e.to_string(),
    })?;
    if peek.arms.iter().any(|x| x.from.is_some()) {
        return Err(invalid(format!(
            "{} borrows arms itself; borrow from the campaign that trains the arm",
            lender_path.display()
        )));
    }
    let lender = Campaign::parse(&text, &lender_path)?;
    let arm_name = from.arm.clone().unwrap_or_else(|| a.name.clone());
    let Some(idx) = lender.arm_index(&arm_name) else {
        return Err(invalid(format!(
            "{} has no arm {arm_name:?} (arms: {})",
            lender_path.display(),
            lender
                .arms
                .iter()
                .map(|x| x.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    };
    for (what, mine, theirs) in [
        ("episodes", file.episodes, lender.episodes),
        ("eval_episodes", file.eval_episodes, lender.eval_episodes),
        (
            "reference_episodes",
            file.reference_episodes,
            lender.reference_episodes,
        ),
    ] {
        if mine != theirs {
            return Err(invalid(format!(
                "{what} is {mine} here and {theirs} in {}: the borrowed cells would be read \
                 otherwise than this campaign's",
                lender_path.display()
            )));
        }
    }
    let seeds = arm_seeds(file, a, path)?;
    let lent = &lender.arms[idx];
    if let Some(s) = seeds.iter().find(|s| !lent.seeds.contains(s)) {
        return Err(invalid(format!(
            "seed {s} is not a seed of {}'s arm {arm_name} (its seeds: {:?})",
            lender_path.display(),
            lent.seeds
        )));
    }
    Ok(Arm {
        name: a.name.clone(),
        description: if a.description.is_empty() {
            lent.description.clone()
        } else {
            a.description.clone()
        },
        config_file: lent.config_file.clone(),
        overrides: lent.overrides.clone(),
        config: lent.config.clone(),
        episodes: lent.episodes,
        seeds,
        base: a.base.clone(),
        counterpart: a.counterpart.clone(),
        lender: Some(Lender {
            file: from.campaign.clone(),
            arm: idx,
            campaign: Box::new(lender),
        }),
    })
}

/// Checks the claims of `section` (`claims` or `post_hoc`) against the arms' `names`.
fn check_claims(
    claims: &[Claim],
    section: &str,
    names: &BTreeSet<String>,
    path: &Path,
) -> Result<(), SpecError> {
    let invalid = |key: String, reason: String| invalid_at(path, key, reason);
    let mut ids = BTreeSet::new();
    for c in claims {
        if !ids.insert(c.id.clone()) {
            return Err(invalid(
                format!("{section}.{}", c.id),
                "two claims have this id".into(),
            ));
        }
        if c.tests.is_empty() {
            return Err(invalid(
                format!("{section}.{}.tests", c.id),
                "no tests".into(),
            ));
        }
        for t in &c.tests {
            for arm in t.arms() {
                if !names.contains(arm) {
                    return Err(invalid(
                        format!("{section}.{}.tests", c.id),
                        format!(
                            "names the arm {arm:?}, which the campaign does not have (arms: {})",
                            names.iter().cloned().collect::<Vec<_>>().join(", ")
                        ),
                    ));
                }
            }
            let two = t.arms();
            if two.len() == 2 && two[0] == two[1] {
                return Err(invalid(
                    format!("{section}.{}.tests", c.id),
                    format!("compares the arm {:?} with itself", two[0]),
                ));
            }
            if let ClaimTest::Similar { margin, .. } = t
                && margin.is_some_and(|m| !(m >= 0.0 && m.is_finite()))
            {
                return Err(invalid(
                    format!("{section}.{}.tests.margin", c.id),
                    "must be a non-negative number".into(),
                ));
            }
        }
    }
    Ok(())
}

impl Campaign {
    /// Reads and checks a campaign file (see the module docs).
    pub fn load(path: &Path) -> Result<Self, SpecError> {
        let text = crate::input::read_text(path).map_err(|source| SpecError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Parses campaign text; arm configs are resolved relative to `path`'s directory.
    pub fn parse(text: &str, path: &Path) -> Result<Self, SpecError> {
        let file: CampaignFile = toml::from_str(text).map_err(|e| SpecError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let invalid = |key: String, reason: String| SpecError::Invalid {
            path: path.to_path_buf(),
            key,
            reason,
        };
        if !is_dir_name(&file.name) {
            return Err(invalid(
                "name".into(),
                format!(
                    "{:?} must be letters, digits, '_' or '-' (it names a directory)",
                    file.name
                ),
            ));
        }
        if file.episodes == 0 {
            return Err(invalid("episodes".into(), "must be at least 1".into()));
        }
        if file.eval_episodes == 0 {
            return Err(invalid("eval_episodes".into(), "must be at least 1".into()));
        }
        if let Err(e) =
            crate::experiments::reference::check_reference_episodes(file.reference_episodes)
        {
            return Err(invalid("reference_episodes".into(), e.to_string()));
        }
        if file.seeds.is_empty() {
            return Err(invalid("seeds".into(), "no seeds".into()));
        }
        let mut seen = BTreeSet::new();
        if let Some(s) = file.seeds.iter().find(|s| !seen.insert(**s)) {
            return Err(invalid("seeds".into(), format!("seed {s} is listed twice")));
        }
        if file.arms.is_empty() {
            return Err(invalid("arms".into(), "no arms".into()));
        }
        for key in ["episodes", "seed"] {
            if file.overrides.train.contains_key(key) {
                return Err(invalid(
                    format!("overrides.train.{key}"),
                    "is set by the campaign (episodes, seeds)".into(),
                ));
            }
        }
        let base_dir = path.parent().unwrap_or(Path::new("."));
        let mut arms = Vec::new();
        let mut names = BTreeSet::new();
        for a in &file.arms {
            if !is_dir_name(&a.name) {
                return Err(invalid(
                    "arms.name".into(),
                    format!("{:?} must be letters, digits, '_' or '-'", a.name),
                ));
            }
            if !names.insert(a.name.clone()) {
                return Err(invalid(
                    format!("arms.{}", a.name),
                    "two arms have this name".into(),
                ));
            }
            let arm = match (&a.config, &a.from) {
                (Some(config), None) => own_arm(&file, a, config, base_dir, path)?,
                (None, Some(from)) => borrowed_arm(&file, a, from, base_dir, path)?,
                (Some(_), Some(_)) => {
                    return Err(invalid(
                        format!("arms.{}", a.name),
                        "has both config and from: an arm is trained here from a config, or \
                         borrowed from another campaign"
                            .into(),
                    ));
                }
                (None, None) => {
                    return Err(invalid(
                        format!("arms.{}", a.name),
                        "needs config (a config file) or from (another campaign's arm)".into(),
                    ));
                }
            };
            arms.push(arm);
        }
        let names_list = || names.iter().cloned().collect::<Vec<_>>().join(", ");
        for a in &file.arms {
            for (key, other) in [("base", &a.base), ("counterpart", &a.counterpart)] {
                if let Some(other) = other
                    && (!names.contains(other) || other == &a.name)
                {
                    return Err(invalid(
                        format!("arms.{}.{key}", a.name),
                        format!(
                            "{other:?} is not another arm of this campaign (arms: {})",
                            names_list()
                        ),
                    ));
                }
            }
        }
        check_claims(&file.claims, "claims", &names, path)?;
        check_claims(&file.post_hoc, "post_hoc", &names, path)?;
        if let Some(c) = file
            .post_hoc
            .iter()
            .find(|p| file.claims.iter().any(|c| c.id == p.id))
        {
            return Err(invalid(
                format!("post_hoc.{}", c.id),
                "a declared claim has this id; a post hoc claim needs its own".into(),
            ));
        }
        for f in &file.follow_ups {
            let key = format!("follow_ups.{}", f.id);
            if let Some(arm) = f.arms.iter().find(|a| !names.contains(*a)) {
                return Err(invalid(
                    format!("{key}.arms"),
                    format!(
                        "names the arm {arm:?}, which the campaign does not have (arms: {})",
                        names_list()
                    ),
                ));
            }
            if f.arms.is_empty() || f.min_solved == 0 {
                return Err(invalid(
                    key,
                    "needs arms to watch and min_solved of at least 1".into(),
                ));
            }
        }
        for (i, acc) in file.accepted_numerics.iter().enumerate() {
            let key = format!("accepted_numerics[{i}]");
            if !names.contains(&acc.arm) {
                return Err(invalid(
                    format!("{key}.arm"),
                    format!("{:?} is not an arm of this campaign", acc.arm),
                ));
            }
            let hex = acc.fingerprint.strip_prefix("xxh3:").unwrap_or("");
            if hex.len() != 16 || !hex.chars().all(|c| c.is_ascii_hexdigit()) {
                return Err(invalid(
                    format!("{key}.fingerprint"),
                    format!("{:?} is not xxh3:<16 hex digits>", acc.fingerprint),
                ));
            }
            for (field, v) in [
                ("commit", &acc.commit),
                ("cpu", &acc.cpu),
                ("reason", &acc.reason),
            ] {
                if v.trim().is_empty() {
                    return Err(invalid(
                        format!("{key}.{field}"),
                        "must say what replays the cells and why they still count".into(),
                    ));
                }
            }
        }
        Ok(Self {
            path: path.to_path_buf(),
            name: file.name,
            description: file.description,
            episodes: file.episodes,
            seeds: file.seeds,
            eval_episodes: file.eval_episodes,
            reference_episodes: file.reference_episodes,
            order: file.order,
            arms,
            claims: file.claims,
            post_hoc: file.post_hoc,
            follow_ups: file.follow_ups,
            accepted_numerics: file.accepted_numerics,
        })
    }

    /// The accepted earlier generation `fingerprint` is of, for `arm`'s cells, if any.
    pub fn accepted(&self, arm: usize, fingerprint: &str) -> Option<&AcceptedNumerics> {
        let name = &self.arms[arm].name;
        self.accepted_numerics
            .iter()
            .find(|a| &a.arm == name && a.fingerprint == fingerprint)
    }

    /// Every cell in the campaign's `order`: seed-major (every arm's first seed, then every
    /// arm's second seed, ... so that a campaign stopped part way is balanced across arms;
    /// an arm's own extra seeds come after the campaign's) or arm-major.
    pub fn cells(&self) -> Vec<Cell> {
        let pairs: Vec<(usize, u64)> = match self.order {
            CellOrder::Seeds => {
                let mut seeds = self.seeds.clone();
                for a in &self.arms {
                    for s in &a.seeds {
                        if !seeds.contains(s) {
                            seeds.push(*s);
                        }
                    }
                }
                seeds
                    .iter()
                    .flat_map(|seed| {
                        self.arms
                            .iter()
                            .enumerate()
                            .filter(|(_, a)| a.seeds.contains(seed))
                            .map(|(arm, _)| (arm, *seed))
                    })
                    .collect()
            }
            CellOrder::Arms => self
                .arms
                .iter()
                .enumerate()
                .flat_map(|(arm, a)| a.seeds.iter().map(move |s| (arm, *s)))
                .collect(),
        };
        pairs
            .into_iter()
            .enumerate()
            .map(|(index, (arm, seed))| Cell { index, arm, seed })
            .collect()
    }

    /// A borrowed cell as its own campaign's cell: that campaign and the cell there.
    pub fn lent_cell(&self, cell: Cell) -> Option<(&Campaign, Cell)> {
        let lender = self.arms[cell.arm].lender.as_ref()?;
        let there = lender
            .campaign
            .cells()
            .into_iter()
            .find(|c| c.arm == lender.arm && c.seed == cell.seed)
            .expect("a borrowed arm's seeds are its lender's (checked on load)");
        Some((&lender.campaign, there))
    }

    /// The cell at `index`, if there is one.
    pub fn cell(&self, index: usize) -> Option<Cell> {
        self.cells().get(index).copied()
    }

    /// The arm called `name`.
    pub fn arm_index(&self, name: &str) -> Option<usize> {
        self.arms.iter().position(|a| a.name == name)
    }

    /// The config a cell trains: its arm's, with its seed.
    pub fn cell_config(&self, cell: Cell) -> RunConfig {
        let mut c = self.arms[cell.arm].config.clone();
        c.train.seed = cell.seed;
        c
    }

    /// Cells declared: every arm's seeds.
    pub fn cells_declared(&self) -> usize {
        self.arms.iter().map(|a| a.seeds.len()).sum()
    }

    /// Whether any overrides apply (for the report).
    pub fn arm_has_overrides(&self, arm: usize) -> bool {
        !self.arms[arm].overrides.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn configs_dir() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("campaigns/x.toml")
    }

    const OK: &str = r#"
        name = "t"
        episodes = 3
        seeds = [4, 7]
        [overrides]
        sac = { batch_size = 32 }
        [[arms]]
        name = "a"
        config = "../configs/sac.toml"
        [[arms]]
        name = "b"
        config = "../configs/sac_3k.toml"
        sac = { batch_size = 16, warmup_steps = 10 }
        [[claims]]
        id = "C"
        statement = "a solves more often than b"
        tests = [{ solves_more_often = { arm = "a", than = "b" } }]
    "#;

    #[test]
    fn cells_are_seed_major_and_overrides_apply() {
        let c = Campaign::parse(OK, &configs_dir()).unwrap();
        let cells: Vec<(usize, usize, u64)> =
            c.cells().iter().map(|c| (c.index, c.arm, c.seed)).collect();
        assert_eq!(cells, vec![(0, 0, 4), (1, 1, 4), (2, 0, 7), (3, 1, 7)]);
        assert_eq!(c.arms[0].config.sac.batch_size, 32);
        assert_eq!(c.arms[1].config.sac.batch_size, 16);
        assert_eq!(c.arms[1].config.sac.warmup_steps, 10);
        assert_eq!(c.arms[0].config.train.episodes, 3);
        assert_eq!(c.cell_config(c.cell(3).unwrap()).train.seed, 7);
        assert!(c.cell(4).is_none());
    }

    #[test]
    fn an_arms_own_seeds_come_after_the_campaigns_in_seed_major_order() {
        let text = OK.replace(
            "sac = { batch_size = 16, warmup_steps = 10 }",
            "sac = { batch_size = 16, warmup_steps = 10 }\nseeds = [7, 9]",
        );
        let c = Campaign::parse(&text, &configs_dir()).unwrap();
        let cells: Vec<(usize, usize, u64)> =
            c.cells().iter().map(|c| (c.index, c.arm, c.seed)).collect();
        // The campaign's seeds 4, 7, then b's own 9; a has no 9, b no 4.
        assert_eq!(cells, vec![(0, 0, 4), (1, 0, 7), (2, 1, 7), (3, 1, 9)]);
        assert_eq!(c.cells_declared(), 4);
        assert_eq!(c.arms[1].config.train.seed, 7);
        assert_eq!(c.arms[1].episodes, 3);
    }

    #[test]
    fn a_substituted_test_names_the_variant_in_the_base_arms_place() {
        let t = ClaimTest::SolvesMoreOften {
            arm: "full_qsac".into(),
            than: "sac_3k".into(),
        };
        assert_eq!(t.substituted("full_qsac", "v").arms(), vec!["v", "sac_3k"]);
        assert_eq!(t.substituted("nobody", "v"), t);
    }

    #[test]
    fn bad_input_names_the_file_and_the_key() {
        let p = configs_dir();
        let cases = [
            (
                OK.replace("episodes = 3", "episodes = 3\nepisodez = 4"),
                "episodez",
            ),
            (
                OK.replace("batch_size = 16", "batch_sise = 16"),
                "batch_sise",
            ),
            (OK.replace("sac_3k.toml", "nope.toml"), "arms.b.config"),
            (OK.replace("name = \"b\"", "name = \"a\""), "arms.a"),
            (OK.replace("than = \"b\"", "than = \"zz\""), "\"zz\""),
            (OK.replace("seeds = [4, 7]", "seeds = [4, 4]"), "seeds"),
            (
                OK.replace("batch_size = 16", "batch_size = 0"),
                "arms.b overrides",
            ),
            (
                OK.replace(
                    "warmup_steps = 10",
                    "warmup_steps = 10 }\ntrain = { seed = 3",
                ),
                "arms.b.train.seed",
            ),
            (
                OK.replace(
                    "config = \"../configs/sac.toml\"",
                    "config = \"../Cargo.toml\"",
                ),
                "arms.a.config",
            ),
        ];
        for (text, key) in cases {
            let e = Campaign::parse(&text, &p).unwrap_err().to_string();
            assert!(e.contains(key) && e.contains("x.toml"), "{key}: {e}");
        }
    }

    #[test]
    fn a_reference_of_fewer_than_two_episodes_is_refused() {
        // One episode has no sigma: the solved test and the checkpoint would hold NaN.
        for n in [0, 1] {
            let text = OK.replace(
                "episodes = 3",
                &format!("episodes = 3\nreference_episodes = {n}"),
            );
            let e = Campaign::parse(&text, &configs_dir())
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("reference_episodes") && e.contains("at least 2"),
                "{n}: {e}"
            );
        }
        let text = OK.replace("episodes = 3", "episodes = 3\nreference_episodes = 2");
        assert_eq!(
            Campaign::parse(&text, &configs_dir())
                .unwrap()
                .reference_episodes,
            2
        );
    }
}
