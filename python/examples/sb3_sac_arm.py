#!/usr/bin/env python3
"""Stable-Baselines3 SAC on the qsac robotic arm (``qsac/RoboticArm-v0``), then its
deterministic policy against the paper's inverse-kinematics benchmark on the same episodes.

Hyperparameters are those of ``configs/sac.toml`` (gamma 0.99, fixed alpha 0.2, lr 3e-4,
polyak 0.995 (SB3's tau 0.005), batch 256, 1000 warm-up steps, one update per step), with SB3's
default MLPs. The default run is short (5,000 steps, a few minutes on a CPU: it shows the
pieces working, not a trained arm); ``--full`` trains for 1,250,000 steps (5000 episodes of at
most 250 steps, the paper's budget).

Needs: pip install ./python stable-baselines3   (torch comes with SB3)
Run:   python python/examples/sb3_sac_arm.py [--full] [--steps N] [--eval-episodes 100]
"""

import argparse
import time

import gymnasium as gym
import numpy as np
import qsac
from qsac.envs import ENV_ID
from stable_baselines3 import SAC
from stable_baselines3.common.monitor import Monitor


def evaluate(model, episodes, seed):
    """Mean return and steps of the deterministic policy on the benchmark's episodes."""
    env = gym.make(ENV_ID)
    returns, steps, solved = [], [], 0
    for i in range(episodes):
        obs, _ = env.reset(seed=qsac.episode_seed(seed, i))
        ret, n, done = 0.0, 0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, r, terminated, truncated, _ = env.step(action)
            ret, n, done = ret + r, n + 1, terminated or truncated
        returns.append(ret)
        steps.append(n)
        solved += int(terminated)
    return float(np.mean(returns)), float(np.mean(steps)), solved


def main():
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--full", action="store_true", help="the paper's budget: 1,250,000 steps")
    ap.add_argument("--steps", type=int, default=None, help="training steps (default 5000)")
    ap.add_argument("--eval-episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--save", default=None, help="save the trained model here (.zip)")
    a = ap.parse_args()
    steps = a.steps or (1_250_000 if a.full else 5_000)

    env = Monitor(gym.make(ENV_ID))
    model = SAC(
        "MlpPolicy",
        env,
        learning_rate=3e-4,
        buffer_size=1_000_000,
        learning_starts=1000,
        batch_size=256,
        tau=0.005,
        gamma=0.99,
        ent_coef=0.2,
        train_freq=1,
        gradient_steps=1,
        seed=a.seed,
        verbose=0,
    )
    t = time.perf_counter()
    model.learn(total_timesteps=steps, progress_bar=False)
    elapsed = time.perf_counter() - t
    episodes = len(env.get_episode_rewards())
    last = env.get_episode_rewards()[-100:]
    print(
        f"trained {steps} steps ({episodes} episodes) in {elapsed:.0f} s, "
        f"{steps / elapsed:.0f} steps/s; mean return of the last {len(last)} episodes "
        f"{np.mean(last):.2f}"
    )
    if a.save:
        model.save(a.save)

    ret, n, solved = evaluate(model, a.eval_episodes, a.seed)
    ik = qsac.ik_benchmark(a.eval_episodes, a.seed)
    print(
        f"deterministic SAC policy on {a.eval_episodes} benchmark episodes: mean return "
        f"{ret:.2f}, mean steps {n:.1f}, solved {solved}"
    )
    print(
        f"inverse-kinematics benchmark on the same episodes:     mean return "
        f"{ik['return']['mean']:.2f}, mean steps {ik['steps']['mean']:.1f}, "
        f"solved {a.eval_episodes - ik['failed']}"
    )


if __name__ == "__main__":
    main()
