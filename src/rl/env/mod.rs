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
    /// Lower bound of each component.
    pub low: Vec<f32>,
    /// Upper bound of each component.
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
    /// The reward of this step.
    pub reward: f32,
    /// The task was solved (a terminal state: no bootstrapping from `obs`).
    pub terminated: bool,
    /// The episode hit its step limit without solving the task (bootstrap from `obs`).
    pub truncated: bool,
}

/// The allocation-free part of a [`Step`], returned by [`Env::step_into`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transition {
    /// The reward of this step.
    pub reward: f32,
    /// The task was solved (a terminal state: no bootstrapping).
    pub terminated: bool,
    /// The step limit was hit without solving the task.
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
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height * 3` bytes, rows top to bottom.
    pub rgb: Vec<u8>,
}

/// Errors of the environments. Each names the culprit.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum EnvError {
    /// An action of the wrong length.
    #[error("action has {got} components, the action space has {expected}")]
    ActionLength {
        /// The action space's dimension.
        expected: usize,
        /// The action's length.
        got: usize,
    },
    /// An action with a NaN or infinite component.
    #[error("action component {index} is {value}: actions must be finite")]
    NonFiniteAction {
        /// The component.
        index: usize,
        /// Its value.
        value: f32,
    },
    /// An observation buffer of the wrong length.
    #[error("observation buffer has {got} components, the observation space has {expected}")]
    ObsLength {
        /// The observation space's dimension.
        expected: usize,
        /// The buffer's length.
        got: usize,
    },
    /// `step` after the episode terminated or was truncated.
    #[error("step called after the episode ended (at step {steps}); call reset first")]
    EpisodeOver {
        /// Steps the episode took.
        steps: usize,
    },
    /// The physics simulation produced a NaN or infinity.
    #[error("physics state became non-finite at step {step} (link {link})")]
    NonFiniteState {
        /// Step of the episode.
        step: usize,
        /// The link whose state is non-finite.
        link: usize,
    },
    /// A joint's two bodies came apart (the solver failed to hold the constraint).
    #[error("joint {joint} drifted apart by {gap} m at step {step}")]
    JointDrift {
        /// The joint.
        joint: usize,
        /// Distance between its anchors, in metres.
        gap: f32,
        /// Step of the episode.
        step: usize,
    },
    /// A config value out of its range.
    #[error("invalid environment config: {field} = {value} ({reason})")]
    InvalidConfig {
        /// The config key.
        field: &'static str,
        /// Its value, as written.
        value: String,
        /// What the key requires.
        reason: &'static str,
    },
    /// Drawing or writing an image failed (the plotting backend's message).
    #[error("rendering failed: {0}")]
    Render(String),
}

/// A Gymnasium-style environment with box observation and action spaces.
pub trait Env {
    /// The space observations lie in (its dimension is the observation width).
    fn observation_space(&self) -> &BoxSpace;
    /// The space actions must lie in (its dimension is the action width).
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
