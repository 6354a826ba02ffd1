#!/usr/bin/env python3
"""A small hybrid torch model (dense -> qsac circuit -> dense) trained end to end: it learns
to imitate the paper's inverse-kinematics policy on the robotic arm, then drives the arm.

Data: observations and (clipped) actions of ``qsac.IkPolicy`` on ``qsac/RoboticArm-v0``.
Model: ``Linear(6, 4) -> tanh * pi -> QuantumLayer(Circuit.reuploading(4, 3)) ->
Linear(4, 2) -> tanh``; the circuit's forward and its adjoint backward run in Rust. Loss: mean
squared error of the actions. Afterwards the cloned policy runs a few episodes against the
benchmark's.

Needs: pip install ./python torch
Run:   python python/examples/torch_hybrid.py [--epochs 30] [--episodes 40]
"""

import argparse
import math
import time

import gymnasium as gym
import numpy as np
import qsac
import torch
from qsac.envs import ENV_ID
from qsac.torch import QuantumLayer
from torch import nn


class HybridPolicy(nn.Module):
    def __init__(self, qubits=4, layers=3):
        super().__init__()
        self.encode = nn.Linear(6, qubits)
        self.circuit = QuantumLayer(qsac.Circuit.reuploading(qubits, layers))
        self.head = nn.Linear(qubits, 2)

    def forward(self, obs):
        angles = math.pi * torch.tanh(self.encode(obs))
        return torch.tanh(self.head(self.circuit(angles)))


def collect(episodes, seed):
    """(observations, actions) of the IK policy, actions clipped to the action space."""
    env, policy = gym.make(ENV_ID), qsac.IkPolicy()
    obs_l, act_l = [], []
    for i in range(episodes):
        obs, _ = env.reset(seed=qsac.episode_seed(seed, i))
        done = False
        while not done:
            a = np.clip(policy.act(obs), -1, 1)
            obs_l.append(obs)
            act_l.append(a)
            obs, _, te, tr, _ = env.step(a)
            done = te or tr
    return torch.as_tensor(np.array(obs_l)), torch.as_tensor(np.array(act_l))


def run_policy(model, episodes, seed):
    env = gym.make(ENV_ID)
    returns = []
    for i in range(episodes):
        obs, _ = env.reset(seed=qsac.episode_seed(seed, i))
        ret, done = 0.0, False
        while not done:
            with torch.no_grad():
                a = model(torch.as_tensor(obs)[None])[0].numpy()
            obs, r, te, tr, _ = env.step(a)
            ret, done = ret + r, te or tr
        returns.append(ret)
    return float(np.mean(returns))


def main():
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--episodes", type=int, default=40, help="IK episodes of training data")
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    torch.manual_seed(a.seed)
    x, y = collect(a.episodes, a.seed)
    print(f"{len(x)} (observation, action) pairs from {a.episodes} IK episodes")
    model = HybridPolicy()
    opt = torch.optim.Adam(model.parameters(), lr=0.02)
    t = time.perf_counter()
    for epoch in range(a.epochs):
        perm = torch.randperm(len(x))
        total = 0.0
        for i in range(0, len(x), a.batch):
            idx = perm[i : i + a.batch]
            opt.zero_grad()
            loss = nn.functional.mse_loss(model(x[idx]), y[idx])
            loss.backward()
            opt.step()
            total += loss.item() * len(idx)
        if epoch % 5 == 0 or epoch == a.epochs - 1:
            print(f"epoch {epoch:3d}  mse {total / len(x):.4f}")
    print(f"trained in {time.perf_counter() - t:.1f} s")
    test_seed = a.seed + 1
    ik = qsac.ik_benchmark(20, test_seed)["return"]["mean"]
    print(
        f"mean return on 20 new episodes: hybrid {run_policy(model, 20, test_seed):.2f}, "
        f"IK benchmark {ik:.2f}"
    )


if __name__ == "__main__":
    main()
