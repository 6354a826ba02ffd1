//! The robotic arm ([`qsac::rl::env::ArmEnv`]) for Python: one arm ([`ArmCore`], which the
//! Gymnasium class `qsac.envs.RoboticArmEnv` wraps), many arms stepped in one call with
//! Gymnasium's autoreset modes ([`ArmVectorCore`], behind `qsac.envs.RoboticArmVectorEnv`),
//! and a whole rollout of given actions without returning to Python ([`arm_rollout`]).
//!
//! The physics, observation, reward and episode rules are the Rust env's, unchanged: these
//! types only move numbers between numpy and [`Env::reset_into`] / [`Env::step_into`].
//! Configs arrive as JSON text of [`ArmConfig`] (serde: unknown keys are errors naming the key).

use numpy::{PyArray1, PyArray2, PyArray3, PyArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use qsac::rl::env::{ArmConfig, ArmEnv, Env, EnvError};
use rayon::prelude::*;

use crate::arrays::{self, Dim};

/// An [`EnvError`] as the Python exception a caller expects: a bad argument is a
/// `ValueError`, stepping a finished episode or a physics failure a `RuntimeError`.
pub fn env_err(e: EnvError) -> PyErr {
    match e {
        EnvError::ActionLength { .. }
        | EnvError::NonFiniteAction { .. }
        | EnvError::ObsLength { .. }
        | EnvError::InvalidConfig { .. } => PyValueError::new_err(e.to_string()),
        _ => PyRuntimeError::new_err(e.to_string()),
    }
}

/// The config from JSON text (`None`: the paper's defaults), validated.
pub fn parse_config(json: Option<&str>) -> PyResult<ArmConfig> {
    let config: ArmConfig = match json {
        None => ArmConfig::default(),
        Some(s) => serde_json::from_str(s)
            .map_err(|e| PyValueError::new_err(format!("arm config: {e}")))?,
    };
    config.validate().map_err(env_err)?;
    Ok(config)
}

/// Reads an action as `f32` of length `n_links` (any float dtype; converted).
fn read_action(obj: &Bound<'_, PyAny>, n: usize) -> PyResult<Vec<f32>> {
    let a = read_f32("action", obj)?;
    arrays::check_shape("action", &a.shape, &[Dim::Is(n)])?;
    Ok(a.data)
}

/// Any numeric array as `f32` (actions come as float64 from many agents).
fn read_f32(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<arrays::Owned<f32>> {
    let np = obj.py().import("numpy")?;
    let a = np.call_method1("asarray", (obj, numpy::dtype::<f32>(obj.py())))?;
    arrays::read::<f32>(name, &a)
}

/// One arm. `reset` and `step` return fresh arrays (Gymnasium's checker requires that a
/// returned observation is not reused).
#[pyclass(module = "qsac._native")]
pub struct ArmCore {
    env: ArmEnv,
}

#[pymethods]
impl ArmCore {
    /// `config`: JSON text of the arm's config fields (None: the paper's table 1).
    #[new]
    #[pyo3(signature = (config = None, seed = 0))]
    fn new(config: Option<&str>, seed: u64) -> PyResult<Self> {
        let env = ArmEnv::new(parse_config(config)?, seed).map_err(env_err)?;
        Ok(Self { env })
    }

    /// Starts an episode (`seed`: reseed first; None continues the random stream).
    #[pyo3(signature = (seed = None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let mut obs = vec![0.0f32; self.env.observation_space().dim()];
        self.env.reset_into(seed, &mut obs).map_err(env_err)?;
        Ok(PyArray1::from_vec(py, obs))
    }

    /// One step: `(obs, reward, terminated, truncated)`.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: &Bound<'py, PyAny>,
    ) -> PyResult<(Bound<'py, PyArray1<f32>>, f64, bool, bool)> {
        let a = read_action(action, self.env.config().n_links)?;
        let mut obs = vec![0.0f32; self.env.observation_space().dim()];
        let t = self.env.step_into(&a, &mut obs).map_err(env_err)?;
        Ok((
            PyArray1::from_vec(py, obs),
            t.reward as f64,
            t.terminated,
            t.truncated,
        ))
    }

    /// The current state drawn by the Rust renderer, `(height, width, 3)` uint8.
    fn render<'py>(
        &self,
        py: Python<'py>,
        width: u32,
        height: u32,
    ) -> PyResult<Bound<'py, PyArray3<u8>>> {
        let f = py
            .detach(|| self.env.render(width, height))
            .map_err(env_err)?;
        let a = PyArray1::from_vec(py, f.rgb);
        a.reshape([f.height as usize, f.width as usize, 3])
    }

    /// `(low, high)` of the observation space.
    fn observation_bounds<'py>(
        &self,
        py: Python<'py>,
    ) -> (Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<f32>>) {
        let s = self.env.observation_space();
        (
            PyArray1::from_slice(py, &s.low),
            PyArray1::from_slice(py, &s.high),
        )
    }

    /// `(low, high)` of the action space.
    fn action_bounds<'py>(
        &self,
        py: Python<'py>,
    ) -> (Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<f32>>) {
        let s = self.env.action_space();
        (
            PyArray1::from_slice(py, &s.low),
            PyArray1::from_slice(py, &s.high),
        )
    }

    /// The config in force, as JSON text (every field, defaults included).
    #[getter]
    fn config_json(&self) -> PyResult<String> {
        serde_json::to_string(self.env.config()).map_err(|e| PyRuntimeError::new_err(e.to_string()))
    }

    /// Steps taken in the current episode.
    #[getter]
    fn steps(&self) -> usize {
        self.env.steps()
    }

    /// The target position `(x, y)`.
    #[getter]
    fn target(&self) -> (f32, f32) {
        let t = self.env.target();
        (t[0], t[1])
    }

    /// Absolute angular velocities of the links (rad/s, counter-clockwise positive).
    #[getter]
    fn angular_velocities(&self) -> Vec<f32> {
        self.env.angular_velocities()
    }
}

/// What the vector env does with an arm whose episode ended (Gymnasium's `AutoresetMode`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Autoreset {
    /// The step after the end resets that arm (its action is ignored; reward 0).
    NextStep,
    /// The ending step resets at once; the final observation goes to `final_obs`.
    SameStep,
    /// No reset: the caller resets with a mask; stepping a finished arm is an error.
    Disabled,
}

/// One arm's slot in the vector: its env and whether its episode has ended (and, in
/// next-step mode, is to be reset on the next step).
struct Slot {
    env: ArmEnv,
    done: bool,
}

/// What one arm's step produced (written into the batch arrays afterwards).
#[derive(Clone, Copy, Default)]
struct Out {
    reward: f32,
    terminated: bool,
    truncated: bool,
    /// The episode ended here and the arm was reset at once (same-step mode).
    reset_now: bool,
}

/// Many arms, stepped in one call. Observations `(num_envs, obs_dim)` float32, rewards
/// float64, terminations and truncations bool, as Gymnasium's vector API.
#[pyclass(module = "qsac._native")]
pub struct ArmVectorCore {
    slots: Vec<Slot>,
    mode: Autoreset,
    obs_dim: usize,
    act_dim: usize,
    /// Step the arms on rayon's pool (the result is the same; one arm is ~9 us, so the
    /// fork-join pays only with idle cores).
    parallel: bool,
}

#[pymethods]
impl ArmVectorCore {
    /// `ArmVectorCore(num_envs, config=None, autoreset_mode="NextStep", parallel=False)`:
    /// `num_envs` arms of one `config` (a JSON `ArmConfig`; None: the paper's arm), all at seed 0
    /// until reset. Raises `ValueError` on zero arms, an unknown mode or a bad config.
    #[new]
    #[pyo3(signature = (num_envs, config = None, autoreset_mode = "NextStep", parallel = false))]
    fn new(
        num_envs: usize,
        config: Option<&str>,
        autoreset_mode: &str,
        parallel: bool,
    ) -> PyResult<Self> {
        if num_envs == 0 {
            return Err(PyValueError::new_err("num_envs must be at least 1"));
        }
        let mode = match autoreset_mode {
            "NextStep" => Autoreset::NextStep,
            "SameStep" => Autoreset::SameStep,
            "Disabled" => Autoreset::Disabled,
            other => {
                return Err(PyValueError::new_err(format!(
                    "autoreset_mode: `{other}` is not one of NextStep, SameStep, Disabled"
                )));
            }
        };
        let config = parse_config(config)?;
        let slots = (0..num_envs)
            .map(|_| ArmEnv::new(config.clone(), 0).map(|env| Slot { env, done: false }))
            .collect::<Result<Vec<_>, _>>()
            .map_err(env_err)?;
        let obs_dim = slots[0].env.observation_space().dim();
        Ok(Self {
            slots,
            mode,
            obs_dim,
            act_dim: config.n_links,
            parallel,
        })
    }

    /// Number of arms.
    #[getter]
    fn num_envs(&self) -> usize {
        self.slots.len()
    }

    /// Resets the arms where `mask` is true (all when None), arm `i` with `seeds[i]` (None:
    /// continue its stream); returns the observations of every arm (the others unchanged).
    #[pyo3(signature = (seeds, mask = None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seeds: Vec<Option<u64>>,
        mask: Option<Vec<bool>>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let n = self.slots.len();
        if seeds.len() != n {
            return Err(PyValueError::new_err(format!(
                "seeds: expected {n} seeds (one per env), got {}",
                seeds.len()
            )));
        }
        let mask = mask.unwrap_or_else(|| vec![true; n]);
        if mask.len() != n {
            return Err(PyValueError::new_err(format!(
                "reset_mask: expected shape ({n},), got ({},)",
                mask.len()
            )));
        }
        let dim = self.obs_dim;
        let mut obs = vec![0.0f32; n * dim];
        for (i, slot) in self.slots.iter_mut().enumerate() {
            let o = &mut obs[i * dim..(i + 1) * dim];
            if mask[i] {
                slot.env.reset_into(seeds[i], o).map_err(env_err)?;
                slot.done = false;
            } else {
                slot.env.observe_into(o);
            }
        }
        PyArray1::from_vec(py, obs).reshape([n, dim])
    }

    /// One step of every arm: `(obs, rewards, terminations, truncations, final_obs, final_mask)`;
    /// the last two are filled in same-step mode only (`final_obs[i]` is the observation that
    /// ended arm `i`'s episode, where `final_mask[i]`).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
    ) -> PyResult<(
        Bound<'py, PyArray2<f32>>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray2<f32>>,
        Bound<'py, PyArray1<bool>>,
    )> {
        let (n, dim, ad) = (self.slots.len(), self.obs_dim, self.act_dim);
        let a = read_f32("actions", actions)?;
        arrays::check_shape("actions", &a.shape, &[Dim::Is(n), Dim::Is(ad)])?;
        // Checked before any arm moves, so that a failed call leaves every arm as it was.
        if let Some(k) = a.data.iter().position(|v| !v.is_finite()) {
            return Err(PyValueError::new_err(format!(
                "actions[{}, {}] is {}: actions must be finite",
                k / ad,
                k % ad,
                a.data[k]
            )));
        }
        if self.mode == Autoreset::Disabled
            && let Some(i) = self.slots.iter().position(|s| s.done)
        {
            return Err(PyRuntimeError::new_err(format!(
                "env {i}: step called after its episode ended (autoreset disabled); call reset first, e.g. with options={{'reset_mask': mask}}"
            )));
        }
        let mut obs = vec![0.0f32; n * dim];
        let mut fin = vec![
            0.0f32;
            if self.mode == Autoreset::SameStep {
                n * dim
            } else {
                0
            }
        ];
        let mode = self.mode;
        let parallel = self.parallel;
        let slots = &mut self.slots;
        let outs: Vec<Out> = py.detach(|| {
            let work = |(i, (slot, o)): (usize, (&mut Slot, &mut [f32]))| {
                step_slot(slot, &a.data[i * ad..(i + 1) * ad], o, mode)
            };
            if parallel {
                slots
                    .par_iter_mut()
                    .zip(obs.par_chunks_mut(dim))
                    .enumerate()
                    .map(work)
                    .collect::<Result<Vec<_>, _>>()
            } else {
                slots
                    .iter_mut()
                    .zip(obs.chunks_mut(dim))
                    .enumerate()
                    .map(work)
                    .collect::<Result<Vec<_>, _>>()
            }
        })?;
        // Same-step: the returned observation of a finished arm is its first of the next
        // episode; the one that ended the episode moves to `final_obs`.
        let mut final_mask = vec![false; n];
        if mode == Autoreset::SameStep {
            for (i, out) in outs.iter().enumerate() {
                if out.reset_now {
                    final_mask[i] = true;
                    let o = &mut obs[i * dim..(i + 1) * dim];
                    fin[i * dim..(i + 1) * dim].copy_from_slice(o);
                    self.slots[i].env.reset_into(None, o).map_err(env_err)?;
                    self.slots[i].done = false;
                }
            }
        }
        let rewards: Vec<f64> = outs.iter().map(|o| o.reward as f64).collect();
        let term: Vec<bool> = outs.iter().map(|o| o.terminated).collect();
        let trunc: Vec<bool> = outs.iter().map(|o| o.truncated).collect();
        let fin_rows = if mode == Autoreset::SameStep { n } else { 0 };
        Ok((
            PyArray1::from_vec(py, obs).reshape([n, dim])?,
            PyArray1::from_vec(py, rewards),
            PyArray1::from_vec(py, term),
            PyArray1::from_vec(py, trunc),
            PyArray1::from_vec(py, fin).reshape([fin_rows, dim])?,
            PyArray1::from_vec(py, final_mask),
        ))
    }

    /// Arm `index` drawn by the Rust renderer, `(height, width, 3)` uint8.
    fn render<'py>(
        &self,
        py: Python<'py>,
        index: usize,
        width: u32,
        height: u32,
    ) -> PyResult<Bound<'py, PyArray3<u8>>> {
        let slot = self
            .slots
            .get(index)
            .ok_or_else(|| PyValueError::new_err(format!("index {index} out of range")))?;
        let f = py
            .detach(|| slot.env.render(width, height))
            .map_err(env_err)?;
        PyArray1::from_vec(py, f.rgb).reshape([f.height as usize, f.width as usize, 3])
    }
}

/// One arm's part of a vector step, by autoreset mode.
fn step_slot(slot: &mut Slot, action: &[f32], obs: &mut [f32], mode: Autoreset) -> PyResult<Out> {
    if mode == Autoreset::NextStep && slot.done {
        slot.env.reset_into(None, obs).map_err(env_err)?;
        slot.done = false;
        return Ok(Out::default());
    }
    let t = slot.env.step_into(action, obs).map_err(env_err)?;
    let done = t.done();
    slot.done = done;
    Ok(Out {
        reward: t.reward,
        terminated: t.terminated,
        truncated: t.truncated,
        reset_now: done && mode == Autoreset::SameStep,
    })
}

/// Runs `actions` (`(steps, n_links)`) on one arm reset with `seed`, resetting with the
/// continued stream whenever an episode ends, entirely in Rust. Returns `(obs, rewards,
/// terminated, truncated, resets)`: `obs[t]` is the observation step `t` returned (the last
/// one of its episode where it ended one), `resets` the observations of the first reset and
/// of every reset after an episode ended, in order.
#[pyfunction]
#[pyo3(signature = (seed, actions, config = None))]
#[allow(clippy::type_complexity)]
pub fn arm_rollout<'py>(
    py: Python<'py>,
    seed: u64,
    actions: &Bound<'py, PyAny>,
    config: Option<&str>,
) -> PyResult<(
    Bound<'py, PyArray2<f32>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray2<f32>>,
)> {
    let config = parse_config(config)?;
    let ad = config.n_links;
    let a = read_f32("actions", actions)?;
    arrays::check_shape("actions", &a.shape, &[Dim::Any("steps"), Dim::Is(ad)])?;
    let steps = a.shape[0];
    let mut env = ArmEnv::new(config, seed).map_err(env_err)?;
    let dim = env.observation_space().dim();
    let run = || -> Result<_, EnvError> {
        let mut obs = vec![0.0f32; steps * dim];
        let mut resets = vec![0.0f32; dim];
        let (mut rew, mut term, mut trunc) = (vec![], vec![], vec![]);
        env.reset_into(Some(seed), &mut resets)?;
        let mut first = vec![0.0f32; dim];
        for (t, o) in obs.chunks_mut(dim).enumerate() {
            let tr = env.step_into(&a.data[t * ad..(t + 1) * ad], o)?;
            rew.push(tr.reward as f64);
            term.push(tr.terminated);
            trunc.push(tr.truncated);
            if tr.done() {
                env.reset_into(None, &mut first)?;
                resets.extend_from_slice(&first);
            }
        }
        Ok((obs, rew, term, trunc, resets))
    };
    let (obs, rew, term, trunc, resets) = py.detach(run).map_err(env_err)?;
    let k = resets.len() / dim;
    Ok((
        PyArray1::from_vec(py, obs).reshape([steps, dim])?,
        PyArray1::from_vec(py, rew),
        PyArray1::from_vec(py, term),
        PyArray1::from_vec(py, trunc),
        PyArray1::from_vec(py, resets).reshape([k, dim])?,
    ))
}
