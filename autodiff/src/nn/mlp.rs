//! A multilayer perceptron: Dense layers with one hidden activation and an output activation,
//! owning its parameter store.

use crate::nn::{Activation, Dense, Module};
use crate::params::{ParamError, ParamStore};
use crate::{Scalar, Tape, Tensor, Var};

/// Errors building a network.
#[derive(Debug, thiserror::Error)]
pub enum NnError {
    /// Fewer than two sizes: there is no layer to build.
    #[error("an MLP needs at least an input and an output size, got {sizes:?}")]
    TooFewSizes {
        /// The sizes given.
        sizes: Vec<usize>,
    },
    /// A layer width of zero.
    #[error("layer size {index} of {sizes:?} is zero")]
    ZeroSize {
        /// Position of the zero in `sizes`.
        index: usize,
        /// The sizes given.
        sizes: Vec<usize>,
    },
    /// Registering a layer's parameters failed.
    #[error(transparent)]
    Param(#[from] ParamError),
}

/// `sizes[0] -> sizes[1] -> ... -> sizes[last]`, `hidden` after every layer but the last,
/// `output` after the last. Parameters are named `fc{i}.weight` / `fc{i}.bias`.
#[derive(Clone, Debug)]
pub struct Mlp<T: Scalar> {
    store: ParamStore<T>,
    layers: Vec<Dense>,
    hidden: Activation,
    output: Activation,
}

impl<T: Scalar> Mlp<T> {
    /// A new network with PyTorch's default initialisation drawn from `rng`.
    pub fn new<R: rand::Rng + ?Sized>(
        sizes: &[usize],
        hidden: Activation,
        output: Activation,
        rng: &mut R,
    ) -> Result<Self, NnError> {
        if sizes.len() < 2 {
            return Err(NnError::TooFewSizes {
                sizes: sizes.to_vec(),
            });
        }
        if let Some(index) = sizes.iter().position(|&s| s == 0) {
            return Err(NnError::ZeroSize {
                index,
                sizes: sizes.to_vec(),
            });
        }
        let mut store = ParamStore::new();
        let layers = sizes
            .windows(2)
            .enumerate()
            .map(|(i, w)| Dense::new(&mut store, &format!("fc{i}"), w[0], w[1], rng))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            store,
            layers,
            hidden,
            output,
        })
    }

    /// The dense layers, input side first.
    pub fn layers(&self) -> &[Dense] {
        &self.layers
    }

    /// Width of the input rows (the first layer's `in_dim`).
    pub fn in_dim(&self) -> usize {
        self.layers[0].in_dim
    }

    /// Width of the output rows (the last layer's `out_dim`).
    pub fn out_dim(&self) -> usize {
        self.layers[self.layers.len() - 1].out_dim
    }

    /// Forward without recording backward data (inference).
    pub fn infer(&self, x: &Tensor<T>) -> Tensor<T> {
        let mut tape = Tape::no_grad();
        let v = tape.constant(x.clone());
        let y = self.forward(&mut tape, v);
        tape.tensor(y).clone()
    }
}

impl<T: Scalar> Module<T> for Mlp<T> {
    fn params(&self) -> &ParamStore<T> {
        &self.store
    }
    fn params_mut(&mut self) -> &mut ParamStore<T> {
        &mut self.store
    }
    fn forward(&self, tape: &mut Tape<T>, x: Var) -> Var {
        let last = self.layers.len() - 1;
        let mut h = x;
        for (i, layer) in self.layers.iter().enumerate() {
            h = layer.forward(tape, &self.store, h);
            h = if i == last { self.output } else { self.hidden }.apply(tape, h);
        }
        h
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn sizes_and_errors() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let m = Mlp::<f32>::new(
            &[8, 256, 256, 1],
            Activation::Relu,
            Activation::Identity,
            &mut rng,
        )
        .unwrap();
        // 8*256+256 + 256*256+256 + 256+1
        assert_eq!(m.num_params(), 2304 + 65792 + 257);
        assert!(matches!(
            Mlp::<f32>::new(&[3], Activation::Relu, Activation::Identity, &mut rng),
            Err(NnError::TooFewSizes { .. })
        ));
        assert!(matches!(
            Mlp::<f32>::new(&[3, 0, 1], Activation::Relu, Activation::Identity, &mut rng),
            Err(NnError::ZeroSize { index: 1, .. })
        ));
    }

    #[test]
    fn infer_equals_recorded_forward() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let m =
            Mlp::<f64>::new(&[3, 5, 2], Activation::Tanh, Activation::Identity, &mut rng).unwrap();
        let x = crate::gradcheck::uniform_tensor(4, 3, -1.0, 1.0, 3);
        let mut tape = Tape::new();
        let v = tape.constant(x.clone());
        let y = m.forward(&mut tape, v);
        assert_eq!(tape.tensor(y), &m.infer(&x));
    }

    #[test]
    fn fits_a_smooth_1d_regression() {
        use crate::optim::{Adam, AdamConfig};
        // y = sin(2x) on 64 points of [-2, 2], full batch, f32 (training precision).
        let n = 64;
        let x = Tensor::<f32>::from_fn(n, 1, |r, _| -2.0 + 4.0 * r as f32 / (n - 1) as f32);
        let y = x.map(|x| (2.0 * x).sin());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(42);
        let mut m = Mlp::<f32>::new(
            &[1, 32, 32, 1],
            Activation::Tanh,
            Activation::Identity,
            &mut rng,
        )
        .unwrap();
        let cfg = AdamConfig {
            lr: 1e-2,
            ..AdamConfig::default()
        };
        let mut opt = Adam::new(m.params(), cfg);
        let mut losses = Vec::new();
        for _ in 0..1500 {
            let mut tape = Tape::new();
            let xv = tape.constant(x.clone());
            let yv = tape.constant(y.clone());
            let pred = m.forward(&mut tape, xv);
            let loss = tape.mse(pred, yv);
            losses.push(tape.tensor(loss).item());
            let g = tape.backward(loss).unwrap();
            opt.step(m.params_mut(), &g);
        }
        let (first, last) = (losses[0], *losses.last().unwrap());
        eprintln!("mlp fit: loss {first} -> {last} ({}x)", first / last);
        assert!(first / last >= 100.0, "loss {first} -> {last}");
    }
}
