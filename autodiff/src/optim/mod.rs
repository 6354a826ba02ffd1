//! Optimisers with PyTorch's exact update rules ([`Adam`], [`Sgd`]) and the polyak soft update
//! for target networks.
//!
//! An optimiser is made for one [`ParamStore`](crate::ParamStore) and keeps its state aligned
//! with that store's parameter ids. `step` takes the store and the tape's gradients; a
//! parameter without a gradient is skipped, as torch skips `p.grad is None`.

pub mod adam;
pub mod polyak;
pub mod sgd;

pub use adam::{Adam, AdamConfig};
pub use polyak::polyak_update;
pub use sgd::{Sgd, SgdConfig};

use crate::{Gradients, ParamStore, Scalar, Tensor};

/// This store's gradients in id order (owned copies, so the store can then be mutated).
pub(crate) fn collect_grads<T: Scalar>(
    store: &ParamStore<T>,
    grads: &Gradients<T>,
) -> Vec<Option<Tensor<T>>> {
    store
        .ids()
        .map(|id| grads.param(store, id).cloned())
        .collect()
}
