//! `qsac circuit ...` (placeholder until the circuits issue lands).
use clap::Subcommand;

#[derive(Subcommand)]
pub enum CircuitCommand {
    /// Evaluate a circuit file.
    Eval { file: std::path::PathBuf },
}

pub fn run(_cmd: CircuitCommand) -> anyhow::Result<()> {
    anyhow::bail!("`qsac circuit` is not built yet")
}
