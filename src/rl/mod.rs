//! Reinforcement learning: the Gymnasium-style environment interface and the robotic arm
//! (`env`), and the paper's deterministic inverse-kinematics benchmark (`benchmark`).

pub mod benchmark;
pub mod env;
