//! The paper's experiments on top of `rl`: config files ([`config`]), the arm's deterministic
//! benchmark reference for the solved test ([`reference`]), independent runs in parallel and
//! their figures and summary ([`reproduce`]), several reproduced configs on one figure
//! ([`compare`]), and the learning-curve and return-distribution plots ([`plots`]).

pub mod compare;
pub mod config;
pub mod param_counts;
pub mod plots;
pub mod reference;
pub mod reproduce;
pub mod run;
pub mod tables;

pub use config::{ConfigError, load_config, parse_config};
