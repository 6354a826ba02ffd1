"""Stable-Baselines3 on the arm (skipped without stable_baselines3): its own env checker, and
a few hundred SAC steps run through the registered env."""

import pytest

pytest.importorskip("torch")
sb3 = pytest.importorskip("stable_baselines3")

import gymnasium as gym
from qsac.envs import ENV_ID
from stable_baselines3.common.env_checker import check_env


def test_sb3_env_checker():
    check_env(gym.make(ENV_ID).unwrapped, warn=True)


def test_sac_runs_on_the_arm():
    env = gym.make(ENV_ID)
    model = sb3.SAC("MlpPolicy", env, learning_starts=100, batch_size=32, seed=0, verbose=0)
    model.learn(total_timesteps=300)
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(action)
