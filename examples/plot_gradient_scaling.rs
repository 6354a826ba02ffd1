//! Plots adjoint vs parameter-shift gradient time against circuit depth and width from the
//! criterion `grid` results (`cargo bench --bench circuits -- grid` first), or from a
//! `medians.csv` this example wrote before, as PNG and SVG beside its input:
//! `scaling_layers` (6 qubits, batch 1 and 256, time against layers) and `scaling_qubits`
//! (5 layers, batch 1, time against qubits). The y axis is `log10(median ms)`: the methods
//! differ by orders of magnitude. From criterion, every cell's median also goes to
//! `medians.csv` beside them (`qubits,layers,batch,method,median_ms`).
//!
//! Run: `cargo run --release --example plot_gradient_scaling [-- CRITERION_DIR | MEDIANS_CSV]`
//! (for example `-- results/gradient_scaling/medians.csv` redraws the committed figures).

use anyhow::{Context, bail};
use qsac::plot::{Labels, Series, ensure_fonts, line_chart_png_svg};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

const METHODS: [&str; 3] = ["forward", "adjoint", "parameter_shift"];
const QUBITS: [usize; 6] = [2, 4, 6, 8, 10, 12];
const LAYERS: [usize; 5] = [1, 2, 5, 10, 20];
const BATCHES: [usize; 2] = [1, 256];

/// `(qubits, layers, batch, method)` to the median in ms, for the cells that ran.
type Medians = BTreeMap<(usize, usize, usize, String), f64>;

/// Median of one criterion benchmark, in ms, if it ran.
fn criterion_median_ms(dir: &Path, method: &str, id: &str) -> Option<f64> {
    let f = dir.join(method).join(id).join("new").join("estimates.json");
    let text = std::fs::read_to_string(f).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    Some(v["median"]["point_estimate"].as_f64()? / 1e6)
}

fn from_criterion(dir: &Path) -> Medians {
    let mut m = Medians::new();
    for n in QUBITS {
        for l in LAYERS {
            for b in BATCHES {
                for method in METHODS {
                    let id = format!("q{n}_l{l}_b{b}");
                    if let Some(ms) = criterion_median_ms(dir, method, &id) {
                        m.insert((n, l, b, method.to_string()), ms);
                    }
                }
            }
        }
    }
    m
}

fn from_csv(path: &Path) -> anyhow::Result<Medians> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut m = Medians::new();
    for (i, line) in text.lines().enumerate().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let parsed = match f.as_slice() {
            [n, l, b, method, ms] => (|| {
                Some((
                    (
                        n.parse().ok()?,
                        l.parse().ok()?,
                        b.parse().ok()?,
                        method.to_string(),
                    ),
                    ms.parse::<f64>().ok().filter(|v| *v > 0.0)?,
                ))
            })(),
            _ => None,
        };
        let Some((key, ms)) = parsed else {
            bail!(
                "{} line {}: expected qubits,layers,batch,method,median_ms, got {line:?}",
                path.display(),
                i + 1
            );
        };
        m.insert(key, ms);
    }
    Ok(m)
}

/// Every grid cell that ran, as CSV rows in the bench's order of qubits, layers, batch.
fn medians_csv(m: &Medians) -> String {
    let mut out = String::from("qubits,layers,batch,method,median_ms\n");
    for n in QUBITS {
        for l in LAYERS {
            for b in BATCHES {
                for method in METHODS {
                    if let Some(ms) = m.get(&(n, l, b, method.to_string())) {
                        let _ = writeln!(out, "{n},{l},{b},{method},{ms:.6}");
                    }
                }
            }
        }
    }
    out
}

/// `(x, log10 ms)` of `method` over `cells` (x and the cell's key), where it ran.
fn series(
    m: &Medians,
    method: &str,
    cells: &[(f64, (usize, usize, usize))],
) -> (Vec<f64>, Vec<f64>) {
    cells
        .iter()
        .filter_map(|&(x, (n, l, b))| {
            m.get(&(n, l, b, method.to_string()))
                .map(|ms| (x, ms.log10()))
        })
        .unzip()
}

fn draw(
    stem: &Path,
    title: &str,
    x: &str,
    owned: &[(String, Vec<f64>, Vec<f64>)],
) -> anyhow::Result<()> {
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
    let labels = Labels {
        title,
        x,
        y: "log10(median ms)",
    };
    line_chart_png_svg(stem, &labels, &s)
        .with_context(|| format!("writing {}.png/.svg", stem.display()))?;
    println!("wrote {}.png and .svg", stem.display());
    Ok(())
}

fn main() -> anyhow::Result<()> {
    ensure_fonts();
    let input = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("target/criterion/grid"));
    let (medians, dir) = if input.is_file() {
        let dir = input.parent().unwrap_or(Path::new(".")).to_path_buf();
        (from_csv(&input)?, dir)
    } else if input.is_dir() {
        let m = from_criterion(&input);
        let out = input.join("medians.csv");
        qsac::rl::train::write_atomic(&out, medians_csv(&m).as_bytes())
            .with_context(|| format!("writing {}", out.display()))?;
        println!("wrote {}", out.display());
        (m, input)
    } else {
        bail!(
            "{} not found: run `cargo bench --bench circuits -- grid` first, or give a \
             medians.csv",
            input.display()
        );
    };
    let mut owned = Vec::new();
    for batch in BATCHES {
        let cells: Vec<_> = LAYERS.iter().map(|&l| (l as f64, (6, l, batch))).collect();
        for m in ["adjoint", "parameter_shift", "forward"] {
            let (x, y) = series(&medians, m, &cells);
            owned.push((format!("{m}, batch {batch}"), x, y));
        }
    }
    draw(
        &dir.join("scaling_layers"),
        "Gradient time vs depth (6 qubits, f64, one thread)",
        "layers",
        &owned,
    )?;
    let cells: Vec<_> = QUBITS.iter().map(|&n| (n as f64, (n, 5, 1))).collect();
    let owned: Vec<_> = ["adjoint", "parameter_shift", "forward"]
        .iter()
        .map(|m| {
            let (x, y) = series(&medians, m, &cells);
            (m.to_string(), x, y)
        })
        .collect();
    draw(
        &dir.join("scaling_qubits"),
        "Gradient time vs width (5 layers, batch 1, f64, one thread)",
        "qubits",
        &owned,
    )
}
