//! The sampled estimators of a circuit behind one [`Sampler`]: finite shots (of the exact
//! density matrix when the circuit has channels, of the statevector when it has none) or Monte
//! Carlo trajectories ([`crate::trajectories`], exact expectations per trajectory), for
//! `<Z_q>`, Pauli sums and their parameter-shift gradients. The CLI's `--shots` and
//! `--trajectories` and the sampled tape node ([`crate::tape_noise::sampled_expect_z`]) all
//! come here, so they agree on what a sample is.
//!
//! Gradients are parameter shift with every shifted circuit its own sampled estimate, drawn
//! in a fixed order from one stream: each estimate is unbiased and the rule is linear in
//! them, so the gradient estimate is unbiased (for trajectories, through every channel; see
//! [`crate::trajectories`]).

use crate::density;
use crate::error::CircuitError;
use crate::gradient::ExpectationGradient;
use crate::kernels::Parallelism;
use crate::noise::NoisyCircuit;
use crate::observable::Observable;
use crate::sampling::{self, Estimate};
use crate::trajectories;
use qsac_autodiff::Scalar;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// How one expectation is estimated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sampler {
    /// This many shots per Pauli term (one set for all `<Z_q>`), from the exact state.
    Shots(usize),
    /// The mean of this many trajectories per sample, each with exact expectations.
    Trajectories(usize),
}

impl Sampler {
    /// A zero count is an error naming which.
    pub fn check(self) -> Result<(), CircuitError> {
        match self {
            Sampler::Shots(0) => Err(CircuitError::NoShots),
            Sampler::Trajectories(0) => Err(CircuitError::NoTrajectories),
            _ => Ok(()),
        }
    }
}

fn check<T: Scalar>(
    circ: &NoisyCircuit,
    sampler: Sampler,
    params: &[T],
    inputs: &[T],
    batch: usize,
) -> Result<(), CircuitError> {
    sampler.check()?;
    if matches!(sampler, Sampler::Shots(_)) && circ.has_channels() {
        density::check_args(circ, params, inputs, batch)
    } else {
        circ.gates().check_args(params, inputs, batch)
    }
}

/// Sampled `<Z_q>` (`[b * n_qubits + q]`) with one angle slot shifted if `shift` says so
/// (arguments already checked).
#[allow(clippy::too_many_arguments)] // the batch arguments, the shift, the stream
fn z_shifted<T: Scalar, R: Rng + ?Sized>(
    circ: &NoisyCircuit,
    sampler: Sampler,
    params: &[T],
    inputs: &[T],
    batch: usize,
    shift: density::SlotShift,
    rng: &mut R,
    par: Parallelism,
) -> Estimate<T> {
    match sampler {
        Sampler::Shots(shots) if circ.has_channels() => {
            let rho = density::run(circ, params, inputs, batch, shift, par);
            sampling::density_sampled_z(&rho, shots, rng)
        }
        // No channel: one trajectory is the statevector (and draws nothing).
        Sampler::Shots(shots) => {
            let psi = trajectories::run(circ, params, inputs, batch, 1, shift, rng, par);
            sampling::sampled_z_estimate(&psi, shots, rng)
        }
        Sampler::Trajectories(n) => {
            trajectories::z_shifted(circ, params, inputs, batch, n, shift, rng, par)
        }
    }
}

/// Sampled `<O>` per sample with one angle slot shifted if `shift` says so.
#[allow(clippy::too_many_arguments)] // the batch arguments, the shift, the stream
fn expectation_shifted<T: Scalar, R: Rng + ?Sized>(
    circ: &NoisyCircuit,
    obs: &Observable,
    sampler: Sampler,
    params: &[T],
    inputs: &[T],
    batch: usize,
    shift: density::SlotShift,
    rng: &mut R,
    par: Parallelism,
) -> Estimate<T> {
    match sampler {
        Sampler::Shots(shots) if circ.has_channels() => {
            let rho = density::run(circ, params, inputs, batch, shift, par);
            sampling::density_sampled_expectation(&rho, obs, shots, rng)
        }
        Sampler::Shots(shots) => {
            let psi = trajectories::run(circ, params, inputs, batch, 1, shift, rng, par);
            sampling::sampled_expectation_estimate(&psi, obs, shots, rng)
        }
        Sampler::Trajectories(n) => {
            trajectories::expectation_shifted(circ, obs, params, inputs, batch, n, shift, rng, par)
        }
    }
}

/// Sampled `<Z_q>` for every sample and qubit (`[b * n_qubits + q]`), with standard errors.
pub fn z_expectations<T: Scalar>(
    circ: &NoisyCircuit,
    sampler: Sampler,
    params: &[T],
    inputs: &[T],
    batch: usize,
    rng: &mut ChaCha8Rng,
    par: Parallelism,
) -> Result<Estimate<T>, CircuitError> {
    check(circ, sampler, params, inputs, batch)?;
    Ok(z_shifted(
        circ, sampler, params, inputs, batch, None, rng, par,
    ))
}

/// Sampled `<O>` for every sample, with standard errors.
#[allow(clippy::too_many_arguments)] // the batch arguments, the sampler, the stream
pub fn expectation<T: Scalar>(
    circ: &NoisyCircuit,
    obs: &Observable,
    sampler: Sampler,
    params: &[T],
    inputs: &[T],
    batch: usize,
    rng: &mut ChaCha8Rng,
    par: Parallelism,
) -> Result<Estimate<T>, CircuitError> {
    check(circ, sampler, params, inputs, batch)?;
    obs.validate(circ.n_qubits())?;
    Ok(expectation_shifted(
        circ, obs, sampler, params, inputs, batch, None, rng, par,
    ))
}

/// Sampled `<O>` per sample (with its standard errors) and its sampled parameter-shift
/// gradient (per sample), the value first and then every shifted circuit, from `rng`.
#[allow(clippy::too_many_arguments)] // the batch arguments, the sampler, the stream
pub fn shift_gradient<T: Scalar>(
    circ: &NoisyCircuit,
    obs: &Observable,
    sampler: Sampler,
    params: &[T],
    inputs: &[T],
    batch: usize,
    rng: &mut ChaCha8Rng,
    par: Parallelism,
) -> Result<(ExpectationGradient<T>, Vec<f64>), CircuitError> {
    check(circ, sampler, params, inputs, batch)?;
    obs.validate(circ.n_qubits())?;
    let values = expectation_shifted(circ, obs, sampler, params, inputs, batch, None, rng, par);
    let mut eval = |shift| {
        expectation_shifted(circ, obs, sampler, params, inputs, batch, shift, rng, par).mean
    };
    let (d_params, d_inputs) = density::shift_rule(circ, batch, 1, &[], &mut eval);
    Ok((
        ExpectationGradient {
            values: values.mean,
            d_params,
            d_inputs,
        },
        values.stderr,
    ))
}

/// The sampled parameter-shift VJP of `<Z_q>` for upstream weights `g[b, q]` (sample-major
/// `batch x n_qubits`): `(Σ_{b,q} g ∂<Z_q>_b/∂θ_k` per parameter, `Σ_q g ∂<Z_q>_b/∂x_{b,i}`
/// per sample and input`), every shifted circuit sampled from `rng`.
#[allow(clippy::too_many_arguments)] // the batch arguments, the sampler, the stream
pub fn shift_vjp_z<T: Scalar>(
    circ: &NoisyCircuit,
    sampler: Sampler,
    params: &[T],
    inputs: &[T],
    batch: usize,
    g: &[T],
    rng: &mut ChaCha8Rng,
    par: Parallelism,
) -> Result<(Vec<T>, Vec<T>), CircuitError> {
    check(circ, sampler, params, inputs, batch)?;
    let n = circ.n_qubits();
    if g.len() != batch * n {
        return Err(CircuitError::UpstreamShape {
            expected: batch * n,
            got: g.len(),
        });
    }
    let mut eval = |shift| z_shifted(circ, sampler, params, inputs, batch, shift, rng, par).mean;
    let (d_params, d_inputs) = density::shift_rule(circ, batch, n, g, &mut eval);
    Ok((
        crate::gradient::sum_rows(&d_params, circ.n_params()),
        d_inputs,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::density::tests::with_random_channels;
    use crate::tests::{random_circuit, random_observable, vals};
    use rand::SeedableRng;

    const PAR: Parallelism = Parallelism::Serial;

    /// `(d_params, d_inputs)` of one sampled VJP.
    type Vjp = (Vec<f64>, Vec<f64>);

    #[test]
    fn density_shots_converge_and_repeat() {
        // Every channel; shots from the exact ρ: |estimate - exact| < 5 standard errors.
        let mut r = ChaCha8Rng::seed_from_u64(31);
        let circ = random_circuit(&mut r, 3, 21, 3, 2);
        let noisy = with_random_channels(&circ, &mut r);
        let obs = random_observable(3, &mut r);
        let batch = 2;
        let params = vals(&mut r, noisy.n_params());
        let inputs = vals(&mut r, batch * noisy.n_inputs());
        let s = Sampler::Shots(20_000);
        let exact = density::expectation(&noisy, &obs, &params, &inputs, batch, PAR).unwrap();
        let exact_z = density::z_expectations(&noisy, &params, &inputs, batch, PAR).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let e = expectation(&noisy, &obs, s, &params, &inputs, batch, &mut rng, PAR).unwrap();
        let z = z_expectations(&noisy, s, &params, &inputs, batch, &mut rng, PAR).unwrap();
        for (est, exact) in [(&e, &exact), (&z, &exact_z)] {
            for (i, &x) in exact.iter().enumerate() {
                let (m, se) = (est.mean[i], est.stderr[i]);
                assert!((m - x).abs() < 5.0 * se + 1e-12, "{i}: {m} vs {x} ({se})");
            }
        }
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let again = expectation(&noisy, &obs, s, &params, &inputs, batch, &mut rng, PAR).unwrap();
        assert_eq!(again, e);
        assert!(matches!(
            expectation(
                &noisy,
                &obs,
                Sampler::Shots(0),
                &params,
                &inputs,
                1,
                &mut rng,
                PAR
            ),
            Err(CircuitError::NoShots)
        ));
    }

    #[test]
    fn sampled_vjps_are_unbiased() {
        // Over repeats, the mean sampled VJP of <Z_q> is within 5 standard errors (+1e-9) of
        // the exact one, for shots on ρ, shots without channels and trajectories.
        let mut r = ChaCha8Rng::seed_from_u64(32);
        let circ = random_circuit(&mut r, 2, 8, 3, 2);
        let noisy = with_random_channels(&circ, &mut r);
        let clean = NoisyCircuit::new(circ.clone());
        let batch = 2;
        let params = vals(&mut r, noisy.n_params());
        let g = vals(&mut r, batch * 2);
        for (c, s) in [
            (&noisy, Sampler::Shots(200)),
            (&clean, Sampler::Shots(200)),
            (&noisy, Sampler::Trajectories(50)),
        ] {
            let inputs = vals(&mut r, batch * c.n_inputs());
            let exact = density::vjp_z(c, &params, &inputs, batch, &g, PAR).unwrap();
            let runs: Vec<_> = (0..30)
                .map(|k| {
                    let mut rng = ChaCha8Rng::seed_from_u64(500 + k);
                    shift_vjp_z(c, s, &params, &inputs, batch, &g, &mut rng, PAR).unwrap()
                })
                .collect();
            let check = |exact: &[f64], pick: &dyn Fn(&Vjp) -> &[f64]| {
                for (i, &x) in exact.iter().enumerate() {
                    let (mut sum, mut sq) = (0.0, 0.0);
                    for v in runs.iter().map(|run| pick(run)[i]) {
                        sum += v;
                        sq += v * v;
                    }
                    let (m, se) = sampling::mean_and_stderr(sum, sq, runs.len());
                    assert!(
                        (m - x).abs() < 5.0 * se + 1e-9,
                        "{s:?} {i}: {m} vs {x} ({se})"
                    );
                }
            };
            check(&exact.d_params, &|v| &v.0);
            check(&exact.d_inputs, &|v| &v.1);
        }
    }
}
