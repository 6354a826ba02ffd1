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
//! (parameters outside the tape), [`nn`] (Dense, Mlp), [`optim`] (Adam, SGD, polyak),
//! [`MatmulPar`] (threads of matrix products), [`simd`] (the one SIMD dispatch: AVX2 + FMA at
//! most, same bits at every level), [`alloc`] (opt-in allocator tuning for binaries).
//!
//! A training step: bind parameters, record, backward, step.
//!
//! ```
//! use qsac_autodiff::nn::{Activation, Mlp, Module};
//! use qsac_autodiff::optim::{Adam, AdamConfig};
//! use qsac_autodiff::{Tape, Tensor};
//! use rand::SeedableRng;
//! let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
//! let mut net = Mlp::<f32>::new(&[2, 16, 1], Activation::Relu, Activation::Identity, &mut rng)?;
//! let mut adam = Adam::new(net.params(), AdamConfig::default());
//! let (x, y) = (Tensor::full(4, 2, 0.5), Tensor::full(4, 1, 1.0));
//! let mut tape = Tape::new();
//! let (xv, yv) = (tape.constant(x), tape.constant(y));
//! let pred = net.forward(&mut tape, xv);
//! let loss = tape.mse(pred, yv);
//! let grads = tape.backward(loss)?;
//! adam.step(net.params_mut(), &grads);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

#![warn(missing_docs)]

pub mod alloc;
pub mod gradcheck;
pub mod nn;
pub mod ops;
pub mod optim;
mod parallelism;
pub mod params;
pub mod scalar;
pub mod simd;
pub mod state;
pub mod tape;
pub mod tensor;
pub mod value;

#[cfg(test)]
mod reversible_tests;

pub use parallelism::MatmulPar;
pub use params::{ParamError, ParamId, ParamStore};
pub use scalar::{Concrete, OverScalar, Scalar};
pub use state::StateBatch;
pub use tape::{BackwardCtx, Gradients, Op, Tape, TapeError, TapeStats, Var};
pub use tensor::{Tensor, TensorError};
pub use value::Value;
