//! qsac: hybrid quantum-classical models, the robotic arm environment, Soft Actor-Critic and the
//! paper's experiments, on the `qsac-autodiff` tape and `qsac-circuits` simulator.

#![warn(missing_docs)]

pub mod cli;
pub mod experiments;
pub mod input;
pub mod integrity;
pub mod models;
pub mod plot;
pub mod rl;
pub mod tensorboard;
