//! `qsac circuit ...`: evaluate a circuit file (expectations and gradients) and export it
//! to OpenQASM 2.0. The file format is `qsac_circuits::json`'s.

use anyhow::{Context, bail};
use clap::{Subcommand, ValueEnum};
use qsac_circuits::json::{self, CircuitFile};
use qsac_circuits::reference::finite_diff;
use qsac_circuits::sampling::{self, Shots};
use qsac_circuits::{Observable, Parallelism, evaluate, observable, qasm};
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

fn load(path: &Path) -> anyhow::Result<CircuitFile> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    json::parse(&text).with_context(|| format!("in {}", path.display()))
}

pub fn run(cmd: CircuitCommand) -> anyhow::Result<()> {
    match cmd {
        CircuitCommand::Eval {
            file,
            method,
            shots,
            seed,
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
            println!("{}", eval(&f, method, shots)?);
            Ok(())
        }
        CircuitCommand::Qasm { file } => {
            let f = load(&file)?;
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

/// The printed object, fields in the documented order.
#[derive(serde::Serialize)]
struct EvalOutput {
    z: Vec<f64>,
    expectation: Option<f64>,
    gradient: Vec<f64>,
    method: &'static str,
}
