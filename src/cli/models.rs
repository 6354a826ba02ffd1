//! `qsac models`: the paper's two configuration tables as parameter counts, ours next to the
//! paper's; with `--config`, the counts and layer summaries of any config files instead (every
//! layer kind and option counted, e.g. `--config configs/qsac_critic_standin.toml` for the
//! classical stand-in, `configs/qsac_critic_tfq_readout.toml` for the readout rescaling).

use clap::Args;

use crate::experiments::param_counts::{TABLE1, TABLE2, count, count_config, format_table};

/// Options of `qsac models`.
#[derive(Args)]
pub struct ModelsArgs {
    /// Print one JSON object {"table1": [...], "table2": [...]} instead of the tables.
    #[arg(long)]
    pub json: bool,
    /// Count these config files instead of the paper's tables (repeatable): actor, critic,
    /// total = actor + 4 x critic, and each network's layers. With --json: {"configs": [...]}.
    #[arg(long = "config", value_name = "CONFIG.toml")]
    pub configs: Vec<std::path::PathBuf>,
}

/// Run `qsac models`: parameter counts of the paper's tables or of given configs.
pub fn run(args: ModelsArgs) -> anyhow::Result<()> {
    if !args.configs.is_empty() {
        let counts = args
            .configs
            .iter()
            .map(|p| count_config(p))
            .collect::<Result<Vec<_>, _>>()?;
        if args.json {
            println!("{}", serde_json::json!({ "configs": counts }));
        } else {
            for c in &counts {
                println!(
                    "{} ({}): actor {}, critic {}, total = actor + 4 x critic = {}\n\nactor\n{}\ncritic\n{}",
                    c.path, c.name, c.actor, c.critic, c.total, c.actor_summary, c.critic_summary
                );
            }
        }
        return Ok(());
    }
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
