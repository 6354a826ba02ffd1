//! A campaign on a Slurm cluster (`qsac campaign slurm`): a batch script that runs the cells
//! not yet done as a job array (one CPU each, `qsac campaign cell --index
//! $SLURM_ARRAY_TASK_ID`), its time limit from the measured cost of finished cells, and an
//! aggregation job that runs `qsac campaign report` once every task has succeeded
//! (`--dependency=afterok`). Submitting calls `sbatch`; waiting polls `squeue` and reads the
//! jobs' final states from `scontrol`.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use crate::experiments::campaign::cell::CampaignDirs;
use crate::experiments::campaign::runner::status;
use crate::experiments::campaign::spec::Campaign;
use crate::rl::train::write_atomic;

/// Errors of the Slurm front end.
#[derive(Debug, thiserror::Error)]
pub enum SlurmError {
    /// Reading or writing a script failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A Slurm command (`sbatch`, `scontrol`, `squeue`) could not be run or failed.
    #[error("running {command}: {reason}")]
    Command {
        /// The command line.
        command: String,
        /// Its error or output.
        reason: String,
    },
    /// A `--time` that is none of Slurm's formats.
    #[error("--time {0:?}: expected minutes, HH:MM:SS or D-HH:MM:SS")]
    BadTime(String),
    #[error(
        "campaign {campaign}: all {cells} cells are done, so there is no job array to write \
         (nothing was written); `qsac campaign report` aggregates them"
    )]
    /// Every cell is done: no array to write.
    NothingToDo {
        /// Name of the campaign.
        campaign: String,
        /// Its cells.
        cells: usize,
    },
    #[error(
        "Slurm job {job} ended {state}; its output is in {logs}. A cell stopped by its time \
         limit was checkpointed first: submitting the campaign again resumes it"
    )]
    /// A submitted job did not end `COMPLETED`.
    JobFailed {
        /// The job id.
        job: String,
        /// Its final Slurm state.
        state: String,
        /// Directory of its output files.
        logs: PathBuf,
    },
}

/// How the scripts are written.
#[derive(Clone, Debug)]
pub struct SlurmOptions {
    /// Slurm partition (`--partition`); `None`: the cluster's default.
    pub partition: Option<String>,
    /// Per-task time limit; `None`: from the measured cell cost.
    pub time: Option<String>,
    /// The qsac binary the tasks run.
    pub exe: PathBuf,
    /// The tasks' working directory.
    pub workdir: PathBuf,
    /// The campaign file and the two roots, as the tasks should name them.
    pub campaign_file: PathBuf,
    /// Root of the committed results.
    pub results_root: PathBuf,
    /// Root of the checkpoints and locks.
    pub runs_root: PathBuf,
}

/// What [`write_scripts`] wrote.
#[derive(Clone, Debug)]
pub struct SlurmScripts {
    /// The job array script (one task per cell to do).
    pub cells: PathBuf,
    /// The aggregation job's script (`campaign report`).
    pub report: PathBuf,
    /// Directory of the jobs' output files.
    pub logs: PathBuf,
    /// The cell indices of the array (those not done).
    pub indices: Vec<usize>,
    /// The per-task time limit written (`D-HH:MM:SS`).
    pub time: String,
    /// How the time limit was chosen.
    pub time_reason: String,
}

/// Seconds ahead of a task's time limit that Slurm sends it SIGTERM (`#SBATCH --signal`):
/// time to finish the episode it is in and write the checkpoint (an episode of the
/// costliest arm takes seconds; a checkpoint of its replay memory well under a minute).
pub const GRACE_S: u32 = 300;

/// `0-3,5,7-9` for `[0, 1, 2, 3, 5, 7, 8, 9]` (sorted input).
pub fn array_spec(indices: &[usize]) -> String {
    let mut parts = Vec::new();
    let mut i = 0;
    while i < indices.len() {
        let mut j = i;
        while j + 1 < indices.len() && indices[j + 1] == indices[j] + 1 {
            j += 1;
        }
        parts.push(if i == j {
            indices[i].to_string()
        } else {
            format!("{}-{}", indices[i], indices[j])
        });
        i = j + 1;
    }
    parts.join(",")
}

/// Slurm's `D-HH:MM:SS` for `seconds` (rounded up to the minute).
pub fn slurm_time(seconds: f64) -> String {
    let m = (seconds / 60.0).ceil().max(1.0) as u64;
    format!("{}-{:02}:{:02}:00", m / 1440, (m / 60) % 24, m % 60)
}

fn check_time(t: &str) -> Result<(), SlurmError> {
    let ok = |s: &str| !s.is_empty() && s.chars().all(|c| c.is_ascii_digit());
    let (days, rest) = t.split_once('-').unwrap_or(("0", t));
    let fields: Vec<&str> = rest.split(':').collect();
    if ok(days) && (1..=3).contains(&fields.len()) && fields.iter().all(|f| ok(f)) {
        Ok(())
    } else {
        Err(SlurmError::BadTime(t.to_string()))
    }
}

fn quote(p: &Path) -> String {
    format!("'{}'", p.display().to_string().replace('\'', r"'\''"))
}

/// Writes `cells.sbatch` and `report.sbatch` under `<work>/slurm/`.
pub fn write_scripts(
    campaign: &Campaign,
    dirs: &CampaignDirs,
    prints: &[String],
    opts: &SlurmOptions,
) -> Result<SlurmScripts, SlurmError> {
    if let Some(t) = &opts.time {
        check_time(t)?;
    }
    let (rows, states) = status(campaign, dirs, prints);
    let indices: Vec<usize> = states
        .iter()
        .filter(|(_, s)| !s.is_done())
        .map(|(c, _)| c.index)
        .collect();
    if indices.is_empty() {
        // An empty `--array=` is a script sbatch rejects with a message about its syntax.
        return Err(SlurmError::NothingToDo {
            campaign: campaign.name.clone(),
            cells: states.len(),
        });
    }
    let measured = rows
        .iter()
        .filter_map(|r| r.cell_cpu_s)
        .fold(None, |m: Option<f64>, c| Some(m.map_or(c, |m| m.max(c))));
    let (time, time_reason) = match (&opts.time, measured) {
        (Some(t), _) => (t.clone(), "given with --time".to_string()),
        (None, Some(c)) => (
            slurm_time(1.5 * c + 600.0),
            format!(
                "1.5 x the costliest arm's measured cell ({:.1} CPU h) + 10 min",
                c / 3600.0
            ),
        ),
        (None, None) => (
            "2-00:00:00".to_string(),
            "no cell measured yet: two days (pass --time to choose)".to_string(),
        ),
    };
    let dir = dirs.work.join("slurm");
    let logs = dir.join("logs");
    std::fs::create_dir_all(&logs).map_err(|source| SlurmError::Io {
        path: logs.clone(),
        source,
    })?;
    let partition = opts
        .partition
        .as_ref()
        .map(|p| format!("#SBATCH --partition={p}\n"))
        .unwrap_or_default();
    let args = format!(
        "{} --results {} --runs {}",
        quote(&opts.campaign_file),
        quote(&opts.results_root),
        quote(&opts.runs_root)
    );
    let head = |job: &str, out: &str| {
        format!(
            "#!/bin/bash\n# Written by `qsac campaign slurm` for campaign {name}.\n\
             #SBATCH --job-name=qsac-{name}-{job}\n#SBATCH --ntasks=1\n\
             #SBATCH --cpus-per-task=1\n{partition}#SBATCH --chdir={workdir}\n\
             #SBATCH --output={logs}/{out}\n",
            name = campaign.name,
            workdir = opts.workdir.display(),
            logs = logs.display(),
        )
    };
    let cells_text = format!(
        "{}#SBATCH --array={}\n#SBATCH --time={time}\n# Time limit: {time_reason}. SIGTERM \
         {GRACE_S} s ahead of it (to qsac itself: `exec` makes it the batch shell) checkpoints \
         the cell after its episode; a task stopped so resumes from its checkpoint when \
         submitted again.\n#SBATCH --signal=B:TERM@{GRACE_S}\nset -euo \
         pipefail\nexport RAYON_NUM_THREADS=1\nexec {} campaign cell {args} --index \
         \"$SLURM_ARRAY_TASK_ID\"\n",
        head("cells", "cell_%a.out"),
        array_spec(&indices),
        quote(&opts.exe),
    );
    let report_text = format!(
        "{}#SBATCH --time=0-01:00:00\nset -euo pipefail\nexec {} campaign report {args}\n",
        head("report", "report.out"),
        quote(&opts.exe),
    );
    let cells = dir.join("cells.sbatch");
    let report = dir.join("report.sbatch");
    write_atomic(&cells, cells_text.as_bytes()).map_err(|e| SlurmError::Io {
        path: cells.clone(),
        source: std::io::Error::other(e.to_string()),
    })?;
    write_atomic(&report, report_text.as_bytes()).map_err(|e| SlurmError::Io {
        path: report.clone(),
        source: std::io::Error::other(e.to_string()),
    })?;
    Ok(SlurmScripts {
        cells,
        report,
        logs,
        indices,
        time,
        time_reason,
    })
}

fn run(cmd: &mut Command) -> Result<String, SlurmError> {
    let command = format!("{cmd:?}");
    let out = cmd.output().map_err(|e| SlurmError::Command {
        command: command.clone(),
        reason: e.to_string(),
    })?;
    if !out.status.success() {
        return Err(SlurmError::Command {
            command,
            reason: format!(
                "{}: {}",
                out.status,
                String::from_utf8_lossy(&out.stderr).trim()
            ),
        });
    }
    Ok(String::from_utf8_lossy(&out.stdout).trim().to_string())
}

/// The job ids `sbatch` gave: the array (if any cell was to do) and the report.
#[derive(Clone, Debug)]
pub struct Submitted {
    /// The array's job id (`None` when no cell was to do).
    pub cells: Option<String>,
    /// The report job's id.
    pub report: String,
}

/// Submits the array and the report job after it.
pub fn submit(scripts: &SlurmScripts) -> Result<Submitted, SlurmError> {
    let id = |s: String| s.split(';').next().unwrap_or_default().to_string();
    let cells = if scripts.indices.is_empty() {
        None
    } else {
        Some(id(run(Command::new("sbatch")
            .arg("--parsable")
            .arg(&scripts.cells))?))
    };
    let mut cmd = Command::new("sbatch");
    cmd.arg("--parsable");
    if let Some(c) = &cells {
        // A task that fails, or stops at its time limit (checkpointed: SIGTERM), can never
        // satisfy `afterok`: without this the report job would wait in the queue forever,
        // and so would `--wait`.
        cmd.arg(format!("--dependency=afterok:{c}"))
            .arg("--kill-on-invalid-dep=yes");
    }
    let report = id(run(cmd.arg(&scripts.report))?);
    Ok(Submitted { cells, report })
}

/// Every `JobState=` of `scontrol show job` (one per array task).
fn job_states(job: &str) -> Result<Vec<String>, SlurmError> {
    let text = run(Command::new("scontrol").args(["-o", "show", "job", job]))?;
    Ok(text
        .lines()
        .filter_map(|l| {
            l.split_whitespace()
                .find_map(|f| f.strip_prefix("JobState="))
                .map(str::to_string)
        })
        .collect())
}

/// Waits until both jobs have left the queue, then checks that every task completed.
pub fn wait(sub: &Submitted, logs: &Path, poll: Duration) -> Result<(), SlurmError> {
    let ids: Vec<&str> = sub
        .cells
        .iter()
        .map(String::as_str)
        .chain([sub.report.as_str()])
        .collect();
    loop {
        let q = run(Command::new("squeue").args(["-h", "-o", "%i %T", "-j", &ids.join(",")]))?;
        if q.is_empty() {
            break;
        }
        std::thread::sleep(poll);
    }
    for job in ids {
        let states = job_states(job)?;
        if let Some(bad) = states.iter().find(|s| *s != "COMPLETED") {
            return Err(SlurmError::JobFailed {
                job: job.to_string(),
                state: bad.clone(),
                logs: logs.to_path_buf(),
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn array_specs_and_times() {
        assert_eq!(array_spec(&[0, 1, 2, 3, 5, 7, 8, 9]), "0-3,5,7-9");
        assert_eq!(array_spec(&[4]), "4");
        assert_eq!(array_spec(&[]), "");
        assert_eq!(slurm_time(59.0), "0-00:01:00");
        assert_eq!(slurm_time(3600.0 * 25.0 + 61.0), "1-01:02:00");
        for ok in ["90", "1:30:00", "2-00:00:00", "10:00"] {
            assert!(check_time(ok).is_ok(), "{ok}");
        }
        for bad in ["", "1h", "2-", "1:2:3:4", "-1"] {
            assert!(check_time(bad).is_err(), "{bad}");
        }
    }
}
