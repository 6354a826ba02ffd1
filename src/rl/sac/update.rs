//! One SAC gradient step, in the order of Algorithm 1 (and CleanRL's
//! `sac_continuous_action.py`):
//!
//! ```text
//! (a) y = r + gamma (1 - terminated) (min_i Q_targ_i(s', a') - alpha log pi(a'|s')),  a' ~ pi(.|s')
//! (b) phi_i  <- Adam( mean_B (Q_phi_i(s, a) - y)^2 ),                                i = 1, 2
//! (c) theta  <- Adam( mean_B [alpha log pi(a~|s) - min_i Q_phi_i(s, a~)] ),     a~ ~ pi(.|s)
//! (d) log alpha <- Adam( -log alpha mean_B [log pi(a~|s) + target_entropy] )  (auto_alpha only)
//! (e) phi_targ_i <- rho phi_targ_i + (1 - rho) phi_i
//! ```
//!
//! The tapes keep matrix products on one thread (`MatmulPar::Seq`): with rayon across two
//! cores, `sac_270k` trained slower (measured: 128 against 151 learning steps/s). Threads
//! come in one level up instead: the two critics are independent, so they run side by side,
//! each on its own tape (`rayon::join`; the same values as one tape): their regressions in
//! (b), and the `min_i Q_i` of (a) and (c) ([`super::twin`]).
//!
//! (c) uses the critics updated in (b); the gradient of (c) flows through the critics into the
//! action, with the critics' parameters held fixed. `alpha` is the value at the start
//! of the step throughout (as Stable-Baselines3).
//!
//! # Non-finite values
//! Each loss, and the gradients it gives, is checked before the network it trains steps; a
//! non-finite one returns [`SacError::NonFiniteLoss`] or [`SacError::NonFiniteGradient`] at
//! once, so no non-finite value ever reaches a parameter or an Adam state. Both critics'
//! losses and gradients are checked before either critic steps. Networks that stepped
//! earlier in the same update keep their step (the critics, when the actor's or the
//! temperature's loss is the one that fails; the actor too, for the temperature's): the agent
//! is not rolled back. The training loop stops on the error without writing a checkpoint, so
//! the last checkpoint holds the finite parameters from before the failing episode. The checks
//! only read values: a run whose values stay finite is unchanged bit for bit.

use qsac_autodiff::nn::Module;
use qsac_autodiff::optim::polyak_update;
use qsac_autodiff::{Gradients, ParamId, ParamStore, Scalar, Tape, Tensor, Var};
use rand::RngExt;
use rand_distr::StandardNormal;

use super::{Sac, SacError, twin};
use crate::rl::replay::Batch;

/// The standard-normal noise one update consumes (`batch x A` each).
#[derive(Clone, Debug)]
pub struct UpdateNoise<T: Scalar> {
    /// For `a' ~ pi(.|s')` in the target.
    pub next: Tensor<T>,
    /// For `a~ ~ pi(.|s)` in the actor loss.
    pub current: Tensor<T>,
}

/// A `rows x cols` tensor of standard-normal draws (row-major, drawn in `f64`).
pub fn standard_normal<T: Scalar, R: rand::Rng + ?Sized>(
    rows: usize,
    cols: usize,
    rng: &mut R,
) -> Tensor<T> {
    Tensor::from_fn(rows, cols, |_, _| {
        T::from_f64(rng.sample::<f64, _>(StandardNormal))
    })
}

impl<T: Scalar> UpdateNoise<T> {
    /// Fresh noise from `rng` (`next` first).
    pub fn draw<R: rand::Rng + ?Sized>(rows: usize, act_dim: usize, rng: &mut R) -> Self {
        let next = standard_normal(rows, act_dim, rng);
        let current = standard_normal(rows, act_dim, rng);
        Self { next, current }
    }
}

/// What one update measured (losses before the step).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UpdateStats {
    /// Mean of the two critics' MSE losses.
    pub critic_loss: f64,
    /// The actor loss, `mean(alpha log pi - min Q)`.
    pub actor_loss: f64,
    /// The temperature used in this update.
    pub alpha: f64,
    /// Mean `log pi(a~|s)` over the batch.
    pub log_pi: f64,
}

/// `Err` naming the first parameter of `store` whose gradient in `grads` is not finite.
fn finite_grads<T: Scalar>(
    which: &'static str,
    store: &ParamStore<T>,
    grads: &Gradients<T>,
    update: u64,
) -> Result<(), SacError> {
    let bad = store.ids().find(|&id| {
        grads
            .param(store, id)
            .is_some_and(|g| g.data().iter().any(|v| !v.is_finite()))
    });
    match bad {
        None => Ok(()),
        Some(id) => Err(SacError::NonFiniteGradient {
            which,
            param: store.name(id).to_string(),
            update,
        }),
    }
}

impl<T, A, C> Sac<T, A, C>
where
    T: Scalar,
    A: Module<T> + Clone,
    C: Module<T> + Clone + Send + Sync,
{
    /// `min(Q_1(s, a), Q_2(s, a))` for the pair `qs`, recorded on `tape` (the critics'
    /// parameters held fixed).
    fn min_q(tape: &mut Tape<T>, qs: &[C; 2], s: Var, a: Var) -> Var {
        let sa = tape.concat_cols(&[s, a]);
        twin::min_q(tape, qs, sa)
    }

    /// One gradient step on `batch` with the given noise (Algorithm 1's update).
    pub fn update_with_noise(
        &mut self,
        batch: &Batch<T>,
        noise: &UpdateNoise<T>,
    ) -> Result<UpdateStats, SacError> {
        let alpha = self.alpha();
        let gamma = T::from_f64(self.config.gamma);
        let update = self.updates;
        let finite = |which, v: T| {
            if v.is_finite() {
                Ok(Scalar::to_f64(v))
            } else {
                Err(SacError::NonFiniteLoss {
                    which,
                    value: Scalar::to_f64(v),
                    update,
                })
            }
        };

        // (a) Target values, recorded on a tape that keeps no backward data.
        let y = {
            let mut tape = Tape::no_grad();
            let s2 = tape.constant(batch.next_obs.clone());
            let (a2, logp2) = self.policy.sample(&mut tape, &self.actor, s2, &noise.next);
            let q_targ = Self::min_q(&mut tape, &self.targets, s2, a2);
            let ent = tape.mul_scalar(logp2, alpha);
            let soft_v = tape.sub(q_targ, ent);
            let v = tape.tensor(soft_v);
            Tensor::from_fn(batch.len(), 1, |b, _| {
                let not_done = T::one() - batch.terminated.get(b, 0);
                batch.rew.get(b, 0) + gamma * not_done * v.get(b, 0)
            })
        };

        // (b) Critic regression onto y: the two critics are independent (disjoint parameters,
        // the loss a sum), so each runs on its own tape and thread; no step before both
        // losses are known to be finite.
        let regress = |critic: &C| {
            let mut tape = Tape::new();
            let s = tape.constant(batch.obs.clone());
            let a = tape.constant(batch.act.clone());
            let y = tape.constant(y.clone());
            let sa = tape.concat_cols(&[s, a]);
            let q = critic.forward(&mut tape, sa);
            let loss = tape.mse(q, y);
            let value = tape.tensor(loss).item();
            tape.backward(loss).map(|g| (value, g))
        };
        let (r1, r2) = rayon::join(|| regress(&self.critics[0]), || regress(&self.critics[1]));
        let ((l1, g1), (l2, g2)) = (r1?, r2?);
        let critic_loss = finite("critic", l1 + l2)? / 2.0;
        finite_grads("critic 1", self.critics[0].params(), &g1, update)?;
        finite_grads("critic 2", self.critics[1].params(), &g2, update)?;
        let [o1, o2] = &mut self.critic_opts;
        let [c1, c2] = &mut self.critics;
        rayon::join(
            || o1.step(c1.params_mut(), &g1),
            || o2.step(c2.params_mut(), &g2),
        );

        // (c) Actor: maximise min_i Q_i(s, a~) - alpha log pi(a~|s) through the frozen critics.
        let (actor_loss, log_pi) = {
            let mut tape = Tape::new();
            let s = tape.constant(batch.obs.clone());
            let (a, logp) = self
                .policy
                .sample(&mut tape, &self.actor, s, &noise.current);
            let q = Self::min_q(&mut tape, &self.critics, s, a);
            let ent = tape.mul_scalar(logp, alpha);
            let diff = tape.sub(ent, q);
            let loss = tape.mean(diff);
            let value = finite("actor", tape.tensor(loss).item())?;
            let log_pi = tape
                .tensor(logp)
                .data()
                .iter()
                .map(|v| Scalar::to_f64(*v))
                .sum::<f64>()
                / batch.len() as f64;
            let g = tape.backward(loss)?;
            finite_grads("actor", self.actor.params(), &g, update)?;
            self.actor_opt.step(self.actor.params_mut(), &g);
            (value, log_pi)
        };

        // (d) Temperature: dL/d(log alpha) = -mean(log pi + target_entropy).
        if let Some(e) = &mut self.entropy {
            let mut tape = Tape::new();
            let la = tape.param(&e.log_alpha, ParamId(0));
            let c = tape.constant(Tensor::scalar(T::from_f64(-(log_pi + e.target_entropy))));
            let loss = tape.mul(la, c);
            finite("alpha", tape.tensor(loss).item())?;
            let g = tape.backward(loss)?;
            finite_grads("alpha", &e.log_alpha, &g, update)?;
            e.opt.step(&mut e.log_alpha, &g);
        }

        // (e) Polyak averaging of the target critics.
        for (t, c) in self.targets.iter_mut().zip(&self.critics) {
            polyak_update(t.params_mut(), c.params(), 1.0 - self.config.rho)?;
        }
        self.updates += 1;
        Ok(UpdateStats {
            critic_loss,
            actor_loss,
            alpha: Scalar::to_f64(alpha),
            log_pi,
        })
    }

    /// One gradient step on `batch`, drawing the policy noise from `rng`.
    pub fn update<R: rand::Rng + ?Sized>(
        &mut self,
        batch: &Batch<T>,
        rng: &mut R,
    ) -> Result<UpdateStats, SacError> {
        let noise = UpdateNoise::draw(batch.len(), self.policy.action_dim, rng);
        self.update_with_noise(batch, &noise)
    }
}
