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
    #[error("reading campaign {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("campaign {path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("campaign {path}: {key}: {reason}")]
    Invalid {
        path: PathBuf,
        key: String,
        reason: String,
    },
    #[error("campaign {path}: arms.{arm}.config: {source}")]
    Config {
        path: PathBuf,
        arm: String,
        source: Box<ConfigError>,
    },
}

/// Overrides of a config's `[sac]` and `[train]` keys (checked against those tables).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Overrides {
    #[serde(default)]
    pub sac: toml::Table,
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
    Solves { arm: String },
    /// Most runs of `arm` do not solve it.
    DoesNotSolve { arm: String },
    /// `arm` solves more often than `than`.
    SolvesMoreOften { arm: String, than: String },
    /// The two arms' `metric` is the same within `margin` (default: the benchmark's sigma).
    Similar {
        arms: [String; 2],
        metric: Metric,
        #[serde(default)]
        margin: Option<f64>,
    },
}

impl ClaimTest {
    /// The arms this test reads.
    pub fn arms(&self) -> Vec<&str> {
        match self {
            ClaimTest::Solves { arm } | ClaimTest::DoesNotSolve { arm } => vec![arm],
            ClaimTest::SolvesMoreOften { arm, than } => vec![arm, than],
            ClaimTest::Similar { arms, .. } => vec![&arms[0], &arms[1]],
        }
    }
}

/// A claim of the paper, declared before the runs, with the tests that decide it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Claim {
    pub id: String,
    pub statement: String,
    pub tests: Vec<ClaimTest>,
}

/// An earlier numerics generation whose finished cells of one arm still count
/// (`[[accepted_numerics]]`): allowed only where the change since is rounding-level, which
/// `reason` states with its measurement. Cells of such a generation do not replay under the
/// current code; `commit` on a CPU like `cpu` replays them (`qsac campaign verify` says so).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AcceptedNumerics {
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

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ArmFile {
    name: String,
    config: PathBuf,
    #[serde(default)]
    description: String,
    #[serde(default)]
    sac: toml::Table,
    #[serde(default)]
    train: toml::Table,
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
    overrides: Overrides,
    arms: Vec<ArmFile>,
    #[serde(default)]
    claims: Vec<Claim>,
    #[serde(default)]
    accepted_numerics: Vec<AcceptedNumerics>,
}

/// One arm: a config with the campaign's and the arm's overrides applied.
#[derive(Clone, Debug, PartialEq)]
pub struct Arm {
    pub name: String,
    pub description: String,
    /// As written in the campaign file (relative to it).
    pub config_file: PathBuf,
    /// The campaign's overrides merged with the arm's (the arm's win).
    pub overrides: Overrides,
    /// The resolved config; `train.episodes` is the campaign's, `train.seed` the first seed.
    pub config: RunConfig,
}

/// One unit of work: an arm and a seed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Cell {
    /// Position in the seed-major order (`qsac campaign cell --index`).
    pub index: usize,
    pub arm: usize,
    pub seed: u64,
}

/// A validated campaign.
#[derive(Clone, Debug)]
pub struct Campaign {
    pub path: PathBuf,
    pub name: String,
    pub description: String,
    pub episodes: usize,
    pub seeds: Vec<u64>,
    /// Final-policy evaluation episodes per cell (fixed episodes, seed [`EVAL_SEED`]).
    pub eval_episodes: usize,
    /// Episodes of the deterministic benchmark behind the solved test.
    pub reference_episodes: usize,
    pub arms: Vec<Arm>,
    pub claims: Vec<Claim>,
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
            for key in ["episodes", "seed"] {
                if a.train.contains_key(key) {
                    return Err(invalid(
                        format!("arms.{}.train.{key}", a.name),
                        "is set by the campaign (episodes, seeds)".into(),
                    ));
                }
            }
            let config_path = base_dir.join(&a.config);
            let base = load_config(&config_path).map_err(|source| SpecError::Config {
                path: path.to_path_buf(),
                arm: a.name.clone(),
                source: Box::new(source),
            })?;
            let overrides = merged(&file.overrides, a);
            let mut config = apply(&base, &overrides)
                .map_err(|e| invalid(format!("arms.{} overrides", a.name), e))?;
            config.train.episodes = file.episodes;
            config.train.seed = file.seeds[0];
            config
                .sac
                .validate()
                .map_err(|e| invalid(format!("arms.{} overrides", a.name), e.to_string()))?;
            if let Some(why) = crate::rl::train::batch_never_fills(&config, file.episodes) {
                return Err(invalid(format!("arms.{} overrides", a.name), why));
            }
            // Build the networks and the agent once: a config that does not build fails here,
            // not hours later in a cell.
            check_config_builds(&config)
                .map_err(|e| invalid(format!("arms.{}.config", a.name), e.to_string()))?;
            arms.push(Arm {
                name: a.name.clone(),
                description: a.description.clone(),
                config_file: a.config.clone(),
                overrides,
                config,
            });
        }
        let mut ids = BTreeSet::new();
        for c in &file.claims {
            if !ids.insert(c.id.clone()) {
                return Err(invalid(
                    format!("claims.{}", c.id),
                    "two claims have this id".into(),
                ));
            }
            if c.tests.is_empty() {
                return Err(invalid(format!("claims.{}.tests", c.id), "no tests".into()));
            }
            for t in &c.tests {
                for arm in t.arms() {
                    if !names.contains(arm) {
                        return Err(invalid(
                            format!("claims.{}.tests", c.id),
                            format!(
                                "names the arm {arm:?}, which the campaign does not have \
                                 (arms: {})",
                                names.iter().cloned().collect::<Vec<_>>().join(", ")
                            ),
                        ));
                    }
                }
                if let ClaimTest::SolvesMoreOften { arm, than } = t
                    && arm == than
                {
                    return Err(invalid(
                        format!("claims.{}.tests", c.id),
                        format!(
                            "solves_more_often compares the arm {arm:?} with itself (arm = \
                             than); it could never hold"
                        ),
                    ));
                }
                if let ClaimTest::Similar { arms, margin, .. } = t {
                    if arms[0] == arms[1] {
                        return Err(invalid(
                            format!("claims.{}.tests", c.id),
                            "similar compares an arm with itself".into(),
                        ));
                    }
                    if margin.is_some_and(|m| !(m >= 0.0 && m.is_finite())) {
                        return Err(invalid(
                            format!("claims.{}.tests.margin", c.id),
                            "must be a non-negative number".into(),
                        ));
                    }
                }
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
            arms,
            claims: file.claims,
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

    /// Every cell, seed-major: every arm's first seed, then every arm's second seed, ... so
    /// that a campaign stopped part way is balanced across arms.
    pub fn cells(&self) -> Vec<Cell> {
        let n = self.arms.len();
        self.seeds
            .iter()
            .enumerate()
            .flat_map(|(s, &seed)| {
                (0..n).map(move |arm| Cell {
                    index: s * n + arm,
                    arm,
                    seed,
                })
            })
            .collect()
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
