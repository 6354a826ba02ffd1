//! A 1-D point mass that must reach a target: a tiny, fast task for SAC tests.
//!
//! Observation `[x, x_t]`, action `a` in `[-1, 1]`, dynamics `x <- clip(x + 0.2 a, -1.5, 1.5)`.
//! Reset: `x` and `x_t` uniform in `[-1, 1]` from the environment's seeded generator. Reward
//! `-|x - x_t|` per step, or `+1` and `terminated` once `|x - x_t| <= 0.1`; `truncated` after
//! `max_steps` (default 30) steps. Moving straight at full speed reaches any target within 10
//! steps.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{BoxSpace, Env, EnvError, Frame, Transition};

/// The point-mass reaching task.
#[derive(Clone, Debug)]
pub struct PointMass {
    obs_space: BoxSpace,
    act_space: BoxSpace,
    rng: ChaCha8Rng,
    x: f32,
    target: f32,
    steps: usize,
    done: bool,
    /// Steps before an episode is truncated (default 30).
    pub max_steps: usize,
}

impl PointMass {
    /// Distance moved per step at full action (`x <- x + SPEED * a`).
    pub const SPEED: f32 = 0.2;
    /// Distance to the target at which the episode terminates as solved.
    pub const THRESHOLD: f32 = 0.1;

    /// A point mass whose generator is seeded with `seed`, reset to its first episode.
    pub fn new(seed: u64) -> Self {
        let mut env = Self {
            obs_space: BoxSpace::uniform(2, -1.5, 1.5),
            act_space: BoxSpace::uniform(1, -1.0, 1.0),
            rng: ChaCha8Rng::seed_from_u64(seed),
            x: 0.0,
            target: 0.0,
            steps: 0,
            done: false,
            max_steps: 30,
        };
        env.reset(None);
        env
    }

    fn check_obs(&self, obs: &[f32]) -> Result<(), EnvError> {
        if obs.len() != 2 {
            return Err(EnvError::ObsLength {
                expected: 2,
                got: obs.len(),
            });
        }
        Ok(())
    }
}

impl Env for PointMass {
    fn observation_space(&self) -> &BoxSpace {
        &self.obs_space
    }
    fn action_space(&self) -> &BoxSpace {
        &self.act_space
    }

    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        self.check_obs(obs)?;
        if let Some(s) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(s);
        }
        self.x = self.rng.random_range(-1.0f32..1.0);
        self.target = self.rng.random_range(-1.0f32..1.0);
        self.steps = 0;
        self.done = false;
        obs.copy_from_slice(&[self.x, self.target]);
        Ok(())
    }

    fn step_into(&mut self, action: &[f32], obs: &mut [f32]) -> Result<Transition, EnvError> {
        self.check_obs(obs)?;
        if action.len() != 1 {
            return Err(EnvError::ActionLength {
                expected: 1,
                got: action.len(),
            });
        }
        if !action[0].is_finite() {
            return Err(EnvError::NonFiniteAction {
                index: 0,
                value: action[0],
            });
        }
        if self.done {
            return Err(EnvError::EpisodeOver { steps: self.steps });
        }
        self.x = (self.x + Self::SPEED * action[0].clamp(-1.0, 1.0)).clamp(-1.5, 1.5);
        self.steps += 1;
        let d = (self.x - self.target).abs();
        let terminated = d <= Self::THRESHOLD;
        let truncated = !terminated && self.steps >= self.max_steps;
        self.done = terminated || truncated;
        obs.copy_from_slice(&[self.x, self.target]);
        Ok(Transition {
            reward: if terminated { 1.0 } else { -d },
            terminated,
            truncated,
        })
    }

    fn render(&self, width: u32, height: u32) -> Result<Frame, EnvError> {
        // A grey strip with the mass (black) and the target (red) as columns.
        let (w, h) = (width as usize, height as usize);
        let mut rgb = vec![200u8; w * h * 3];
        let col = |v: f32| (((v + 1.5) / 3.0) * (w.saturating_sub(1)) as f32) as usize;
        for (c, colour) in [(col(self.target), [220, 0, 0]), (col(self.x), [0, 0, 0])] {
            for r in 0..h {
                let i = (r * w + c.min(w.saturating_sub(1))) * 3;
                rgb[i..i + 3].copy_from_slice(&colour);
            }
        }
        Ok(Frame { width, height, rgb })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straight_moves_reach_and_reset_is_seeded() {
        let mut env = PointMass::new(0);
        let mut obs = [0.0; 2];
        env.reset_into(Some(3), &mut obs).unwrap();
        let first = obs;
        let mut steps = 0;
        loop {
            let a = (obs[1] - obs[0]).signum();
            let t = env.step_into(&[a], &mut obs).unwrap();
            steps += 1;
            if t.done() {
                assert!(t.terminated);
                assert_eq!(t.reward, 1.0);
                break;
            }
            assert!(t.reward < 0.0);
        }
        // |x - x_t| <= 2, 0.2 per step: at most 10 steps.
        assert!(steps <= 10);
        env.reset_into(Some(3), &mut obs).unwrap();
        assert_eq!(obs, first);
    }
}
