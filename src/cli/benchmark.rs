//! `qsac benchmark` (placeholder until the environment issue lands).
use clap::Args;

#[derive(Args)]
pub struct BenchmarkArgs {}

pub fn run(_args: BenchmarkArgs) -> anyhow::Result<()> {
    anyhow::bail!("`qsac benchmark` is not built yet")
}
