//! Soft Actor-Critic (Haarnoja et al. 2018; the paper's Algorithm 1): the agent [`Sac`] (one
//! actor, two critics, two target critics, their Adam states, the entropy temperature), its
//! hyperparameters [`SacConfig`], the squashed Gaussian [`policy`], and the gradient step in
//! [`update`].
//!
//! The agent is generic over the scalar `T` (train in `f32`, test against PyTorch in `f64`) and
//! over the actor and critic types: anything that is a [`Module`] and `Clone` (the clone is the
//! target network) plugs in, classical MLPs and hybrid quantum models alike; nothing here
//! branches on what a network is made of.
//!
//! # Defaults and choices
//! From the paper's tables: `gamma = 0.99`, `alpha = 0.2` fixed, Adam with `lr = 3e-4` for
//! every network (`actor_lr`, `critic_lr`, `alpha_lr` set one network's own rate), replay memory `1e6`, polyak `rho = 0.995`. Not given by the paper, chosen
//! here: batch 256 (the usual SAC value; the paper's reference code used 32), 1000 uniformly
//! random warm-up steps before learning (as the reference code), one gradient step per
//! environment step, log-std clamped to `[-20, 2]`. Automatic entropy tuning (target entropy
//! `-|A|`) is a switch, off by default. Both target critics start as copies of their own
//! critic (Algorithm 1's `phi_targ,2 <- phi_1` reads as a typo).
//!
//! # Truncation is not termination
//! A time-limit truncation (the arm's 250 steps) is stored as non-terminal, so the target
//! bootstraps through it: the state at step 250 is not worth zero. The paper's reference code
//! treated it as terminal.

pub mod policy;
pub mod twin;
pub mod update;

pub use policy::SquashedGaussian;
pub use update::{UpdateNoise, UpdateStats};

use qsac_autodiff::nn::Module;
use qsac_autodiff::optim::{Adam, AdamConfig};
use qsac_autodiff::{ParamStore, Scalar, Tape, Tensor};
use serde::{Deserialize, Serialize};

/// Hyperparameters of SAC (the `[sac]` table of a config).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SacConfig {
    /// Discount `gamma`.
    pub gamma: f64,
    /// Entropy temperature `alpha` (the initial value when `auto_alpha` is on).
    pub alpha: f64,
    /// Adam learning rate of actor, critics (and `log alpha`), unless the network's own rate
    /// below is given.
    pub lr: f64,
    /// The actor's Adam learning rate (`None`: `lr`).
    // Unset rates are not serialised, so the configs of existing runs (in checkpoints and
    // campaign cells) read and compare exactly as before.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub actor_lr: Option<f64>,
    /// Both critics' Adam learning rate (`None`: `lr`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub critic_lr: Option<f64>,
    /// The Adam learning rate of `log alpha` under `auto_alpha` (`None`: `lr`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub alpha_lr: Option<f64>,
    /// Polyak factor `rho`: `phi_targ <- rho phi_targ + (1 - rho) phi`.
    pub rho: f64,
    /// Replay memory capacity.
    pub buffer_capacity: usize,
    /// Minibatch size.
    pub batch_size: usize,
    /// Uniformly random actions before the first gradient step.
    pub warmup_steps: usize,
    /// Gradient steps per environment step.
    pub updates_per_step: usize,
    /// Learn `alpha` towards the target entropy.
    pub auto_alpha: bool,
    /// Target entropy for `auto_alpha` (`None`: `-|A|`).
    pub target_entropy: Option<f64>,
    /// Lower clamp of the policy's log-std (default -20).
    pub log_std_min: f64,
    /// Upper clamp of the policy's log-std (default 2).
    pub log_std_max: f64,
}

impl Default for SacConfig {
    fn default() -> Self {
        Self {
            gamma: 0.99,
            alpha: 0.2,
            lr: 3e-4,
            actor_lr: None,
            critic_lr: None,
            alpha_lr: None,
            rho: 0.995,
            buffer_capacity: 1_000_000,
            batch_size: 256,
            warmup_steps: 1000,
            updates_per_step: 1,
            auto_alpha: false,
            target_entropy: None,
            log_std_min: -20.0,
            log_std_max: 2.0,
        }
    }
}

/// The Adam learning rate of each network, after the defaults ([`SacConfig::learning_rates`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LearningRates {
    /// The actor's.
    pub actor: f64,
    /// Both critics'.
    pub critic: f64,
    /// The temperature's (with `auto_alpha`).
    pub alpha: f64,
}

/// Errors of the agent.
#[derive(Debug, thiserror::Error)]
pub enum SacError {
    #[error(
        "the actor outputs {got} columns; a policy over {action_dim} actions needs {expected} (mean and log-std)"
    )]
    /// The actor's output is not `2 * action_dim` wide.
    ActorOutputWidth {
        /// Its width.
        got: usize,
        /// `2 * action_dim`.
        expected: usize,
        /// Dimension of the action space.
        action_dim: usize,
    },
    /// A critic whose output is not one column.
    #[error("critic {index} outputs {got} columns, a Q-function outputs 1")]
    CriticOutputWidth {
        /// Which critic (0 or 1).
        index: usize,
        /// Its output width.
        got: usize,
    },
    /// A hyperparameter out of its range.
    #[error("invalid SAC config: {field} = {value} ({reason})")]
    InvalidConfig {
        /// The config key.
        field: &'static str,
        /// Its value, as written.
        value: String,
        /// What the key requires.
        reason: &'static str,
    },
    /// A loss came out NaN or infinite; the update was not applied.
    #[error("non-finite {which} loss {value} at update {update}: training stopped")]
    NonFiniteLoss {
        /// "critic", "actor" or "alpha".
        which: &'static str,
        /// The loss.
        value: f64,
        /// Index of the update (gradient steps before it).
        update: u64,
    },
    #[error(
        "non-finite gradient of the {which} loss in parameter {param} at update {update}: training stopped"
    )]
    /// A gradient came out NaN or infinite; the update was not applied.
    NonFiniteGradient {
        /// Which loss it is the gradient of.
        which: &'static str,
        /// The parameter's name in its store.
        param: String,
        /// Index of the update.
        update: u64,
    },
    /// Action bounds `low` and `high` of different lengths.
    #[error("action bounds: low has {low} components, high {high}")]
    Bounds {
        /// Length of `low`.
        low: usize,
        /// Length of `high`.
        high: usize,
    },
    /// Recording or backward failed on a tape.
    #[error(transparent)]
    Tape(#[from] qsac_autodiff::TapeError),
    /// A parameter store rejected an operation.
    #[error(transparent)]
    Param(#[from] qsac_autodiff::ParamError),
}

/// The learned temperature: `log alpha` as a 1x1 parameter and its Adam state.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(bound = "")]
pub struct EntropyTuning<T: Scalar> {
    /// `log alpha`, one 1x1 parameter (alpha stays positive).
    pub log_alpha: ParamStore<T>,
    /// Adam state of `log alpha`.
    pub opt: Adam<T>,
    /// The entropy the policy is pushed towards (default `-|A|`).
    pub target_entropy: f64,
}

/// The SAC agent: networks, targets, optimiser states and the policy's squashing.
#[derive(Clone, Debug)]
pub struct Sac<T: Scalar, A, C> {
    /// The hyperparameters.
    pub config: SacConfig,
    /// The tanh squashing of the actor's Gaussian onto the action box.
    pub policy: SquashedGaussian<T>,
    /// The policy network: observation -> `[mean, log_std]`.
    pub actor: A,
    /// The twin Q-networks: `[observation, action]` -> Q.
    pub critics: [C; 2],
    /// Polyak-averaged copies of the critics, for the TD target.
    pub targets: [C; 2],
    /// Adam state of the actor.
    pub actor_opt: Adam<T>,
    /// Adam state of each critic.
    pub critic_opts: [Adam<T>; 2],
    /// `Some` when `auto_alpha` is on.
    pub entropy: Option<EntropyTuning<T>>,
    /// Gradient steps taken.
    pub updates: u64,
}

impl<T, A, C> Sac<T, A, C>
where
    T: Scalar,
    A: Module<T> + Clone,
    C: Module<T> + Clone,
{
    /// A new agent for observations of width `obs_dim` and actions in `[low, high]`. The
    /// targets start as copies of the critics. Checks the networks' output widths.
    pub fn new(
        config: SacConfig,
        actor: A,
        critics: [C; 2],
        obs_dim: usize,
        low: &[f32],
        high: &[f32],
    ) -> Result<Self, SacError> {
        validate(&config)?;
        if low.len() != high.len() {
            return Err(SacError::Bounds {
                low: low.len(),
                high: high.len(),
            });
        }
        let act_dim = low.len();
        let probe = |m: &dyn Fn(&mut Tape<T>, qsac_autodiff::Var) -> qsac_autodiff::Var,
                     width: usize| {
            let mut tape = Tape::no_grad();
            let x = tape.constant(Tensor::zeros(1, width));
            let y = m(&mut tape, x);
            tape.shape(y).1
        };
        let got = probe(&|t, x| actor.forward(t, x), obs_dim);
        if got != 2 * act_dim {
            return Err(SacError::ActorOutputWidth {
                got,
                expected: 2 * act_dim,
                action_dim: act_dim,
            });
        }
        for (index, c) in critics.iter().enumerate() {
            let got = probe(&|t, x| c.forward(t, x), obs_dim + act_dim);
            if got != 1 {
                return Err(SacError::CriticOutputWidth { index, got });
            }
        }
        let rates = config.learning_rates();
        let adam = |lr| AdamConfig {
            lr,
            ..AdamConfig::default()
        };
        let entropy = config.auto_alpha.then(|| {
            let mut log_alpha = ParamStore::new();
            log_alpha
                .add("log_alpha", Tensor::scalar(T::from_f64(config.alpha.ln())))
                .expect("a fresh store has no names");
            EntropyTuning {
                opt: Adam::new(&log_alpha, adam(rates.alpha)),
                log_alpha,
                target_entropy: config.target_entropy.unwrap_or(-(act_dim as f64)),
            }
        });
        Ok(Self {
            policy: SquashedGaussian::new(low, high, config.log_std_min, config.log_std_max),
            actor_opt: Adam::new(actor.params(), adam(rates.actor)),
            critic_opts: [
                Adam::new(critics[0].params(), adam(rates.critic)),
                Adam::new(critics[1].params(), adam(rates.critic)),
            ],
            targets: critics.clone(),
            actor,
            critics,
            entropy,
            updates: 0,
            config,
        })
    }

    /// The current temperature `alpha`.
    pub fn alpha(&self) -> T {
        match &self.entropy {
            Some(e) => e.log_alpha.get(qsac_autodiff::ParamId(0)).item().exp(),
            None => T::from_f64(self.config.alpha),
        }
    }

    /// Actions for a batch of observations (`rows x obs_dim`): sampled with `noise` (a
    /// `rows x A` standard-normal tensor) or, with `None`, the deterministic mean action.
    pub fn act(&self, obs: &Tensor<T>, noise: Option<&Tensor<T>>) -> Tensor<T> {
        let mut tape = Tape::no_grad();
        let s = tape.constant(obs.clone());
        let a = match noise {
            Some(e) => self.policy.sample(&mut tape, &self.actor, s, e).0,
            None => self.policy.mean_action(&mut tape, &self.actor, s),
        };
        tape.tensor(a).clone()
    }

    /// Total trainable scalars of actor, both critics and both targets (the paper's count).
    pub fn num_params(&self) -> usize {
        self.actor.num_params()
            + self.critics.iter().map(Module::num_params).sum::<usize>()
            + self.targets.iter().map(Module::num_params).sum::<usize>()
    }
}

impl SacConfig {
    /// The range checks `Sac::new` applies (an error names the field).
    pub fn validate(&self) -> Result<(), SacError> {
        validate(self)
    }

    /// Each network's own rate where the config gives one, `lr` where it does not.
    pub fn learning_rates(&self) -> LearningRates {
        LearningRates {
            actor: self.actor_lr.unwrap_or(self.lr),
            critic: self.critic_lr.unwrap_or(self.lr),
            alpha: self.alpha_lr.unwrap_or(self.lr),
        }
    }
}

/// The largest replay memory a config may ask for (50 million transitions; about 3 GiB for
/// the arm), checked before anything is allocated.
pub const MAX_BUFFER_CAPACITY: usize = 50_000_000;

fn validate(c: &SacConfig) -> Result<(), SacError> {
    let bad = |field, value: String, reason| {
        Err(SacError::InvalidConfig {
            field,
            value,
            reason,
        })
    };
    if !(c.gamma >= 0.0 && c.gamma <= 1.0) {
        return bad("gamma", c.gamma.to_string(), "must lie in [0, 1]");
    }
    if !(c.alpha > 0.0 && c.alpha.is_finite()) {
        return bad("alpha", c.alpha.to_string(), "must be positive");
    }
    if !(c.lr > 0.0 && c.lr.is_finite()) {
        return bad("lr", c.lr.to_string(), "must be positive");
    }
    for (field, rate) in [
        ("actor_lr", c.actor_lr),
        ("critic_lr", c.critic_lr),
        ("alpha_lr", c.alpha_lr),
    ] {
        if let Some(lr) = rate
            && !(lr > 0.0 && lr.is_finite())
        {
            return bad(field, lr.to_string(), "must be positive");
        }
    }
    if !(c.rho >= 0.0 && c.rho <= 1.0) {
        return bad("rho", c.rho.to_string(), "must lie in [0, 1]");
    }
    if c.batch_size == 0 {
        return bad("batch_size", "0".into(), "must be at least 1");
    }
    if c.buffer_capacity < c.batch_size {
        return bad(
            "buffer_capacity",
            c.buffer_capacity.to_string(),
            "must hold at least one batch",
        );
    }
    if c.updates_per_step == 0 {
        // Accepted before, it trained nothing: a run that never learns is not a setting.
        return bad(
            "updates_per_step",
            "0".into(),
            "must be at least 1 (0 would never update the networks)",
        );
    }
    if c.buffer_capacity > MAX_BUFFER_CAPACITY {
        return bad(
            "buffer_capacity",
            c.buffer_capacity.to_string(),
            "must be at most 50000000 transitions (the paper uses 1000000)",
        );
    }
    if c.target_entropy.is_some_and(|t| !t.is_finite()) {
        return bad(
            "target_entropy",
            format!("{:?}", c.target_entropy),
            "must be a finite number",
        );
    }
    if c.log_std_min.is_nan() || c.log_std_max.is_nan() || c.log_std_min >= c.log_std_max {
        return bad(
            "log_std_min",
            c.log_std_min.to_string(),
            "must be below log_std_max",
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::{LayerSpec, ModelSpec};
    use qsac_autodiff::nn::Activation;
    use rand::SeedableRng;

    fn tiny_agent(
        config: SacConfig,
    ) -> Sac<f64, crate::models::Model<f64>, crate::models::Model<f64>> {
        let dense = |units, activation| LayerSpec::Dense { units, activation };
        let net = |input, out| ModelSpec {
            input,
            layers: vec![dense(4, Activation::Relu), dense(out, Activation::Identity)],
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let actor = net(2, 2).build(&mut rng).unwrap();
        let critics = [0, 1].map(|_| net(3, 1).build(&mut rng).unwrap());
        Sac::new(config, actor, critics, 2, &[-1.0], &[1.0]).unwrap()
    }

    #[test]
    fn each_networks_learning_rate_defaults_to_lr() {
        let config = SacConfig {
            lr: 1e-3,
            auto_alpha: true,
            ..SacConfig::default()
        };
        let all = LearningRates {
            actor: 1e-3,
            critic: 1e-3,
            alpha: 1e-3,
        };
        assert_eq!(config.learning_rates(), all);
        let sac = tiny_agent(config.clone());
        assert_eq!(sac.actor_opt.config.lr, 1e-3);
        assert_eq!(sac.critic_opts.each_ref().map(|o| o.config.lr), [1e-3; 2]);
        assert_eq!(sac.entropy.as_ref().unwrap().opt.config.lr, 1e-3);

        // One rate given: only that network's optimiser changes.
        let critic_only = SacConfig {
            critic_lr: Some(3e-3),
            ..config.clone()
        };
        assert_eq!(
            critic_only.learning_rates(),
            LearningRates {
                critic: 3e-3,
                ..all
            }
        );
        let sac = tiny_agent(SacConfig {
            actor_lr: Some(1e-1),
            critic_lr: Some(3e-3),
            alpha_lr: Some(3e-4),
            ..config
        });
        assert_eq!(sac.actor_opt.config.lr, 1e-1);
        assert_eq!(sac.critic_opts.each_ref().map(|o| o.config.lr), [3e-3; 2]);
        assert_eq!(sac.entropy.as_ref().unwrap().opt.config.lr, 3e-4);
    }

    #[test]
    fn unset_rates_are_not_serialised_and_parse_from_toml() {
        // Existing configs (in checkpoints and campaign cells) serialise exactly as before.
        let json = serde_json::to_string(&SacConfig::default()).unwrap();
        assert!(!json.contains("_lr"), "{json}");
        let c: SacConfig = toml::from_str("lr = 3e-4\ncritic_lr = 3e-3").unwrap();
        assert_eq!(
            (c.actor_lr, c.critic_lr, c.alpha_lr),
            (None, Some(3e-3), None)
        );
        let json = serde_json::to_string(&c).unwrap();
        assert!(
            json.contains("\"critic_lr\":0.003") && !json.contains("actor_lr"),
            "{json}"
        );
    }

    #[test]
    fn bad_rates_are_errors_naming_the_key() {
        for (field, config) in [
            (
                "actor_lr",
                SacConfig {
                    actor_lr: Some(0.0),
                    ..SacConfig::default()
                },
            ),
            (
                "critic_lr",
                SacConfig {
                    critic_lr: Some(-1e-3),
                    ..SacConfig::default()
                },
            ),
            (
                "alpha_lr",
                SacConfig {
                    alpha_lr: Some(f64::NAN),
                    ..SacConfig::default()
                },
            ),
        ] {
            let e = config.validate().unwrap_err();
            assert!(
                matches!(e, SacError::InvalidConfig { field: f, .. } if f == field),
                "{e}"
            );
            assert!(e.to_string().contains(field), "{e}");
        }
        let e = toml::from_str::<SacConfig>("critic_lr = \"fast\"").unwrap_err();
        assert!(e.to_string().contains("critic_lr"), "{e}");
    }
}
