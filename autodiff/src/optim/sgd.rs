//! SGD exactly as `torch.optim.SGD` (dampening 0, no Nesterov):
//! `d = g + weight_decay p`; with momentum `mu`, `buf = d` on the first step and
//! `buf = mu buf + d` after, `d = buf`; then `p -= lr d`.

use crate::{Gradients, ParamId, ParamStore, Scalar, Tensor};
use serde::{Deserialize, Serialize};

/// SGD hyperparameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SgdConfig {
    /// Learning rate (step size).
    pub lr: f64,
    /// Momentum factor `mu` (0: plain SGD).
    pub momentum: f64,
    /// L2 penalty added to the gradient (`d = g + weight_decay * p`).
    pub weight_decay: f64,
}

impl SgdConfig {
    /// Plain SGD with learning rate `lr`.
    pub fn new(lr: f64) -> Self {
        Self {
            lr,
            momentum: 0.0,
            weight_decay: 0.0,
        }
    }
}

/// SGD state (momentum buffers) for one parameter store.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(bound = "")]
pub struct Sgd<T: Scalar> {
    /// The hyperparameters; may be changed between steps.
    pub config: SgdConfig,
    bufs: Vec<Option<Tensor<T>>>,
}

impl<T: Scalar> Sgd<T> {
    /// Fresh state (no momentum buffers yet) for the parameters of `store`.
    pub fn new(store: &ParamStore<T>, config: SgdConfig) -> Self {
        Self {
            config,
            bufs: vec![None; store.len()],
        }
    }

    /// One update of `store` from the tape's gradients.
    pub fn step(&mut self, store: &mut ParamStore<T>, grads: &Gradients<T>) {
        let g = super::collect_grads(store, grads);
        self.step_with(store, &g);
    }

    /// One update from gradients in id order (`None`: skip).
    #[track_caller]
    pub fn step_with(&mut self, store: &mut ParamStore<T>, grads: &[Option<Tensor<T>>]) {
        assert_eq!(grads.len(), self.bufs.len(), "Sgd made for another store");
        let c = self.config;
        let (lr, mu, wd) = (
            T::from_f64(c.lr),
            T::from_f64(c.momentum),
            T::from_f64(c.weight_decay),
        );
        for (i, (buf, g)) in self.bufs.iter_mut().zip(grads).enumerate() {
            let Some(g) = g else { continue };
            let p = store.get_mut(ParamId(i));
            let mut d = g.clone();
            if c.weight_decay != 0.0 {
                for (dk, &pk) in d.data_mut().iter_mut().zip(p.data()) {
                    *dk += wd * pk;
                }
            }
            if c.momentum != 0.0 {
                match buf {
                    Some(b) => {
                        for (bk, &dk) in b.data_mut().iter_mut().zip(d.data()) {
                            *bk = *bk * mu + dk;
                        }
                    }
                    None => *buf = Some(d.clone()),
                }
                d.data_mut()
                    .copy_from_slice(buf.as_ref().expect("just set").data());
            }
            for (pk, &dk) in p.data_mut().iter_mut().zip(d.data()) {
                *pk += -lr * dk;
            }
        }
    }
}
