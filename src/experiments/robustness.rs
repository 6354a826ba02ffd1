//! A trained policy's returns under noise: the sweep behind `qsac robustness`. Each point
//! evaluates a policy's deterministic actor on the benchmark's episodes with one noise
//! strength (every named key of a [`NoiseModel`] set to it) on every quantum layer of the
//! actor, on the exact density-matrix backend (strength 0 is the noiseless statevector
//! path), read out exactly or with a number of shots (drawn from the exact state). The
//! sweep's results are one CSV row per point and a figure of return against strength,
//! with the deterministic inverse-kinematics benchmark on the same episodes as reference.

use std::path::{Path, PathBuf};

use qsac_circuits::NoiseModel;
use qsac_circuits::ir::noise::NoiseError;

use crate::experiments::run::{
    ActorReadout, RunError, evaluate_checkpoint_sampled, load_policy_sampled,
    load_policy_with_noise,
};
use crate::plot::{ChartStyle, Labels, PlotError, Scale, Series, display_name, line_chart_styled};
use crate::rl::ik_policy::{DEFAULT_C1, DEFAULT_C2, IkPolicy, run_benchmark};
use crate::rl::train::write_atomic;

/// Errors of a sweep, each naming what is wrong before any point is evaluated.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The noise model at one strength is invalid.
    #[error("--noise {keys:?} at strength {strength}: {source}")]
    Noise {
        /// The `--noise` keys, as given.
        keys: String,
        /// The strength.
        strength: f64,
        /// The noise error.
        source: NoiseError,
    },
    /// A list of the sweep is empty.
    #[error("{what} must not be empty")]
    Empty {
        /// Which list (policies, strengths, ...).
        what: &'static str,
    },
    /// Zero episodes per point.
    #[error("--episodes must be at least 1")]
    NoEpisodes,
    /// A noise key given twice.
    #[error("--noise: the key {key:?} is given twice")]
    DuplicateKey {
        /// The key.
        key: String,
    },
    /// A policy label given twice.
    #[error("--policy {label:?} is given twice")]
    DuplicateLabel {
        /// The label.
        label: String,
    },
    /// A policy file could not be loaded.
    #[error("policy {label:?} ({path}): {source}")]
    Policy {
        /// Its label.
        label: String,
        /// The checkpoint or policy file.
        path: PathBuf,
        /// The load error.
        source: Box<RunError>,
    },
    /// Evaluating a point failed.
    #[error(transparent)]
    Run(#[from] RunError),
    /// The figure could not be drawn.
    #[error(transparent)]
    Plot(#[from] PlotError),
}

/// What a sweep evaluates: every policy at every strength and every shot count.
#[derive(Clone, Debug)]
pub struct SweepSpec {
    /// `(label, checkpoint or policy file)`.
    pub policies: Vec<(String, PathBuf)>,
    /// The [`NoiseModel`] keys (those of `--noise`) that the strength is given to.
    pub keys: Vec<String>,
    /// Noise strengths, each given to every key.
    pub strengths: Vec<f64>,
    /// Shots per `<Z>` readout; 0 is the exact expectation.
    pub shots: Vec<usize>,
    /// Evaluation episodes per point.
    pub episodes: usize,
    /// Seed of the evaluation's environment (the same episodes at every point).
    pub seed: u64,
}

/// One evaluated point of a sweep.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepPoint {
    /// The policy's label.
    pub label: String,
    /// The noise strength.
    pub strength: f64,
    /// `None`: the exact expectation.
    pub shots: Option<usize>,
    /// Episodes evaluated.
    pub episodes: usize,
    /// Mean return.
    pub mean_return: f64,
    /// Sample standard deviation of the return.
    pub std_return: f64,
    /// Episodes that did not reach the target.
    pub failed: usize,
    /// Mean steps per episode.
    pub mean_steps: f64,
}

impl SweepPoint {
    /// Standard error of the mean return.
    pub fn sem_return(&self) -> f64 {
        self.std_return / (self.episodes as f64).sqrt()
    }
}

impl SweepSpec {
    /// The noise model at `strength` (`None` at 0: the noiseless path).
    pub fn noise_at(&self, strength: f64) -> Result<Option<NoiseModel>, SweepError> {
        let text: Vec<String> = self
            .keys
            .iter()
            .map(|k| format!("{k}={strength}"))
            .collect();
        let model: NoiseModel = text.join(",").parse().map_err(|source| SweepError::Noise {
            keys: self.keys.join(","),
            strength,
            source,
        })?;
        Ok((strength != 0.0).then_some(model))
    }

    /// Everything that can be wrong, checked before the first evaluation: empty lists,
    /// unknown keys, strengths outside [0, 1], unreadable policies, an actor without a
    /// quantum layer.
    pub fn validate(&self) -> Result<(), SweepError> {
        if self.policies.is_empty() {
            return Err(SweepError::Empty { what: "--policy" });
        }
        if self.keys.is_empty() {
            return Err(SweepError::Empty { what: "--noise" });
        }
        if self.strengths.is_empty() {
            return Err(SweepError::Empty {
                what: "--strengths",
            });
        }
        if self.shots.is_empty() {
            return Err(SweepError::Empty { what: "--shots" });
        }
        if self.episodes == 0 {
            return Err(SweepError::NoEpisodes);
        }
        // Each strength goes to every key once: a repeated key is a typo, not a setting.
        for (i, key) in self.keys.iter().enumerate() {
            if self.keys[..i].contains(key) {
                return Err(SweepError::DuplicateKey { key: key.clone() });
            }
        }
        let mut models = Vec::new();
        for &s in &self.strengths {
            models.push(self.noise_at(s)?);
        }
        // Any strength's model (and any shot count) checks that the actor has a quantum
        // layer and that the readout builds.
        let probe = ActorReadout {
            noise: models.iter().flatten().next().copied(),
            shots: self.shots.iter().copied().find(|&s| s > 0),
            trajectories: None,
        };
        for (i, (label, path)) in self.policies.iter().enumerate() {
            if self.policies[..i].iter().any(|(l, _)| l == label) {
                return Err(SweepError::DuplicateLabel {
                    label: label.clone(),
                });
            }
            load_policy_sampled(path, &probe).map_err(|e| SweepError::Policy {
                label: label.clone(),
                path: path.clone(),
                source: Box::new(e),
            })?;
        }
        Ok(())
    }
}

/// Evaluates every point of `spec` (validated first), calling `progress` after each.
pub fn run_sweep(
    spec: &SweepSpec,
    progress: &mut dyn FnMut(&SweepPoint),
) -> Result<Vec<SweepPoint>, SweepError> {
    spec.validate()?;
    let mut points = Vec::new();
    for (label, path) in &spec.policies {
        for (&strength, &shots) in spec
            .strengths
            .iter()
            .flat_map(|s| spec.shots.iter().map(move |n| (s, n)))
        {
            let readout = ActorReadout {
                noise: spec.noise_at(strength)?,
                shots: (shots > 0).then_some(shots),
                trajectories: None,
            };
            let r = evaluate_checkpoint_sampled(path, spec.episodes, spec.seed, &readout)?;
            let point = SweepPoint {
                label: label.clone(),
                strength,
                shots: readout.shots,
                episodes: spec.episodes,
                mean_return: r.ret.mean,
                std_return: r.ret.std,
                failed: r.failed,
                mean_steps: r.steps.mean,
            };
            progress(&point);
            points.push(point);
        }
    }
    Ok(points)
}

/// The deterministic inverse-kinematics benchmark's mean return on the sweep's episodes
/// (the environment of the first policy).
pub fn benchmark_mean(spec: &SweepSpec) -> Result<f64, SweepError> {
    let (label, path) = spec
        .policies
        .first()
        .ok_or(SweepError::Empty { what: "--policy" })?;
    let (config, _, _) = load_policy_with_noise(path, None).map_err(|e| SweepError::Policy {
        label: label.clone(),
        path: path.clone(),
        source: Box::new(e),
    })?;
    let ik = IkPolicy::new(&config.env, DEFAULT_C1, DEFAULT_C2).map_err(RunError::from)?;
    let report = run_benchmark(&config.env, &ik, spec.episodes, spec.seed, &|_| {})
        .map_err(RunError::from)?;
    Ok(report.ret.mean)
}

/// One row per point.
pub fn sweep_csv(spec: &SweepSpec, points: &[SweepPoint]) -> String {
    let mut s = String::from(
        "policy,noise,strength,shots,episodes,seed,mean_return,std_return,sem_return,failed,mean_steps\n",
    );
    for p in points {
        s.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{}\n",
            p.label,
            spec.keys.join("+"),
            p.strength,
            p.shots.map_or("exact".to_string(), |s| s.to_string()),
            p.episodes,
            spec.seed,
            p.mean_return,
            p.std_return,
            p.sem_return(),
            p.failed,
            p.mean_steps
        ));
    }
    s
}

/// One line of the sweep's figure, in strength (the figure's x axis is logarithmic).
#[derive(Clone, Debug, PartialEq)]
pub struct SweepLine {
    /// Legend entry (policy, and shots if sampled).
    pub label: String,
    /// Noise strengths.
    pub x: Vec<f64>,
    /// Mean return at each strength.
    pub y: Vec<f64>,
    /// Lower end of each point's error bar.
    pub lo: Vec<f64>,
    /// Upper end of each point's error bar.
    pub hi: Vec<f64>,
}

/// The figure's lines: per policy and shot count (policies by display name), its points at
/// positive strengths, and, where the sweep has strength 0 (the noiseless circuit), a flat
/// line at that mean (band: its standard error) across the whole axis, labelled "strength
/// 0": a log axis has no place for 0, and dropping it would hide the level the noisy points
/// fall from. With the axis's range; `None` when no strength is positive (nothing to draw).
pub fn sweep_lines(
    spec: &SweepSpec,
    points: &[SweepPoint],
) -> Option<(Vec<SweepLine>, (f64, f64))> {
    let positive = spec.strengths.iter().copied().filter(|&s| s > 0.0);
    let lo_x = positive.clone().fold(f64::INFINITY, f64::min);
    let hi_x = positive.fold(f64::NEG_INFINITY, f64::max);
    if !lo_x.is_finite() {
        return None;
    }
    let mut lines = Vec::new();
    let mut flat = Vec::new();
    for ((label, _), &shots) in spec
        .policies
        .iter()
        .flat_map(|p| spec.shots.iter().map(move |s| (p, s)))
    {
        let shots = (shots > 0).then_some(shots);
        let shown = display_name(label);
        let name = match (spec.shots.len(), shots) {
            (1, None) => shown,
            (_, None) => format!("{shown}, exact"),
            (_, Some(s)) => format!("{shown}, {s} shots"),
        };
        let mut line = SweepLine {
            label: name.clone(),
            x: vec![],
            y: vec![],
            lo: vec![],
            hi: vec![],
        };
        for p in points
            .iter()
            .filter(|p| &p.label == label && p.shots == shots)
        {
            let (m, e) = (p.mean_return, p.sem_return());
            if p.strength > 0.0 {
                line.x.push(p.strength);
                line.y.push(m);
                line.lo.push(m - e);
                line.hi.push(m + e);
            } else {
                flat.push(SweepLine {
                    label: format!("{name}, strength 0"),
                    x: vec![lo_x, hi_x],
                    y: vec![m, m],
                    lo: vec![m - e, m - e],
                    hi: vec![m + e, m + e],
                });
            }
        }
        lines.push(line);
    }
    lines.extend(flat);
    Some((lines, (lo_x, hi_x)))
}

/// Writes `<stem>.csv` and the figure `<stem>.png` / `.svg`: mean return (band: ± one
/// standard error) against the strength on a log axis, one line per policy and shot count, a
/// flat line per policy and shot count at its strength-0 (noiseless) mean ([`sweep_lines`]),
/// and the benchmark. Returns whether the figure was drawn (not when every strength is 0).
pub fn write_sweep(
    stem: &Path,
    spec: &SweepSpec,
    points: &[SweepPoint],
    benchmark: f64,
) -> Result<bool, SweepError> {
    let csv = stem.with_extension("csv");
    write_atomic(&csv, sweep_csv(spec, points).as_bytes()).map_err(RunError::from)?;
    let Some((lines, (lo_x, hi_x))) = sweep_lines(spec, points) else {
        return Ok(false);
    };
    let bench_x = [lo_x, hi_x];
    let bench_y = [benchmark, benchmark];
    let mut series: Vec<Series> = lines
        .iter()
        .map(|l| Series {
            label: &l.label,
            x: &l.x,
            y: &l.y,
            band: Some((&l.lo, &l.hi)),
        })
        .collect();
    series.push(Series {
        label: "IK benchmark",
        x: &bench_x,
        y: &bench_y,
        band: None,
    });
    let x_label = format!("{} strength", spec.keys.join(" = "));
    let title = format!(
        "Deterministic policy under noise ({} episodes, mean ± s.e.)",
        spec.episodes
    );
    line_chart_styled(
        stem,
        &Labels {
            title: &title,
            x: &x_label,
            y: "mean return",
        },
        &series,
        &ChartStyle {
            x: Scale::Log,
            ..ChartStyle::default()
        },
    )?;
    Ok(true)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(keys: &[&str]) -> SweepSpec {
        SweepSpec {
            policies: vec![("a".into(), PathBuf::from("/nonexistent/policy.qsacp"))],
            keys: keys.iter().map(|k| k.to_string()).collect(),
            strengths: vec![0.0, 0.01],
            shots: vec![0],
            episodes: 3,
            seed: 0,
        }
    }

    #[test]
    fn every_key_gets_the_strength_and_zero_is_the_noiseless_path() {
        let s = spec(&["depolarizing", "readout"]);
        assert_eq!(s.noise_at(0.0).unwrap(), None);
        let m = s.noise_at(0.02).unwrap().unwrap();
        assert_eq!(m.depolarizing, 0.02);
        assert_eq!((m.readout_p01, m.readout_p10), (0.02, 0.02));
        assert_eq!(m.depolarizing2, 0.0);
    }

    #[test]
    fn bad_sweeps_are_refused_before_any_evaluation() {
        let err = spec(&["depolarising"]).validate().unwrap_err().to_string();
        assert!(err.contains("depolarising"), "{err}");
        let mut s = spec(&["depolarizing"]);
        s.strengths.push(1.5);
        let err = s.validate().unwrap_err().to_string();
        assert!(err.contains("1.5"), "{err}");
        let err = spec(&["depolarizing"]).validate().unwrap_err().to_string();
        assert!(err.contains("/nonexistent/policy.qsacp"), "{err}");
        let mut s = spec(&["depolarizing"]);
        s.episodes = 0;
        assert!(matches!(s.validate(), Err(SweepError::NoEpisodes)));
    }

    fn point(strength: f64, mean_return: f64) -> SweepPoint {
        SweepPoint {
            label: "a".into(),
            strength,
            shots: None,
            episodes: 4,
            mean_return,
            std_return: 2.0,
            failed: 0,
            mean_steps: 30.0,
        }
    }

    #[test]
    fn strength_zero_is_a_flat_line_not_dropped() {
        let mut s = spec(&["depolarizing"]);
        s.strengths = vec![0.0, 0.001, 0.1];
        let points = [point(0.0, -10.0), point(0.001, -11.0), point(0.1, -30.0)];
        let (lines, (lo, hi)) = sweep_lines(&s, &points).expect("positive strengths");
        assert_eq!((lo, hi), (0.001, 0.1));
        assert_eq!(lines.len(), 2);
        assert_eq!(lines[0].label, "a");
        assert_eq!(lines[0].x, [0.001, 0.1]);
        assert_eq!(lines[0].y, [-11.0, -30.0]);
        assert_eq!(lines[1].label, "a, strength 0");
        assert_eq!(lines[1].x, [0.001, 0.1]);
        assert_eq!(lines[1].y, [-10.0, -10.0]);
        // Its band is the standard error of the strength-0 mean: std 2 over 4 episodes.
        assert_eq!((lines[1].lo[0], lines[1].hi[0]), (-11.0, -9.0));
        // Only strength 0: no axis to draw.
        s.strengths = vec![0.0];
        assert!(sweep_lines(&s, &points[..1]).is_none());
    }
}
