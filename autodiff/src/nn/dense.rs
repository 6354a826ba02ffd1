//! The fully connected layer `y = x W + b` with PyTorch's default initialisation.
//!
//! `torch.nn.Linear` draws its weight with `kaiming_uniform_(a = sqrt(5))`, i.e. gain
//! `sqrt(2 / (1 + 5)) = sqrt(1/3)` and bound `gain * sqrt(3 / fan_in) = 1 / sqrt(fan_in)`, and
//! its bias from `U(-1/sqrt(fan_in), 1/sqrt(fan_in))`: both uniform in `+-1/sqrt(fan_in)`.
//! Sizes therefore mean the same as in papers written with PyTorch. `W` is stored
//! `in x out` (rows are batch samples), drawn in torch's `out x in` order.

use crate::params::{ParamError, ParamId, ParamStore};
use crate::{Scalar, Tape, Tensor, Var};
use rand::RngExt;
use serde::{Deserialize, Serialize};

/// A dense layer: its parameter ids in some store, and its sizes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Dense {
    /// The weight matrix, `in_dim x out_dim` (`y = x W + b`).
    pub weight: ParamId,
    /// The bias row, `1 x out_dim`, broadcast over the batch.
    pub bias: ParamId,
    /// Features per input row.
    pub in_dim: usize,
    /// Features per output row.
    pub out_dim: usize,
}

impl Dense {
    /// Register `{name}.weight` and `{name}.bias` in `store`, initialised like
    /// `torch.nn.Linear(in_dim, out_dim)`.
    pub fn new<T: Scalar, R: rand::Rng + ?Sized>(
        store: &mut ParamStore<T>,
        name: &str,
        in_dim: usize,
        out_dim: usize,
        rng: &mut R,
    ) -> Result<Self, ParamError> {
        let bound = 1.0 / (in_dim as f64).sqrt();
        let mut draw = || T::from_f64(rng.random_range(-bound..bound));
        let mut w = Tensor::zeros(in_dim, out_dim);
        for o in 0..out_dim {
            for i in 0..in_dim {
                w.set(i, o, draw());
            }
        }
        let b = Tensor::from_fn(1, out_dim, |_, _| draw());
        let weight = store.add(format!("{name}.weight"), w)?;
        let bias = store.add(format!("{name}.bias"), b)?;
        Ok(Self {
            weight,
            bias,
            in_dim,
            out_dim,
        })
    }

    /// Record `x W + b` for `x: batch x in_dim`.
    #[track_caller]
    pub fn forward<T: Scalar>(&self, tape: &mut Tape<T>, store: &ParamStore<T>, x: Var) -> Var {
        let w = tape.param(store, self.weight);
        let b = tape.param(store, self.bias);
        tape.linear(x, w, b)
    }

    /// Number of scalars: `in * out + out`.
    pub fn num_params(&self) -> usize {
        self.in_dim * self.out_dim + self.out_dim
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gradcheck::uniform_tensor;
    use crate::ops::test_util::check;
    use rand::SeedableRng;

    #[test]
    fn init_is_uniform_within_torch_bound() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let mut s = ParamStore::<f64>::new();
        let d = Dense::new(&mut s, "fc", 64, 300, &mut rng).unwrap();
        let bound = 1.0 / 8.0;
        let w = s.get(d.weight);
        assert!(w.data().iter().all(|x| x.abs() < bound));
        // Uniform(-b, b) has variance b^2/3; 19200 draws pin it to within a few percent.
        let var = w.data().iter().map(|x| x * x).sum::<f64>() / w.len() as f64;
        assert!((var / (bound * bound / 3.0) - 1.0).abs() < 0.05, "{var}");
        assert!(s.get(d.bias).data().iter().all(|x| x.abs() < bound));
        assert_eq!(s.num_scalars(), 64 * 300 + 300);
    }

    #[test]
    fn gradcheck_dense_against_weights_and_input() {
        // The layer's op (`linear`) as a function of (x, W, b), all three checked.
        let x = uniform_tensor(4, 3, -1.0, 1.0, 1);
        let w = uniform_tensor(3, 5, -1.0, 1.0, 2);
        let b = uniform_tensor(1, 5, -1.0, 1.0, 3);
        check(
            |t, v| t.linear(v[0], v[1], v[2]),
            vec![x.into(), w.into(), b.into()],
        );
    }
}
