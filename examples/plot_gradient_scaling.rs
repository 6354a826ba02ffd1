//! Plots adjoint vs parameter-shift gradient time against circuit depth and width from the
//! criterion `grid` results (`cargo bench --bench circuits -- grid` first), as PNG:
//! `target/criterion/grid/scaling_layers.png` (6 qubits, batch 1 and 256, time against layers)
//! and `scaling_qubits.png` (5 layers, batch 1, time against qubits). The y axis is
//! `log10(median ms)`: the methods differ by orders of magnitude. Every cell's median goes to
//! `medians.csv` beside them (`qubits,layers,batch,method,median_ms`).
//!
//! Run: `cargo run --release --example plot_gradient_scaling [-- CRITERION_DIR]`.

use anyhow::Context;
use qsac::plot::{Labels, Series, ensure_fonts, line_chart};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

const METHODS: [&str; 3] = ["forward", "adjoint", "parameter_shift"];

/// Median of one criterion benchmark, in ms, if it ran.
fn median_ms(dir: &Path, method: &str, id: &str) -> Option<f64> {
    let f = dir.join(method).join(id).join("new").join("estimates.json");
    let text = std::fs::read_to_string(f).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    Some(v["median"]["point_estimate"].as_f64()? / 1e6)
}

fn series(dir: &Path, method: &str, ids: &[(f64, String)]) -> (Vec<f64>, Vec<f64>) {
    ids.iter()
        .filter_map(|(x, id)| median_ms(dir, method, id).map(|ms| (*x, ms.log10())))
        .unzip()
}

/// Every grid cell that ran, as CSV rows in the bench's order of qubits, layers, batch.
fn medians_csv(dir: &Path) -> String {
    let mut out = String::from("qubits,layers,batch,method,median_ms\n");
    for n in [2usize, 4, 6, 8, 10, 12] {
        for l in [1usize, 2, 5, 10, 20] {
            for b in [1usize, 256] {
                for m in METHODS {
                    if let Some(ms) = median_ms(dir, m, &format!("q{n}_l{l}_b{b}")) {
                        let _ = writeln!(out, "{n},{l},{b},{m},{ms:.6}");
                    }
                }
            }
        }
    }
    out
}

fn main() -> anyhow::Result<()> {
    ensure_fonts();
    let dir = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("target/criterion/grid"));
    anyhow::ensure!(
        dir.is_dir(),
        "{} not found: run `cargo bench --bench circuits -- grid` first",
        dir.display()
    );
    let layers = [1usize, 2, 5, 10, 20];
    let mut owned = Vec::new();
    for batch in [1usize, 256] {
        let ids: Vec<(f64, String)> = layers
            .iter()
            .map(|&l| (l as f64, format!("q6_l{l}_b{batch}")))
            .collect();
        for m in ["adjoint", "parameter_shift", "forward"] {
            let (x, y) = series(&dir, m, &ids);
            owned.push((format!("{m}, batch {batch}"), x, y));
        }
    }
    let s: Vec<Series> = owned
        .iter()
        .filter(|(_, x, _)| !x.is_empty())
        .map(|(label, x, y)| Series {
            label,
            x,
            y,
            band: None,
        })
        .collect();
    let out = dir.join("scaling_layers.png");
    line_chart(
        &out,
        &Labels {
            title: "Gradient time vs depth (6 qubits, f64, one thread)",
            x: "layers",
            y: "log10(median ms)",
        },
        &s,
    )
    .with_context(|| format!("writing {}", out.display()))?;
    println!("wrote {}", out.display());
    let ids: Vec<(f64, String)> = [2usize, 4, 6, 8, 10, 12]
        .iter()
        .map(|&n| (n as f64, format!("q{n}_l5_b1")))
        .collect();
    let owned: Vec<(String, Vec<f64>, Vec<f64>)> = ["adjoint", "parameter_shift", "forward"]
        .iter()
        .map(|m| {
            let (x, y) = series(&dir, m, &ids);
            (m.to_string(), x, y)
        })
        .collect();
    let s: Vec<Series> = owned
        .iter()
        .filter(|(_, x, _)| !x.is_empty())
        .map(|(label, x, y)| Series {
            label,
            x,
            y,
            band: None,
        })
        .collect();
    let out = dir.join("scaling_qubits.png");
    line_chart(
        &out,
        &Labels {
            title: "Gradient time vs width (5 layers, batch 1, f64, one thread)",
            x: "qubits",
            y: "log10(median ms)",
        },
        &s,
    )
    .with_context(|| format!("writing {}", out.display()))?;
    println!("wrote {}", out.display());
    let out = dir.join("medians.csv");
    qsac::rl::train::write_atomic(&out, medians_csv(&dir).as_bytes())
        .with_context(|| format!("writing {}", out.display()))?;
    println!("wrote {}", out.display());
    Ok(())
}
