//! The training loop: a run's config ([`RunConfig`], the TOML file), the [`Trainer`] that
//! plays episodes and does one SAC update per environment step, the per-episode log
//! ([`EpisodeLog`], written as CSV), checkpoints (atomic, bit-exact resume) and the paper's
//! "solved" test ([`SolvedCriterion`]).
//!
//! # Determinism
//! A run is a function of its config and seed. Episode `i` resets the environment with
//! [`episode_seed`]`(seed, i)`; three ChaCha8 streams of the seed serve network initialisation
//! (stream 0), acting (warm-up actions and exploration noise, stream 1) and learning (replay
//! sampling and update noise, stream 2). Checkpoints are taken between episodes and hold
//! everything else (networks, targets, Adam states, temperature, replay contents, the two
//! generators' positions, the log), so a resumed run continues bit-identically.
//!
//! # Checkpoint file
//! In the [`crate::integrity`] envelope (`QSACCKPT`, format version 2, an XXH3-64 checksum at
//! the end): a little-endian `u64` length and that many bytes of JSON (everything but the
//! replay rows; floats round-trip exactly), then the replay rows as little-endian `f32`.
//! Written to a temporary file and renamed. Version 1 (no checksum) is refused with a message
//! that says so.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use qsac_autodiff::nn::Module;
use qsac_autodiff::optim::Adam;
use qsac_autodiff::{ParamStore, Tensor};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::integrity::{FileKind, IntegrityError};
use crate::models::{Model, ModelSpec};
use crate::rl::env::{ArmConfig, Env, EnvError};
use crate::rl::ik_policy::episode_seed;
use crate::rl::replay::{Batch, ReplayBuffer, ReplayError};
use crate::rl::sac::update::standard_normal;
use crate::rl::sac::{EntropyTuning, Sac, SacConfig, SacError};

/// Length and bookkeeping of a run (the `[train]` table).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// Episodes to train.
    pub episodes: usize,
    /// Checkpoint every this many episodes (and at the end); 0: only at the end (and when the
    /// CLI stops the run on a signal). A run killed with SIGKILL loses the episodes since.
    pub checkpoint_every: usize,
    /// Seed of the run's generators (environment, exploration, minibatches, initialisation).
    pub seed: u64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            episodes: 5000,
            checkpoint_every: 250,
            seed: 0,
        }
    }
}

/// A whole experiment config: one TOML file of `configs/`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Short name (the default run directory is `runs/<name>`).
    pub name: String,
    /// Free text about the experiment.
    #[serde(default)]
    pub description: String,
    /// SAC hyperparameters (`[sac]`).
    #[serde(default)]
    pub sac: SacConfig,
    /// Length and checkpoints (`[train]`).
    #[serde(default)]
    pub train: TrainConfig,
    /// The arm (`[env]`).
    #[serde(default)]
    pub env: ArmConfig,
    /// The policy network (`[actor]`): observation -> `[mean, log_std]`.
    pub actor: ModelSpec,
    /// Each of the two Q-networks (`[critic]`): `[observation, action]` -> Q.
    pub critic: ModelSpec,
}

/// One line of the training log.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeLog {
    /// 1-based episode number.
    pub episode: usize,
    /// Steps taken.
    pub steps: usize,
    /// Sum of the episode's rewards.
    #[serde(rename = "return")]
    pub ret: f64,
    /// Terminated (target reached) rather than truncated.
    pub reached: bool,
    /// Wall seconds since the run started (resumed runs include the time before).
    pub wall_s: f64,
    /// Mean critic loss over this episode's updates (`None` before learning starts).
    pub critic_loss: Option<f64>,
    /// Mean actor loss over this episode's updates (`None` before learning starts).
    pub actor_loss: Option<f64>,
}

impl EpisodeLog {
    /// The header line of `log.csv`.
    pub const CSV_HEADER: &'static str =
        "episode,steps,return,reached,wall_s,critic_loss,actor_loss";

    /// This entry as a line of `log.csv` (no newline; losses empty when `None`).
    pub fn csv_row(&self) -> String {
        let opt = |v: Option<f64>| v.map(|x| x.to_string()).unwrap_or_default();
        format!(
            "{},{},{},{},{:.3},{},{}",
            self.episode,
            self.steps,
            self.ret,
            self.reached as u8,
            self.wall_s,
            opt(self.critic_loss),
            opt(self.actor_loss)
        )
    }

    /// The log without its wall-clock column (what determinism tests compare).
    pub fn without_time(&self) -> Self {
        Self {
            wall_s: 0.0,
            ..self.clone()
        }
    }
}

/// The paper's "solved" test: over the last `window` episodes, mean return at least
/// `mu - sigma` of the deterministic benchmark and at most `max_failed_fraction` failed
/// episodes, both by episode `deadline`.
///
/// The paper asks for the mean "within `[mu - sigma, mu]`"; a mean above `mu` (better than the
/// benchmark) is counted as solved here, since rejecting it would call a better policy a
/// failure. [`SolvedCriterion::above_benchmark`] reports that case.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SolvedCriterion {
    /// The benchmark's mean return.
    pub mu: f64,
    /// The benchmark's return standard deviation.
    pub sigma: f64,
    /// Episodes averaged over.
    pub window: usize,
    /// Largest fraction of failed episodes in the window.
    pub max_failed_fraction: f64,
    /// Last episode by which the test must pass.
    pub deadline: usize,
}

impl SolvedCriterion {
    /// The paper's window (1000), failure budget (1%) and deadline (5000) around `(mu, sigma)`.
    pub fn paper(mu: f64, sigma: f64) -> Self {
        Self {
            mu,
            sigma,
            window: 1000,
            max_failed_fraction: 0.01,
            deadline: 5000,
        }
    }

    /// `(mean return, failed)` of the last `window` episodes of `log`, if there are that many.
    pub fn window_stats(&self, log: &[EpisodeLog]) -> Option<(f64, usize)> {
        if log.len() < self.window || self.window == 0 {
            return None;
        }
        let w = &log[log.len() - self.window..];
        let mean = w.iter().map(|e| e.ret).sum::<f64>() / self.window as f64;
        Some((mean, w.iter().filter(|e| !e.reached).count()))
    }

    /// Whether both criteria hold at the end of `log` (ignoring the deadline).
    pub fn holds(&self, log: &[EpisodeLog]) -> bool {
        self.window_stats(log).is_some_and(|(mean, failed)| {
            mean >= self.mu - self.sigma
                && failed as f64 <= self.max_failed_fraction * self.window as f64
        })
    }

    /// Whether the windowed mean at the end of `log` exceeds `mu`.
    pub fn above_benchmark(&self, log: &[EpisodeLog]) -> bool {
        self.window_stats(log).is_some_and(|(m, _)| m > self.mu)
    }

    /// The first episode (1-based) at which both criteria held, if any by the deadline.
    pub fn first_solved(&self, log: &[EpisodeLog]) -> Option<usize> {
        (self.window..=log.len().min(self.deadline)).find(|&n| self.holds(&log[..n]))
    }

    /// The paper's literal reading: [`holds`](Self::holds) with the mean also at most `mu`
    /// (within `[mu - sigma, mu]`).
    pub fn holds_strict(&self, log: &[EpisodeLog]) -> bool {
        self.holds(log) && !self.above_benchmark(log)
    }

    /// The first episode at which [`holds_strict`](Self::holds_strict) held, by the deadline.
    pub fn first_solved_strict(&self, log: &[EpisodeLog]) -> Option<usize> {
        (self.window..=log.len().min(self.deadline)).find(|&n| self.holds_strict(&log[..n]))
    }
}

/// Why a run of `config` over `episodes` episodes could never update its networks: the
/// replay memory must hold a batch and the warm-up must be over, and `episodes` episodes of
/// at most `env.max_steps` steps give at most their product in transitions. `None` when it
/// can update.
pub fn never_updates(config: &RunConfig, episodes: usize) -> Option<String> {
    batch_never_fills(config, episodes).or_else(|| {
        too_short_for(
            config,
            episodes,
            "sac.warmup_steps",
            config.sac.warmup_steps,
        )
    })
}

/// [`never_updates`]'s first half: the replay memory could never hold one batch.
pub fn batch_never_fills(config: &RunConfig, episodes: usize) -> Option<String> {
    too_short_for(config, episodes, "sac.batch_size", config.sac.batch_size)
}

fn too_short_for(config: &RunConfig, episodes: usize, key: &str, need: usize) -> Option<String> {
    let most = episodes.saturating_mul(config.env.max_steps);
    (need > most).then(|| {
        format!(
            "{key} = {need}: {episodes} episodes of at most {} steps give at most {most} \
             transitions, so the networks would never be updated",
            config.env.max_steps
        )
    })
}

/// Errors of training.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error(
        "config {what}: the {net} takes {got} inputs, the environment needs {expected} \
         ({why})"
    )]
    /// A network's input width does not fit the environment.
    InputWidth {
        /// The config key at fault.
        what: &'static str,
        /// "actor" or "critic".
        net: &'static str,
        /// The network's input width.
        got: usize,
        /// The width the environment needs.
        expected: usize,
        /// How that width is made up.
        why: &'static str,
    },
    /// A network could not be built from its spec.
    #[error("building the {net} from its spec")]
    Build {
        /// "actor" or "critic".
        net: &'static str,
        /// The build error.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// The agent failed.
    #[error(transparent)]
    Sac(#[from] SacError),
    /// The environment failed.
    #[error(transparent)]
    Env(#[from] EnvError),
    /// The replay buffer failed.
    #[error(transparent)]
    Replay(#[from] ReplayError),
    /// A parameter store failed.
    #[error(transparent)]
    Param(#[from] qsac_autodiff::ParamError),
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A file that does not read as a checkpoint.
    #[error("{path} is not a qsac checkpoint: {reason}")]
    BadCheckpoint {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A file that does not read as a policy.
    #[error("{path} is not a qsac policy file: {reason}")]
    BadPolicy {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A file failed its checksum.
    #[error(transparent)]
    Integrity(#[from] IntegrityError),
    #[error(
        "{what} is {value}: JSON has no NaN or infinity, so a file holding it could not be read \
         back; nothing was written"
    )]
    /// A float about to be written is NaN or infinite.
    NonFinite {
        /// What it is.
        what: String,
        /// Its value.
        value: f64,
    },
    /// A file that would not read back was not written.
    #[error("refusing to write {path}: it would not read back ({reason})")]
    Unreadable {
        /// The file.
        path: PathBuf,
        /// Why it would not read back.
        reason: String,
    },
}

/// Refuses a float that is about to be serialised and must read back: JSON writes NaN and
/// infinities as `null`, which no `f64` field reads.
pub fn check_finite(what: impl Into<String>, value: f64) -> Result<(), TrainError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(TrainError::NonFinite {
            what: what.into(),
            value,
        })
    }
}

/// A ChaCha8 generator's position, for checkpoints.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RngState {
    /// The 32-byte key.
    pub seed: [u8; 32],
    /// The stream number.
    pub stream: u64,
    /// High 64 bits of the 128-bit word position.
    pub word_pos_hi: u64,
    /// Low 64 bits of the word position.
    pub word_pos_lo: u64,
}

impl RngState {
    /// The position of `rng`.
    pub fn of(rng: &ChaCha8Rng) -> Self {
        let w = rng.get_word_pos();
        Self {
            seed: rng.get_seed(),
            stream: rng.get_stream(),
            word_pos_hi: (w >> 64) as u64,
            word_pos_lo: w as u64,
        }
    }

    /// A generator at this position: it continues where the saved one stopped.
    pub fn rng(&self) -> ChaCha8Rng {
        let mut r = ChaCha8Rng::from_seed(self.seed);
        r.set_stream(self.stream);
        r.set_word_pos(((self.word_pos_hi as u128) << 64) | self.word_pos_lo as u128);
        r
    }
}

/// Everything of a run but the replay rows (the JSON part of a checkpoint).
#[derive(Serialize, Deserialize)]
struct CheckpointState {
    config: RunConfig,
    total_steps: u64,
    elapsed_s: f64,
    log: Vec<EpisodeLog>,
    solved: Option<SolvedCriterion>,
    actor: ParamStore<f32>,
    critics: [ParamStore<f32>; 2],
    targets: [ParamStore<f32>; 2],
    actor_opt: Adam<f32>,
    critic_opts: [Adam<f32>; 2],
    entropy: Option<EntropyTuning<f32>>,
    updates: u64,
    act_rng: RngState,
    learn_rng: RngState,
    replay_len: usize,
    replay_head: usize,
    /// CPU seconds spent in episodes so far (see [`Trainer::cpu_s`]).
    #[serde(default)]
    cpu_s: f64,
}

/// SAC updates in the numerics fingerprint ([`Trainer::numerics_fingerprint`]): enough
/// full-batch updates that every path of an update has run on values it produced itself.
pub const FINGERPRINT_UPDATES: usize = 50;

const CHECKPOINT_FILE: FileKind = FileKind {
    what: "qsac checkpoint",
    magic: b"QSACCKPT",
    version: 2,
    older: &[(1, "written by a qsac before checkpoints carried a checksum")],
};

/// CPU seconds used so far by the calling thread (`CLOCK_THREAD_CPUTIME_ID`): a run's cost
/// that neither a paused process (`kill -STOP`) nor other load on the machine inflates.
pub fn thread_cpu_s() -> f64 {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `t` is a valid, writable timespec; the clock id is a constant of the platform.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) };
    if rc != 0 {
        return 0.0;
    }
    t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
}

/// A SAC training run on an environment `E` with hybrid (or classical) [`Model`]s.
pub struct Trainer<E: Env> {
    /// The run's config.
    pub config: RunConfig,
    /// The environment.
    pub env: E,
    /// The agent: actor, twin critics and targets, optimisers.
    pub sac: Sac<f32, Model<f32>, Model<f32>>,
    /// The replay memory.
    pub replay: ReplayBuffer,
    /// Environment steps taken (all episodes).
    pub total_steps: u64,
    /// One entry per finished episode.
    pub log: Vec<EpisodeLog>,
    /// The paper's solved test, when the arm's benchmark reference is known.
    pub solved: Option<SolvedCriterion>,
    act_rng: ChaCha8Rng,
    learn_rng: ChaCha8Rng,
    elapsed_before: f64,
    started: Instant,
    cpu_s: f64,
    batch: Batch<f32>,
}

fn stream(seed: u64, s: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(s);
    r
}

impl<E: Env> Trainer<E> {
    /// A fresh run: networks initialised from the config's seed, empty replay memory.
    pub fn new(config: RunConfig, env: E) -> Result<Self, TrainError> {
        let obs_dim = env.observation_space().dim();
        let act = env.action_space().clone();
        let checks = [
            (
                "actor.input",
                "actor",
                config.actor.input,
                obs_dim,
                "the observation",
            ),
            (
                "critic.input",
                "critic",
                config.critic.input,
                obs_dim + act.dim(),
                "observation and action",
            ),
        ];
        for (what, net, got, expected, why) in checks {
            if got != expected {
                return Err(TrainError::InputWidth {
                    what,
                    net,
                    got,
                    expected,
                    why,
                });
            }
        }
        let mut init = stream(config.train.seed, 0);
        let build = |net: &'static str, spec: &ModelSpec, rng: &mut ChaCha8Rng| {
            spec.build::<f32>(rng).map_err(|e| TrainError::Build {
                net,
                source: Box::new(e),
            })
        };
        let actor = build("actor", &config.actor, &mut init)?;
        let c1 = build("critic", &config.critic, &mut init)?;
        let c2 = build("critic", &config.critic, &mut init)?;
        let sac = Sac::new(
            config.sac.clone(),
            actor,
            [c1, c2],
            obs_dim,
            &act.low,
            &act.high,
        )?;
        let replay = ReplayBuffer::new(config.sac.buffer_capacity, obs_dim, act.dim())?;
        Ok(Self {
            batch: Batch::zeros(config.sac.batch_size, obs_dim, act.dim()),
            act_rng: stream(config.train.seed, 1),
            learn_rng: stream(config.train.seed, 2),
            config,
            env,
            sac,
            replay,
            total_steps: 0,
            log: Vec::new(),
            solved: None,
            elapsed_before: 0.0,
            started: Instant::now(),
            cpu_s: 0.0,
        })
    }

    /// Episodes finished so far.
    pub fn episodes_done(&self) -> usize {
        self.log.len()
    }

    /// Wall seconds of this run (including the time before a resume).
    pub fn elapsed_s(&self) -> f64 {
        self.elapsed_before + self.started.elapsed().as_secs_f64()
    }

    /// CPU seconds of the thread(s) that played the episodes so far, over every resume.
    /// With a single-threaded run this is its cost, whatever else the machine does.
    pub fn cpu_s(&self) -> f64 {
        self.cpu_s
    }

    /// The first episode at which the solved test held (if a criterion is set).
    pub fn solved_at(&self) -> Option<usize> {
        self.solved.and_then(|c| c.first_solved(&self.log))
    }

    /// Plays one episode, learning after every step once the warm-up is over.
    pub fn run_episode(&mut self) -> Result<&EpisodeLog, TrainError> {
        let cpu0 = thread_cpu_s();
        let obs_dim = self.env.observation_space().dim();
        let space = self.env.action_space().clone();
        let act_dim = space.dim();
        let index = self.log.len() as u64;
        let mut obs = vec![0.0f32; obs_dim];
        let mut next = vec![0.0f32; obs_dim];
        let mut action = vec![0.0f32; act_dim];
        self.env
            .reset_into(Some(episode_seed(self.config.train.seed, index)), &mut obs)?;
        let (mut steps, mut ret) = (0usize, 0.0f64);
        let (mut closs, mut aloss, mut n_updates) = (0.0f64, 0.0f64, 0usize);
        let warmup = self.config.sac.warmup_steps as u64;
        let reached = loop {
            if self.total_steps < warmup {
                for (j, a) in action.iter_mut().enumerate() {
                    *a = self.act_rng.random_range(space.low[j]..=space.high[j]);
                }
            } else {
                let s = Tensor::from_vec(1, obs_dim, obs.clone()).expect("1 x obs_dim");
                let noise = standard_normal::<f32, _>(1, act_dim, &mut self.act_rng);
                let a = self.sac.act(&s, Some(&noise));
                action.copy_from_slice(a.data());
            }
            let t = self.env.step_into(&action, &mut next)?;
            // Truncation is not terminal: only `terminated` stops the bootstrap.
            self.replay
                .push(&obs, &action, t.reward, &next, t.terminated)?;
            self.total_steps += 1;
            steps += 1;
            ret += t.reward as f64;
            if self.total_steps >= warmup && self.replay.len() >= self.config.sac.batch_size {
                for _ in 0..self.config.sac.updates_per_step {
                    self.replay
                        .sample_into(&mut self.batch, &mut self.learn_rng)?;
                    let s = self.sac.update(&self.batch, &mut self.learn_rng)?;
                    closs += s.critic_loss;
                    aloss += s.actor_loss;
                    n_updates += 1;
                }
            }
            if t.done() {
                break t.terminated;
            }
            std::mem::swap(&mut obs, &mut next);
        };
        let mean = |x: f64| (n_updates > 0).then(|| x / n_updates as f64);
        self.cpu_s += thread_cpu_s() - cpu0;
        self.log.push(EpisodeLog {
            episode: self.log.len() + 1,
            steps,
            ret,
            reached,
            wall_s: self.elapsed_s(),
            critic_loss: mean(closs),
            actor_loss: mean(aloss),
        });
        Ok(self.log.last().expect("just pushed"))
    }

    /// The numerics fingerprint of `config`: the XXH3-64 hash of a short, fixed training
    /// through every numeric path a run of this config takes, as bits. From a fixed seed:
    /// `batch_size` warm-up steps with uniform actions (the replay then holds a full batch),
    /// then [`FINGERPRINT_UPDATES`] steps of acting (the stochastic actor at batch 1), one
    /// environment step and one SAC update on a full batch (targets, polyak, the actor through
    /// the critics, the temperature where it learns), then the deterministic evaluation policy
    /// at batch 1 on the last observations. Hashed: every action, observation, reward and
    /// update statistic, every parameter of actor, critics and targets, the temperature and
    /// every Adam moment. A change to the simulator, the tape, the environment or SAC that
    /// alters any arm's training numerics changes it; it takes about a second.
    ///
    /// It is the same on every x86-64 CPU with AVX2 + FMA (`qsac_autodiff::simd`: one
    /// summation order at every SIMD level, nothing chosen by cache sizes), and the same at
    /// any thread count of a cell (one).
    pub fn numerics_fingerprint(mut config: RunConfig, env: E) -> Result<u64, TrainError> {
        const SEED: u64 = 0x5eed_f1e6;
        config.train.seed = SEED;
        let mut tr = Self::new(config, env)?;
        let obs_dim = tr.env.observation_space().dim();
        let space = tr.env.action_space().clone();
        let act_dim = space.dim();
        let mut bits: Vec<u8> = b"qsac numerics fingerprint v2".to_vec();
        let put =
            |bits: &mut Vec<u8>, xs: &[f32]| xs.iter().for_each(|x| bits.extend(x.to_le_bytes()));
        let (mut obs, mut next) = (vec![0.0f32; obs_dim], vec![0.0f32; obs_dim]);
        let mut action = vec![0.0f32; act_dim];
        let mut episode = 0;
        tr.env.reset_into(Some(episode_seed(SEED, 0)), &mut obs)?;
        put(&mut bits, &obs);
        let warmup = tr.config.sac.batch_size;
        let mut recent: Vec<Vec<f32>> = Vec::new();
        for step in 0..warmup + FINGERPRINT_UPDATES {
            if step < warmup {
                for (j, a) in action.iter_mut().enumerate() {
                    *a = tr.act_rng.random_range(space.low[j]..=space.high[j]);
                }
            } else {
                let s = Tensor::from_vec(1, obs_dim, obs.clone()).expect("1 x obs_dim");
                let noise = standard_normal::<f32, _>(1, act_dim, &mut tr.act_rng);
                action.copy_from_slice(tr.sac.act(&s, Some(&noise)).data());
            }
            let t = tr.env.step_into(&action, &mut next)?;
            tr.replay
                .push(&obs, &action, t.reward, &next, t.terminated)?;
            put(&mut bits, &action);
            put(&mut bits, &next);
            put(&mut bits, &[t.reward]);
            if tr.replay.len() >= tr.config.sac.batch_size {
                tr.replay.sample_into(&mut tr.batch, &mut tr.learn_rng)?;
                let u = tr.sac.update(&tr.batch, &mut tr.learn_rng)?;
                for x in [u.critic_loss, u.actor_loss, u.alpha, u.log_pi] {
                    bits.extend(x.to_le_bytes());
                }
            }
            if t.done() {
                episode += 1;
                tr.env
                    .reset_into(Some(episode_seed(SEED, episode)), &mut next)?;
            }
            std::mem::swap(&mut obs, &mut next);
            recent.push(obs.clone());
        }
        // The evaluation policy (`rl::eval`): the mean action, at batch 1.
        for o in recent.iter().rev().take(16) {
            let s = Tensor::from_vec(1, obs_dim, o.clone()).expect("1 x obs_dim");
            put(&mut bits, tr.sac.act(&s, None).data());
        }
        let mut stores = vec![
            tr.sac.actor.params(),
            tr.sac.critics[0].params(),
            tr.sac.critics[1].params(),
            tr.sac.targets[0].params(),
            tr.sac.targets[1].params(),
        ];
        if let Some(t) = &tr.sac.entropy {
            stores.push(&t.log_alpha);
        }
        for store in stores {
            for (_, _, t) in store.iter() {
                put(&mut bits, t.data());
            }
        }
        let opts = [
            &tr.sac.actor_opt,
            &tr.sac.critic_opts[0],
            &tr.sac.critic_opts[1],
        ];
        for opt in opts {
            bits.extend(serde_json::to_vec(opt).expect("Adam state serialises"));
        }
        if let Some(t) = &tr.sac.entropy {
            bits.extend(serde_json::to_vec(&t.opt).expect("Adam state serialises"));
        }
        Ok(xxhash_rust::xxh3::xxh3_64(&bits))
    }

    /// The checkpoint as bytes (see the module docs for the format).
    pub fn checkpoint_bytes(&self) -> Vec<u8> {
        let (replay_len, replay_head, rows) = self.replay.to_bytes();
        let state = CheckpointState {
            config: self.config.clone(),
            total_steps: self.total_steps,
            elapsed_s: self.elapsed_s(),
            log: self.log.clone(),
            solved: self.solved,
            actor: self.sac.actor.params().clone(),
            critics: [
                self.sac.critics[0].params().clone(),
                self.sac.critics[1].params().clone(),
            ],
            targets: [
                self.sac.targets[0].params().clone(),
                self.sac.targets[1].params().clone(),
            ],
            actor_opt: self.sac.actor_opt.clone(),
            critic_opts: self.sac.critic_opts.clone(),
            entropy: self.sac.entropy.clone(),
            updates: self.sac.updates,
            act_rng: RngState::of(&self.act_rng),
            learn_rng: RngState::of(&self.learn_rng),
            replay_len,
            replay_head,
            cpu_s: self.cpu_s,
        };
        let json = serde_json::to_vec(&state).expect("checkpoint state serialises");
        let mut payload = Vec::with_capacity(8 + json.len() + rows.len());
        payload.extend_from_slice(&(json.len() as u64).to_le_bytes());
        payload.extend_from_slice(&json);
        payload.extend_from_slice(&rows);
        CHECKPOINT_FILE.seal(&payload)
    }

    /// Writes the checkpoint atomically (temporary file, then rename). A checkpoint that
    /// could not be read back (a float JSON cannot hold) is an error, and nothing is written.
    pub fn save_checkpoint(&self, path: &Path) -> Result<(), TrainError> {
        self.check_serialisable()?;
        let bytes = self.checkpoint_bytes();
        // The last guard: what is written is what a resume reads.
        parse_checkpoint(path, &bytes).map_err(|e| TrainError::Unreadable {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        write_atomic(path, &bytes)
    }

    /// The checkpoint's own floats that must be finite, each named (the networks' and
    /// optimisers' are caught by the read-back in [`Trainer::save_checkpoint`]).
    fn check_serialisable(&self) -> Result<(), TrainError> {
        check_finite("the run's elapsed seconds", self.elapsed_s())?;
        check_finite("the run's CPU seconds", self.cpu_s)?;
        if let Some(s) = &self.solved {
            check_finite("the solved test's mu (benchmark mean return)", s.mu)?;
            check_finite("the solved test's sigma (benchmark return std)", s.sigma)?;
            check_finite("the solved test's failure budget", s.max_failed_fraction)?;
        }
        for e in &self.log {
            let n = e.episode;
            check_finite(format!("the return of episode {n}"), e.ret)?;
            check_finite(format!("the wall seconds of episode {n}"), e.wall_s)?;
            for (what, v) in [("critic", e.critic_loss), ("actor", e.actor_loss)] {
                if let Some(v) = v {
                    check_finite(format!("the {what} loss of episode {n}"), v)?;
                }
            }
        }
        Ok(())
    }

    /// Continues the run saved at `path` on `env` (a fresh environment of the same kind).
    pub fn resume(path: &Path, env: E) -> Result<Self, TrainError> {
        let bytes = crate::input::read_binary(path).map_err(|source| TrainError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let (state, rows) = parse_checkpoint(path, &bytes)?;
        let mut t = Self::new(state.config.clone(), env)?;
        t.sac.actor.params_mut().copy_from(&state.actor)?;
        for i in 0..2 {
            t.sac.critics[i].params_mut().copy_from(&state.critics[i])?;
            t.sac.targets[i].params_mut().copy_from(&state.targets[i])?;
        }
        t.sac.actor_opt = state.actor_opt;
        t.sac.critic_opts = state.critic_opts;
        t.sac.entropy = state.entropy;
        t.sac.updates = state.updates;
        t.replay
            .restore(state.replay_len, state.replay_head, rows)?;
        t.act_rng = state.act_rng.rng();
        t.learn_rng = state.learn_rng.rng();
        t.total_steps = state.total_steps;
        t.log = state.log;
        t.solved = state.solved;
        t.elapsed_before = state.elapsed_s;
        t.started = Instant::now();
        t.cpu_s = state.cpu_s;
        Ok(t)
    }
}

fn parse_checkpoint<'a>(
    path: &Path,
    bytes: &'a [u8],
) -> Result<(CheckpointState, &'a [u8]), TrainError> {
    let bad = |reason: String| TrainError::BadCheckpoint {
        path: path.to_path_buf(),
        reason,
    };
    let payload = CHECKPOINT_FILE.open(path, bytes)?;
    if payload.len() < 8 {
        return Err(bad("no JSON length".into()));
    }
    let n = u64::from_le_bytes(payload[..8].try_into().expect("8 bytes"));
    let rest = &payload[8..];
    let n = usize::try_from(n)
        .ok()
        .filter(|&n| n <= rest.len())
        .ok_or_else(|| bad(format!("JSON length {n} exceeds the file")))?;
    let state: CheckpointState =
        serde_json::from_slice(&rest[..n]).map_err(|e| bad(e.to_string()))?;
    Ok((state, &rest[n..]))
}

/// Checks and parses checkpoint `bytes` (as read from `path`, which only names the file in
/// errors) and returns the run config and the number of logged episodes: everything a reader
/// checks, without a file (what the fuzz target and the corpus replay call).
pub fn check_checkpoint_bytes(path: &Path, bytes: &[u8]) -> Result<(RunConfig, usize), TrainError> {
    let (state, rows) = parse_checkpoint(path, bytes)?;
    // A replay row: observation, action, reward, next observation, terminated.
    let (obs, act) = (state.config.actor.input, state.config.env.n_links);
    let width = obs
        .checked_mul(2)
        .and_then(|w| w.checked_add(act))
        .and_then(|w| w.checked_add(2))
        .unwrap_or(usize::MAX);
    let expected = width
        .checked_mul(4)
        .and_then(|b| state.replay_len.checked_mul(b));
    let capacity = state.config.sac.buffer_capacity;
    if expected != Some(rows.len())
        || state.replay_len > capacity
        || state.replay_head >= capacity.max(1)
    {
        return Err(TrainError::BadCheckpoint {
            path: path.to_path_buf(),
            reason: format!(
                "{} replay rows (head {}, capacity {capacity}) of {width} floats, {} bytes of rows",
                state.replay_len,
                state.replay_head,
                rows.len()
            ),
        });
    }
    Ok((state.config, state.log.len()))
}

/// The run config stored in a checkpoint, and the actor's parameters (for evaluation).
pub fn read_checkpoint_policy(
    path: &Path,
) -> Result<(RunConfig, ParamStore<f32>, Vec<EpisodeLog>), TrainError> {
    let bytes = crate::input::read_binary(path).map_err(|source| TrainError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let (state, _) = parse_checkpoint(path, &bytes)?;
    Ok((state.config, state.actor, state.log))
}

/// A trained policy on its own, without the rest of a checkpoint (a campaign cell's
/// `policy.qsacp`): in the [`crate::integrity`] envelope, the JSON of its run config and the
/// actor's parameters.
pub const POLICY_FILE: FileKind = FileKind {
    what: "qsac policy",
    magic: b"QSACPOLI",
    version: 1,
    older: &[],
};

#[derive(Serialize, Deserialize)]
struct PolicyPayload {
    config: RunConfig,
    actor: ParamStore<f32>,
}

/// The sealed bytes of a policy file (see [`POLICY_FILE`]).
pub fn seal_policy(config: RunConfig, actor: ParamStore<f32>) -> Vec<u8> {
    let payload = serde_json::to_vec(&PolicyPayload { config, actor }).expect("serialisable");
    POLICY_FILE.seal(&payload)
}

/// The run config and actor parameters of a policy file.
pub fn read_policy(path: &Path) -> Result<(RunConfig, ParamStore<f32>), TrainError> {
    let bytes = crate::input::read_binary(path).map_err(|source| TrainError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    policy_of_bytes(path, &bytes)
}

/// The run config and actor parameters of policy file `bytes` (read from `path`).
fn policy_of_bytes(path: &Path, bytes: &[u8]) -> Result<(RunConfig, ParamStore<f32>), TrainError> {
    let payload = POLICY_FILE.open(path, bytes)?;
    let p: PolicyPayload = serde_json::from_slice(payload).map_err(|e| TrainError::BadPolicy {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })?;
    Ok((p.config, p.actor))
}

/// The run config and actor parameters of a checkpoint or of a policy file, told apart by
/// their magic bytes: what evaluating a trained actor needs.
pub fn read_trained_actor(path: &Path) -> Result<(RunConfig, ParamStore<f32>), TrainError> {
    // Read once (capped, a regular file), then told apart by the magic.
    let bytes = crate::input::read_binary(path).map_err(|source| TrainError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    if bytes.starts_with(POLICY_FILE.magic) {
        policy_of_bytes(path, &bytes)
    } else {
        let (state, _) = parse_checkpoint(path, &bytes)?;
        Ok((state.config, state.actor))
    }
}

/// Writes `bytes` to a temporary file next to `path`, then renames it into place.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), TrainError> {
    let io = |source| TrainError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(format!("{TMP_SUFFIX}{}", std::process::id()));
    let tmp = PathBuf::from(tmp);
    let written = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if written.is_err() {
        // A full disk or a failed rename leaves no partial file behind (the error is the
        // write's; a failed removal only leaves what a crash would).
        let _ = std::fs::remove_file(&tmp);
    }
    written.map_err(io)
}

/// What [`write_atomic`] appends to a file's name for its temporary file, before the pid.
pub const TMP_SUFFIX: &str = ".tmp-";

/// The whole log as CSV text (header and one row per episode).
pub fn log_csv(log: &[EpisodeLog]) -> String {
    let mut s = String::from(EpisodeLog::CSV_HEADER);
    s.push('\n');
    for e in log {
        s += &e.csv_row();
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_policy_file_reads_back_as_written() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/sac_3k.toml");
        let config = crate::experiments::load_config(&path).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let actor = config.actor.build::<f32>(&mut rng).unwrap();
        let dir = std::env::temp_dir().join(format!("qsac-policy-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("policy.qsacp");
        write_atomic(&file, &seal_policy(config.clone(), actor.params().clone())).unwrap();
        let (c, p) = read_policy(&file).unwrap();
        assert_eq!(c, config);
        assert_eq!(p.to_json(), actor.params().to_json());
        // The same through the reader that tells policies and checkpoints apart.
        let (c, p) = read_trained_actor(&file).unwrap();
        assert_eq!((c, p.to_json()), (config, actor.params().to_json()));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn non_finite_floats_are_named_before_serialising() {
        assert!(check_finite("x", 1.5).is_ok());
        for v in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let e = check_finite("the solved test's sigma", v)
                .unwrap_err()
                .to_string();
            assert!(e.contains("the solved test's sigma") && e.contains("nothing was written"));
        }
    }

    fn ep(ret: f64, reached: bool) -> EpisodeLog {
        EpisodeLog {
            episode: 0,
            steps: 1,
            ret,
            reached,
            wall_s: 0.0,
            critic_loss: None,
            actor_loss: None,
        }
    }

    #[test]
    fn solved_test_window_and_failures() {
        let c = SolvedCriterion {
            mu: -10.0,
            sigma: 2.0,
            window: 4,
            max_failed_fraction: 0.25,
            deadline: 100,
        };
        // Windows of 4: means -20, then -12 (one failure), -11 (two failures), -11 (one).
        let log: Vec<_> = [
            (-20.0, true),
            (-20.0, true),
            (-20.0, true),
            (-20.0, true),
            (-8.0, false),
            (-8.0, false),
            (-8.0, true),
            (-20.0, true),
        ]
        .iter()
        .map(|&(r, ok)| ep(r, ok))
        .collect();
        // After 7 episodes: (-20 - 8 - 8 - 8)/4 = -11 >= -12, but 2 failures > 1.
        assert!(!c.holds(&log[..7]));
        // After 8: (-8 - 8 - 8 - 20)/4 = -11, 2 failures: still no.
        assert_eq!(c.first_solved(&log), None);
        let mut log2 = log.clone();
        log2.push(ep(-8.0, true));
        // After 9: (-8 - 8 - 20 - 8)/4 = -11, failures 1 <= 1.
        assert_eq!(c.first_solved(&log2), Some(9));
        let late = SolvedCriterion { deadline: 8, ..c };
        assert_eq!(late.first_solved(&log2), None);
    }

    #[test]
    fn rng_state_round_trip() {
        let mut r = stream(5, 2);
        for _ in 0..37 {
            let _: u32 = r.random();
        }
        let mut back = RngState::of(&r).rng();
        for _ in 0..10 {
            assert_eq!(r.random::<u64>(), back.random::<u64>());
        }
    }
}
