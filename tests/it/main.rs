//! The one integration-test binary: cross-crate agreement tests and CLI tests, one module per
//! area.
mod amplitude;
mod autodiff;
mod bench_cli;
mod campaign;
mod campaign_sensitivity;
mod circuit_cli;
mod env;
mod faults;
mod fuzz_corpus;
mod hybrid;
mod limits_cli;
mod noise;
mod plot_cli;
mod sac;
mod sample_circuits;
mod sampled;
