//! The one integration-test binary: cross-crate agreement tests and CLI tests, one module per
//! area.
mod amplitude;
mod autodiff;
mod bench_cli;
mod campaign;
mod circuit_cli;
mod env;
mod faults;
mod fuzz_corpus;
mod hybrid;
mod limits_cli;
mod noise;
mod plot_cli;
mod reliability_cli;
mod sac;
mod sampled;
