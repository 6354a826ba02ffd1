#!/usr/bin/env python3
"""Stable-Baselines3 SAC on qsac/RoboticArm-v0 with the paper's quantum actor as its policy
network's body, against the Rust qsac_actor arm on the same budget of env steps.

The SB3 actor: observation (6) -> qsac.torch.QuantumLayer(Circuit.reuploading(6, 4)), the
re-uploading ansatz of configs/qsac_actor.toml (6 qubits, 4 layers, <Z> on each qubit) ->
SB3's mean and log-std heads (6 -> 2 each, as the Rust actor's dense 4). The critics are SB3's
own, 64x64 ReLU. Hyperparameters as configs/qsac_actor.toml at the campaign's batch 32:
gamma 0.99, fixed alpha 0.2, lr 3e-4, polyak 0.995 (tau 0.005), 1000 warm-up steps, one update
per step. The Rust arm runs `qsac train --config configs/qsac_actor.toml --batch-size 32` with
the same seeds, and its log is cut at the same number of env steps.

What is the same: the env (the Rust ArmEnv), the tanh-squashed Gaussian with log-std clamped
to [-20, 2], uniform random actions for the 1000 warm-up steps, one update per step after
them. Differences that are SB3's: torch's default initialisation of its heads and critics,
its own replay sampling and seeding (the same seed is not the same run), Python's overhead
per step (the wall times). Differences that are ours: the Rust quantum layer has trainable
input scaling (24 more parameters) that Circuit.reuploading does not, and starts its angles
from the Rust initialiser, not torch's uniform [-pi, pi).

Needs: pip install ./python stable-baselines3; the CLI built (cargo build --release --bin qsac)
Run:   python python/examples/sb3_quantum_actor.py [--steps 20000] [--seeds 0 1 2]
"""

import argparse
import csv
import os
import pathlib
import subprocess
import tempfile
import time

import gymnasium as gym
import numpy as np
import qsac
import torch
from qsac.envs import ENV_ID
from qsac.torch import QuantumLayer
from stable_baselines3 import SAC
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.sac.policies import Actor, SACPolicy

ROOT = pathlib.Path(__file__).resolve().parents[2]


class QuantumExtractor(BaseFeaturesExtractor):
    """The actor's body: the observation through the re-uploading circuit, <Z_q> out."""

    def __init__(self, observation_space, qubits: int = 6, layers: int = 4):
        super().__init__(observation_space, features_dim=qubits)
        if observation_space.shape != (qubits,):
            raise ValueError(f"the circuit reads {qubits} inputs, the env gives {observation_space.shape}")
        self.quantum = QuantumLayer(qsac.Circuit.reuploading(qubits, layers))

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        """``<Z_q>`` of each observation, ``(batch, qubits)``."""
        return self.quantum(observations)


class QuantumActorPolicy(SACPolicy):
    """SB3's SAC policy with a quantum actor body and SB3's own (classical) critics."""

    def make_actor(self, features_extractor=None) -> Actor:
        """The actor on a :class:`QuantumExtractor` of its own (the critics keep theirs)."""
        extractor = QuantumExtractor(self.observation_space)
        kwargs = self._update_features_extractor(self.actor_kwargs, extractor)
        return Actor(**kwargs).to(self.device)


class Outcomes(gym.Wrapper):
    """Records whether each episode ended on the target (terminated) or at the step limit."""

    def __init__(self, env):
        super().__init__(env)
        self.reached = []

    def step(self, action):
        """The wrapped step, noting how a finished episode ended."""
        obs, r, terminated, truncated, info = self.env.step(action)
        if terminated or truncated:
            self.reached.append(bool(terminated))
        return obs, r, terminated, truncated, info


def budget_stats(returns, lengths, reached, seconds):
    """The table's columns for episodes within the budget."""
    last = slice(max(0, len(returns) - 100), len(returns))
    return {
        "episodes": len(returns),
        "mean return (last 100)": float(np.mean(returns[last])) if returns else float("nan"),
        "failed (last 100)": int(len(returns[last]) - sum(reached[last])),
        "failed (all)": int(len(returns) - sum(reached)),
        "wall s": seconds,
    }


def run_sb3(seed: int, steps: int):
    outcomes = Outcomes(gym.make(ENV_ID))
    env = Monitor(outcomes)
    model = SAC(
        QuantumActorPolicy,
        env,
        learning_rate=3e-4,
        buffer_size=1_000_000,
        learning_starts=1000,
        batch_size=32,
        tau=0.005,
        gamma=0.99,
        ent_coef=0.2,
        train_freq=1,
        gradient_steps=1,
        policy_kwargs=dict(net_arch=dict(pi=[], qf=[64, 64])),
        seed=seed,
        verbose=0,
    )
    t = time.perf_counter()
    model.learn(total_timesteps=steps)
    seconds = time.perf_counter() - t
    returns = list(env.get_episode_rewards())
    lengths = list(env.get_episode_lengths())
    reached = outcomes.reached[: len(returns)]
    n_params = sum(p.numel() for p in model.actor.parameters())
    return budget_stats(returns, lengths, reached, seconds), n_params


def run_rust(seed: int, steps: int, qsac_bin: str):
    out = pathlib.Path(tempfile.mkdtemp(prefix=f"qsac-arm-{seed}-")) / "run"
    base = [qsac_bin, "train", "--quiet"]
    episodes = max(10, steps // 60)
    cmd = base + ["--config", str(ROOT / "configs" / "qsac_actor.toml"), "--batch-size", "32",
                  "--seed", str(seed), "--episodes", str(episodes), "--out", str(out),
                  "--benchmark-episodes", "2"]  # fmt: skip
    while True:
        subprocess.run(cmd, check=True, capture_output=True, cwd=ROOT)
        with open(out / "log.csv") as f:
            log = list(csv.DictReader(f))
        if sum(int(r["steps"]) for r in log) >= steps:
            break
        # Bit-identical continuation until the log covers the budget.
        episodes += max(10, episodes // 2)
        cmd = base + ["--resume", str(out), "--episodes", str(episodes)]
    within, total = [], 0
    for r in log:
        total += int(r["steps"])
        if total > steps:
            break
        within.append(r)
    returns = [float(r["return"]) for r in within]
    lengths = [int(r["steps"]) for r in within]
    reached = [r["reached"] == "1" for r in within]
    seconds = float(within[-1]["wall_s"]) if within else 0.0
    return budget_stats(returns, lengths, reached, seconds)


def main():
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--steps", type=int, default=20_000, help="env steps per run (default 20000)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--qsac", default=os.environ.get("QSAC_BIN", str(ROOT / "target/release/qsac")))
    a = ap.parse_args()
    if a.steps < 1001:
        ap.error("--steps must exceed the 1000 warm-up steps")
    if not pathlib.Path(a.qsac).is_file():
        ap.error(f"no qsac CLI at {a.qsac} (cargo build --release --bin qsac, or --qsac PATH)")
    torch.set_num_threads(1)  # as the Rust cells: one thread per run
    rows = []
    for seed in a.seeds:
        sb3, n_params = run_sb3(seed, a.steps)
        rows.append(("SB3 SAC + QuantumLayer actor", seed, sb3))
        rows.append(("qsac qsac_actor (Rust)", seed, run_rust(seed, a.steps, a.qsac)))
        print(f"seed {seed} done (SB3 actor: {n_params} parameters)", flush=True)
    cols = list(rows[0][2])
    print(f"\n{a.steps} env steps per run, batch 32\n")
    print("| run | seed | " + " | ".join(cols) + " |")
    print("| --- | ---: | " + " | ".join("---:" for _ in cols) + " |")
    for name, seed, r in rows:
        cells = [f"{r[c]:.2f}" if isinstance(r[c], float) else str(r[c]) for c in cols]
        print(f"| {name} | {seed} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
