//! `qsac models`: the paper's two configuration tables as parameter counts, ours next to the
//! paper's.

use clap::Args;

use crate::experiments::param_counts::{TABLE1, TABLE2, count, format_table};

#[derive(Args)]
pub struct ModelsArgs {
    /// Print one JSON object {"table1": [...], "table2": [...]} instead of the tables.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: ModelsArgs) -> anyhow::Result<()> {
    let t1 = TABLE1.iter().map(count).collect::<Result<Vec<_>, _>>()?;
    let t2 = TABLE2.iter().map(count).collect::<Result<Vec<_>, _>>()?;
    if args.json {
        println!("{}", serde_json::json!({ "table1": t1, "table2": t2 }));
    } else {
        println!(
            "{}",
            format_table(
                "Table 1 (table:configurations1): parameters, total = actor + 4 x critic",
                &t1
            )
        );
        println!(
            "{}",
            format_table(
                "Table 2 (table:configurations2): parameters, total = actor + 4 x critic",
                &t2
            )
        );
    }
    Ok(())
}
