//! The compiled [`FusedCircuit`] behind the [`Engine`] trait: its own forward, `<Z_q>` and VJP
//! passes, the adjoint gradient of any observable as a compiled forward pass and a per-gate
//! backward sweep, and parameter shift and central differences overridden by their batched
//! form ([`crate::engines::batched_shift`]: every shifted circuit a row of one batch, the
//! rule and its sums the same as the trait's). Its forward memory is the batch's final states
//! ([`FinalStates`]), so a kept VJP is the backward sweep alone.

use super::compiled::{FinalStates, FusedCircuit};
use crate::engines::batched_shift;
use crate::engines::reference::adjoint;
use crate::engines::{Engine, ForwardMemory};
use crate::grad::{ExpectationGradient, Wanted, ZVjp};
use crate::ir::circuit::{Bound, Circuit};
use crate::ir::error::CircuitError;
use crate::ir::observable::Observable;
use crate::kernels::Parallelism;
use qsac_autodiff::Scalar;

impl<T: Scalar> Engine<T> for FusedCircuit {
    fn name(&self) -> &'static str {
        "compiled"
    }

    fn gates(&self) -> &Circuit {
        self.circuit()
    }

    fn z_expectations(&self, args: Bound<'_, T>, par: Parallelism) -> Result<Vec<T>, CircuitError> {
        FusedCircuit::z_expectations(self, args.params, args.inputs, args.batch, par)
    }

    fn expectations(
        &self,
        obs: &Observable,
        args: Bound<'_, T>,
        par: Parallelism,
    ) -> Result<Vec<T>, CircuitError> {
        obs.validate(self.circuit().n_qubits())?;
        Ok(obs.expectation(&self.forward(args.params, args.inputs, args.batch, par)?))
    }

    fn vjp_z(
        &self,
        args: Bound<'_, T>,
        g: &[T],
        par: Parallelism,
    ) -> Result<ZVjp<T>, CircuitError> {
        FusedCircuit::vjp_z(self, args.params, args.inputs, args.batch, g, par)
    }

    fn z_expectations_keep(
        &self,
        args: Bound<'_, T>,
        par: Parallelism,
    ) -> Result<(Vec<T>, ForwardMemory), CircuitError> {
        let (z, states) =
            FusedCircuit::z_expectations_keep(self, args.params, args.inputs, args.batch, par)?;
        Ok((z, ForwardMemory::keep(states)))
    }

    fn vjp_z_kept(
        &self,
        args: Bound<'_, T>,
        g: &[T],
        memory: ForwardMemory,
        wanted: Wanted,
        par: Parallelism,
    ) -> Result<ZVjp<T>, CircuitError> {
        match memory.take::<FinalStates<T>>(Engine::<T>::name(self))? {
            Some(states) => self.vjp_z_from(args.params, args.inputs, g, states, par, wanted),
            None => FusedCircuit::vjp_z(self, args.params, args.inputs, args.batch, g, par),
        }
    }

    /// The forward pass compiled, the backward sweep per gate
    /// ([`adjoint::expectation_gradient_from`]).
    fn adjoint_gradient(
        &self,
        obs: &Observable,
        args: Bound<'_, T>,
        par: Parallelism,
    ) -> Result<ExpectationGradient<T>, CircuitError> {
        let Bound {
            params,
            inputs,
            batch,
        } = args;
        obs.validate(self.circuit().n_qubits())?;
        let psi = self.forward(params, inputs, batch, par)?;
        Ok(adjoint::expectation_gradient_from(
            self.circuit(),
            obs,
            params,
            inputs,
            psi,
            par,
        ))
    }

    /// [`batched_shift::shift_gradient`] (its calls take the threads they need).
    fn shift_gradient(
        &self,
        obs: &Observable,
        args: Bound<'_, T>,
        _par: Parallelism,
    ) -> Result<ExpectationGradient<T>, CircuitError> {
        batched_shift::shift_gradient(self.circuit(), obs, args.params, args.inputs, args.batch)
    }

    /// [`batched_shift::finite_diff_gradient`].
    fn finite_diff_gradient(
        &self,
        obs: &Observable,
        args: Bound<'_, T>,
        h: f64,
        _par: Parallelism,
    ) -> Result<ExpectationGradient<T>, CircuitError> {
        let Bound {
            params,
            inputs,
            batch,
        } = args;
        batched_shift::finite_diff_gradient(self.circuit(), obs, params, inputs, batch, h)
    }
}
