//! Layers: the [`Module`] trait, [`Dense`] with PyTorch's default initialisation,
//! [`Activation`]s and the [`Mlp`] stack.

pub mod activation;
pub mod dense;
pub mod mlp;

pub use activation::Activation;
pub use dense::Dense;
pub use mlp::{Mlp, NnError};

use crate::{ParamStore, Scalar, Tape, Var};

/// A model whose parameters live in a [`ParamStore`] outside the tape.
pub trait Module<T: Scalar> {
    /// The parameters (bind them with `Tape::param`, step them with an optimiser).
    fn params(&self) -> &ParamStore<T>;
    /// The parameters, mutable (for an optimiser step or loading a checkpoint).
    fn params_mut(&mut self) -> &mut ParamStore<T>;
    /// Record the forward pass of `x` on `tape`.
    fn forward(&self, tape: &mut Tape<T>, x: Var) -> Var;
    /// Number of trainable scalars.
    fn num_params(&self) -> usize {
        self.params().num_scalars()
    }
}
