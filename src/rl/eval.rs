//! Evaluation of a trained policy on the arm with its deterministic (mean) action
//! `scale tanh(mean) + bias`, over the same episodes as the deterministic benchmark (episode
//! `i` reset with [`episode_seed`]`(seed, i)`), giving the benchmark's statistics table.

use qsac_autodiff::nn::Module;
use qsac_autodiff::{Tape, Tensor};
use rayon::prelude::*;

use crate::rl::env::{ArmConfig, ArmEnv, Env, EnvError};
use crate::rl::ik_policy::{BenchmarkReport, EpisodeRecord, episode_seed};
use crate::rl::sac::SquashedGaussian;

/// Runs `episodes` episodes of the deterministic policy of `actor` (in parallel on rayon's
/// pool; the result does not depend on the thread count).
pub fn evaluate_arm<M: Module<f32> + Sync>(
    config: &ArmConfig,
    actor: &M,
    policy: &SquashedGaussian<f32>,
    episodes: usize,
    seed: u64,
) -> Result<BenchmarkReport, EnvError> {
    const CHUNK: usize = 32;
    let chunks: Vec<Vec<EpisodeRecord>> = (0..episodes.div_ceil(CHUNK))
        .into_par_iter()
        .map(|c| {
            let mut env = ArmEnv::new(config.clone(), seed)?;
            (c * CHUNK..((c + 1) * CHUNK).min(episodes))
                .map(|i| run_policy_episode(&mut env, actor, policy, episode_seed(seed, i as u64)))
                .collect::<Result<Vec<_>, _>>()
        })
        .collect::<Result<_, EnvError>>()?;
    Ok(BenchmarkReport::from_episodes(
        chunks.into_iter().flatten().collect(),
    ))
}

/// One episode of the deterministic policy from `env.reset(Some(seed))`.
pub fn run_policy_episode<M: Module<f32>>(
    env: &mut ArmEnv,
    actor: &M,
    policy: &SquashedGaussian<f32>,
    seed: u64,
) -> Result<EpisodeRecord, EnvError> {
    let dim = env.observation_space().dim();
    let mut obs = vec![0.0f32; dim];
    env.reset_into(Some(seed), &mut obs)?;
    let target = env.target();
    let (mut ret, mut steps) = (0.0f64, 0usize);
    loop {
        let mut tape = Tape::no_grad();
        let s = tape.constant(Tensor::from_vec(1, dim, obs.clone()).expect("1 x dim"));
        let a = policy.mean_action(&mut tape, actor, s);
        let action = tape.tensor(a).data().to_vec();
        let t = env.step_into(&action, &mut obs)?;
        steps += 1;
        ret += t.reward as f64;
        if t.done() {
            return Ok(EpisodeRecord {
                target,
                steps,
                ret,
                solved: t.terminated,
            });
        }
    }
}
