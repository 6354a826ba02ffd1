//! Plots adjoint vs parameter-shift gradient time against circuit depth and width from the
//! criterion `grid` results (`cargo bench --bench circuits -- grid` first), or from a
//! `medians.csv` this example wrote before, as PNG and SVG beside its input:
//! `scaling_layers` (6 qubits, batch 1 and 256, one thread, time against layers) and
//! `scaling_qubits` (5 layers, batch 1, time against qubits 2-24: forward, adjoint and
//! parameter shift on one thread, and forward and adjoint on every thread where the bench ran
//! them, `forward_threads{T}` / `adjoint_threads{T}`, from 6 qubits). The y axis is the
//! median in ms on a log axis: the methods differ by orders of magnitude. Cells that did not run (a
//! partial or filtered bench) are left out of the lines. From criterion, every cell's median
//! also goes to `medians.csv` beside them (`qubits,layers,batch,method,threads,median_ms`; a
//! `medians.csv` without the `threads` column, as written before the threaded cells, reads
//! as one thread).
//!
//! Run: `cargo run --release --example plot_gradient_scaling [-- CRITERION_DIR | MEDIANS_CSV]`
//! (for example `-- results/gradient_scaling/medians.csv` redraws the committed figures).

use anyhow::{Context, bail};
use qsac::plot::{
    ChartStyle, Labels, Scale, Series, display_name, ensure_fonts, line_chart_styled,
};
use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

const METHODS: [&str; 3] = ["forward", "adjoint", "parameter_shift"];
/// The methods the bench also runs on every thread (`{method}_threads{T}`).
const THREADED: [&str; 2] = ["forward", "adjoint"];
/// Qubits 14 and up ran at 5 layers, batch 1 only.
const QUBITS: [usize; 12] = [2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24];
const LAYERS: [usize; 5] = [1, 2, 5, 10, 20];
const BATCHES: [usize; 2] = [1, 256];

/// `(qubits, layers, batch, method, threads)` to the median in ms, for the cells that ran.
type Key = (usize, usize, usize, String, usize);
type Medians = BTreeMap<Key, f64>;

/// Median of one criterion benchmark, in ms, if it ran.
fn criterion_median_ms(dir: &Path, method: &str, id: &str) -> Option<f64> {
    let f = dir.join(method).join(id).join("new").join("estimates.json");
    let text = std::fs::read_to_string(f).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    Some(v["median"]["point_estimate"].as_f64()? / 1e6)
}

/// The criterion benchmark directories of `dir` as `(directory, method, threads)`: the
/// one-thread methods, and every `{method}_threads{T}` present.
fn criterion_methods(dir: &Path) -> Vec<(String, &'static str, usize)> {
    let mut out: Vec<_> = METHODS.iter().map(|&m| (m.to_string(), m, 1)).collect();
    let names: BTreeSet<String> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .filter_map(|e| e.ok()?.file_name().into_string().ok())
        .collect();
    for name in names {
        for m in THREADED {
            let t = name
                .strip_prefix(m)
                .and_then(|r| r.strip_prefix("_threads"))
                .and_then(|t| t.parse::<usize>().ok());
            if let Some(t) = t {
                out.push((name.clone(), m, t));
            }
        }
    }
    out
}

fn from_criterion(dir: &Path) -> Medians {
    let methods = criterion_methods(dir);
    let mut m = Medians::new();
    for n in QUBITS {
        for l in LAYERS {
            for b in BATCHES {
                for (bench, method, threads) in &methods {
                    let id = format!("q{n}_l{l}_b{b}");
                    if let Some(ms) = criterion_median_ms(dir, bench, &id) {
                        m.insert((n, l, b, method.to_string(), *threads), ms);
                    }
                }
            }
        }
    }
    m
}

/// One row of `medians.csv`: `qubits,layers,batch,method[,threads],median_ms`.
fn csv_row(f: &[&str]) -> Option<(Key, f64)> {
    let (n, l, b, method, threads, ms) = match *f {
        [n, l, b, method, ms] => (n, l, b, method, "1", ms),
        [n, l, b, method, threads, ms] => (n, l, b, method, threads, ms),
        _ => return None,
    };
    Some((
        (
            n.parse().ok()?,
            l.parse().ok()?,
            b.parse().ok()?,
            method.to_string(),
            threads.parse().ok().filter(|t| *t > 0)?,
        ),
        ms.parse::<f64>().ok().filter(|v| *v > 0.0)?,
    ))
}

fn from_csv(path: &Path) -> anyhow::Result<Medians> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut lines = text.lines().enumerate();
    let width = match lines.next().map(|(_, h)| h.trim()) {
        Some("qubits,layers,batch,method,median_ms") => 5,
        Some("qubits,layers,batch,method,threads,median_ms") => 6,
        h => bail!(
            "{}: expected the header qubits,layers,batch,method[,threads],median_ms, got {h:?}",
            path.display()
        ),
    };
    let mut m = Medians::new();
    for (i, line) in lines {
        let f: Vec<&str> = line.split(',').collect();
        let parsed = if f.len() == width { csv_row(&f) } else { None };
        let Some((key, ms)) = parsed else {
            bail!(
                "{} line {}: expected {} fields (qubits,layers,batch,method{},median_ms), got \
                 {line:?}",
                path.display(),
                i + 1,
                width,
                if width == 6 { ",threads" } else { "" }
            );
        };
        m.insert(key, ms);
    }
    Ok(m)
}

/// The thread counts in `m`, one first.
fn thread_counts(m: &Medians) -> BTreeSet<usize> {
    m.keys().map(|k| k.4).collect()
}

/// Every grid cell that ran, as CSV rows in the bench's order of qubits, layers, batch.
fn medians_csv(m: &Medians) -> String {
    let threads = thread_counts(m);
    let mut out = String::from("qubits,layers,batch,method,threads,median_ms\n");
    for n in QUBITS {
        for l in LAYERS {
            for b in BATCHES {
                for &t in &threads {
                    for method in METHODS {
                        if let Some(ms) = m.get(&(n, l, b, method.to_string(), t)) {
                            let _ = writeln!(out, "{n},{l},{b},{method},{t},{ms:.6}");
                        }
                    }
                }
            }
        }
    }
    out
}

fn thread_label(t: usize) -> String {
    if t == 1 {
        "1 thread".to_string()
    } else {
        format!("{t} threads")
    }
}

/// `(x, ms)` of `method` on `threads` over `cells` (x and the cell's key), where it ran.
fn series(
    m: &Medians,
    method: &str,
    threads: usize,
    cells: &[(f64, (usize, usize, usize))],
) -> (Vec<f64>, Vec<f64>) {
    cells
        .iter()
        .filter_map(|&(x, (n, l, b))| {
            m.get(&(n, l, b, method.to_string(), threads))
                .map(|&ms| (x, ms))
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
        y: "median time (ms)",
    };
    let log_y = ChartStyle {
        y: Scale::Log,
        ..ChartStyle::default()
    };
    line_chart_styled(stem, &labels, &s, &log_y)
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
            let (x, y) = series(&medians, m, 1, &cells);
            owned.push((format!("{}, batch {batch}", display_name(m)), x, y));
        }
    }
    draw(
        &dir.join("scaling_layers"),
        "Gradient time vs depth (6 qubits, f64, one thread)",
        "layers",
        &owned,
    )?;
    let cells: Vec<_> = QUBITS.iter().map(|&n| (n as f64, (n, 5, 1))).collect();
    let mut owned = Vec::new();
    for t in thread_counts(&medians) {
        for m in ["adjoint", "parameter_shift", "forward"] {
            let (x, y) = series(&medians, m, t, &cells);
            owned.push((format!("{}, {}", display_name(m), thread_label(t)), x, y));
        }
    }
    draw(
        &dir.join("scaling_qubits"),
        "Gradient time vs width (5 layers, batch 1, f64)",
        "qubits",
        &owned,
    )
}
