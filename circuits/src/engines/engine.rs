//! [`Engine`]: the one interface every backend implements (Yao's single `apply!`, spinoza's
//! single `apply`): the arguments bound once in a [`Bound`], then `<Z_q>`, `<O>`, the `<Z_q>`
//! VJP and the three gradient methods. Parameter shift and central differences are written
//! here once, as the trait's default methods over the engine's own evaluations
//! ([`crate::grad::shift::shift_rule`], [`crate::grad::finite_diff::central_differences`]);
//! an engine overrides them only to run the same rule faster (the compiled engine puts every
//! shifted circuit in one batch, [`super::batched_shift`]). A method a backend cannot do
//! returns [`CircuitError::Unsupported`]. Calls dispatch once per call, never per gate.
//!
//! The tape's circuit nodes run forward now and backward later: [`Engine::z_expectations_keep`]
//! returns, beside `<Z_q>`, a [`ForwardMemory`] of what the engine's VJP restarts from (the
//! compiled engine's final states, the density backend's checkpoints), and
//! [`Engine::vjp_z_kept`] takes it back, so backward does not simulate the circuit again.

use crate::grad::finite_diff::central_differences;
use crate::grad::shift::{SlotShift, shift_rule};
use crate::grad::{ExpectationGradient, Wanted, ZVjp};
use crate::ir::circuit::{Bound, Circuit};
use crate::ir::error::CircuitError;
use crate::ir::observable::Observable;
use crate::kernels::Parallelism;
use qsac_autodiff::Scalar;
use std::any::Any;

/// What an engine's forward pass kept for its VJP, opaque to the caller: made by
/// [`Engine::z_expectations_keep`], taken by [`Engine::vjp_z_kept`] of the same engine with the
/// same arguments. Empty ([`ForwardMemory::none`]) when nothing was kept; the VJP then runs
/// the forward pass itself.
#[derive(Default)]
pub struct ForwardMemory(Option<Box<dyn Any + Send + Sync>>);

impl ForwardMemory {
    /// Nothing kept.
    pub fn none() -> Self {
        ForwardMemory(None)
    }

    /// Whether nothing was kept.
    pub fn is_empty(&self) -> bool {
        self.0.is_none()
    }

    /// Keep `memory` (an engine's own type).
    pub(crate) fn keep<M: Any + Send + Sync>(memory: M) -> Self {
        ForwardMemory(Some(Box::new(memory)))
    }

    /// The kept `M`, `None` when nothing was kept, or [`CircuitError::ForeignMemory`] when
    /// another type was (another engine's memory, or another scalar's).
    pub(crate) fn take<M: Any>(self, engine: &'static str) -> Result<Option<M>, CircuitError> {
        match self.0 {
            None => Ok(None),
            Some(kept) => kept
                .downcast::<M>()
                .map(|m| Some(*m))
                .map_err(|_| CircuitError::ForeignMemory { engine }),
        }
    }
}

/// A backend that runs one circuit on bound arguments. Implemented by the per-gate
/// [`super::reference::Reference`], the compiled [`crate::FusedCircuit`], the density-matrix
/// [`super::density::Density`] and the sampled [`super::estimator::Sampled`] (shots or
/// trajectories).
pub trait Engine<T: Scalar> {
    /// The backend's name, for errors.
    fn name(&self) -> &'static str;

    /// The gate circuit the engine runs (its parameter, input and qubit counts).
    fn gates(&self) -> &Circuit;

    /// `<Z_q>` for every sample and qubit (`[b * n_qubits + q]`).
    fn z_expectations(&self, args: Bound<'_, T>, par: Parallelism) -> Result<Vec<T>, CircuitError>;

    /// `<O>` for every sample.
    fn expectations(
        &self,
        obs: &Observable,
        args: Bound<'_, T>,
        par: Parallelism,
    ) -> Result<Vec<T>, CircuitError>;

    /// `<O>` for every sample with one angle slot shifted, the evaluation the parameter-shift
    /// rule asks for.
    fn shifted_expectations(
        &self,
        _obs: &Observable,
        _args: Bound<'_, T>,
        _shift: SlotShift,
        _par: Parallelism,
    ) -> Result<Vec<T>, CircuitError> {
        Err(self.unsupported("shifted expectations"))
    }

    /// `<Z_q>` and the gradient of `Σ_b Σ_q g[b, q] <Z_q>_b` (`g` sample-major
    /// `batch x n_qubits`) with respect to the parameters (summed) and inputs (per sample).
    fn vjp_z(
        &self,
        _args: Bound<'_, T>,
        _g: &[T],
        _par: Parallelism,
    ) -> Result<ZVjp<T>, CircuitError> {
        Err(self.unsupported("vjp_z"))
    }

    /// [`Engine::z_expectations`] that also keeps what [`Engine::vjp_z_kept`] restarts from.
    /// By default it keeps nothing.
    fn z_expectations_keep(
        &self,
        args: Bound<'_, T>,
        par: Parallelism,
    ) -> Result<(Vec<T>, ForwardMemory), CircuitError> {
        Ok((self.z_expectations(args, par)?, ForwardMemory::none()))
    }

    /// [`Engine::vjp_z`] from the `memory` of [`Engine::z_expectations_keep`] with the same
    /// `args` (an empty memory: from scratch). `wanted` may let an engine skip the parameters'
    /// gradient ([`Wanted::InputsOnly`]: `d_params` may then be empty); an engine is free to
    /// compute it anyway. By default: [`Engine::vjp_z`].
    fn vjp_z_kept(
        &self,
        args: Bound<'_, T>,
        g: &[T],
        memory: ForwardMemory,
        _wanted: Wanted,
        par: Parallelism,
    ) -> Result<ZVjp<T>, CircuitError> {
        // The default forward keeps nothing, so any memory is another engine's.
        if !memory.is_empty() {
            return Err(CircuitError::ForeignMemory {
                engine: self.name(),
            });
        }
        self.vjp_z(args, g, par)
    }

    /// `<O>` per sample and its exact gradient by reverse mode (the adjoint method).
    fn adjoint_gradient(
        &self,
        _obs: &Observable,
        _args: Bound<'_, T>,
        _par: Parallelism,
    ) -> Result<ExpectationGradient<T>, CircuitError> {
        Err(self.unsupported("adjoint gradient"))
    }

    /// `<O>` per sample and its gradient by parameter shift: the rule of
    /// [`crate::grad::shift`] over [`Engine::shifted_expectations`], the unshifted value first
    /// and then every shifted circuit in the rule's fixed order.
    fn shift_gradient(
        &self,
        obs: &Observable,
        args: Bound<'_, T>,
        par: Parallelism,
    ) -> Result<ExpectationGradient<T>, CircuitError> {
        let values = self.expectations(obs, args, par)?;
        let mut failed = None;
        let (d_params, d_inputs) =
            shift_rule(self.gates(), args.batch, 1, &[], &mut |shift| match self
                .shifted_expectations(obs, args, shift, par)
            {
                Ok(v) => v,
                Err(e) => {
                    failed.get_or_insert(e);
                    vec![T::zero(); args.batch]
                }
            });
        match failed {
            Some(e) => Err(e),
            None => Ok(ExpectationGradient {
                values,
                d_params,
                d_inputs,
            }),
        }
    }

    /// `<O>` per sample and its gradient by central differences with step `h` (meant for
    /// `f64`): [`crate::grad::finite_diff::central_differences`] over
    /// [`Engine::expectations`].
    fn finite_diff_gradient(
        &self,
        obs: &Observable,
        args: Bound<'_, T>,
        h: f64,
        par: Parallelism,
    ) -> Result<ExpectationGradient<T>, CircuitError> {
        let batch = args.batch;
        self.gates().check_args(args.params, args.inputs, batch)?;
        obs.validate(self.gates().n_qubits())?;
        central_differences(self.gates(), args.params, args.inputs, batch, h, |p, x| {
            self.expectations(obs, Bound::new(p, x, batch), par)
        })
    }

    /// The error for a method this backend does not have.
    fn unsupported(&self, method: &'static str) -> CircuitError {
        CircuitError::Unsupported {
            engine: self.name(),
            method,
        }
    }
}
