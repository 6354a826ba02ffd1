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
    /// Learning rate (step size).
    pub lr: f64,
    /// Decay of the running mean of gradients (`m`).
    pub beta1: f64,
    /// Decay of the running mean of squared gradients (`v`).
    pub beta2: f64,
    /// Added to `sqrt(v_hat)` in the denominator, against division by zero.
    pub eps: f64,
    /// L2 penalty added to the gradient (`g += weight_decay * p`, torch's `Adam`, not `AdamW`).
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
    /// The hyperparameters; may be changed between steps.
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
            crate::simd::dispatch(AdamPass {
                p: pd,
                m,
                v,
                g: g.data(),
                k: AdamConsts {
                    w,
                    b2,
                    one_m_b2,
                    wd: (c.weight_decay != 0.0).then_some(wd),
                    eps,
                    bc2_sqrt,
                    step_size,
                },
            });
        }
    }
}

#[derive(Clone, Copy)]
struct AdamConsts<T> {
    w: T,
    b2: T,
    one_m_b2: T,
    wd: Option<T>,
    eps: T,
    bc2_sqrt: T,
    step_size: T,
}

/// One parameter's Adam update inside `pulp` dispatch: zipped slices and the weight-decay
/// test outside the loop, so it runs in the widest vectors the CPU has (it had been 4-lane
/// SSE, a fifth of a 271k-parameter SAC update). The same operations in the same order as
/// element by element, so the same bits.
struct AdamPass<'a, T> {
    p: &'a mut [T],
    m: &'a mut [T],
    v: &'a mut [T],
    g: &'a [T],
    k: AdamConsts<T>,
}

impl<T: Scalar> pulp::WithSimd for AdamPass<'_, T> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let k = self.k;
        let update = |p: &mut T, m: &mut T, v: &mut T, gk: T| {
            // torch's lerp for weight < 0.5.
            *m = flush(*m + k.w * (gk - *m));
            *v = flush(*v * k.b2 + k.one_m_b2 * gk * gk);
            let denom = v.sqrt() / k.bc2_sqrt + k.eps;
            *p += (-k.step_size) * *m / denom;
        };
        let lanes = self.p.iter_mut().zip(self.m.iter_mut());
        let lanes = lanes.zip(self.v.iter_mut()).zip(self.g);
        match k.wd {
            Some(wd) => {
                for (((p, m), v), &gk) in lanes {
                    let gk = gk + wd * *p;
                    update(p, m, v, gk);
                }
            }
            None => {
                for (((p, m), v), &gk) in lanes {
                    update(p, m, v, gk);
                }
            }
        }
    }
}

/// A moment below the smallest normal number becomes zero. torch keeps subnormal moments;
/// they move no weight measurably (a step of `lr * m / eps` below `1e-30`), but every
/// operation on one costs a microcode assist on x86: the first moments of dead ReLU units
/// decay by `beta1` per update and turn subnormal after about 800 updates.
#[inline(always)]
fn flush<T: Scalar>(x: T) -> T {
    if x.abs() < T::min_positive_value() {
        T::zero()
    } else {
        x
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decayed_moments_flush_to_zero_and_move_no_weight() {
        // One gradient, then zeros (a dead unit): m decays by beta1 per step and would turn
        // subnormal after about 800 steps in f32.
        let mut store = ParamStore::<f32>::new();
        let id = store.add("w", Tensor::full(1, 2, 0.5)).unwrap();
        let mut opt = Adam::new(&store, AdamConfig::default());
        let (mut p, mut m, mut v) = (0.5f32, 0.0f32, 0.0f32);
        let mut moved_at = Vec::new();
        for t in 1..=1500 {
            let g = if t == 1 { 1e-3 } else { 0.0 };
            let grads = vec![Some(Tensor::from_vec(1, 2, vec![g, g]).unwrap())];
            opt.step_with(&mut store, &grads);
            // The same step without the flush.
            m = m + 0.1 * (g - m);
            v = v * 0.999 + 0.001 * g * g;
            let bc1 = 1.0 - 0.9f64.powi(t);
            let bc2 = ((1.0 - 0.999f64.powi(t)).sqrt()) as f32;
            let before = p;
            p += -((1e-3 / bc1) as f32) * m / (v.sqrt() / bc2 + 1e-8);
            if p != before {
                moved_at.push(t);
            }
            let (sm, sv) = (opt.slots[0].m.data()[0], opt.slots[0].v.data()[0]);
            assert!(sm == 0.0 || sm.is_normal(), "step {t}: m = {sm:e}");
            assert!(sv == 0.0 || sv.is_normal(), "step {t}: v = {sv:e}");
            assert_eq!(store.get(id).data()[0], p, "step {t}");
        }
        assert!(m != 0.0 && !m.is_normal(), "the reference did go subnormal");
        assert_eq!(opt.slots[0].m.data()[0], 0.0);
        assert!(moved_at.len() > 10);
    }
}
