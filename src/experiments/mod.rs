//! The paper's experiments on top of `rl`: config files ([`config`]), campaigns of many
//! resumable cells and their claims report ([`campaign`]), the arm's deterministic
//! benchmark reference for the solved test ([`reference`](mod@reference)), independent runs in parallel and
//! their figures and summary ([`reproduce`]), trained policies under noise
//! ([`robustness`]), several reproduced configs on one figure
//! ([`compare`]), the learning-curve and return-distribution plots ([`plots`]), and the
//! statistics behind a campaign report's verdicts ([`stats`]).

pub mod campaign;
pub mod compare;
pub mod config;
pub mod param_counts;
pub mod plots;
pub mod reference;
pub mod reproduce;
pub mod robustness;
pub mod run;
pub mod stats;
pub mod tables;

pub use config::{ConfigError, load_config, parse_config};
