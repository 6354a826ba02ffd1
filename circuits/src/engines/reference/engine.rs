//! [`Reference`]: the per-gate simulator behind the [`Engine`] trait. Parameter shift and
//! central differences are the trait's, over [`simulate`]'s per-gate runs.

use crate::engines::Engine;
use crate::engines::reference::{adjoint, simulate};
use crate::grad::shift::{SlotShift, check_shifted};
use crate::grad::{ExpectationGradient, ZVjp};
use crate::ir::circuit::{Bound, Circuit};
use crate::ir::error::CircuitError;
use crate::ir::observable::Observable;
use crate::kernels::Parallelism;
use qsac_autodiff::{Scalar, StateBatch};

/// A circuit on the per-gate reference simulator (nothing compiled, nothing cached).
#[derive(Clone, Copy, Debug)]
pub struct Reference<'a>(pub &'a Circuit);

impl<T: Scalar> Engine<T> for Reference<'_> {
    fn name(&self) -> &'static str {
        "reference"
    }

    fn gates(&self) -> &Circuit {
        self.0
    }

    fn z_expectations(&self, args: Bound<'_, T>, par: Parallelism) -> Result<Vec<T>, CircuitError> {
        simulate::z_expectations(self.0, args.params, args.inputs, args.batch, par)
    }

    fn expectations(
        &self,
        obs: &Observable,
        args: Bound<'_, T>,
        par: Parallelism,
    ) -> Result<Vec<T>, CircuitError> {
        simulate::expectation(self.0, obs, args.params, args.inputs, args.batch, par)
    }

    fn shifted_expectations(
        &self,
        obs: &Observable,
        args: Bound<'_, T>,
        shift: SlotShift,
        par: Parallelism,
    ) -> Result<Vec<T>, CircuitError> {
        check_shifted(self.0, obs, args, shift)?;
        let Bound {
            params,
            inputs,
            batch,
        } = args;
        let mut s = StateBatch::zero_state(self.0.n_qubits(), batch);
        simulate::run_ops(self.0, &mut s, params, inputs, shift, par);
        Ok(obs.expectation(&s))
    }

    fn vjp_z(
        &self,
        args: Bound<'_, T>,
        g: &[T],
        par: Parallelism,
    ) -> Result<ZVjp<T>, CircuitError> {
        adjoint::vjp_z(self.0, args.params, args.inputs, args.batch, g, par)
    }

    fn adjoint_gradient(
        &self,
        obs: &Observable,
        args: Bound<'_, T>,
        par: Parallelism,
    ) -> Result<ExpectationGradient<T>, CircuitError> {
        adjoint::expectation_gradient(self.0, obs, args.params, args.inputs, args.batch, par)
    }
}
