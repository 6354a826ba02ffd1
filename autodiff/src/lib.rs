//! qsac-autodiff: a reverse-mode tape whose nodes carry real tensors or complex statevector
//! batches, so dense layers and quantum gates backpropagate on one tape.
//!
//! ```
//! use qsac_autodiff::{Tape, Tensor};
//! let mut tape = Tape::<f64>::new();
//! let x = tape.leaf_with_grad(Tensor::from_rows(&[vec![1.0, -2.0]]).unwrap());
//! let y = tape.mul(x, x);
//! let loss = tape.sum(y); // sum(x^2)
//! let grads = tape.backward(loss).unwrap();
//! assert_eq!(grads.tensor(x).unwrap().data(), &[2.0, -4.0]); // 2x
//! ```
//!
//! Layout: [`tape`] (engine, [`Op`] trait for other crates' ops), [`value`] (tensor or state),
//! [`tensor`], [`state`], [`ops`] (built-in ops as `Tape` methods), [`gradcheck`], [`params`]
//! (parameters outside the tape), [`nn`] (Dense, Mlp), [`optim`] (Adam, SGD, polyak).

pub mod alloc;
pub mod gradcheck;
pub mod nn;
pub mod ops;
pub mod optim;
pub mod params;
pub mod scalar;
pub mod state;
pub mod tape;
pub mod tensor;
pub mod value;

#[cfg(test)]
mod reversible_tests;

pub use ops::MatmulPar;
pub use params::{ParamError, ParamId, ParamStore};
pub use scalar::Scalar;
pub use state::StateBatch;
pub use tape::{BackwardCtx, Gradients, Op, Tape, TapeError, TapeStats, Var};
pub use tensor::{Tensor, TensorError};
pub use value::Value;
