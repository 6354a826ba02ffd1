//! Campaigns: the paper's protocol as independent, resumable cells (arms x seeds) that
//! accumulate on disk, run on this machine or on a Slurm cluster, and are aggregated into the
//! paper's figures and a claims table.
//!
//! - [`spec`]: the campaign file, its arms, claims and cells, checked before any work;
//! - [`cell`]: one cell trained under a lock, resumable, written as a checksummed directory;
//! - [`runner`]: running cells N at a time, numerics fingerprints, the status table;
//! - [`report`]: the claims' verdicts, the per-arm statistics and the figures;
//! - [`readings`]: a cell at the verdict horizon, and the two readings of "solved";
//! - [`rliable`]: the interquartile mean, performance profiles and probability of improvement;
//! - [`slurm`]: a Slurm job array over the cells and the aggregation job after it;
//! - [`verify`]: finished cells replayed from scratch and compared bit for bit.

pub mod cell;
pub mod readings;
pub mod report;
pub mod rliable;
pub mod runner;
pub mod slurm;
pub mod spec;
pub mod verify;

pub use cell::{CampaignDirs, CellRun, CellState};
pub use spec::{Campaign, Cell, SpecError};
