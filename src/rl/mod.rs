//! Reinforcement learning: the Gymnasium-style environment interface, the robotic arm and a
//! 1-D point mass for tests (`env`), the paper's deterministic inverse-kinematics benchmark
//! (`ik_policy`), the replay memory (`replay`), Soft Actor-Critic (`sac`), the training loop
//! with logs, checkpoints and the paper's "solved" test (`train`), evaluation of a trained
//! policy (`eval`).

pub mod env;
pub mod eval;
pub mod ik_policy;
pub mod replay;
pub mod sac;
pub mod train;

/// The module's name before it was renamed to say what it holds, kept so the Python bindings
/// (`python/src/benchmark.rs`, edited by another session) keep building; remove it once they
/// import `ik_policy`.
#[doc(hidden)]
pub use ik_policy as benchmark;
