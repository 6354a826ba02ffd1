//! The `qsac` command line: one subcommand per job, each defined in `qsac::cli::<name>`.

use clap::{Parser, Subcommand};
use qsac::cli;

#[derive(Parser)]
#[command(
    name = "qsac",
    version,
    about = "Hybrid quantum-classical ML and quantum Soft Actor-Critic"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Evaluate circuits from JSON files (expectations and gradients).
    #[command(subcommand)]
    Circuit(cli::circuit::CircuitCommand),
    /// Timings: the simulator's forward pass and gradients, one SAC update (`qsac bench
    /// gradients`, `qsac bench update`).
    #[command(subcommand)]
    Bench(cli::bench::BenchCommand),
    /// The paper's deterministic inverse-kinematics policy on the arm: its statistics table,
    /// figures and the gain grid search (not a timing: timings are `qsac bench`).
    IkBenchmark(cli::ik_benchmark::BenchmarkArgs),
    /// The old name of `ik-benchmark` (still works, with a note).
    #[command(hide = true)]
    Benchmark(cli::ik_benchmark::BenchmarkArgs),
    /// Train SAC / QSAC on the arm from a config (default: configs/full_qsac.toml).
    Train(cli::train::TrainArgs),
    /// Evaluate a checkpoint's deterministic policy (statistics table and histogram).
    Eval(cli::eval::EvalArgs),
    /// Trained policies' returns under noise of growing strength (CSV and figure).
    Robustness(cli::robustness::RobustnessArgs),
    /// Independent runs in parallel, learning curve, return distribution and summary.
    Reproduce(cli::reproduce::ReproduceArgs),
    /// Finished reproduce directories on shared figures (learning curves, return distributions).
    Compare(cli::compare::CompareArgs),
    /// The paper's protocol as resumable cells: status, run, cell, cells, slurm, report.
    #[command(subcommand)]
    Campaign(cli::campaign::CampaignCommand),
    /// The paper's two configuration tables: our parameter counts next to the paper's.
    Models(cli::models::ModelsArgs),
    /// Figures redrawn from finished files (`qsac plot curve LOG.csv...`).
    #[command(subcommand)]
    Plot(cli::plot::PlotCommand),
}

/// Counts heap bytes only inside `bench gradients --memory`'s measured call.
#[global_allocator]
static ALLOC: cli::heap::CountingAlloc = cli::heap::CountingAlloc;

fn main() {
    // Tapes free and reallocate the same buffers every step: keep them in the process.
    qsac_autodiff::alloc::tune_malloc_for_tapes();
    let cli = Cli::parse();
    // `QSAC_SIMD=scalar` forces every kernel to scalar code, `QSAC_SIMD=avx2` the large-state
    // passes down from AVX-512: the same bits, slower (for proving that, and for debugging).
    // Read here, at the edge, never inside the libraries.
    if let Ok(level) = std::env::var("QSAC_SIMD") {
        match qsac_autodiff::simd::SimdLevel::parse(&level) {
            Some(l) => qsac_autodiff::simd::set_level(l),
            None => {
                eprintln!("error: QSAC_SIMD={level:?}: expected `best`, `avx2` or `scalar`");
                std::process::exit(2);
            }
        }
    }
    let result = match cli.command {
        Command::Circuit(cmd) => cli::circuit::run(cmd),
        Command::Bench(cmd) => cli::bench::run(cmd),
        Command::IkBenchmark(args) => cli::ik_benchmark::run(args),
        Command::Benchmark(args) => {
            eprintln!(
                "note: `qsac benchmark` is now `qsac ik-benchmark` (the IK policy's statistics; \
                 timings are `qsac bench`); the old name will be removed"
            );
            cli::ik_benchmark::run(args)
        }
        Command::Train(args) => cli::train::run(args),
        Command::Eval(args) => cli::eval::run(args),
        Command::Robustness(args) => cli::robustness::run(args),
        Command::Reproduce(args) => cli::reproduce::run(args),
        Command::Compare(args) => cli::compare::run(args),
        Command::Models(args) => cli::models::run(args),
        Command::Campaign(cmd) => cli::campaign::run(cmd),
        Command::Plot(cmd) => cli::plot::run(cmd),
    };
    if let Err(err) = result {
        // A run stopped by SIGTERM / SIGINT after its checkpoint: the conventional status.
        if let Some(stopped) = err.downcast_ref::<cli::signals::Interrupted>() {
            eprintln!("{stopped}");
            std::process::exit(stopped.exit_status());
        }
        // Bad input (files, flags, configs) is the common failure: exit 2, never a panic.
        eprintln!("error: {}", error_chain(&err));
        std::process::exit(2);
    }
}

/// The error and its causes joined by ": ", each cause left out when the message before it
/// already says it (library errors such as "reading config x: {source}" name their source).
fn error_chain(err: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in err.chain() {
        let message = cause.to_string();
        if out.contains(&message) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&message);
    }
    out
}
