//! Shot sampling: sampled expectations with a seeded number of shots (like TFQ's
//! `SampledExpectation`). Each Pauli term is measured on its own copy of the state after the
//! basis change `X -> H`, `Y -> H S^†` (so that the term becomes a Z word), with `shots` draws
//! per term and sample; `<Z_q>` for all qubits share one set of computational-basis shots.
//! The same functions sample a noisy circuit's exact density matrix (`density_*`: the shots
//! are drawn from the diagonal of `ρ` after the same basis change), and each comes with its
//! standard error (the `*_estimate` forms: per term `√((1 - m²)/(S - 1))` for a mean `m` of
//! `S` outcomes ±1, the sample standard deviation over `√S`, summed in quadrature with the
//! coefficients). Deterministic: the same `rng` state gives the same estimates, bit for bit.

use crate::engines::density::DensityBatch;
use crate::ir::error::CircuitError;
use crate::ir::gate::Gate;
use crate::ir::observable::{Observable, Pauli};
use crate::kernels::{self, GateAngles, Parallelism};
use qsac_autodiff::{Scalar, StateBatch};
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A shot budget and the seed of its random stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shots {
    /// Shots per estimate (at least 1).
    pub shots: usize,
    /// Seed of the ChaCha8 stream the shots are drawn from.
    pub seed: u64,
}

impl Shots {
    /// The seeded generator (ChaCha8) that every sampling function here draws from.
    pub fn rng(&self) -> Result<ChaCha8Rng, CircuitError> {
        if self.shots == 0 {
            return Err(CircuitError::NoShots);
        }
        Ok(ChaCha8Rng::seed_from_u64(self.seed))
    }
}

/// A sampled estimate: the mean per entry and its standard error (the sample standard
/// deviation over `√count`; NaN from a single draw, which says nothing about the spread).
#[derive(Clone, Debug, PartialEq)]
pub struct Estimate<T> {
    /// The mean of the draws, per entry.
    pub mean: Vec<T>,
    /// The standard error of each entry of `mean`.
    pub stderr: Vec<f64>,
}

/// Mean and standard error of `count` draws from their sum and sum of squares.
pub(crate) fn mean_and_stderr(sum: f64, sum_sq: f64, count: usize) -> (f64, f64) {
    let n = count as f64;
    let mean = sum / n;
    if count < 2 {
        return (mean, f64::NAN);
    }
    let var = ((sum_sq - n * mean * mean) / (n - 1.0)).max(0.0);
    (mean, (var / n).sqrt())
}

/// The standard error of a mean `m` of `shots` outcomes ±1 (NaN for one shot).
fn pm_one_stderr(m: f64, shots: usize) -> f64 {
    mean_and_stderr(m * shots as f64, shots as f64, shots).1
}

/// `shots` indices drawn from the (unnormalised) probabilities `probs` (inverse-CDF with
/// binary search).
fn draw<R: Rng + ?Sized>(probs: &[f64], shots: usize, rng: &mut R) -> Vec<usize> {
    let mut cdf = Vec::with_capacity(probs.len());
    let mut acc = 0.0f64;
    for &p in probs {
        acc += p;
        cdf.push(acc);
    }
    (0..shots)
        .map(|_| {
            let u: f64 = rng.random::<f64>() * acc;
            cdf.partition_point(|&c| c <= u).min(probs.len() - 1)
        })
        .collect()
}

/// `|ψ_b|^2` per basis index.
fn state_probs<T: Scalar>(s: &StateBatch<T>, b: usize) -> Vec<f64> {
    (0..s.dim())
        .map(|k| {
            let (r, i) = s.amp(k, b);
            Scalar::to_f64(r * r + i * i)
        })
        .collect()
}

/// The diagonal of `ρ_b` (negative rounding clamped to 0).
fn density_probs<T: Scalar>(rho: &DensityBatch<T>, b: usize) -> Vec<f64> {
    let (dim, batch) = (rho.dim(), rho.batch());
    (0..dim)
        .map(|k| Scalar::to_f64(rho.vec.re[(k * dim + k) * batch + b]).max(0.0))
        .collect()
}

/// `shots` basis indices drawn from `|ψ_b|^2` (inverse-CDF with binary search).
pub fn sample_indices<T: Scalar, R: Rng + ?Sized>(
    s: &StateBatch<T>,
    b: usize,
    shots: usize,
    rng: &mut R,
) -> Vec<usize> {
    draw(&state_probs(s, b), shots, rng)
}

/// `<Z_q>` on `n` qubits for every sample from one set of `shots` shots each, the
/// probabilities of sample `b` from `probs(b)`.
fn z_from<T: Scalar, R: Rng + ?Sized>(
    n: usize,
    batch: usize,
    probs: impl Fn(usize) -> Vec<f64>,
    shots: usize,
    rng: &mut R,
) -> Estimate<T> {
    let mut mean = vec![T::zero(); n * batch];
    let mut stderr = vec![0.0; n * batch];
    for b in 0..batch {
        let mut counts = vec![0i64; n];
        for k in draw(&probs(b), shots, rng) {
            for (q, c) in counts.iter_mut().enumerate() {
                *c += if (k >> (n - 1 - q)) & 1 == 0 { 1 } else { -1 };
            }
        }
        for q in 0..n {
            let m = counts[q] as f64 / shots as f64;
            mean[b * n + q] = T::from_f64(m);
            stderr[b * n + q] = pm_one_stderr(m, shots);
        }
    }
    Estimate { mean, stderr }
}

/// `<O>` on `n` qubits for every sample, each term from `shots` shots of the probabilities
/// `rotated(active)[b]` (sample `b` after the basis change of the term's non-identity
/// letters `active`).
fn expectation_from<T: Scalar, R: Rng + ?Sized>(
    n: usize,
    batch: usize,
    obs: &Observable,
    mut rotated: impl FnMut(&[(Pauli, usize)]) -> Vec<Vec<f64>>,
    shots: usize,
    rng: &mut R,
) -> Estimate<T> {
    let mut out = vec![0.0f64; batch];
    let mut var = vec![0.0f64; batch];
    for t in &obs.terms {
        let active: Vec<(Pauli, usize)> = t
            .paulis
            .iter()
            .copied()
            .filter(|(p, _)| *p != Pauli::I)
            .collect();
        if active.is_empty() {
            out.iter_mut().for_each(|o| *o += t.coeff);
            continue;
        }
        let probs = rotated(&active);
        let mask: usize = active.iter().fold(0, |m, &(_, w)| m | 1 << (n - 1 - w));
        for (b, o) in out.iter_mut().enumerate() {
            let sum: i64 = draw(&probs[b], shots, rng)
                .into_iter()
                .map(|k| {
                    if (k & mask).count_ones().is_multiple_of(2) {
                        1
                    } else {
                        -1
                    }
                })
                .sum();
            *o += t.coeff * sum as f64 / shots as f64;
            let se = pm_one_stderr(sum as f64 / shots as f64, shots);
            var[b] += t.coeff * t.coeff * se * se;
        }
    }
    Estimate {
        mean: out.into_iter().map(T::from_f64).collect(),
        stderr: var.into_iter().map(f64::sqrt).collect(),
    }
}

/// The gates that turn the term's letters into Z words (`Y -> S^†` then `H`, `X -> H`).
fn basis_change(active: &[(Pauli, usize)]) -> Vec<(Gate, usize)> {
    let mut gates = Vec::new();
    for &(p, w) in active {
        if p == Pauli::Y {
            gates.push((Gate::Sdg, w));
        }
        if p != Pauli::Z {
            gates.push((Gate::H, w));
        }
    }
    gates
}

/// Sampled `<Z_q>` for every sample and qubit (`[b * n_qubits + q]`).
pub fn sampled_z<T: Scalar, R: Rng + ?Sized>(
    s: &StateBatch<T>,
    shots: usize,
    rng: &mut R,
) -> Vec<T> {
    sampled_z_estimate(s, shots, rng).mean
}

/// [`sampled_z`] with its standard errors.
pub fn sampled_z_estimate<T: Scalar, R: Rng + ?Sized>(
    s: &StateBatch<T>,
    shots: usize,
    rng: &mut R,
) -> Estimate<T> {
    z_from(s.n_qubits, s.batch, |b| state_probs(s, b), shots, rng)
}

/// Sampled `<O>` for every sample: each term estimated from `shots` shots.
pub fn sampled_expectation<T: Scalar, R: Rng + ?Sized>(
    s: &StateBatch<T>,
    obs: &Observable,
    shots: usize,
    rng: &mut R,
) -> Vec<T> {
    sampled_expectation_estimate(s, obs, shots, rng).mean
}

/// [`sampled_expectation`] with its standard errors.
pub fn sampled_expectation_estimate<T: Scalar, R: Rng + ?Sized>(
    s: &StateBatch<T>,
    obs: &Observable,
    shots: usize,
    rng: &mut R,
) -> Estimate<T> {
    let rotated = |active: &[(Pauli, usize)]| {
        let mut rot = s.clone();
        let none = GateAngles::none();
        for (g, w) in basis_change(active) {
            kernels::apply_gate(&mut rot, g, &[w], &none, Parallelism::Serial);
        }
        (0..s.batch).map(|b| state_probs(&rot, b)).collect()
    };
    expectation_from(s.n_qubits, s.batch, obs, rotated, shots, rng)
}

/// Sampled `<Z_q>` of density matrices (`[b * n_qubits + q]`): one set of `shots` shots per
/// sample from the diagonal of `ρ_b`, with standard errors.
pub fn density_sampled_z<T: Scalar, R: Rng + ?Sized>(
    rho: &DensityBatch<T>,
    shots: usize,
    rng: &mut R,
) -> Estimate<T> {
    z_from(
        rho.n_qubits,
        rho.batch(),
        |b| density_probs(rho, b),
        shots,
        rng,
    )
}

/// Sampled `Tr(O ρ_b)` for every sample: each term from `shots` shots of the diagonal of
/// `V ρ V†` (`V` the term's basis change), with standard errors.
pub fn density_sampled_expectation<T: Scalar, R: Rng + ?Sized>(
    rho: &DensityBatch<T>,
    obs: &Observable,
    shots: usize,
    rng: &mut R,
) -> Estimate<T> {
    let rotated = |active: &[(Pauli, usize)]| {
        let mut rot = rho.clone();
        let none = GateAngles::none();
        for (gate, w) in basis_change(active) {
            let op = crate::ir::circuit::Op {
                gate,
                wires: vec![w],
                angles: vec![],
            };
            rot.apply_gate(&op, &none, Parallelism::Serial);
        }
        (0..rho.batch()).map(|b| density_probs(&rot, b)).collect()
    };
    expectation_from(rho.n_qubits, rho.batch(), obs, rotated, shots, rng)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evaluate;
    use crate::ir::circuit::{Angle, Circuit};

    #[test]
    fn sampled_expectations_converge_and_are_deterministic() {
        let mut c = Circuit::new(3).unwrap();
        c.rot(Gate::Ry, &[0], Angle::Const(0.7)).unwrap();
        c.fixed(Gate::H, &[1]).unwrap();
        c.rot(Gate::Rx, &[2], Angle::Const(1.1)).unwrap();
        c.fixed(Gate::Cx, &[0, 2]).unwrap();
        let s = evaluate::forward::<f64>(&c, &[], &[], 1, Parallelism::Serial).unwrap();
        let mut obs = Observable::z(0);
        obs.add_term(0.5, "XY", &[1, 2]).unwrap();
        obs.add_term(-0.25, "YZ", &[2, 0]).unwrap();
        let exact = obs.expectation(&s)[0];
        let shots = 200_000;
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let est = sampled_expectation(&s, &obs, shots, &mut rng)[0];
        // 3 terms, each with standard error <= |coeff| / sqrt(shots); 5 sigma.
        assert!(
            (est - exact).abs() < 5.0 * 1.75 / (shots as f64).sqrt(),
            "{est} vs {exact}"
        );
        let mut rng2 = ChaCha8Rng::seed_from_u64(7);
        assert_eq!(sampled_expectation(&s, &obs, shots, &mut rng2)[0], est);
        let z = crate::ir::observable::expect_z(&s);
        let zs = sampled_z(&s, shots, &mut ChaCha8Rng::seed_from_u64(8));
        for q in 0..3 {
            assert!((z[q] - zs[q]).abs() < 5.0 / (shots as f64).sqrt());
        }
    }
}
