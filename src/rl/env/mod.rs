//! The Gymnasium-style environment interface that the RL code sees ([`Env`], [`BoxSpace`],
//! [`Step`], [`EnvError`]), and its one implementation, the planar robotic arm on rapier2d
//! ([`arm::ArmEnv`]), with rendering to PNG frames and animated GIFs ([`render`]).
//!
//! Numbers: observations, actions and rewards are `f32` (SAC trains in `f32`; rapier2d is
//! `f32`). Returns summed over an episode should be accumulated in `f64` by the caller.
//!
//! The trait is object-safe (`Box<dyn Env>` works). The hot path is [`Env::step_into`], which
//! writes the next observation into a caller-owned buffer and allocates nothing;
//! [`Env::step`] and [`Env::reset`] are the allocating Gymnasium-shaped conveniences.

pub mod arm;
pub mod point_mass;
pub mod render;

pub use arm::{ArmConfig, ArmEnv};
pub use point_mass::PointMass;

/// A box-shaped space: every component `i` lies in `[low[i], high[i]]`.
#[derive(Clone, Debug, PartialEq)]
pub struct BoxSpace {
    pub low: Vec<f32>,
    pub high: Vec<f32>,
}

impl BoxSpace {
    /// A box with the same bounds on every one of `dim` components.
    pub fn uniform(dim: usize, low: f32, high: f32) -> Self {
        Self {
            low: vec![low; dim],
            high: vec![high; dim],
        }
    }

    /// Number of components.
    pub fn dim(&self) -> usize {
        self.low.len()
    }

    /// Whether `x` has the right length and every component lies within its bounds.
    pub fn contains(&self, x: &[f32]) -> bool {
        x.len() == self.dim()
            && x.iter()
                .zip(self.low.iter().zip(&self.high))
                .all(|(v, (lo, hi))| *v >= *lo && *v <= *hi)
    }
}

/// What one step returns, Gymnasium-style.
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    /// The observation after the step.
    pub obs: Vec<f32>,
    pub reward: f32,
    /// The task was solved (a terminal state: no bootstrapping from `obs`).
    pub terminated: bool,
    /// The episode hit its step limit without solving the task (bootstrap from `obs`).
    pub truncated: bool,
}

/// The allocation-free part of a [`Step`], returned by [`Env::step_into`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transition {
    pub reward: f32,
    pub terminated: bool,
    pub truncated: bool,
}

impl Transition {
    /// The episode is over (terminated or truncated); call `reset` before the next step.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// An RGB image, row-major, 3 bytes a pixel.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
}

/// Errors of the environments. Each names the culprit.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum EnvError {
    #[error("action has {got} components, the action space has {expected}")]
    ActionLength { expected: usize, got: usize },
    #[error("action component {index} is {value}: actions must be finite")]
    NonFiniteAction { index: usize, value: f32 },
    #[error("observation buffer has {got} components, the observation space has {expected}")]
    ObsLength { expected: usize, got: usize },
    #[error("step called after the episode ended (at step {steps}); call reset first")]
    EpisodeOver { steps: usize },
    #[error("physics state became non-finite at step {step} (link {link})")]
    NonFiniteState { step: usize, link: usize },
    #[error("joint {joint} drifted apart by {gap} m at step {step}")]
    JointDrift { joint: usize, gap: f32, step: usize },
    #[error("invalid environment config: {field} = {value} ({reason})")]
    InvalidConfig {
        field: &'static str,
        value: String,
        reason: &'static str,
    },
    #[error("rendering failed: {0}")]
    Render(String),
}

/// A Gymnasium-style environment with box observation and action spaces.
pub trait Env {
    fn observation_space(&self) -> &BoxSpace;
    fn action_space(&self) -> &BoxSpace;

    /// Starts a new episode and writes its first observation into `obs`. `Some(seed)` reseeds
    /// the environment's random generator first (Gymnasium's `reset(seed=...)`); `None`
    /// continues its stream, so a sequence of `reset(None)` after one seed is deterministic.
    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError>;

    /// Applies `action` for one time step and writes the next observation into `obs`.
    fn step_into(&mut self, action: &[f32], obs: &mut [f32]) -> Result<Transition, EnvError>;

    /// Draws the current state as an RGB image.
    fn render(&self, width: u32, height: u32) -> Result<Frame, EnvError>;

    /// [`Env::reset_into`] into a fresh vector.
    fn reset(&mut self, seed: Option<u64>) -> Vec<f32> {
        let mut obs = vec![0.0; self.observation_space().dim()];
        self.reset_into(seed, &mut obs)
            .expect("a buffer of the observation space's dimension is always accepted");
        obs
    }

    /// [`Env::step_into`] into a fresh vector.
    fn step(&mut self, action: &[f32]) -> Result<Step, EnvError> {
        let mut obs = vec![0.0; self.observation_space().dim()];
        let t = self.step_into(action, &mut obs)?;
        Ok(Step {
            obs,
            reward: t.reward,
            terminated: t.terminated,
            truncated: t.truncated,
        })
    }
}
