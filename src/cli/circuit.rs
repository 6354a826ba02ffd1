//! `qsac circuit ...`: evaluate a circuit file (expectations and gradients), explain how the
//! compiled engine runs it, and export it to OpenQASM 2.0. The file format is `qsac_circuits::io::json`'s. A file with noise channels,
//! or any file with `--noise`, is evaluated exactly on the density-matrix backend (same
//! output keys; `adjoint` is then its checkpointed reverse-mode gradient). `--shots` and
//! `--trajectories` make every number a seeded sample (`qsac_circuits::engines::estimator`), with
//! standard errors in `z_stderr` and `expectation_stderr`.

use crate::cli::Precision;
use anyhow::{Context, bail};
use clap::{Subcommand, ValueEnum};
use qsac_circuits::engines::estimator::{self, Sampler};
use qsac_circuits::engines::sampling::{self, Shots};
use qsac_circuits::grad::finite_diff;
use qsac_circuits::io::json::{self, CircuitFile, NoisyCircuitFile};
use qsac_circuits::ir::noise::NoisyCircuit;
use qsac_circuits::{
    Bound, Engine, ExpectationGradient, FusedCircuit, NoiseModel, Observable, Parallelism,
    engines::density, evaluate, io::qasm, ir::observable,
};
use std::path::{Path, PathBuf};

use crate::cli::limits;

/// `qsac circuit`'s subcommands.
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
        /// Estimate expectations from this many shots per term (parameter shift only); with
        /// channels, the shots are drawn from the exact density matrix.
        #[arg(long)]
        shots: Option<usize>,
        /// Estimate a noisy circuit's expectations as the mean of this many Monte Carlo
        /// trajectories on the statevector (parameter shift only; needs channels or --noise).
        #[arg(long)]
        trajectories: Option<usize>,
        /// Seed of the shot or trajectory sampler (default 0).
        #[arg(long)]
        seed: Option<u64>,
        /// Add a noise model to the circuit, e.g.
        /// `depolarizing=0.01,depolarizing2=0.02,readout=0.02` (keys: depolarizing,
        /// depolarizing2, amplitude_damping, phase_damping, readout, readout_p01,
        /// readout_p10); runs on the density-matrix backend.
        #[arg(long, value_parser = crate::cli::noise_arg::parse)]
        noise: Option<NoiseModel>,
    },
    /// Print how the compiled engine runs a circuit: its fused steps, the layout a batch
    /// takes and, for large states, the passes over the state and the bytes they move.
    ///
    /// Give a circuit file, or --qubits and --layers for the re-uploading ansatz (as
    /// `qsac bench gradients` times it). QSAC_CHUNK and QSAC_TILE_BITS apply as they do there.
    Explain {
        /// Circuit file (JSON, gates only).
        #[arg(conflicts_with_all = ["qubits", "layers"], required_unless_present = "qubits")]
        file: Option<PathBuf>,
        /// Qubits of the re-uploading ansatz (1..=26).
        #[arg(long, requires = "layers")]
        qubits: Option<usize>,
        /// Layers of the re-uploading ansatz (>= 1).
        #[arg(long, requires = "qubits")]
        layers: Option<usize>,
        /// Batch size the layout is chosen for (>= 1).
        #[arg(long, default_value_t = 1)]
        batch: usize,
        /// Scalar type of the simulation.
        #[arg(long, value_enum, default_value_t = Precision::F32)]
        precision: Precision,
    },
    /// Print the circuit as OpenQASM 2.0 with its parameters bound.
    Qasm {
        /// Circuit file (JSON).
        file: PathBuf,
    },
}

/// `qsac circuit explain`'s text: the circuit from `file` or the re-uploading ansatz of
/// `qubits x layers`, compiled with the CLI's engine options.
fn explain(
    file: Option<&Path>,
    qubits: Option<usize>,
    layers: Option<usize>,
    batch: usize,
    precision: Precision,
) -> anyhow::Result<String> {
    if batch == 0 {
        bail!("--batch must be at least 1");
    }
    let circuit = match (file, qubits, layers) {
        (Some(path), _, _) => {
            gates_only(
                load(path)?,
                path,
                "the compiled engine runs gate circuits only",
            )?
            .circuit
        }
        (None, Some(n), Some(l)) => {
            if !(1..=26).contains(&n) {
                bail!("--qubits must be 1..=26, got {n}");
            }
            if l == 0 {
                bail!("--layers must be at least 1");
            }
            qsac_circuits::ir::templates::reuploading(n, l)
        }
        _ => bail!("give a circuit file, or --qubits and --layers"),
    };
    let fused = FusedCircuit::new(&circuit).with_options(crate::cli::engine_options_from_env()?);
    let text = match precision {
        Precision::F32 => fused.explain::<f32>(batch).to_string(),
        Precision::F64 => fused.explain::<f64>(batch).to_string(),
    };
    Ok(text + "\n")
}

/// How `qsac circuit eval` computes the gradient.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Method {
    /// One forward pass and one adjoint sweep (exact).
    Adjoint,
    /// Parameter-shift rules, two evaluations per angle slot (exact, or from shots).
    ParameterShift,
    /// Central finite differences (approximate).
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

/// Read and parse a circuit file (also `qsac bench gradients --circuit`'s loader).
pub(crate) fn load(path: &Path) -> anyhow::Result<NoisyCircuitFile> {
    let text =
        crate::input::read_text(path).with_context(|| format!("reading {}", path.display()))?;
    json::parse_noisy(&text).with_context(|| format!("in {}", path.display()))
}

/// The gate-only file, or an error naming the first channel of a noisy one (why it is one:
/// `what`).
pub(crate) fn gates_only(
    f: NoisyCircuitFile,
    path: &Path,
    what: &str,
) -> anyhow::Result<CircuitFile> {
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

/// Run a `qsac circuit` subcommand, printing its JSON or QASM to stdout.
pub fn run(cmd: CircuitCommand) -> anyhow::Result<()> {
    match cmd {
        CircuitCommand::Eval {
            file,
            method,
            shots,
            trajectories,
            seed,
            noise,
        } => {
            if let Some(s) = shots {
                limits::check_shots("--shots", s)?;
            }
            if let Some(n) = trajectories {
                limits::check_trajectories("--trajectories", n)?;
            }
            let f = load(&file)?;
            // The state (with the adjoint's or the shifts' working copies) must fit in memory:
            // 30 qubits pass the statevector's limit and need 16 GiB a copy.
            let density = f.circuit.has_channels() || noise.is_some();
            limits::check_state_memory(
                f.circuit.n_qubits(),
                density,
                3,
                limits::available_memory(),
            )
            .with_context(|| format!("in {}", file.display()))?;
            let sampler = match (shots, trajectories) {
                (Some(_), Some(_)) => bail!(
                    "--shots and --trajectories are two ways to sample; give one (shots with channels are drawn from the exact density matrix)"
                ),
                (Some(0), None) => bail!("--shots must be at least 1"),
                (None, Some(0)) => bail!("--trajectories must be at least 1"),
                (Some(n), None) => Some(Sampler::Shots(n)),
                (None, Some(n)) => Some(Sampler::Trajectories(n)),
                (None, None) => None,
            };
            if seed.is_some() && sampler.is_none() {
                bail!("--seed seeds a sampler: give --shots or --trajectories with it");
            }
            let method = method.unwrap_or(if sampler.is_some() {
                Method::ParameterShift
            } else {
                Method::Adjoint
            });
            if let Some(s) = sampler
                && method != Method::ParameterShift
            {
                bail!(
                    "{} works with --method parameter-shift only ({} needs exact expectations)",
                    match s {
                        Sampler::Shots(_) => "--shots",
                        Sampler::Trajectories(_) => "--trajectories",
                    },
                    method.name()
                );
            }
            let seed = seed.unwrap_or(0);
            if f.circuit.has_channels() || noise.is_some() {
                let circuit = match noise {
                    Some(m) => m.apply_noisy(&f.circuit)?,
                    None => f.circuit.clone(),
                };
                match sampler {
                    Some(s) => println!("{}", eval_sampled(&f, &circuit, s, seed)?),
                    None => println!("{}", eval_noisy(&f, &circuit, method)?),
                }
                return Ok(());
            }
            if let Some(Sampler::Trajectories(_)) = sampler {
                bail!(
                    "--trajectories needs noise: the file has no channels and there is no --noise (a noiseless circuit has one trajectory, its statevector)"
                );
            }
            // No channel and no --noise: the statevector path, as before.
            let f = CircuitFile {
                circuit: f.circuit.gates().clone(),
                params: f.params,
                observable: f.observable,
            };
            let shots = shots.map(|n| Shots { shots: n, seed });
            println!("{}", eval(&f, method, shots)?);
            Ok(())
        }
        CircuitCommand::Explain {
            file,
            qubits,
            layers,
            batch,
            precision,
        } => {
            print!(
                "{}",
                explain(file.as_deref(), qubits, layers, batch, precision)?
            );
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
    let (z, expectation, stderr) = match shots {
        None => (
            observable::expect_z(&state),
            f.observable.as_ref().map(|o| o.expectation(&state)[0]),
            None,
        ),
        Some(s) => {
            let mut rng = s.rng()?;
            let z = sampling::sampled_z_estimate(&state, s.shots, &mut rng);
            let e = f
                .observable
                .as_ref()
                .map(|o| sampling::sampled_expectation_estimate(&state, o, s.shots, &mut rng));
            let stderr = Stderr {
                z_stderr: z.stderr,
                expectation_stderr: e.as_ref().map(|e| e.stderr[0]),
            };
            (z.mean, e.map(|e| e.mean[0]), Some(stderr))
        }
    };
    let g = match (method, shots) {
        // Sampled parameter shift runs per gate, each shifted circuit from one stream.
        (Method::ParameterShift, Some(_)) => {
            evaluate::shift_gradient(c, &target, p, &[], 1, shots)?
        }
        _ => gradient(&FusedCircuit::new(c), method, &target, p)?,
    };
    let out = EvalOutput {
        z,
        expectation,
        gradient: g.d_params,
        method: method.name(),
        stderr,
    };
    Ok(serde_json::to_string(&out)?)
}

/// The gradient of `target` at `params` (one sample, no inputs) by `method`, on any exact
/// engine: the compiled one for a statevector file, the density matrix for a noisy one.
fn gradient(
    engine: &dyn Engine<f64>,
    method: Method,
    target: &Observable,
    params: &[f64],
) -> anyhow::Result<ExpectationGradient<f64>> {
    let (args, par) = (Bound::new(params, &[], 1), Parallelism::Serial);
    Ok(match method {
        Method::Adjoint => engine.adjoint_gradient(target, args, par)?,
        Method::ParameterShift => engine.shift_gradient(target, args, par)?,
        Method::FiniteDiff => {
            engine.finite_diff_gradient(target, args, finite_diff::DEFAULT_STEP, par)?
        }
    })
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
    let g = gradient(&density::Density(circuit), method, &target, p)?;
    let out = EvalOutput {
        z,
        expectation,
        gradient: g.d_params,
        method: method.name(),
        stderr: None,
    };
    Ok(serde_json::to_string(&out)?)
}

/// A noisy circuit sampled (`--shots` from its density matrix, or `--trajectories`): `<Z_q>`,
/// the observable and the parameter-shift gradient of the target, in that order from one
/// stream seeded by `seed`.
fn eval_sampled(
    f: &NoisyCircuitFile,
    circuit: &NoisyCircuit,
    sampler: Sampler,
    seed: u64,
) -> anyhow::Result<String> {
    let p = &f.params[..];
    let par = Parallelism::Serial;
    let target = f
        .observable
        .clone()
        .unwrap_or_else(|| Observable::sum_z(circuit.n_qubits()));
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(seed);
    let z = estimator::z_expectations(circuit, sampler, Bound::new(p, &[], 1), &mut rng, par)?;
    let e = match &f.observable {
        Some(o) => Some(estimator::expectation(
            circuit,
            o,
            sampler,
            Bound::new(p, &[], 1),
            &mut rng,
            par,
        )?),
        None => None,
    };
    let (g, _) = estimator::shift_gradient(
        circuit,
        &target,
        sampler,
        Bound::new(p, &[], 1),
        &mut rng,
        par,
    )?;
    let out = EvalOutput {
        z: z.mean,
        expectation: e.as_ref().map(|e| e.mean[0]),
        gradient: g.d_params,
        method: Method::ParameterShift.name(),
        stderr: Some(Stderr {
            z_stderr: z.stderr,
            expectation_stderr: e.map(|e| e.stderr[0]),
        }),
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
    /// Sampled runs only: the standard errors of `z` and `expectation` (null where one
    /// shot or one trajectory says nothing about the spread).
    #[serde(flatten, skip_serializing_if = "Option::is_none")]
    stderr: Option<Stderr>,
}

#[derive(serde::Serialize)]
struct Stderr {
    z_stderr: Vec<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    expectation_stderr: Option<f64>,
}
