//! Reinforcement learning: the Gymnasium-style environment interface, the robotic arm and a
//! 1-D point mass for tests (`env`), the paper's deterministic inverse-kinematics benchmark
//! (`benchmark`), the replay memory (`replay`), Soft Actor-Critic (`sac`), the training loop
//! with logs, checkpoints and the paper's "solved" test (`train`), evaluation of a trained
//! policy (`eval`).

pub mod benchmark;
pub mod env;
pub mod eval;
pub mod replay;
pub mod sac;
pub mod train;
