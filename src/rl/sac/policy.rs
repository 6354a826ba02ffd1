//! The squashed Gaussian policy `pi_theta(a | s)` on top of any actor [`Module`].
//!
//! The actor's output row is `[mean (A), log_std (A)]`. With `log_std` clamped to
//! `[log_std_min, log_std_max]` (default `[-20, 2]`; the clamp passes no gradient outside),
//! noise `e ~ N(0, I)`, and the action bounds `[low, high]`:
//!
//! ```text
//! u = mean + exp(log_std) e                         (reparameterised, differentiable)
//! a = scale tanh(u) + bias,  scale = (high - low) / 2,  bias = (high + low) / 2
//! log pi(a|s) = sum_j [ log N(u_j; mean_j, std_j) - log(1 - tanh(u_j)^2) - log scale_j ]
//! ```
//!
//! The deterministic (evaluation) action is `scale tanh(mean) + bias`.

use qsac_autodiff::nn::Module;
use qsac_autodiff::{Scalar, Tape, Tensor, Var};

/// A tanh-squashed diagonal Gaussian over a box of actions.
#[derive(Clone, Debug)]
pub struct SquashedGaussian<T: Scalar> {
    /// Number of action components.
    pub action_dim: usize,
    scale: Tensor<T>,
    bias: Tensor<T>,
    log_scale_sum: T,
    /// Lower clamp of the log-std.
    pub log_std_min: T,
    /// Upper clamp of the log-std.
    pub log_std_max: T,
}

impl<T: Scalar> SquashedGaussian<T> {
    /// The policy for actions in `[low[j], high[j]]`, log-std clamped to `[min, max]`.
    pub fn new(low: &[f32], high: &[f32], log_std_min: f64, log_std_max: f64) -> Self {
        let a = low.len();
        let scale = Tensor::from_fn(1, a, |_, j| {
            T::from_f64((high[j] as f64 - low[j] as f64) / 2.0)
        });
        let bias = Tensor::from_fn(1, a, |_, j| {
            T::from_f64((high[j] as f64 + low[j] as f64) / 2.0)
        });
        let log_scale_sum = scale.data().iter().map(|s| s.ln()).sum();
        Self {
            action_dim: a,
            scale,
            bias,
            log_scale_sum,
            log_std_min: T::from_f64(log_std_min),
            log_std_max: T::from_f64(log_std_max),
        }
    }

    /// `(mean, clamped log_std)` of the actor at `obs`.
    fn heads(&self, tape: &mut Tape<T>, actor: &impl Module<T>, obs: Var) -> (Var, Var) {
        let a = self.action_dim;
        let out = actor.forward(tape, obs);
        let mean = tape.slice_cols(out, 0, a);
        let log_std = tape.slice_cols(out, a, 2 * a);
        let log_std = tape.clamp(log_std, self.log_std_min, self.log_std_max);
        (mean, log_std)
    }

    /// `a = scale x + bias` for `x` in `[-1, 1]`.
    fn to_bounds(&self, tape: &mut Tape<T>, x: Var) -> Var {
        let s = tape.constant(self.scale.clone());
        let b = tape.constant(self.bias.clone());
        let y = tape.mul(x, s);
        tape.add(y, b)
    }

    /// A reparameterised sample `a ~ pi(.|s)` with the given standard-normal `noise`
    /// (`batch x A`) and its log-probability (`batch x 1`), both on `tape`.
    pub fn sample(
        &self,
        tape: &mut Tape<T>,
        actor: &impl Module<T>,
        obs: Var,
        noise: &Tensor<T>,
    ) -> (Var, Var) {
        let (mean, log_std) = self.heads(tape, actor, obs);
        let u = tape.gaussian_rsample(mean, log_std, noise);
        let log_n = tape.gaussian_log_prob(log_std, noise);
        let log_det = tape.tanh_log_det(u);
        let lp = tape.sub(log_n, log_det);
        let lp = tape.add_scalar(lp, -self.log_scale_sum);
        let squashed = tape.tanh(u);
        (self.to_bounds(tape, squashed), lp)
    }

    /// The deterministic action `scale tanh(mean) + bias`.
    pub fn mean_action(&self, tape: &mut Tape<T>, actor: &impl Module<T>, obs: Var) -> Var {
        let (mean, _) = self.heads(tape, actor, obs);
        let squashed = tape.tanh(mean);
        self.to_bounds(tape, squashed)
    }
}
