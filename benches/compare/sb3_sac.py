"""Stable-Baselines3 SAC throughput on the arm's sizes, for the side-by-side with `qsac train`.

Needs (pip): stable-baselines3, gymnasium, torch (CPU).
Run:  python3 benches/compare/sb3_sac.py --critic 256 256 --steps 4000 --threads 1

The environment is a stand-in with the arm's observation (6) and action (2) sizes and
episodes of 250 steps whose dynamics cost microseconds, so the number measured is the
learning loop (one gradient update at batch 256 per environment step after 1000 random
warm-up steps, as in qsac's configs). Prints one JSON object with steps/s over all steps and
over the learning steps only.
"""
import argparse
import json
import time

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import SAC


class ArmSized(gym.Env):
    """Point reaching on the arm's sizes: obs = (target, effector, two angles)."""

    def __init__(self):
        self.observation_space = gym.spaces.Box(-10.0, 10.0, (6,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.rng = np.random.default_rng(0)

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        self.target = self.rng.uniform(-0.9, 0.9, 2).astype(np.float32)
        self.pos = np.zeros(2, np.float32)
        return self._obs(), {}

    def _obs(self):
        return np.concatenate([self.target, self.pos, self.pos]).astype(np.float32)

    def step(self, action):
        self.t += 1
        self.pos = np.clip(self.pos + 0.05 * np.asarray(action, np.float32), -1, 1)
        d = float(np.linalg.norm(self.pos - self.target))
        reached = d <= 0.25
        reward = 5.0 if reached else -d
        return self._obs(), reward, reached, self.t >= 250, {}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--critic", type=int, nargs="+", default=[256, 256])
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    warmup = 1000
    model = SAC(
        "MlpPolicy",
        ArmSized(),
        learning_rate=3e-4,
        buffer_size=1_000_000,
        learning_starts=warmup,
        batch_size=256,
        gamma=0.99,
        tau=0.005,
        ent_coef=0.2,
        train_freq=1,
        gradient_steps=1,
        policy_kwargs=dict(net_arch=dict(pi=[7, 8], qf=args.critic)),
        seed=0,
        device="cpu",
    )
    t0 = time.perf_counter()
    model.learn(total_timesteps=warmup)
    t1 = time.perf_counter()
    model.learn(total_timesteps=args.steps - warmup, reset_num_timesteps=False)
    t2 = time.perf_counter()
    print(json.dumps({
        "tool": "stable-baselines3 " + __import__("stable_baselines3").__version__,
        "critic": args.critic,
        "threads": args.threads,
        "steps": args.steps,
        "steps_per_s": args.steps / (t2 - t0),
        "learning_steps_per_s": (args.steps - warmup) / (t2 - t1),
    }))


if __name__ == "__main__":
    main()
