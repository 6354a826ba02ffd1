//! [`Density`]: the density-matrix backend behind the [`Engine`] trait. Parameter shift and
//! central differences are the trait's, over [`super::run`]'s exact (shifted) passes. Its
//! forward memory is the checkpointed pass's `<Z_q>` and [`Checkpoints`].

use super::gradient::{Checkpoints, forward_keep, vjp_z_from};
use super::{check_args, run};
use crate::engines::{Engine, ForwardMemory};
use crate::grad::shift::{SlotShift, check_shifted};
use crate::grad::{ExpectationGradient, Wanted, ZVjp};
use crate::ir::circuit::{Bound, Circuit};
use crate::ir::error::CircuitError;
use crate::ir::noise::NoisyCircuit;
use crate::ir::observable::Observable;
use crate::kernels::Parallelism;
use qsac_autodiff::Scalar;

/// A noisy circuit on the exact density-matrix backend.
#[derive(Clone, Copy, Debug)]
pub struct Density<'a>(pub &'a NoisyCircuit);

impl<T: Scalar> Engine<T> for Density<'_> {
    fn name(&self) -> &'static str {
        "density-matrix"
    }

    fn gates(&self) -> &Circuit {
        self.0.gates()
    }

    fn z_expectations(&self, args: Bound<'_, T>, par: Parallelism) -> Result<Vec<T>, CircuitError> {
        super::z_expectations(self.0, args.params, args.inputs, args.batch, par)
    }

    fn expectations(
        &self,
        obs: &Observable,
        args: Bound<'_, T>,
        par: Parallelism,
    ) -> Result<Vec<T>, CircuitError> {
        super::expectation(self.0, obs, args.params, args.inputs, args.batch, par)
    }

    fn shifted_expectations(
        &self,
        obs: &Observable,
        args: Bound<'_, T>,
        shift: SlotShift,
        par: Parallelism,
    ) -> Result<Vec<T>, CircuitError> {
        check_args(self.0, args.params, args.inputs, args.batch)?;
        check_shifted(self.0.gates(), obs, args, shift)?;
        let Bound {
            params,
            inputs,
            batch,
        } = args;
        Ok(run(self.0, params, inputs, batch, shift, par).expectation(obs))
    }

    fn vjp_z(
        &self,
        args: Bound<'_, T>,
        g: &[T],
        par: Parallelism,
    ) -> Result<ZVjp<T>, CircuitError> {
        super::vjp_z(self.0, args.params, args.inputs, args.batch, g, par)
    }

    fn z_expectations_keep(
        &self,
        args: Bound<'_, T>,
        par: Parallelism,
    ) -> Result<(Vec<T>, ForwardMemory), CircuitError> {
        let (rho, checkpoints) = forward_keep(self.0, args.params, args.inputs, args.batch, par)?;
        let z = rho.expect_z();
        Ok((
            z.clone(),
            ForwardMemory::keep(DensityMemory { z, checkpoints }),
        ))
    }

    /// The checkpointed reverse sweep (it computes every gradient, whatever `wanted` says).
    fn vjp_z_kept(
        &self,
        args: Bound<'_, T>,
        g: &[T],
        memory: ForwardMemory,
        _wanted: Wanted,
        par: Parallelism,
    ) -> Result<ZVjp<T>, CircuitError> {
        match memory.take::<DensityMemory<T>>(Engine::<T>::name(self))? {
            Some(DensityMemory { z, checkpoints }) => {
                let Bound { params, inputs, .. } = args;
                Ok(vjp_z_from(self.0, params, inputs, z, g, checkpoints, par))
            }
            None => super::vjp_z(self.0, args.params, args.inputs, args.batch, g, par),
        }
    }

    fn adjoint_gradient(
        &self,
        obs: &Observable,
        args: Bound<'_, T>,
        par: Parallelism,
    ) -> Result<ExpectationGradient<T>, CircuitError> {
        super::adjoint_gradient(self.0, obs, args.params, args.inputs, args.batch, par)
    }
}

/// The density backend's forward memory: the forward pass's `<Z_q>` and its checkpoints.
struct DensityMemory<T: Scalar> {
    z: Vec<T>,
    checkpoints: Checkpoints<T>,
}
