//! `qsac campaign verify`: finished cells replayed from scratch and compared bit for bit.
//!
//! A cell is trained again from its config and seed for its first `E` episodes, in memory on
//! one thread (as cells train), and every column of the replayed `episodes.csv` rows is
//! compared as text with the committed file, which holds exact round-trip floats. The same
//! bits on another CPU are the portable-numerics promise (`docs/campaigns.md`); a cell of an
//! accepted earlier numerics generation cannot replay under this code, and verify says which
//! commit and CPU kind replay it instead.

use crate::experiments::campaign::cell::{
    CampaignDirs, CellRecord, CellState, EPISODES, episodes_csv,
};
use crate::experiments::campaign::runner::single_thread_pool;
use crate::experiments::campaign::spec::{Campaign, Cell};
use crate::experiments::run::ArmTrainer;
use crate::rl::env::ArmEnv;
use crate::rl::train::TrainError;

/// Errors of a replay.
#[derive(Debug, thiserror::Error)]
pub enum VerifyError {
    /// Reading a cell's file failed.
    #[error("reading {path}: {source}")]
    Read {
        /// The file.
        path: std::path::PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Replaying the training failed.
    #[error(transparent)]
    Train(#[from] TrainError),
}

/// What replaying one cell showed.
#[derive(Clone, Debug, PartialEq)]
pub enum Replay {
    /// The first `episodes` rows are identical.
    Identical {
        /// Rows compared.
        episodes: usize,
    },
    /// Row `episode` (1-based) differs: the committed and the replayed line.
    Differs {
        /// The first differing row, 1-based.
        episode: usize,
        /// That row of the committed `episodes.csv`.
        committed: String,
        /// That row as replayed.
        replayed: String,
    },
    /// An accepted earlier numerics generation: not replayable by this code.
    EarlierNumerics {
        /// The fingerprint the cell was trained under.
        fingerprint: String,
        /// The commit that replays it.
        commit: String,
        /// The CPU kind it was trained on.
        cpu: String,
    },
}

impl Replay {
    /// Whether the replay found a differing row.
    pub fn is_difference(&self) -> bool {
        matches!(self, Replay::Differs { .. })
    }
}

/// The finished cells of `states` that this code can replay (fingerprint `prints[arm]`), and
/// those of an accepted earlier generation, in cell order.
pub fn finished_cells<'a>(
    states: &'a [(Cell, CellState)],
    prints: &[String],
) -> Vec<(Cell, &'a CellRecord, bool)> {
    states
        .iter()
        .filter_map(|(cell, s)| match s {
            CellState::Done(rec) => {
                Some((*cell, &**rec, rec.summary.fingerprint == prints[cell.arm]))
            }
            _ => None,
        })
        .collect()
}

/// Replays the first `episodes` episodes of `cell` (finished, `rec`) and compares them with
/// its `episodes.csv`.
pub fn replay_cell(
    campaign: &Campaign,
    dirs: &CampaignDirs,
    cell: Cell,
    rec: &CellRecord,
    current: bool,
    episodes: usize,
) -> Result<Replay, VerifyError> {
    // A borrowed cell is its lender's: that campaign accepts its generations and holds it.
    if let Some((lender, there)) = campaign.lent_cell(cell) {
        return replay_cell(
            lender,
            &dirs.for_campaign(lender),
            there,
            rec,
            current,
            episodes,
        );
    }
    if !current {
        let acc = campaign
            .accepted(cell.arm, &rec.summary.fingerprint)
            .expect("a counted cell of other numerics is of an accepted generation");
        return Ok(Replay::EarlierNumerics {
            fingerprint: acc.fingerprint.clone(),
            commit: acc.commit.clone(),
            cpu: acc.cpu.clone(),
        });
    }
    let episodes = episodes.min(rec.returns.len());
    let config = campaign.cell_config(cell);
    let path = dirs.cell(campaign, cell).join(EPISODES);
    let committed = crate::input::read_text(&path).map_err(|source| VerifyError::Read {
        path: path.clone(),
        source,
    })?;
    let log = single_thread_pool().install(|| -> Result<_, TrainError> {
        let env = ArmEnv::new(config.env.clone(), config.train.seed)?;
        let mut tr = ArmTrainer::new(config, env)?;
        for _ in 0..episodes {
            tr.run_episode()?;
        }
        Ok(tr.log)
    })?;
    let replayed = episodes_csv(&log);
    for (i, (c, r)) in committed.lines().zip(replayed.lines()).enumerate() {
        if c != r {
            return Ok(Replay::Differs {
                episode: i,
                committed: c.to_string(),
                replayed: r.to_string(),
            });
        }
    }
    Ok(Replay::Identical { episodes })
}
