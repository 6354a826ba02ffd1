//! The sampled estimators of a circuit behind one [`Sampler`]: finite shots (of the exact
//! density matrix when the circuit has channels, of the statevector when it has none) or Monte
//! Carlo trajectories ([`crate::engines::trajectories`], exact expectations per trajectory), for
//! `<Z_q>`, Pauli sums and their parameter-shift gradients. The CLI's `--shots` and
//! `--trajectories` and the sampled tape node ([`crate::tape::circuit_node::sampled_expect_z`]) all
//! come here, so they agree on what a sample is.
//!
//! Gradients are parameter shift with every shifted circuit its own sampled estimate, drawn
//! in a fixed order from one stream: each estimate is unbiased and the rule is linear in
//! them, so the gradient estimate is unbiased (for trajectories, through every channel; see
//! [`crate::engines::trajectories`]).

use crate::engines::density;
use crate::engines::sampling::{self, Estimate};
use crate::engines::trajectories;
use crate::engines::{Engine, ForwardMemory};
use crate::grad::shift::{SlotShift, check_shifted, shift_rule};
use crate::grad::{ExpectationGradient, Wanted, ZVjp};
use crate::ir::circuit::{Bound, Circuit};
use crate::ir::error::CircuitError;
use crate::ir::noise::NoisyCircuit;
use crate::ir::observable::Observable;
use crate::kernels::Parallelism;
use qsac_autodiff::Scalar;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::cell::RefCell;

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
    args: Bound<'_, T>,
) -> Result<(), CircuitError> {
    let Bound {
        params,
        inputs,
        batch,
    } = args;
    sampler.check()?;
    if matches!(sampler, Sampler::Shots(_)) && circ.has_channels() {
        density::check_args(circ, params, inputs, batch)
    } else {
        circ.gates().check_args(params, inputs, batch)
    }
}

/// Sampled `<Z_q>` (`[b * n_qubits + q]`) with one angle slot shifted if `shift` says so
/// (arguments already checked).
fn z_shifted<T: Scalar, R: Rng + ?Sized>(
    circ: &NoisyCircuit,
    sampler: Sampler,
    args: Bound<'_, T>,
    shift: SlotShift,
    rng: &mut R,
    par: Parallelism,
) -> Estimate<T> {
    let Bound {
        params,
        inputs,
        batch,
    } = args;
    match sampler {
        Sampler::Shots(shots) if circ.has_channels() => {
            let rho = density::run(circ, params, inputs, batch, shift, par);
            sampling::density_sampled_z(&rho, shots, rng)
        }
        // No channel: one trajectory is the statevector (and draws nothing).
        Sampler::Shots(shots) => {
            let psi = trajectories::run(circ, args, 1, shift, rng, par);
            sampling::sampled_z_estimate(&psi, shots, rng)
        }
        Sampler::Trajectories(n) => trajectories::z_shifted(circ, args, n, shift, rng, par),
    }
}

/// Sampled `<O>` per sample with one angle slot shifted if `shift` says so.
fn expectation_shifted<T: Scalar, R: Rng + ?Sized>(
    circ: &NoisyCircuit,
    obs: &Observable,
    sampler: Sampler,
    args: Bound<'_, T>,
    shift: SlotShift,
    rng: &mut R,
    par: Parallelism,
) -> Estimate<T> {
    let Bound {
        params,
        inputs,
        batch,
    } = args;
    match sampler {
        Sampler::Shots(shots) if circ.has_channels() => {
            let rho = density::run(circ, params, inputs, batch, shift, par);
            sampling::density_sampled_expectation(&rho, obs, shots, rng)
        }
        Sampler::Shots(shots) => {
            let psi = trajectories::run(circ, args, 1, shift, rng, par);
            sampling::sampled_expectation_estimate(&psi, obs, shots, rng)
        }
        Sampler::Trajectories(n) => {
            trajectories::expectation_shifted(circ, obs, args, n, shift, rng, par)
        }
    }
}

/// Sampled `<Z_q>` for every sample and qubit (`[b * n_qubits + q]`), with standard errors.
pub fn z_expectations<T: Scalar>(
    circ: &NoisyCircuit,
    sampler: Sampler,
    args: Bound<'_, T>,
    rng: &mut ChaCha8Rng,
    par: Parallelism,
) -> Result<Estimate<T>, CircuitError> {
    check(circ, sampler, args)?;
    Ok(z_shifted(circ, sampler, args, None, rng, par))
}

/// Sampled `<O>` for every sample, with standard errors.
pub fn expectation<T: Scalar>(
    circ: &NoisyCircuit,
    obs: &Observable,
    sampler: Sampler,
    args: Bound<'_, T>,
    rng: &mut ChaCha8Rng,
    par: Parallelism,
) -> Result<Estimate<T>, CircuitError> {
    check(circ, sampler, args)?;
    obs.validate(circ.n_qubits())?;
    Ok(expectation_shifted(
        circ, obs, sampler, args, None, rng, par,
    ))
}

/// Sampled `<O>` per sample (with its standard errors) and its sampled parameter-shift
/// gradient (per sample), the value first and then every shifted circuit, from `rng`.
pub fn shift_gradient<T: Scalar>(
    circ: &NoisyCircuit,
    obs: &Observable,
    sampler: Sampler,
    args: Bound<'_, T>,
    rng: &mut ChaCha8Rng,
    par: Parallelism,
) -> Result<(ExpectationGradient<T>, Vec<f64>), CircuitError> {
    let batch = args.batch;
    check(circ, sampler, args)?;
    obs.validate(circ.n_qubits())?;
    let values = expectation_shifted(circ, obs, sampler, args, None, rng, par);
    let mut eval = |shift| expectation_shifted(circ, obs, sampler, args, shift, rng, par).mean;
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

/// The sampled parameter-shift VJP of `<Z_q>` for upstream weights `g[b, q]` (sample-major
/// `batch x n_qubits`): `(Σ_{b,q} g ∂<Z_q>_b/∂θ_k` per parameter, `Σ_q g ∂<Z_q>_b/∂x_{b,i}`
/// per sample and input`), every shifted circuit sampled from `rng`.
pub fn shift_vjp_z<T: Scalar>(
    circ: &NoisyCircuit,
    sampler: Sampler,
    args: Bound<'_, T>,
    g: &[T],
    rng: &mut ChaCha8Rng,
    par: Parallelism,
) -> Result<(Vec<T>, Vec<T>), CircuitError> {
    let batch = args.batch;
    check(circ, sampler, args)?;
    let n = circ.n_qubits();
    if g.len() != batch * n {
        return Err(CircuitError::UpstreamShape {
            expected: batch * n,
            got: g.len(),
        });
    }
    let mut eval = |shift| z_shifted(circ, sampler, args, shift, rng, par).mean;
    let (d_params, d_inputs) = shift_rule(circ.gates(), batch, n, g, &mut eval);
    Ok((crate::grad::sum_rows(&d_params, circ.n_params()), d_inputs))
}

/// A noisy circuit sampled by a [`Sampler`] behind the [`Engine`] trait, every call drawing
/// from the engine's one seeded stream in call order (so a sequence of calls is
/// deterministic). Parameter shift is the trait's, each shifted circuit a fresh estimate; the
/// estimates' standard errors are [`z_expectations`]' and [`expectation`]'s. The `<Z_q>` VJP
/// is [`shift_vjp_z`]; its forward memory is the forward estimate of `<Z_q>` (so a kept VJP
/// draws only the shifted circuits).
pub struct Sampled<'a> {
    circ: &'a NoisyCircuit,
    sampler: Sampler,
    rng: RefCell<ChaCha8Rng>,
}

impl<'a> Sampled<'a> {
    /// `circ` sampled by `sampler`, drawing from `rng`.
    pub fn new(circ: &'a NoisyCircuit, sampler: Sampler, rng: ChaCha8Rng) -> Self {
        Sampled {
            circ,
            sampler,
            rng: RefCell::new(rng),
        }
    }
}

impl<T: Scalar> Engine<T> for Sampled<'_> {
    fn name(&self) -> &'static str {
        match self.sampler {
            Sampler::Shots(_) => "shots",
            Sampler::Trajectories(_) => "trajectories",
        }
    }

    fn gates(&self) -> &Circuit {
        self.circ.gates()
    }

    fn z_expectations(&self, args: Bound<'_, T>, par: Parallelism) -> Result<Vec<T>, CircuitError> {
        let rng = &mut self.rng.borrow_mut();
        Ok(z_expectations(self.circ, self.sampler, args, rng, par)?.mean)
    }

    fn expectations(
        &self,
        obs: &Observable,
        args: Bound<'_, T>,
        par: Parallelism,
    ) -> Result<Vec<T>, CircuitError> {
        let rng = &mut self.rng.borrow_mut();
        Ok(expectation(self.circ, obs, self.sampler, args, rng, par)?.mean)
    }

    fn shifted_expectations(
        &self,
        obs: &Observable,
        args: Bound<'_, T>,
        shift: SlotShift,
        par: Parallelism,
    ) -> Result<Vec<T>, CircuitError> {
        check(self.circ, self.sampler, args)?;
        check_shifted(self.circ.gates(), obs, args, shift)?;
        let rng = &mut *self.rng.borrow_mut();
        Ok(expectation_shifted(self.circ, obs, self.sampler, args, shift, rng, par).mean)
    }

    /// [`shift_vjp_z`], then a fresh estimate of `<Z_q>` (the VJP drawn first).
    fn vjp_z(
        &self,
        args: Bound<'_, T>,
        g: &[T],
        par: Parallelism,
    ) -> Result<ZVjp<T>, CircuitError> {
        self.vjp_z_kept(args, g, ForwardMemory::none(), Wanted::All, par)
    }

    fn z_expectations_keep(
        &self,
        args: Bound<'_, T>,
        par: Parallelism,
    ) -> Result<(Vec<T>, ForwardMemory), CircuitError> {
        let z = Engine::z_expectations(self, args, par)?;
        Ok((z.clone(), ForwardMemory::keep(z)))
    }

    /// [`shift_vjp_z`], with the kept `<Z_q>` or else a fresh estimate drawn after it (every
    /// gradient, whatever `wanted` says).
    fn vjp_z_kept(
        &self,
        args: Bound<'_, T>,
        g: &[T],
        memory: ForwardMemory,
        _wanted: Wanted,
        par: Parallelism,
    ) -> Result<ZVjp<T>, CircuitError> {
        let kept = memory.take::<Vec<T>>(Engine::<T>::name(self))?;
        let rng = &mut self.rng.borrow_mut();
        let (d_params, d_inputs) = shift_vjp_z(self.circ, self.sampler, args, g, rng, par)?;
        let z = match kept {
            Some(z) => z,
            None => z_expectations(self.circ, self.sampler, args, rng, par)?.mean,
        };
        Ok(ZVjp {
            z,
            d_params,
            d_inputs,
        })
    }

    /// Central differences of sampled estimates divide the sampling noise by `2h`: not offered.
    fn finite_diff_gradient(
        &self,
        _obs: &Observable,
        _args: Bound<'_, T>,
        _h: f64,
        _par: Parallelism,
    ) -> Result<ExpectationGradient<T>, CircuitError> {
        Err(<Self as Engine<T>>::unsupported(self, "finite differences"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engines::density::tests::with_random_channels;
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
        let e = expectation(
            &noisy,
            &obs,
            s,
            Bound::new(&params, &inputs, batch),
            &mut rng,
            PAR,
        )
        .unwrap();
        let z = z_expectations(
            &noisy,
            s,
            Bound::new(&params, &inputs, batch),
            &mut rng,
            PAR,
        )
        .unwrap();
        for (est, exact) in [(&e, &exact), (&z, &exact_z)] {
            for (i, &x) in exact.iter().enumerate() {
                let (m, se) = (est.mean[i], est.stderr[i]);
                assert!((m - x).abs() < 5.0 * se + 1e-12, "{i}: {m} vs {x} ({se})");
            }
        }
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let again = expectation(
            &noisy,
            &obs,
            s,
            Bound::new(&params, &inputs, batch),
            &mut rng,
            PAR,
        )
        .unwrap();
        assert_eq!(again, e);
        assert!(matches!(
            expectation(
                &noisy,
                &obs,
                Sampler::Shots(0),
                Bound::new(&params, &inputs, 1),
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
                    shift_vjp_z(c, s, Bound::new(&params, &inputs, batch), &g, &mut rng, PAR)
                        .unwrap()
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

    /// The trait's parameter shift on [`Sampled`] is [`shift_gradient`] draw for draw (one
    /// stream, the same order), for shots and trajectories; what a sampler cannot do is an
    /// error naming the engine and the method.
    #[test]
    fn the_sampled_engine_is_the_estimator_through_the_trait() {
        let mut r = ChaCha8Rng::seed_from_u64(31);
        let circ = random_circuit(&mut r, 3, 14, 3, 2);
        let noisy = with_random_channels(&circ, &mut r);
        let obs = random_observable(3, &mut r);
        let batch = 2;
        let params = vals(&mut r, noisy.n_params());
        let inputs = vals(&mut r, batch * noisy.n_inputs());
        let args = Bound::new(&params[..], &inputs[..], batch);
        for s in [Sampler::Shots(50), Sampler::Trajectories(20)] {
            let mut rng = ChaCha8Rng::seed_from_u64(5);
            let (want, _) = shift_gradient(&noisy, &obs, s, args, &mut rng, PAR).unwrap();
            let engine = Sampled::new(&noisy, s, ChaCha8Rng::seed_from_u64(5));
            assert_eq!(engine.shift_gradient(&obs, args, PAR).unwrap(), want);
            assert!(matches!(
                engine.finite_diff_gradient(&obs, args, 1e-5, PAR),
                Err(CircuitError::Unsupported {
                    method: "finite differences",
                    ..
                })
            ));
            assert!(matches!(
                engine.adjoint_gradient(&obs, args, PAR),
                Err(CircuitError::Unsupported {
                    method: "adjoint gradient",
                    ..
                })
            ));
        }
    }
}
