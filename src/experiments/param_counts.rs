//! The paper's two configuration tables (`table:configurations1`, `table:configurations2`) as
//! parameter counts: ours, from building each shipped config's networks, next to the paper's.
//!
//! [`count_config`] counts any other config file the same way (`qsac models --config`).
//!
//! Totals count the actor, both critics and both target critics, as the paper does:
//! `total = actor + 4 * critic`. Our counts are exact (every weight, bias, rotation angle and
//! input-scaling weight). The paper's critic counts evidently omit biases and, for the
//! classical critics, the output layer (8·64 + 64·64 = 4608); each row says where.

use serde::Serialize;

use crate::experiments::config::{ConfigError, parse_config};
use crate::models::ModelError;
use rand::SeedableRng;

/// One column of a paper table: the shipped config and the paper's numbers.
#[derive(Clone, Copy, Debug)]
pub struct PaperColumn {
    /// The config file under `configs/`.
    pub config: &'static str,
    /// The column's title in the paper's table.
    pub title: &'static str,
    toml: &'static str,
    /// The paper's actor parameter count.
    pub paper_actor: usize,
    /// The paper's count for one critic.
    pub paper_critic: usize,
    /// The paper's total (`actor + 4 * critic`).
    pub paper_total: usize,
    /// Where the paper's counting evidently differs from ours.
    pub note: &'static str,
}

macro_rules! column {
    ($name:literal, $title:literal, $a:expr, $c:expr, $t:expr, $note:literal) => {
        PaperColumn {
            config: $name,
            title: $title,
            toml: include_str!(concat!("../../configs/", $name, ".toml")),
            paper_actor: $a,
            paper_critic: $c,
            paper_total: $t,
            note: $note,
        }
    };
}

/// `table:configurations1`: SAC and the three quantum variants.
pub const TABLE1: [PaperColumn; 4] = [
    column!(
        "sac",
        "SAC",
        149,
        4608,
        18581,
        "paper's critic = 8*64 + 64*64 weights (no biases, no output layer)"
    ),
    column!(
        "qsac_actor",
        "QSAC quantum actor only",
        100,
        4608,
        18532,
        "paper's critic as for SAC; its actor count (100) is not reproduced by any reading we tried"
    ),
    column!(
        "qsac_actor_small_critic",
        "QSAC quantum actor, critic / 10",
        100,
        384,
        1636,
        "paper's critic = 8*16 + 16*16 weights (no biases, no output layer)"
    ),
    column!(
        "qsac_critic",
        "QSAC quantum critic only",
        149,
        650,
        2749,
        "ours include input-scaling weights (one per qubit per encoding layer) and all biases"
    ),
];

/// `table:configurations2`: SAC of about the Full QSAC's size, SAC 100x larger, Full QSAC.
pub const TABLE2: [PaperColumn; 4] = [
    column!(
        "sac_3k",
        "SAC 3000 parameters",
        149,
        719,
        3025,
        "paper's 719 matches neither 8-22-21-1's weights (659) nor weights and biases (703)"
    ),
    column!(
        "sac_270k",
        "SAC 270000 parameters",
        149,
        67840,
        271509,
        "paper's critic = 8*256 + 256*256 + 256 (no biases of the first layers, no output layer)"
    ),
    column!(
        "full_qsac",
        "Full QSAC",
        112,
        650,
        2712,
        "paper's actor 112 = 84 rotation angles + 28 head weights, i.e. without input scaling"
    ),
    column!(
        "full_qsac_paper_count",
        "Full QSAC without input scaling",
        112,
        650,
        2712,
        "full_qsac less its input-scaling weights; actor as the paper's; critic 72 + 472 rotation \
         angles + 72 + 9 = 625 (paper 650); total 2612 is below sac_3k's 2961, as in the paper"
    ),
];

/// Our counts for one column.
#[derive(Clone, Debug, Serialize)]
pub struct CountRow {
    /// The config file under `configs/`.
    pub config: &'static str,
    /// The column's title in the paper's table.
    pub title: &'static str,
    /// Our actor's trainable scalars.
    pub actor: usize,
    /// Our count for one critic.
    pub critic: usize,
    /// `actor + 4 * critic` (two critics and their targets).
    pub total: usize,
    /// The paper's actor count.
    pub paper_actor: usize,
    /// The paper's critic count.
    pub paper_critic: usize,
    /// The paper's total.
    pub paper_total: usize,
    /// Where the paper's counting evidently differs from ours.
    pub note: &'static str,
}

/// Errors building a shipped config (a bug in the shipped files, reported, not panicked).
#[derive(Debug, thiserror::Error)]
pub enum CountError {
    /// A shipped config did not load.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A shipped config's network did not build.
    #[error("config {config}, {net}: {source}")]
    Model {
        /// The config file.
        config: &'static str,
        /// "actor" or "critic".
        net: &'static str,
        /// The build error.
        source: ModelError,
    },
    /// A network of a config given by path did not build.
    #[error("config {}, {net}: {source}", path.display())]
    FileModel {
        /// The config file.
        path: std::path::PathBuf,
        /// "actor" or "critic".
        net: &'static str,
        /// The build error.
        source: ModelError,
    },
}

/// Our counts for a config file given by path, with the Keras-like summary of each network.
#[derive(Clone, Debug, Serialize)]
pub struct ConfigCount {
    /// The config file, as given.
    pub path: String,
    /// The config's `name`.
    pub name: String,
    /// The actor's trainable scalars.
    pub actor: usize,
    /// One critic's trainable scalars.
    pub critic: usize,
    /// `actor + 4 * critic`, the paper's rule.
    pub total: usize,
    /// The actor's layer table ([`Model::summary`](crate::models::Model::summary)).
    pub actor_summary: String,
    /// A critic's layer table.
    pub critic_summary: String,
}

/// Reads, checks and builds (f32, seed 0) the actor and critic of the config at `path`.
pub fn count_config(path: &std::path::Path) -> Result<ConfigCount, CountError> {
    let config = crate::experiments::config::load_config(path)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let mut build = |net, spec: &crate::models::ModelSpec| {
        spec.build::<f32>(&mut rng)
            .map_err(|source| CountError::FileModel {
                path: path.to_path_buf(),
                net,
                source,
            })
    };
    let actor = build("actor", &config.actor)?;
    let critic = build("critic", &config.critic)?;
    let (a, c) = (
        qsac_autodiff::nn::Module::num_params(&actor),
        qsac_autodiff::nn::Module::num_params(&critic),
    );
    Ok(ConfigCount {
        path: path.display().to_string(),
        name: config.name,
        actor: a,
        critic: c,
        total: a + 4 * c,
        actor_summary: actor.summary(),
        critic_summary: critic.summary(),
    })
}

/// Builds the column's actor and critic (f32) and counts their parameters.
pub fn count(column: &PaperColumn) -> Result<CountRow, CountError> {
    let path = format!("configs/{}.toml", column.config);
    let config = parse_config(column.toml, path.as_ref())?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let build = |net, spec: &crate::models::ModelSpec, rng: &mut rand_chacha::ChaCha8Rng| {
        spec.build::<f32>(rng)
            .map(|m| qsac_autodiff::nn::Module::num_params(&m))
            .map_err(|source| CountError::Model {
                config: column.config,
                net,
                source,
            })
    };
    let actor = build("actor", &config.actor, &mut rng)?;
    let critic = build("critic", &config.critic, &mut rng)?;
    Ok(CountRow {
        config: column.config,
        title: column.title,
        actor,
        critic,
        total: actor + 4 * critic,
        paper_actor: column.paper_actor,
        paper_critic: column.paper_critic,
        paper_total: column.paper_total,
        note: column.note,
    })
}

/// A plain-text table of `rows`.
pub fn format_table(caption: &str, rows: &[CountRow]) -> String {
    let mut out = format!("{caption}\n");
    out += &format!(
        "{:<34} {:>7} {:>7} {:>8} {:>8} {:>8} {:>8}\n",
        "model", "actor", "paper", "critic", "paper", "total", "paper"
    );
    for r in rows {
        out += &format!(
            "{:<34} {:>7} {:>7} {:>8} {:>8} {:>8} {:>8}\n",
            r.title, r.actor, r.paper_actor, r.critic, r.paper_critic, r.total, r.paper_total
        );
    }
    for r in rows {
        out += &format!("  {}: {}\n", r.title, r.note);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Closed forms of our counts: dense n->m has n*m + m; a re-uploading VQC on q qubits with
    /// L layers has 3q(L-1) + 2q angles and qL input-scaling weights.
    #[test]
    fn counts_match_closed_forms_and_totals_follow_the_papers_rule() {
        let dense = |n: usize, m: usize| n * m + m;
        let vqc = |q: usize, l: usize| 3 * q * (l - 1) + 2 * q + q * l;
        let vqc_unscaled = |q: usize, l: usize| 3 * q * (l - 1) + 2 * q;
        let sac_actor = dense(6, 7) + dense(7, 8) + dense(8, 4);
        assert_eq!(
            sac_actor, 149,
            "the paper's classical actor count includes biases"
        );
        let expect = [
            (
                "sac",
                sac_actor,
                dense(8, 64) + dense(64, 64) + dense(64, 1),
            ),
            (
                "qsac_actor",
                vqc(6, 4) + dense(6, 4),
                dense(8, 64) + dense(64, 64) + dense(64, 1),
            ),
            (
                "qsac_actor_small_critic",
                vqc(6, 4) + dense(6, 4),
                dense(8, 16) + dense(16, 16) + dense(16, 1),
            ),
            (
                "qsac_critic",
                sac_actor,
                dense(8, 8) + vqc(8, 20) + dense(8, 8) + dense(8, 1),
            ),
            (
                "sac_3k",
                sac_actor,
                dense(8, 22) + dense(22, 21) + dense(21, 1),
            ),
            (
                "sac_270k",
                sac_actor,
                dense(8, 256) + dense(256, 256) + dense(256, 1),
            ),
            (
                "full_qsac",
                vqc(6, 5) + dense(6, 4),
                dense(8, 8) + vqc(8, 20) + dense(8, 8) + dense(8, 1),
            ),
            (
                "full_qsac_paper_count",
                vqc_unscaled(6, 5) + dense(6, 4),
                dense(8, 8) + vqc_unscaled(8, 20) + dense(8, 8) + dense(8, 1),
            ),
        ];
        for column in TABLE1.iter().chain(TABLE2.iter()) {
            let row = count(column).expect("shipped configs build");
            let &(_, actor, critic) = expect
                .iter()
                .find(|e| e.0 == column.config)
                .expect("listed");
            assert_eq!(
                (row.actor, row.critic),
                (actor, critic),
                "{}",
                column.config
            );
            assert_eq!(row.total, actor + 4 * critic);
            // The paper's own totals follow the same rule from its per-component counts.
            assert_eq!(
                column.paper_total,
                column.paper_actor + 4 * column.paper_critic
            );
        }
    }

    /// The sensitivity study's critics (`qsac models --config`): the stand-in is a dense
    /// 8 -> 8 layer where the VQC stood; TFQ's readout adds one scale and one bias per qubit.
    #[test]
    fn sensitivity_configs_count_the_standin_and_the_readout_rescaling() {
        let dense = |n: usize, m: usize| n * m + m;
        let vqc = |q: usize, l: usize| 3 * q * (l - 1) + 2 * q + q * l;
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
        let standin = count_config(&root.join("configs/qsac_critic_standin.toml")).unwrap();
        assert_eq!(
            standin.critic,
            dense(8, 8) + dense(8, 8) + dense(8, 8) + dense(8, 1)
        );
        assert_eq!(standin.critic, 225);
        assert!(
            standin
                .critic_summary
                .contains("1: standin 8q (dense 8->8 tanh)"),
            "{}",
            standin.critic_summary
        );
        let tfq = count_config(&root.join("configs/qsac_critic_tfq_readout.toml")).unwrap();
        let readout = 2 * 8;
        assert_eq!(
            tfq.critic,
            dense(8, 8) + vqc(8, 20) + readout + dense(8, 8) + dense(8, 1)
        );
        assert_eq!(tfq.critic, 801);
        assert!(
            tfq.critic_summary.contains("tanh squash, rescaled readout"),
            "{}",
            tfq.critic_summary
        );
        // Both keep qsac_critic's actor and total rule.
        assert_eq!((standin.actor, tfq.actor), (149, 149));
        assert_eq!(tfq.total, 149 + 4 * 801);
    }
}
