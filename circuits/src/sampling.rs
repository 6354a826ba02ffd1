//! Shot sampling: sampled expectations with a seeded number of shots (like TFQ's
//! `SampledExpectation`). Each Pauli term is measured on its own copy of the state after the
//! basis change `X -> H`, `Y -> H S^†` (so that the term becomes a Z word), with `shots` draws
//! per term and sample; `<Z_q>` for all qubits share one set of computational-basis shots.
//! Deterministic: the same `rng` state gives the same estimates, bit for bit.

use crate::error::CircuitError;
use crate::gate::Gate;
use crate::kernels::{self, GateAngles, Parallelism};
use crate::observable::{Observable, Pauli};
use qsac_autodiff::{Scalar, StateBatch};
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A shot budget and the seed of its random stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shots {
    pub shots: usize,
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

/// `shots` basis indices drawn from `|ψ_b|^2` (inverse-CDF with binary search).
pub fn sample_indices<T: Scalar, R: Rng + ?Sized>(
    s: &StateBatch<T>,
    b: usize,
    shots: usize,
    rng: &mut R,
) -> Vec<usize> {
    let mut cdf = Vec::with_capacity(s.dim());
    let mut acc = 0.0f64;
    for k in 0..s.dim() {
        let (r, i) = s.amp(k, b);
        acc += Scalar::to_f64(r * r + i * i);
        cdf.push(acc);
    }
    (0..shots)
        .map(|_| {
            let u: f64 = rng.random::<f64>() * acc;
            cdf.partition_point(|&c| c <= u).min(s.dim() - 1)
        })
        .collect()
}

/// Sampled `<Z_q>` for every sample and qubit (`[b * n_qubits + q]`).
pub fn sampled_z<T: Scalar, R: Rng + ?Sized>(
    s: &StateBatch<T>,
    shots: usize,
    rng: &mut R,
) -> Vec<T> {
    let n = s.n_qubits;
    let mut out = vec![T::zero(); n * s.batch];
    for b in 0..s.batch {
        let mut counts = vec![0i64; n];
        for k in sample_indices(s, b, shots, rng) {
            for (q, c) in counts.iter_mut().enumerate() {
                *c += if (k >> (n - 1 - q)) & 1 == 0 { 1 } else { -1 };
            }
        }
        for q in 0..n {
            out[b * n + q] = T::from_f64(counts[q] as f64 / shots as f64);
        }
    }
    out
}

/// Sampled `<O>` for every sample: each term estimated from `shots` shots.
pub fn sampled_expectation<T: Scalar, R: Rng + ?Sized>(
    s: &StateBatch<T>,
    obs: &Observable,
    shots: usize,
    rng: &mut R,
) -> Vec<T> {
    let n = s.n_qubits;
    let mut out = vec![0.0f64; s.batch];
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
        let mut rot = s.clone();
        let none = GateAngles::none();
        for &(p, w) in &active {
            if p == Pauli::Y {
                kernels::apply_gate(&mut rot, Gate::Sdg, &[w], &none, Parallelism::Serial);
            }
            if p != Pauli::Z {
                kernels::apply_gate(&mut rot, Gate::H, &[w], &none, Parallelism::Serial);
            }
        }
        let mask: usize = active.iter().fold(0, |m, &(_, w)| m | 1 << (n - 1 - w));
        for (b, o) in out.iter_mut().enumerate() {
            let sum: i64 = sample_indices(&rot, b, shots, rng)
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
        }
    }
    out.into_iter().map(T::from_f64).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::circuit::{Angle, Circuit};
    use crate::evaluate;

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
        let z = crate::observable::expect_z(&s);
        let zs = sampled_z(&s, shots, &mut ChaCha8Rng::seed_from_u64(8));
        for q in 0..3 {
            assert!((z[q] - zs[q]).abs() < 5.0 / (shots as f64).sqrt());
        }
    }
}
