//! `qsac circuit ...`: evaluate a circuit file (expectations and gradients) and export it
//! to OpenQASM 2.0. The file format is `qsac_circuits::json`'s. A file with noise channels,
//! or any file with `--noise`, is evaluated exactly on the density-matrix backend (same
//! output keys; `adjoint` is then its checkpointed reverse-mode gradient).

use anyhow::{Context, bail};
use clap::{Subcommand, ValueEnum};
use qsac_circuits::json::{self, CircuitFile, NoisyCircuitFile};
use qsac_circuits::noise::NoisyCircuit;
use qsac_circuits::reference::finite_diff;
use qsac_circuits::sampling::{self, Shots};
use qsac_circuits::{NoiseModel, Observable, Parallelism, density, evaluate, observable, qasm};
use std::path::{Path, PathBuf};

#[derive(Subcommand)]
pub enum CircuitCommand {
    /// Evaluate a circuit file: prints {"z", "expectation", "gradient", "method"} as JSON.
    ///
    /// The gradient is of the file's observable, or of Σ_q <Z_q> when it has none, with
    /// respect to `params`.
    Eval {
        /// Circuit file (JSON).
        file: PathBuf,
        /// Gradient method (default: adjoint; parameter-shift when --shots is given).
        #[arg(long, value_enum)]
        method: Option<Method>,
        /// Estimate expectations from this many shots per term (parameter shift only).
        #[arg(long)]
        shots: Option<usize>,
        /// Seed of the shot sampler.
        #[arg(long, requires = "shots")]
        seed: Option<u64>,
        /// Add a noise model to the circuit, e.g.
        /// `depolarizing=0.01,depolarizing2=0.02,readout=0.02` (keys: depolarizing,
        /// depolarizing2, amplitude_damping, phase_damping, readout, readout_p01,
        /// readout_p10); runs on the density-matrix backend.
        #[arg(long)]
        noise: Option<NoiseModel>,
    },
    /// Print the circuit as OpenQASM 2.0 with its parameters bound.
    Qasm {
        /// Circuit file (JSON).
        file: PathBuf,
    },
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Method {
    Adjoint,
    ParameterShift,
    FiniteDiff,
}

impl Method {
    fn name(self) -> &'static str {
        match self {
            Method::Adjoint => "adjoint",
            Method::ParameterShift => "parameter-shift",
            Method::FiniteDiff => "finite-diff",
        }
    }
}

fn load(path: &Path) -> anyhow::Result<NoisyCircuitFile> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    json::parse_noisy(&text).with_context(|| format!("in {}", path.display()))
}

/// The gate-only file, or an error naming the first channel of a noisy one (why it is one:
/// `what`).
fn gates_only(f: NoisyCircuitFile, path: &Path, what: &str) -> anyhow::Result<CircuitFile> {
    if let Some((op, c)) = f.circuit.channels().first() {
        bail!(
            "in {}: ops[{op}] is a {} channel; {what}",
            path.display(),
            c.channel.name()
        );
    }
    Ok(CircuitFile {
        circuit: f.circuit.gates().clone(),
        params: f.params,
        observable: f.observable,
    })
}

pub fn run(cmd: CircuitCommand) -> anyhow::Result<()> {
    match cmd {
        CircuitCommand::Eval {
            file,
            method,
            shots,
            seed,
            noise,
        } => {
            let f = load(&file)?;
            let method = method.unwrap_or(if shots.is_some() {
                Method::ParameterShift
            } else {
                Method::Adjoint
            });
            let shots = match shots {
                Some(0) => bail!("--shots must be at least 1"),
                Some(n) => Some(Shots {
                    shots: n,
                    seed: seed.unwrap_or(0),
                }),
                None => None,
            };
            if shots.is_some() && method != Method::ParameterShift {
                bail!(
                    "--shots works with --method parameter-shift only ({} needs exact expectations)",
                    method.name()
                );
            }
            if f.circuit.has_channels() || noise.is_some() {
                if shots.is_some() {
                    bail!(
                        "--shots is not available with noise channels (the density-matrix backend is exact)"
                    );
                }
                let circuit = match noise {
                    Some(m) => m.apply_noisy(&f.circuit)?,
                    None => f.circuit.clone(),
                };
                println!("{}", eval_noisy(&f, &circuit, method)?);
                return Ok(());
            }
            // No channel and no --noise: the statevector path, as before.
            let f = CircuitFile {
                circuit: f.circuit.gates().clone(),
                params: f.params,
                observable: f.observable,
            };
            println!("{}", eval(&f, method, shots)?);
            Ok(())
        }
        CircuitCommand::Qasm { file } => {
            let f = gates_only(load(&file)?, &file, "OpenQASM 2.0 has no noise channels")?;
            print!("{}", qasm::export(&f.circuit, &f.params, &[])?);
            Ok(())
        }
    }
}

fn eval(f: &CircuitFile, method: Method, shots: Option<Shots>) -> anyhow::Result<String> {
    let (c, p) = (&f.circuit, &f.params[..]);
    let target = f
        .observable
        .clone()
        .unwrap_or_else(|| Observable::sum_z(c.n_qubits()));
    let state = evaluate::forward(c, p, &[], 1, Parallelism::Serial)?;
    let (z, expectation) = match shots {
        None => (
            observable::expect_z(&state),
            f.observable.as_ref().map(|o| o.expectation(&state)[0]),
        ),
        Some(s) => {
            let mut rng = s.rng()?;
            let z = sampling::sampled_z(&state, s.shots, &mut rng);
            (
                z,
                f.observable
                    .as_ref()
                    .map(|o| sampling::sampled_expectation(&state, o, s.shots, &mut rng)[0]),
            )
        }
    };
    let g = match method {
        Method::Adjoint => evaluate::adjoint_gradient(c, &target, p, &[], 1, Parallelism::Serial)?,
        Method::ParameterShift => evaluate::shift_gradient(c, &target, p, &[], 1, shots)?,
        Method::FiniteDiff => {
            evaluate::finite_diff_gradient(c, &target, p, &[], 1, finite_diff::DEFAULT_STEP)?
        }
    };
    let out = EvalOutput {
        z,
        expectation,
        gradient: g.d_params,
        method: method.name(),
    };
    Ok(serde_json::to_string(&out)?)
}

/// [`eval`] on the density-matrix backend, for `circuit` (the file's, with any `--noise`).
fn eval_noisy(
    f: &NoisyCircuitFile,
    circuit: &NoisyCircuit,
    method: Method,
) -> anyhow::Result<String> {
    let p = &f.params[..];
    let target = f
        .observable
        .clone()
        .unwrap_or_else(|| Observable::sum_z(circuit.n_qubits()));
    let rho = density::forward(circuit, p, &[], 1, Parallelism::Serial)?;
    let z = rho.expect_z();
    let expectation = f.observable.as_ref().map(|o| rho.expectation(o)[0]);
    drop(rho);
    let g = match method {
        Method::Adjoint => {
            density::adjoint_gradient(circuit, &target, p, &[], 1, Parallelism::Serial)?
        }
        Method::ParameterShift => density::shift_gradient(circuit, &target, p, &[], 1)?,
        Method::FiniteDiff => {
            density::finite_diff_gradient(circuit, &target, p, &[], 1, finite_diff::DEFAULT_STEP)?
        }
    };
    let out = EvalOutput {
        z,
        expectation,
        gradient: g.d_params,
        method: method.name(),
    };
    Ok(serde_json::to_string(&out)?)
}

/// The printed object, fields in the documented order.
#[derive(serde::Serialize)]
struct EvalOutput {
    z: Vec<f64>,
    expectation: Option<f64>,
    gradient: Vec<f64>,
    method: &'static str,
}
