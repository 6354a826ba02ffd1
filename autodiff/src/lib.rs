//! qsac-autodiff: a reverse-mode tape whose nodes carry real tensors or complex statevector
//! batches, so dense layers and quantum gates backpropagate on one tape.

pub mod scalar;
pub mod state;

pub use scalar::Scalar;
pub use state::StateBatch;
