//! `qsac plot curve LOG.csv...`: learning curves redrawn from training logs (`log.csv` of
//! `qsac train`, `episodes.csv` of a campaign cell), without rerunning anything. Logs that
//! share a label are runs of one curve (mean and one-std band over them); the deterministic
//! benchmark's mean is the reference line, as in the figures `train` and `reproduce` draw.
//! A log's default label is its run's name: the arm of a campaign cell (its `summary.json`),
//! the config of a `train` run (its `run.json`), else the directory's name. Logs under one
//! label whose runs record different configs are refused: their mean would be no one's.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::{Args, Subcommand};

use crate::experiments::plots::{curve_over_runs, learning_curve};
use crate::experiments::reference::{REFERENCE_EPISODES, benchmark_reference};
use crate::rl::env::ArmConfig;

/// `qsac plot`'s subcommands.
#[derive(Subcommand, Debug)]
pub enum PlotCommand {
    /// Learning curves (20-episode average return) from training logs, as PNG and SVG.
    Curve(CurveArgs),
}

/// Options of `qsac plot curve`.
#[derive(Args, Debug)]
pub struct CurveArgs {
    /// Training logs: CSV files with a `return` column, one row per episode.
    #[arg(required = true)]
    pub logs: Vec<PathBuf>,
    /// One label per log (logs with the same label are averaged as runs of one curve);
    /// default: the arm (campaign cell) or config name (`train` run) its directory records,
    /// else the directory's name.
    #[arg(long = "label")]
    pub labels: Vec<String>,
    /// Output path without extension: writes `<out>.png` and `<out>.svg`.
    #[arg(long)]
    pub out: PathBuf,
    /// Title of the figure.
    #[arg(long, default_value = "learning curve")]
    pub title: String,
    /// Moving-average window in episodes.
    #[arg(long, default_value_t = 20)]
    pub window: usize,
}

/// Run a `qsac plot` subcommand.
pub fn run(cmd: PlotCommand) -> anyhow::Result<()> {
    match cmd {
        PlotCommand::Curve(args) => curve(args),
    }
}

fn curve(args: CurveArgs) -> anyhow::Result<()> {
    if args.window == 0 {
        bail!("--window must be at least 1");
    }
    if !args.labels.is_empty() && args.labels.len() != args.logs.len() {
        bail!(
            "{} --label values for {} logs: give one per log or none",
            args.labels.len(),
            args.logs.len()
        );
    }
    // Every log is read and checked before anything is drawn.
    let mut runs: BTreeMap<String, Vec<Vec<f64>>> = BTreeMap::new();
    let mut order: Vec<String> = Vec::new();
    // The first log of each label that records its config, and that config.
    let mut configs: BTreeMap<String, (&Path, serde_json::Value)> = BTreeMap::new();
    for (i, log) in args.logs.iter().enumerate() {
        let recorded = recorded_run(log)?;
        let label = match (args.labels.get(i), &recorded) {
            (Some(l), _) => l.clone(),
            (None, Some(r)) => r.name.clone(),
            (None, None) => default_label(log),
        };
        if let Some(r) = recorded {
            match configs.get(&label) {
                Some((first, config)) if *config != r.config => bail!(
                    "{} and {} are runs of different configs ({} and {}), so they cannot be \
                     averaged as one curve {label:?}; give them different --label values",
                    first.display(),
                    log.display(),
                    recorded_file(first),
                    r.file
                ),
                Some(_) => {}
                None => {
                    configs.insert(label.clone(), (log, r.config));
                }
            }
        }
        let returns = read_returns(log)?;
        if !runs.contains_key(&label) {
            order.push(label.clone());
        }
        runs.entry(label).or_default().push(returns);
    }
    let curves: Vec<_> = order
        .iter()
        .map(|label| curve_over_runs(label, &runs[label], args.window))
        .collect();
    let reference = benchmark_reference(&ArmConfig::default(), REFERENCE_EPISODES)
        .context("the deterministic benchmark's reference")?;
    // The figure's files are the stem's with the extension replaced (`curve.png` and
    // `curve` both give curve.png and curve.svg): named as written.
    let (png, svg) = (
        args.out.with_extension("png"),
        args.out.with_extension("svg"),
    );
    learning_curve(
        &args.out,
        &args.title,
        &curves,
        reference.mu,
        reference.sigma,
    )
    .with_context(|| format!("writing {} and {}", png.display(), svg.display()))?;
    for label in &order {
        println!("{label}: {} run(s)", runs[label].len());
    }
    println!("{} and {}", png.display(), svg.display());
    Ok(())
}

/// What the directory of a log records about its run: its name (arm or config) and its
/// config without the seed (runs of one config differ only there).
struct RecordedRun {
    name: String,
    config: serde_json::Value,
    /// The file it was read from, for messages.
    file: String,
}

/// The record beside `log`: a campaign cell's `summary.json` (`arm`, `config`), or a
/// `train` run's `run.json` (`config`).
fn recorded_file(log: &Path) -> String {
    let dir = log.parent().unwrap_or(Path::new("."));
    ["summary.json", "run.json"]
        .iter()
        .map(|f| dir.join(f))
        .find(|p| p.is_file())
        .map_or_else(|| "no record".into(), |p| p.display().to_string())
}

/// The run `log` belongs to, if its directory records one (see [`RecordedRun`]).
fn recorded_run(log: &Path) -> anyhow::Result<Option<RecordedRun>> {
    let dir = log.parent().unwrap_or(Path::new("."));
    for file in ["summary.json", "run.json"] {
        let path = dir.join(file);
        if !path.is_file() {
            continue;
        }
        let text = crate::input::read_text(&path)
            .with_context(|| format!("reading {}", path.display()))?;
        let Ok(serde_json::Value::Object(mut record)) = serde_json::from_str(&text) else {
            continue;
        };
        let Some(mut config) = record.remove("config") else {
            continue;
        };
        if let Some(train) = config.get_mut("train").and_then(|t| t.as_object_mut()) {
            train.remove("seed");
        }
        let name = record
            .get("arm")
            .or_else(|| config.get("name"))
            .and_then(|n| n.as_str())
            .map(str::to_string);
        if let Some(name) = name {
            return Ok(Some(RecordedRun {
                name,
                config,
                file: path.display().to_string(),
            }));
        }
    }
    Ok(None)
}

/// The name of the directory holding `log` (or the file's stem at the top level).
fn default_label(log: &Path) -> String {
    log.parent()
        .and_then(Path::file_name)
        .or_else(|| log.file_stem())
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "run".into())
}

/// The `return` column of a CSV training log; every row must have a finite value.
fn read_returns(log: &Path) -> anyhow::Result<Vec<f64>> {
    let text =
        crate::input::read_text(log).with_context(|| format!("reading {}", log.display()))?;
    let mut reader = csv::Reader::from_reader(text.as_bytes());
    let headers = reader
        .headers()
        .with_context(|| format!("reading {}", log.display()))?
        .clone();
    let Some(col) = headers.iter().position(|h| h == "return") else {
        bail!(
            "{}: no `return` column (columns: {headers:?})",
            log.display()
        );
    };
    let mut returns = Vec::new();
    for (i, row) in reader.records().enumerate() {
        let row = row.with_context(|| format!("{}: row {}", log.display(), i + 2))?;
        let cell = row.get(col).unwrap_or("");
        match cell.parse::<f64>() {
            Ok(v) if v.is_finite() => returns.push(v),
            _ => bail!(
                "{}: row {}: `return` is {cell:?}, not a finite number",
                log.display(),
                i + 2
            ),
        }
    }
    if returns.is_empty() {
        bail!("{}: no episodes", log.display());
    }
    Ok(returns)
}
