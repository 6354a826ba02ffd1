//! `qsac bench gradients`: the built-in benchmark a user runs to see forward and gradient
//! timings for their own circuit size, on the paper's data re-uploading ansatz
//! (`qsac_circuits::ir::templates::reuploading`), or on a circuit file (`--circuit`, the format
//! `qsac circuit eval` reads), readout `<Z_q>` on every qubit.
//! `qsac bench update`: the median time of one SAC update (Algorithm 1's target, both
//! critics, actor, polyak) for a config's models at a chosen batch size.
//!
//! `forward_ms` is the median time of one batched forward pass to the `<Z_q>` outputs;
//! `gradient_ms` the median time of one call that returns the outputs **and** the gradient of
//! `Σ_b Σ_q g[b,q] <Z_q>_b` with respect to every trainable angle and every input (forward
//! included, as the Python tools in `benches/compare/` are timed). Both run on the circuit
//! compiled once (`FusedCircuit`), as a hybrid layer and the Python package hold it, and
//! `compile_ms` is the median time of that compile; parameter shift and finite differences
//! are one call each of `qsac_circuits::evaluate` (their batch of shifted circuits is built
//! inside it).

use crate::cli::Precision;
use anyhow::{Context, bail};
use clap::{Args, Subcommand, ValueEnum};
use qsac_autodiff::{Scalar, Tape, Tensor};
use qsac_circuits::engines::estimator::{self, Sampler};
use qsac_circuits::engines::fused::FusedCircuit;
use qsac_circuits::grad::finite_diff;
use qsac_circuits::ir::noise::NoisyCircuit;
use qsac_circuits::{
    Bound, Circuit, Engine, NoiseModel, Observable, Parallelism, engines::density, evaluate,
    ir::templates, tape::circuit_node,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::time::Instant;

/// `qsac bench`'s subcommands.
#[derive(Subcommand)]
pub enum BenchCommand {
    /// Time forward and gradient of the re-uploading ansatz or a circuit file (prints a line,
    /// or JSON).
    Gradients(GradientsArgs),
    /// Time one SAC update of a config's models on random transitions (a line, or JSON).
    Update(UpdateArgs),
}

/// Options of `qsac bench update`.
#[derive(Args, Debug)]
pub struct UpdateArgs {
    /// Run config (TOML) whose actor, critics and SAC settings are timed.
    #[arg(long, default_value = "configs/full_qsac.toml")]
    pub config: std::path::PathBuf,
    /// Batch size of the update (default: the config's `sac.batch_size`).
    #[arg(long)]
    pub batch: Option<usize>,
    /// Timed updates (the median is reported), after two warm-up updates.
    #[arg(long, default_value_t = 15)]
    pub repeats: usize,
    /// Worker threads for the quantum layers' batch chunks (0: all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Print one JSON object instead of a line.
    #[arg(long)]
    pub json: bool,
}

#[derive(serde::Serialize)]
struct UpdateReport {
    config: String,
    batch: usize,
    threads: usize,
    repeats: usize,
    update_ms: f64,
    min_ms: f64,
    max_ms: f64,
}

/// Median, min and max of one SAC update in ms.
fn time_updates(a: &UpdateArgs, batch: usize) -> anyhow::Result<(f64, f64, f64)> {
    use crate::rl::env::{ArmEnv, Env};
    use crate::rl::replay::{Batch, ReplayBuffer};
    use crate::rl::train::Trainer;
    let mut cfg = crate::experiments::load_config(&a.config)?;
    cfg.sac.batch_size = batch;
    let env = ArmEnv::new(cfg.env.clone(), 0)?;
    let (obs_dim, act_dim) = (env.observation_space().dim(), env.action_space().dim());
    let mut tr = Trainer::<ArmEnv>::new(cfg, env)?;
    // A replay memory of random transitions in the observation and action boxes.
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut rb = ReplayBuffer::new(10_000, obs_dim, act_dim)?;
    for _ in 0..10_000 {
        let o: Vec<f32> = (0..obs_dim).map(|_| rng.random_range(-1.0..1.0)).collect();
        let o2: Vec<f32> = (0..obs_dim).map(|_| rng.random_range(-1.0..1.0)).collect();
        let act: Vec<f32> = (0..act_dim).map(|_| rng.random_range(-1.0..1.0)).collect();
        rb.push(&o, &act, rng.random_range(-2.0..0.0), &o2, false)?;
    }
    let mut b = Batch::<f32>::zeros(batch, obs_dim, act_dim);
    let mut times = Vec::with_capacity(a.repeats);
    for i in 0..a.repeats + 2 {
        rb.sample_into(&mut b, &mut rng)?;
        let t = Instant::now();
        std::hint::black_box(tr.sac.update(&b, &mut rng)?);
        if i >= 2 {
            times.push(t.elapsed().as_secs_f64() * 1e3);
        }
    }
    times.sort_by(f64::total_cmp);
    Ok((times[times.len() / 2], times[0], times[times.len() - 1]))
}

fn run_update(a: UpdateArgs) -> anyhow::Result<()> {
    if a.repeats == 0 {
        bail!("--repeats must be at least 1");
    }
    if a.batch == Some(0) {
        bail!("--batch must be at least 1");
    }
    let cfg = crate::experiments::load_config(&a.config)?;
    let batch = a.batch.unwrap_or(cfg.sac.batch_size);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(a.threads)
        .build()
        .context("building the thread pool")?;
    let threads = pool.current_num_threads();
    let (update_ms, min_ms, max_ms) = pool
        .install(|| time_updates(&a, batch))
        .with_context(|| format!("timing updates of {}", a.config.display()))?;
    let r = UpdateReport {
        config: cfg.name,
        batch,
        threads,
        repeats: a.repeats,
        update_ms,
        min_ms,
        max_ms,
    };
    if a.json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        println!(
            "{}: one SAC update at batch {} on {} thread(s): median {:.2} ms (min {:.2}, max \
             {:.2}, {} updates)",
            r.config, r.batch, r.threads, r.update_ms, r.min_ms, r.max_ms, r.repeats
        );
    }
    Ok(())
}

/// How `qsac bench gradients` differentiates the circuit.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Method {
    /// Gradient through the autodiff tape: the circuit as one fused node, as in hybrid layers.
    Tape,
    /// One forward and one fused adjoint sweep (the tape's VJP).
    Adjoint,
    /// Exact parameter-shift rules (2 forward passes per angle slot).
    ParameterShift,
    /// Central finite differences.
    FiniteDiff,
}

impl Method {
    fn name(self) -> &'static str {
        match self {
            Method::Tape => "tape",
            Method::Adjoint => "adjoint",
            Method::ParameterShift => "parameter-shift",
            Method::FiniteDiff => "finite-diff",
        }
    }
}

/// Options of `qsac bench gradients`.
#[derive(Args, Debug)]
pub struct GradientsArgs {
    /// Number of qubits (1..=26, 26 qubits in f32 being 512 MiB per state). A small batch
    /// runs in the amplitude layout, one sample at a time: batch 1 from 6 qubits, 2 to 4
    /// from 8, and from 14 (in cache-sized tiles) up to 8 samples in f64 or 16 in f32.
    #[arg(long, default_value_t = 8)]
    pub qubits: usize,
    /// Number of re-uploading layers (>= 1).
    #[arg(long, default_value_t = 20)]
    pub layers: usize,
    /// Time this circuit file (JSON, as `qsac circuit eval` reads) instead of the
    /// re-uploading ansatz: its qubits and gates; the angles and inputs are random as for
    /// the ansatz. Excludes --qubits, --layers and --distinct-inputs.
    // clap checks conflicts only against flags the user typed, so the defaults above stay.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["qubits", "layers", "distinct_inputs"])]
    pub circuit: Option<std::path::PathBuf>,
    /// Batch size (number of input samples, >= 1).
    #[arg(long, default_value_t = 256)]
    pub batch: usize,
    /// Gradient method.
    #[arg(long, value_enum, default_value_t = Method::Adjoint)]
    pub method: Method,
    /// Scalar type of the simulation.
    #[arg(long, value_enum, default_value_t = Precision::F32)]
    pub precision: Precision,
    /// Timed repetitions of each measurement (the median is reported), after one warm-up.
    #[arg(long, default_value_t = 7)]
    pub repeats: usize,
    /// Use rayon threads across batch chunks (default: one thread).
    #[arg(long)]
    pub threads: bool,
    /// Give every encoding gate its own input column, as a hybrid layer with trainable input
    /// scaling does (`w_r ⊙ x` per upload round): `layers x qubits` inputs.
    #[arg(long)]
    pub distinct_inputs: bool,
    /// Measure the memory ONE gradient call adds instead of timing: the peak of live heap
    /// bytes (exact) and the peak resident size (Linux: `/proc/self/status` VmHWM minus the
    /// resident size just before the call).
    #[arg(long)]
    pub memory: bool,
    /// Run the circuit under this noise model on the density-matrix backend (e.g.
    /// `depolarizing=0.01,depolarizing2=0.01`, the keys of `qsac circuit eval --noise`).
    #[arg(long, value_parser = crate::cli::noise_arg::parse)]
    pub noise: Option<NoiseModel>,
    /// With `--noise`: this many Monte Carlo trajectories per sample on the statevector
    /// instead of the density matrix (forward: the trajectory mean of `<Z_q>`; gradient:
    /// `--method parameter-shift`, every shifted circuit with fresh trajectories). No
    /// 12-qubit limit.
    #[arg(long)]
    pub trajectories: Option<usize>,
    /// Print one JSON object instead of a line.
    #[arg(long)]
    pub json: bool,
}

#[derive(serde::Serialize)]
struct Report {
    method: &'static str,
    precision: &'static str,
    /// What was timed: `reuploading(n, L)` (with `, distinct inputs`), or the `--circuit`
    /// path as given.
    circuit: String,
    qubits: usize,
    /// The ansatz's layers; absent with `--circuit` (a file has no layers).
    #[serde(skip_serializing_if = "Option::is_none")]
    layers: Option<usize>,
    batch: usize,
    params: usize,
    inputs: usize,
    threads: bool,
    repeats: usize,
    forward_ms: f64,
    gradient_ms: f64,
    /// The fastest and slowest of the timed calls (the spread of the medians above).
    forward_min_ms: f64,
    forward_max_ms: f64,
    gradient_min_ms: f64,
    gradient_max_ms: f64,
    /// Median time of compiling the circuit (`FusedCircuit::new`), outside the timings
    /// above; absent with `--noise` (timed on the noisy backends, not on the compiled engine).
    #[serde(skip_serializing_if = "Option::is_none")]
    compile_ms: Option<f64>,
    /// With `--noise`: the model and the number of channels it added.
    #[serde(skip_serializing_if = "Option::is_none")]
    noise: Option<NoiseModel>,
    #[serde(skip_serializing_if = "Option::is_none")]
    channels: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    trajectories: Option<usize>,
    /// With `--memory`: peak resident bytes the gradient call added (KiB, `VmHWM`; the
    /// kernel's batched counters make it vary by a few hundred KiB between processes).
    #[serde(skip_serializing_if = "Option::is_none")]
    peak_extra_kib: Option<u64>,
    /// With `--memory`: the most heap bytes the gradient call held at once beyond what was
    /// live before it (KiB, counted exactly by [`super::heap`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    peak_heap_kib: Option<f64>,
}

/// What `--memory` measured over one gradient call (KiB).
struct Memory {
    resident: u64,
    heap: Option<f64>,
}

/// `VmRSS` and `VmHWM` of this process in KiB.
fn resident_kib() -> anyhow::Result<(u64, u64)> {
    let status = std::fs::read_to_string("/proc/self/status")
        .context("reading /proc/self/status (--memory needs Linux)")?;
    let field = |name: &str| -> anyhow::Result<u64> {
        status
            .lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
            .with_context(|| format!("no {name} in /proc/self/status"))
    };
    Ok((field("VmRSS:")?, field("VmHWM:")?))
}

/// Median, min and max of the timed calls, in ms (one call each with `--memory`).
#[derive(Clone, Copy)]
struct Timing {
    median: f64,
    min: f64,
    max: f64,
}

impl Timing {
    fn once(ms: f64) -> Self {
        Timing {
            median: ms,
            min: ms,
            max: ms,
        }
    }
}

fn median_ms(repeats: usize, mut f: impl FnMut() -> anyhow::Result<()>) -> anyhow::Result<Timing> {
    f()?;
    let mut v = Vec::with_capacity(repeats);
    for _ in 0..repeats {
        let t = Instant::now();
        f()?;
        v.push(t.elapsed().as_secs_f64() * 1e3);
    }
    v.sort_by(f64::total_cmp);
    Ok(Timing {
        median: v[v.len() / 2],
        min: v[0],
        max: v[v.len() - 1],
    })
}

/// [`measure`] on the density-matrix backend: forward is `<Z_q>`, the gradient methods are
/// the density backend's (`tape`: its one tape node).
fn measure_noisy<T: Scalar>(
    a: &GradientsArgs,
    circ: &NoisyCircuit,
) -> anyhow::Result<(Timing, Timing)> {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut v = |n: usize| -> Vec<T> {
        (0..n)
            .map(|_| T::from_f64(rng.random_range(-1.0..1.0)))
            .collect()
    };
    let (p, x, g) = (
        v(circ.n_params()),
        v(a.batch * circ.n_inputs()),
        v(a.batch * circ.n_qubits()),
    );
    let par = if a.threads {
        Parallelism::AUTO
    } else {
        Parallelism::Serial
    };
    let obs = Observable::sum_z(circ.n_qubits());
    let shared = std::sync::Arc::new(circ.clone());
    let forward_once = || -> anyhow::Result<()> {
        std::hint::black_box(density::z_expectations(circ, &p, &x, a.batch, par)?);
        Ok(())
    };
    let gradient_once = || -> anyhow::Result<()> {
        match a.method {
            Method::Tape => {
                let mut tape = Tape::<T>::new();
                let pv = tape.leaf_with_grad(Tensor::from_vec(1, p.len(), p.clone())?);
                let xv =
                    tape.leaf_with_grad(Tensor::from_vec(a.batch, circ.n_inputs(), x.clone())?);
                let z = circuit_node::density_expect_z(
                    &mut tape,
                    &shared,
                    Some(pv),
                    Some(xv),
                    a.batch,
                    par,
                )?;
                let gv = tape.constant(Tensor::from_vec(a.batch, circ.n_qubits(), g.clone())?);
                let zg = tape.mul(z, gv);
                let loss = tape.sum(zg);
                std::hint::black_box(tape.backward(loss)?);
            }
            Method::Adjoint => {
                std::hint::black_box(density::vjp_z(circ, &p, &x, a.batch, &g, par)?);
            }
            Method::ParameterShift => {
                let args = Bound::new(&p[..], &x[..], a.batch);
                let engine = density::Density(circ);
                std::hint::black_box(engine.shift_gradient(&obs, args, Parallelism::Serial)?);
            }
            Method::FiniteDiff => {
                let h = if T::NAME == "f32" {
                    1e-3
                } else {
                    finite_diff::DEFAULT_STEP
                };
                let args = Bound::new(&p[..], &x[..], a.batch);
                let engine = density::Density(circ);
                let serial = Parallelism::Serial;
                std::hint::black_box(engine.finite_diff_gradient(&obs, args, h, serial)?);
            }
        }
        Ok(())
    };
    let forward = median_ms(a.repeats, forward_once)?;
    let gradient = median_ms(a.repeats, gradient_once)?;
    Ok((forward, gradient))
}

/// [`measure_noisy`] with `n` trajectories per sample: forward is the trajectory estimate of
/// `<Z_q>`, the gradient the sampled parameter shift of `Σ_q <Z_q>` (the only gradient of
/// the trajectory backend), both from one seeded stream.
fn measure_trajectories<T: Scalar>(
    a: &GradientsArgs,
    circ: &NoisyCircuit,
    n: usize,
) -> anyhow::Result<(Timing, Timing)> {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut v = |len: usize| -> Vec<T> {
        (0..len)
            .map(|_| T::from_f64(rng.random_range(-1.0..1.0)))
            .collect()
    };
    let (p, x) = (v(circ.n_params()), v(a.batch * circ.n_inputs()));
    let par = if a.threads {
        Parallelism::AUTO
    } else {
        Parallelism::Serial
    };
    let obs = Observable::sum_z(circ.n_qubits());
    let sampler = Sampler::Trajectories(n);
    let stream = std::cell::RefCell::new(ChaCha8Rng::seed_from_u64(11));
    let forward = median_ms(a.repeats, || -> anyhow::Result<()> {
        let mut r = stream.borrow_mut();
        let z = estimator::z_expectations(circ, sampler, Bound::new(&p, &x, a.batch), &mut r, par)?;
        std::hint::black_box(z);
        Ok(())
    })?;
    let gradient = median_ms(a.repeats, || -> anyhow::Result<()> {
        let mut r = stream.borrow_mut();
        let g = estimator::shift_gradient(
            circ,
            &obs,
            sampler,
            Bound::new(&p, &x, a.batch),
            &mut r,
            par,
        )?;
        std::hint::black_box(g);
        Ok(())
    })?;
    Ok((forward, gradient))
}

/// `(forward_ms, gradient_ms, memory)`: medians, or with `--memory` one call each and the
/// memory the gradient call added.
fn measure<T: Scalar>(
    a: &GradientsArgs,
    circ: &Circuit,
) -> anyhow::Result<(Timing, Timing, Option<Memory>, Timing)> {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut v = |n: usize| -> Vec<T> {
        (0..n)
            .map(|_| T::from_f64(rng.random_range(-1.0..1.0)))
            .collect()
    };
    let (p, x, g) = (
        v(circ.n_params()),
        v(a.batch * circ.n_inputs()),
        v(a.batch * circ.n_qubits()),
    );
    let par = if a.threads {
        Parallelism::AUTO
    } else {
        Parallelism::Serial
    };
    let obs = Observable::sum_z(circ.n_qubits());
    // Compiled once, as a hybrid layer and the Python package's `Circuit` hold it; the
    // compile is timed on its own.
    let options = super::engine_options_from_env()?;
    let compile = median_ms(a.repeats, || {
        std::hint::black_box(FusedCircuit::new(circ).with_options(options));
        Ok(())
    })?;
    let fused = std::sync::Arc::new(FusedCircuit::new(circ).with_options(options));
    let forward_once = || -> anyhow::Result<()> {
        std::hint::black_box(fused.z_expectations(&p, &x, a.batch, par)?);
        Ok(())
    };
    let gradient_once = || -> anyhow::Result<()> {
        match a.method {
            Method::Tape => {
                // The hybrid layers' path: the circuit as one fused node on the tape, the
                // loss sum(g ⊙ <Z>), backward to the angles and the inputs.
                let mut tape = Tape::<T>::new();
                let pv = tape.leaf_with_grad(Tensor::from_vec(1, p.len(), p.clone())?);
                let xv =
                    tape.leaf_with_grad(Tensor::from_vec(a.batch, circ.n_inputs(), x.clone())?);
                let z = circuit_node::fused_expect_z(
                    &mut tape,
                    &fused,
                    Some(pv),
                    Some(xv),
                    a.batch,
                    par,
                )?;
                let gv = tape.constant(Tensor::from_vec(a.batch, circ.n_qubits(), g.clone())?);
                let zg = tape.mul(z, gv);
                let loss = tape.sum(zg);
                std::hint::black_box(tape.backward(loss)?);
            }
            Method::Adjoint => {
                std::hint::black_box(fused.vjp_z(&p, &x, a.batch, &g, par)?);
            }
            Method::ParameterShift => {
                std::hint::black_box(evaluate::shift_gradient(circ, &obs, &p, &x, a.batch, None)?);
            }
            Method::FiniteDiff => {
                let h = if T::NAME == "f32" {
                    1e-3
                } else {
                    finite_diff::DEFAULT_STEP
                };
                std::hint::black_box(evaluate::finite_diff_gradient(
                    circ, &obs, &p, &x, a.batch, h,
                )?);
            }
        }
        Ok(())
    };
    if a.memory {
        // Nothing has run yet, so the high-water mark starts at the resident size now.
        let (before, _) = resident_kib()?;
        let t = Instant::now();
        let (done, heap) = super::heap::measure(gradient_once);
        done?;
        let gradient = t.elapsed().as_secs_f64() * 1e3;
        let (_, peak) = resident_kib()?;
        let t = Instant::now();
        forward_once()?;
        let forward = t.elapsed().as_secs_f64() * 1e3;
        let memory = Memory {
            resident: peak.saturating_sub(before),
            heap: heap.map(|b| (b as f64 / 1024.0 * 10.0).round() / 10.0),
        };
        return Ok((
            Timing::once(forward),
            Timing::once(gradient),
            Some(memory),
            compile,
        ));
    }
    let forward = median_ms(a.repeats, forward_once)?;
    let gradient = median_ms(a.repeats, gradient_once)?;
    Ok((forward, gradient, None, compile))
}

/// The gates of a `--circuit` file, through `qsac circuit`'s loader. A file with noise
/// channels is refused rather than silently timed without them.
fn file_circuit(path: &std::path::Path) -> anyhow::Result<Circuit> {
    let f = super::circuit::gates_only(
        super::circuit::load(path)?,
        path,
        "bench gradients --circuit times gate-only files (add noise with --noise)",
    )?;
    Ok(f.circuit)
}

/// Run a `qsac bench` subcommand: time it and print the line or JSON.
pub fn run(cmd: BenchCommand) -> anyhow::Result<()> {
    let a = match cmd {
        BenchCommand::Gradients(a) => a,
        BenchCommand::Update(a) => return run_update(a),
    };
    if a.batch == 0 {
        bail!("--batch must be at least 1");
    }
    if a.repeats == 0 {
        bail!("--repeats must be at least 1");
    }
    let (circ, source) = match &a.circuit {
        Some(path) => (file_circuit(path)?, path.display().to_string()),
        None => {
            if !(1..=26).contains(&a.qubits) {
                bail!("--qubits must be in 1..=26, got {}", a.qubits);
            }
            if a.layers == 0 {
                bail!("--layers must be at least 1");
            }
            let mut circ = templates::reuploading(a.qubits, a.layers);
            let mut source = format!("reuploading({}, {})", a.qubits, a.layers);
            if a.distinct_inputs {
                circ = crate::models::model::split_rounds(&circ, a.qubits)?.0;
                source.push_str(", distinct inputs");
            }
            (circ, source)
        }
    };
    let qubits = circ.n_qubits();
    let layers = a.circuit.is_none().then_some(a.layers);
    let noisy = match &a.noise {
        None => None,
        Some(_) if a.memory => bail!("--memory does not measure the density-matrix backend"),
        Some(_) if a.trajectories.is_none() && qubits > density::MAX_DENSITY_QUBITS => bail!(
            "--noise runs the density-matrix backend: at most {} qubits, got {}",
            density::MAX_DENSITY_QUBITS,
            qubits
        ),
        Some(m) => Some(m.apply(&circ)?),
    };
    match a.trajectories {
        Some(_) if noisy.is_none() => {
            bail!("--trajectories needs --noise (a noiseless trajectory is the statevector)")
        }
        Some(0) => bail!("--trajectories must be at least 1"),
        Some(_) if a.method != Method::ParameterShift => bail!(
            "--trajectories: the trajectory backend's gradient is parameter shift; give --method parameter-shift"
        ),
        _ => {}
    }
    let context = || format!("benchmarking {source} on {qubits} qubits");
    let (forward, gradient, memory, compile) = match (&noisy, a.precision) {
        (Some(n), Precision::F32) if let Some(t) = a.trajectories => {
            measure_trajectories::<f32>(&a, n, t).map(|(f, g)| (f, g, None, None))
        }
        (Some(n), Precision::F64) if let Some(t) = a.trajectories => {
            measure_trajectories::<f64>(&a, n, t).map(|(f, g)| (f, g, None, None))
        }
        (Some(n), Precision::F32) => measure_noisy::<f32>(&a, n).map(|(f, g)| (f, g, None, None)),
        (Some(n), Precision::F64) => measure_noisy::<f64>(&a, n).map(|(f, g)| (f, g, None, None)),
        (None, Precision::F32) => measure::<f32>(&a, &circ).map(|(f, g, m, c)| (f, g, m, Some(c))),
        (None, Precision::F64) => measure::<f64>(&a, &circ).map(|(f, g, m, c)| (f, g, m, Some(c))),
    }
    .with_context(context)?;
    let r = Report {
        method: a.method.name(),
        precision: match a.precision {
            Precision::F32 => "f32",
            Precision::F64 => "f64",
        },
        circuit: source.clone(),
        qubits,
        layers,
        batch: a.batch,
        params: circ.n_params(),
        inputs: circ.n_inputs(),
        threads: a.threads,
        repeats: a.repeats,
        forward_ms: forward.median,
        gradient_ms: gradient.median,
        forward_min_ms: forward.min,
        forward_max_ms: forward.max,
        gradient_min_ms: gradient.min,
        gradient_max_ms: gradient.max,
        compile_ms: compile.map(|c| c.median),
        noise: a.noise,
        channels: noisy.as_ref().map(|n| n.channels().len()),
        trajectories: a.trajectories,
        peak_extra_kib: memory.as_ref().map(|m| m.resident),
        peak_heap_kib: memory.as_ref().and_then(|m| m.heap),
    };
    if a.json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        println!(
            "{} {} on {} qubits, batch {} ({} params): forward {:.3} ms, forward+gradient ({}) \
             {:.3} ms, ratio {:.2}",
            r.precision,
            r.circuit,
            r.qubits,
            r.batch,
            r.params,
            r.forward_ms,
            r.method,
            r.gradient_ms,
            r.gradient_ms / r.forward_ms
        );
        if let Some(c) = r.compile_ms {
            println!("compile (once per circuit, not in the timings above): {c:.3} ms");
        }
        if let Some(k) = r.peak_extra_kib {
            println!("peak resident memory added by the gradient call: {k} KiB (one call)");
        }
        if let Some(k) = r.peak_heap_kib {
            println!("peak heap bytes the gradient call held: {k} KiB (exact)");
        }
    }
    Ok(())
}
