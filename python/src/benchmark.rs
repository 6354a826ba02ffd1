//! The paper's deterministic inverse-kinematics benchmark for Python: the run
//! ([`ik_benchmark`], [`qsac::rl::benchmark::run_benchmark`] with the gains of the CLI), its
//! policy ([`PyIkPolicy`], to drive the Gymnasium env with it) and the per-episode seeds
//! ([`episode_seed`]), so a Python loop can replay exactly the CLI's episodes.

use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use qsac::rl::benchmark::{self, DEFAULT_C1, DEFAULT_C2, IkPolicy};

use crate::arrays::{self, Dim};
use crate::env::{env_err, parse_config};

fn check_gain(name: &str, v: f64) -> PyResult<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(PyValueError::new_err(format!(
            "{name} must be a finite positive number, got {v}"
        )))
    }
}

/// Runs the benchmark (`qsac benchmark --episodes N --seed S --json`, the same numbers) and
/// returns its statistics as the CLI's JSON object parsed: `{"steps": {...}, "return": {...},
/// "failed": n}`, each statistic with `count, mean, std, min, p25, p50, p75, max`. With
/// `episodes_detail`, also `"episodes"`: `[{"target", "steps", "return", "solved"}]` in order.
/// Episodes run on rayon's pool with the GIL released.
#[pyfunction]
#[pyo3(signature = (episodes, seed = 0, c1 = DEFAULT_C1, c2 = DEFAULT_C2, config = None, episodes_detail = false))]
pub fn ik_benchmark<'py>(
    py: Python<'py>,
    episodes: usize,
    seed: u64,
    c1: f64,
    c2: f64,
    config: Option<&str>,
    episodes_detail: bool,
) -> PyResult<Bound<'py, PyAny>> {
    if episodes == 0 {
        return Err(PyValueError::new_err("episodes must be at least 1"));
    }
    check_gain("c1", c1)?;
    check_gain("c2", c2)?;
    let config = parse_config(config)?;
    let policy = IkPolicy::new(&config, c1, c2).map_err(env_err)?;
    let report = py
        .detach(|| benchmark::run_benchmark(&config, &policy, episodes, seed, &|_| {}))
        .map_err(env_err)?;
    let mut value =
        serde_json::to_value(&report).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    if episodes_detail {
        value["episodes"] = report
            .episodes
            .iter()
            .map(|e| {
                serde_json::json!({
                    "target": e.target, "steps": e.steps, "return": e.ret, "solved": e.solved
                })
            })
            .collect();
    }
    let text = serde_json::to_string(&value).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    py.import("json")?.call_method1("loads", (text,))
}

/// The seed of episode `i` of a benchmark run seeded `seed` (the CLI's, SplitMix64).
#[pyfunction]
pub fn episode_seed(seed: u64, i: u64) -> u64 {
    benchmark::episode_seed(seed, i)
}

/// The deterministic policy of the paper's Algorithm 2 for the two-link arm.
#[pyclass(name = "IkPolicy", module = "qsac", frozen)]
pub struct PyIkPolicy {
    policy: IkPolicy,
}

#[pymethods]
impl PyIkPolicy {
    /// `IkPolicy(c1=1.0, c2=4.0, config=None)`: the policy with gains `c1` (link 1) and `c2`
    /// (link 2) for the arm of `config` (a JSON `ArmConfig`; None: the paper's two-link arm).
    /// Raises `ValueError` on a gain that is not finite and positive or a bad config.
    #[new]
    #[pyo3(signature = (c1 = DEFAULT_C1, c2 = DEFAULT_C2, config = None))]
    fn new(c1: f64, c2: f64, config: Option<&str>) -> PyResult<Self> {
        check_gain("c1", c1)?;
        check_gain("c2", c2)?;
        let config = parse_config(config)?;
        let policy = IkPolicy::new(&config, c1, c2).map_err(env_err)?;
        Ok(Self { policy })
    }

    /// The proportional gain of the first (main) joint, on its angle error `dtheta`.
    #[getter]
    fn c1(&self) -> f64 {
        self.policy.c1
    }

    /// The proportional gain of the second (elbow) joint, on its angle error `dphi`.
    #[getter]
    fn c2(&self) -> f64 {
        self.policy.c2
    }

    /// The (unclipped) action `[a_m, a_e]` for one observation `[x_t, y_t, x_e, y_e, theta, phi]`.
    fn act<'py>(
        &self,
        py: Python<'py>,
        obs: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let o = read_obs(obs)?;
        arrays::check_shape("obs", &o.shape, &[Dim::Is(6)])?;
        Ok(PyArray1::from_slice(py, &self.policy.act(&o.data)))
    }

    /// Actions `(n, 2)` for observations `(n, 6)`.
    fn act_batch<'py>(
        &self,
        py: Python<'py>,
        obs: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let o = read_obs(obs)?;
        arrays::check_shape("obs", &o.shape, &[Dim::Any("n"), Dim::Is(6)])?;
        let a: Vec<f32> = o.data.chunks(6).flat_map(|r| self.policy.act(r)).collect();
        PyArray1::from_vec(py, a).reshape([o.shape[0], 2])
    }

    /// The target configuration `(theta*, phi*)` the policy steers to for a target `(x, y)`.
    fn target_configuration(&self, target: (f64, f64)) -> (f64, f64) {
        self.policy.target_configuration([target.0, target.1])
    }

    /// `IkPolicy(c1=..., c2=...)`.
    fn __repr__(&self) -> String {
        format!("IkPolicy(c1={}, c2={})", self.policy.c1, self.policy.c2)
    }
}

fn read_obs(obj: &Bound<'_, PyAny>) -> PyResult<arrays::Owned<f32>> {
    let np = obj.py().import("numpy")?;
    let a = np.call_method1("asarray", (obj, numpy::dtype::<f32>(obj.py())))?;
    arrays::read::<f32>("obs", &a)
}
