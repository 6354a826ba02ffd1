//! The command-line subcommands: argument structs (clap) and `run` functions. `anyhow` lives
//! here, at the edge; the library modules return `thiserror` errors.

pub mod bench;
pub mod campaign;
pub mod circuit;
pub mod compare;
pub mod eta;
pub mod eval;
pub mod heap;
pub mod ik_benchmark;
pub mod limits;
pub mod models;
pub mod noise_arg;
pub mod plot;
pub mod reproduce;
pub mod robustness;
pub mod signals;
pub mod train;
