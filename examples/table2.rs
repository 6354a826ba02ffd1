//! The paper's `table:configurations2` comparison: every column's config trained with
//! `qsac reproduce`'s protocol (10 runs of 5000 episodes each, in parallel over the cores),
//! then one row per column: parameters, runs solved, mean solved episode, wall time, env
//! steps per second. Figures and summaries land in `runs/table2/<config>/`.
//!
//! `cargo run --release --example table2 [-- --quick]`; `--quick` runs 2 runs of 3
//! episodes per column (seconds; what the tests run).

use std::path::Path;

use qsac::experiments::tables::{Size, TABLE2, format_rows, run_comparison};

fn main() -> anyhow::Result<()> {
    let quick = std::env::args().any(|a| a == "--quick");
    let size = if quick { Size::Quick } else { Size::Full };
    let out = Path::new("runs").join(if quick { "table2_quick" } else { "table2" });
    let rows = run_comparison(&TABLE2, Path::new("configs"), &out, size);
    print!("{}", format_rows(&rows));
    let json = serde_json::to_string_pretty(&rows)?;
    std::fs::create_dir_all(&out)?;
    std::fs::write(out.join("table.json"), json)?;
    println!("results in {}", out.display());
    Ok(())
}
