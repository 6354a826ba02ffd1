//! Monte Carlo (quantum) trajectories: a noisy circuit simulated on the statevector, `N`
//! seeded trajectories per sample. At every channel each trajectory picks one Kraus operator
//! `K_i` with probability `p_i = ‖K_i ψ‖²` and continues from `K_i ψ / √p_i`; the average of
//! `|ψ><ψ|` over the choices is exactly the channel's `Σ_i K_i ρ K_i†`, so the mean of any
//! expectation over trajectories is an unbiased estimate of the density-matrix value, with
//! a standard error that shrinks like `1/√N`. Memory: `N · batch` statevectors (`2^n` each)
//! instead of `4^n` per sample, so it reaches registers the density backend cannot.
//! `readout_error` is the channel of [`crate::ir::channel`] like any other (it collapses the
//! trajectory's qubit and flips the bit with the error probability).
//!
//! # Randomness
//! One `f64` uniform per channel and trajectory, drawn in a fixed order (channel by channel,
//! trajectory row by row) from the caller's generator: the same seed gives bit-identical
//! results, whatever [`Parallelism`] the gate kernels use. A circuit without channels draws
//! nothing and its trajectories are its statevector, bit for bit.
//!
//! # Gradient
//! [`shift_gradient`]: parameter shift in which every shifted expectation is its own
//! trajectory estimate (fresh trajectories). Each estimate is unbiased and the shift rule is
//! linear in them, so the gradient estimate is unbiased for every channel. (Differentiating a
//! trajectory with its Kraus choices frozen is not: for a non-unital channel such as
//! amplitude damping the choice probabilities depend on the angles, and the frozen-choice
//! adjoint misses that term; it is not offered.)

use crate::engines::density;
pub use crate::engines::sampling::Estimate;
use crate::engines::sampling::mean_and_stderr;
use crate::grad::ExpectationGradient;
use crate::grad::shift::{SlotShift, shift_rule};
use crate::ir::circuit::Bound;
use crate::ir::error::CircuitError;
use crate::ir::noise::{NoisyCircuit, Step};
use crate::ir::observable::{self, Observable};
use crate::kernels::{self, Parallelism};
use num_complex::Complex64 as C64;
use qsac_autodiff::{Scalar, StateBatch};
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A number of trajectories per sample and the seed of their random stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Trajectories {
    /// Trajectories per sample (at least 1).
    pub trajectories: usize,
    /// Seed of the ChaCha8 stream that picks every trajectory's Kraus operators.
    pub seed: u64,
}

impl Trajectories {
    /// The seeded generator (ChaCha8) the trajectories draw from.
    pub fn rng(&self) -> Result<ChaCha8Rng, CircuitError> {
        if self.trajectories == 0 {
            return Err(CircuitError::NoTrajectories);
        }
        Ok(ChaCha8Rng::seed_from_u64(self.seed))
    }
}

/// The final trajectory states: row `b * n + t` is trajectory `t` of sample `b`
/// (`n` = `trajectories`), with one angle slot shifted if `shift` says so. Arguments are
/// checked by the caller.
pub(crate) fn run<T: Scalar, R: Rng + ?Sized>(
    circ: &NoisyCircuit,
    args: Bound<'_, T>,
    trajectories: usize,
    shift: SlotShift,
    rng: &mut R,
    par: Parallelism,
) -> StateBatch<T> {
    let Bound {
        params,
        inputs,
        batch,
    } = args;
    let rows = batch * trajectories;
    // Every trajectory of a sample reads that sample's inputs.
    let ni = circ.n_inputs();
    let mut x = Vec::with_capacity(rows * ni);
    for b in 0..batch {
        for _ in 0..trajectories {
            x.extend_from_slice(&inputs[b * ni..(b + 1) * ni]);
        }
    }
    let mut s = StateBatch::zero_state(circ.n_qubits(), rows);
    for step in circ.steps() {
        match step {
            Step::Gate { index, op } => {
                let a = density::angles_of(circ, index, op, params, &x, rows, shift);
                kernels::apply_gate(&mut s, op.gate, &op.wires, &a, par);
            }
            Step::Channel(c) => {
                let kraus = c.channel.kraus(&c.params);
                let local = Local::new(circ.n_qubits(), &c.wires);
                for row in 0..rows {
                    local.jump(&mut s, row, &kraus, rng.random::<f64>());
                }
            }
        }
    }
    s
}

/// The basis indices a `d`-dimensional local operator on some wires mixes: every `base`
/// (wire bits clear) plus `offsets[j]` for local index `j` (the first wire most significant,
/// as in [`crate::ir::gate::Matrix::kron`]).
struct Local {
    bases: Vec<usize>,
    offsets: Vec<usize>,
}

impl Local {
    fn new(n_qubits: usize, wires: &[usize]) -> Self {
        let k = wires.len();
        let bit = |w: usize| 1usize << (n_qubits - 1 - w);
        let mask: usize = wires.iter().map(|&w| bit(w)).sum();
        let offsets = (0..1usize << k)
            .map(|j| {
                (0..k)
                    .filter(|&m| (j >> (k - 1 - m)) & 1 == 1)
                    .map(|m| bit(wires[m]))
                    .sum()
            })
            .collect();
        let bases = (0..1usize << n_qubits).filter(|i| i & mask == 0).collect();
        Local { bases, offsets }
    }

    /// Pick a Kraus operator for one trajectory with probability `‖K_i ψ‖²` (by the uniform
    /// `u`) and replace the row by `K_i ψ / ‖K_i ψ‖`.
    fn jump<T: Scalar>(
        &self,
        s: &mut StateBatch<T>,
        row: usize,
        kraus: &[crate::ir::gate::Matrix],
        u: f64,
    ) {
        let batch = s.batch;
        let dim = s.dim();
        let psi: Vec<C64> = (0..dim)
            .map(|i| {
                C64::new(
                    Scalar::to_f64(s.re[i * batch + row]),
                    Scalar::to_f64(s.im[i * batch + row]),
                )
            })
            .collect();
        let norm: f64 = psi.iter().map(C64::norm_sqr).sum();
        let target = u * norm;
        let d = self.offsets.len();
        let mut phi = vec![C64::new(0.0, 0.0); dim];
        let mut chosen: Option<(Vec<C64>, f64)> = None;
        let mut acc = 0.0;
        for k in kraus {
            let mut p = 0.0;
            for &base in &self.bases {
                for r in 0..d {
                    let mut v = C64::new(0.0, 0.0);
                    for c in 0..d {
                        v += k.get(r, c) * psi[base + self.offsets[c]];
                    }
                    p += v.norm_sqr();
                    phi[base + self.offsets[r]] = v;
                }
            }
            acc += p;
            if p > 0.0 {
                // Kept as the fallback when rounding leaves `target` just past the last sum.
                chosen = Some((phi.clone(), p));
                if target < acc {
                    break;
                }
            }
        }
        let (phi, p) = chosen.expect("a trace-preserving channel has a non-zero branch");
        // Keep the row's norm (1 up to rounding) rather than forcing it to exactly 1.
        let scale = (norm / p).sqrt();
        for (i, v) in phi.iter().enumerate() {
            s.re[i * batch + row] = T::from_f64(v.re * scale);
            s.im[i * batch + row] = T::from_f64(v.im * scale);
        }
    }
}

/// Per-sample mean and standard error over the trajectory rows of `per_row` (row
/// `b * n + t`, `width` values each).
fn reduce<T: Scalar>(per_row: &[T], batch: usize, n: usize, width: usize) -> Estimate<T> {
    let mut mean = vec![T::zero(); batch * width];
    let mut stderr = vec![0.0; batch * width];
    for b in 0..batch {
        for q in 0..width {
            let (mut sum, mut sum_sq) = (0.0, 0.0);
            for t in 0..n {
                let v = Scalar::to_f64(per_row[(b * n + t) * width + q]);
                sum += v;
                sum_sq += v * v;
            }
            let (m, se) = mean_and_stderr(sum, sum_sq, n);
            mean[b * width + q] = T::from_f64(m);
            stderr[b * width + q] = se;
        }
    }
    Estimate { mean, stderr }
}

/// `<Z_q>` for every sample and qubit (`[b * n_qubits + q]`): the mean over trajectories of
/// each trajectory's exact `<Z_q>`, and its standard error.
pub fn z_expectations<T: Scalar, R: Rng + ?Sized>(
    circ: &NoisyCircuit,
    args: Bound<'_, T>,
    trajectories: usize,
    rng: &mut R,
    par: Parallelism,
) -> Result<Estimate<T>, CircuitError> {
    check(circ, args, trajectories)?;
    Ok(z_shifted(circ, args, trajectories, None, rng, par))
}

pub(crate) fn z_shifted<T: Scalar, R: Rng + ?Sized>(
    circ: &NoisyCircuit,
    args: Bound<'_, T>,
    trajectories: usize,
    shift: SlotShift,
    rng: &mut R,
    par: Parallelism,
) -> Estimate<T> {
    let batch = args.batch;
    let s = run(circ, args, trajectories, shift, rng, par);
    reduce(
        &observable::expect_z(&s),
        batch,
        trajectories,
        circ.n_qubits(),
    )
}

/// `<O>` for every sample: the mean over trajectories of each trajectory's exact `<O>`, and
/// its standard error.
pub fn expectation<T: Scalar, R: Rng + ?Sized>(
    circ: &NoisyCircuit,
    obs: &Observable,
    args: Bound<'_, T>,
    trajectories: usize,
    rng: &mut R,
    par: Parallelism,
) -> Result<Estimate<T>, CircuitError> {
    check(circ, args, trajectories)?;
    obs.validate(circ.n_qubits())?;
    Ok(expectation_shifted(
        circ,
        obs,
        args,
        trajectories,
        None,
        rng,
        par,
    ))
}

pub(crate) fn expectation_shifted<T: Scalar, R: Rng + ?Sized>(
    circ: &NoisyCircuit,
    obs: &Observable,
    args: Bound<'_, T>,
    trajectories: usize,
    shift: SlotShift,
    rng: &mut R,
    par: Parallelism,
) -> Estimate<T> {
    let batch = args.batch;
    let s = run(circ, args, trajectories, shift, rng, par);
    reduce(&obs.expectation(&s), batch, trajectories, 1)
}

fn check<T: Scalar>(
    circ: &NoisyCircuit,
    args: Bound<'_, T>,
    trajectories: usize,
) -> Result<(), CircuitError> {
    let Bound {
        params,
        inputs,
        batch,
    } = args;
    if trajectories == 0 {
        return Err(CircuitError::NoTrajectories);
    }
    circ.gates().check_args(params, inputs, batch)
}

/// `<O>` per sample (trajectory mean, with its standard error) and its gradient by parameter
/// shift with every shifted expectation a fresh trajectory estimate (unbiased, see the module
/// docs), all drawn in a fixed order from one stream seeded by `traj.seed`.
pub fn shift_gradient<T: Scalar>(
    circ: &NoisyCircuit,
    obs: &Observable,
    args: Bound<'_, T>,
    traj: Trajectories,
    par: Parallelism,
) -> Result<(ExpectationGradient<T>, Vec<f64>), CircuitError> {
    let batch = args.batch;
    let mut rng = traj.rng()?;
    check(circ, args, traj.trajectories)?;
    obs.validate(circ.n_qubits())?;
    let n = traj.trajectories;
    let values = expectation_shifted(circ, obs, args, n, None, &mut rng, par);
    let mut eval = |shift| expectation_shifted(circ, obs, args, n, shift, &mut rng, par).mean;
    let (d_params, d_inputs) = shift_rule(circ.gates(), batch, 1, &[], &mut eval);
    Ok((
        ExpectationGradient {
            values: values.mean,
            d_params,
            d_inputs,
        },
        values.stderr,
    ))
}

#[cfg(test)]
mod tests;
