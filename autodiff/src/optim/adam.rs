//! Adam exactly as `torch.optim.Adam` (single-tensor path, `amsgrad = False`):
//!
//! ```text
//! t += 1;  g += weight_decay * p
//! m = lerp(m, g, 1 - beta1)            (torch's lerp: m + w (g - m) for w < 0.5)
//! v = beta2 v + (1 - beta2) g^2
//! p -= lr / (1 - beta1^t) * m / (sqrt(v) / sqrt(1 - beta2^t) + eps)
//! ```
//!
//! with the bias corrections computed in `f64` like Python floats. Defaults: lr 1e-3,
//! betas (0.9, 0.999), eps 1e-8, weight decay 0.

use crate::{Gradients, ParamId, ParamStore, Scalar, Tensor};
use serde::{Deserialize, Serialize};

/// Adam's hyperparameters (torch's defaults from `Default`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AdamConfig {
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
    pub weight_decay: f64,
}

impl Default for AdamConfig {
    fn default() -> Self {
        Self {
            lr: 1e-3,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 0.0,
        }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(bound = "")]
struct Slot<T: Scalar> {
    step: u64,
    m: Tensor<T>,
    v: Tensor<T>,
}

/// Adam state for one parameter store.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(bound = "")]
pub struct Adam<T: Scalar> {
    pub config: AdamConfig,
    slots: Vec<Slot<T>>,
}

impl<T: Scalar> Adam<T> {
    /// Zeroed moments for every parameter of `store`.
    pub fn new(store: &ParamStore<T>, config: AdamConfig) -> Self {
        let slots = store
            .iter()
            .map(|(_, _, p)| Slot {
                step: 0,
                m: Tensor::zeros(p.rows(), p.cols()),
                v: Tensor::zeros(p.rows(), p.cols()),
            })
            .collect();
        Self { config, slots }
    }

    /// Steps taken by parameter `id`.
    pub fn steps(&self, id: ParamId) -> u64 {
        self.slots[id.0].step
    }

    /// One update of `store` from the tape's gradients.
    pub fn step(&mut self, store: &mut ParamStore<T>, grads: &Gradients<T>) {
        let g = super::collect_grads(store, grads);
        self.step_with(store, &g);
    }

    /// One update from gradients given in id order (`None`: skip that parameter).
    #[track_caller]
    pub fn step_with(&mut self, store: &mut ParamStore<T>, grads: &[Option<Tensor<T>>]) {
        assert_eq!(grads.len(), self.slots.len(), "Adam made for another store");
        let c = self.config;
        let b2 = T::from_f64(c.beta2);
        let w = T::from_f64(1.0 - c.beta1);
        let one_m_b2 = T::from_f64(1.0 - c.beta2);
        let wd = T::from_f64(c.weight_decay);
        let eps = T::from_f64(c.eps);
        for (i, (slot, g)) in self.slots.iter_mut().zip(grads).enumerate() {
            let Some(g) = g else { continue };
            let p = store.get_mut(ParamId(i));
            assert_eq!(p.shape(), g.shape(), "gradient shape of parameter {i}");
            slot.step += 1;
            let t = slot.step as i32;
            let bc1 = 1.0 - c.beta1.powi(t);
            let bc2_sqrt = T::from_f64((1.0 - c.beta2.powi(t)).sqrt());
            let step_size = T::from_f64(c.lr / bc1);
            let pd = p.data_mut();
            let (m, v) = (slot.m.data_mut(), slot.v.data_mut());
            for k in 0..pd.len() {
                let mut gk = g.data()[k];
                if c.weight_decay != 0.0 {
                    gk += wd * pd[k];
                }
                // torch's lerp for weight < 0.5.
                m[k] = m[k] + w * (gk - m[k]);
                v[k] = v[k] * b2 + one_m_b2 * gk * gk;
                let denom = v[k].sqrt() / bc2_sqrt + eps;
                pd[k] += (-step_size) * m[k] / denom;
            }
        }
    }
}
