"""Reference SAC updates in PyTorch (float64) for tests/it/sac.rs.

Two consecutive SAC updates (Algorithm 1 of the paper, in CleanRL / Stable-Baselines3 form) on
a tiny problem with given initial weights, batch and noise, for fixed alpha and for automatic
entropy tuning; writes the parameters after each update to testdata/sac_update_torch.json.

Needs: torch (CPU), numpy.   Run: python3 scripts/sac_torch_reference.py

Conventions mirrored from qsac (the things a reimplementation must agree on, not its code):
- Dense weights are stored `in x out` (y = x W + b) in the JSON.
- actor output = [mean (A), log_std (A)], log_std clamped to [-20, 2];
  u = mean + exp(log_std) * noise, a = scale * tanh(u) + bias;
  log pi = Normal(mean, std).log_prob(u).sum - sum log(scale (1 - tanh(u)^2)), the last term
  evaluated as log scale + 2 (log 2 - u - softplus(-2u)) (same value, no cancellation).
- critic input = concat(s, a); y = r + gamma (1 - terminated) (min Q_targ(s', a') - alpha log pi').
- critic loss = mse(Q1, y) + mse(Q2, y); actor loss = mean(alpha log pi - min Q(s, a~)) with the
  critics already updated; alpha loss = -(log_alpha * (log pi + target_entropy)).mean(), log pi
  from the actor step; alpha is the value at the start of the step everywhere.
- polyak: targ.mul_(1 - tau); targ.add_(tau * online), tau = 1 - rho.
"""
import json
import math
import os

import numpy as np
import torch

torch.set_default_dtype(torch.float64)
OBS, ACT, B = 3, 2, 5
LOW = [-2.0, -1.0]
HIGH = [2.0, 3.0]


def dense_stack(rng, sizes, scale=0.6):
    return [
        (
            torch.tensor(rng.uniform(-scale, scale, (i, o)), requires_grad=True),
            torch.tensor(rng.uniform(-scale, scale, (1, o)), requires_grad=True),
        )
        for i, o in zip(sizes[:-1], sizes[1:])
    ]


def forward(layers, acts, x):
    for (w, b), act in zip(layers, acts):
        x = x @ w + b
        if act == "relu":
            x = torch.relu(x)
        elif act == "tanh":
            x = torch.tanh(x)
    return x


ACTOR_ACTS = ["tanh", "identity"]
CRITIC_ACTS = ["relu", "identity"]
scale = torch.tensor([(h - l) / 2 for l, h in zip(LOW, HIGH)])
bias = torch.tensor([(h + l) / 2 for l, h in zip(LOW, HIGH)])


def sample(actor, s, noise):
    out = forward(actor, ACTOR_ACTS, s)
    mean, log_std = out[:, :ACT], out[:, ACT:]
    log_std = torch.clamp(log_std, -20.0, 2.0)
    std = torch.exp(log_std)
    u = mean + std * noise
    normal = torch.distributions.Normal(mean, std)
    log_det = torch.log(scale) + 2.0 * (math.log(2.0) - u - torch.nn.functional.softplus(-2.0 * u))
    logp = (normal.log_prob(u) - log_det).sum(dim=1, keepdim=True)
    return scale * torch.tanh(u) + bias, logp


def q(critic, s, a):
    return forward(critic, CRITIC_ACTS, torch.cat([s, a], dim=1))


def params(layers):
    return [p for wb in layers for p in wb]


def dump(layers):
    return [{"w": w.detach().tolist(), "b": b.detach().tolist()} for w, b in layers]


def case(name, auto_alpha, seed):
    rng = np.random.default_rng(seed)
    actor = dense_stack(rng, [OBS, 4, 2 * ACT])
    with torch.no_grad():
        actor[-1][1][0, ACT] = 2.5  # the first log-std starts above the clamp
    critics = [dense_stack(rng, [OBS + ACT, 6, 1]) for _ in range(2)]
    targets = []
    for c in critics:
        targets.append(
            [
                (
                    (w.detach() + torch.tensor(rng.uniform(-0.05, 0.05, w.shape))),
                    (b.detach() + torch.tensor(rng.uniform(-0.05, 0.05, b.shape))),
                )
                for w, b in c
            ]
        )
    cfg = {"gamma": 0.99, "alpha": 0.2, "lr": 0.01, "rho": 0.9}
    batch = {
        "obs": rng.uniform(-1, 1, (B, OBS)).tolist(),
        "act": rng.uniform(-1, 1, (B, ACT)).tolist(),
        "rew": rng.uniform(-2, 1, (B, 1)).tolist(),
        "next_obs": rng.uniform(-1, 1, (B, OBS)).tolist(),
        "terminated": [[0.0], [1.0], [0.0], [0.0], [1.0]],
    }
    t = {k: torch.tensor(v) for k, v in batch.items()}
    initial = {"actor": dump(actor), "critics": [dump(c) for c in critics], "targets": [dump(c) for c in targets]}
    log_alpha = torch.tensor(math.log(cfg["alpha"]), requires_grad=True)
    target_entropy = -float(ACT)
    opt_q = torch.optim.Adam(params(critics[0]) + params(critics[1]), lr=cfg["lr"])
    opt_pi = torch.optim.Adam(params(actor), lr=cfg["lr"])
    opt_a = torch.optim.Adam([log_alpha], lr=cfg["lr"])
    steps = []
    for _ in range(2):
        noise_next = torch.tensor(rng.standard_normal((B, ACT)))
        noise_cur = torch.tensor(rng.standard_normal((B, ACT)))
        alpha = log_alpha.detach().exp() if auto_alpha else torch.tensor(cfg["alpha"])
        with torch.no_grad():
            a2, logp2 = sample(actor, t["next_obs"], noise_next)
            qt = torch.minimum(q(targets[0], t["next_obs"], a2), q(targets[1], t["next_obs"], a2))
            y = t["rew"] + cfg["gamma"] * (1 - t["terminated"]) * (qt - alpha * logp2)
        l1 = ((q(critics[0], t["obs"], t["act"]) - y) ** 2).mean()
        l2 = ((q(critics[1], t["obs"], t["act"]) - y) ** 2).mean()
        opt_q.zero_grad()
        (l1 + l2).backward()
        opt_q.step()
        a, logp = sample(actor, t["obs"], noise_cur)
        qa = torch.minimum(q(critics[0], t["obs"], a), q(critics[1], t["obs"], a))
        actor_loss = (alpha * logp - qa).mean()
        opt_pi.zero_grad()
        actor_loss.backward()
        opt_pi.step()
        if auto_alpha:
            alpha_loss = -(log_alpha * (logp.detach() + target_entropy)).mean()
            opt_a.zero_grad()
            alpha_loss.backward()
            opt_a.step()
        tau = 1.0 - cfg["rho"]
        with torch.no_grad():
            for tl, cl in zip(targets, critics):
                for (tw, tb), (cw, cb) in zip(tl, cl):
                    for tp, cp in ((tw, cw), (tb, cb)):
                        tp.mul_(1.0 - tau)
                        tp.add_(tau * cp)
        steps.append(
            {
                "noise_next": noise_next.tolist(),
                "noise_current": noise_cur.tolist(),
                "critic_loss": float((l1 + l2).item() / 2),
                "actor_loss": float(actor_loss.item()),
                "actor": dump(actor),
                "critics": [dump(c) for c in critics],
                "targets": [dump(c) for c in targets],
                "log_alpha": float(log_alpha.item()),
            }
        )
    return {
        "name": name,
        "auto_alpha": auto_alpha,
        "config": cfg,
        "low": LOW,
        "high": HIGH,
        "actor_activations": ACTOR_ACTS,
        "critic_activations": CRITIC_ACTS,
        "initial": initial,
        "batch": batch,
        "steps": steps,
    }


def main():
    out = {
        "generator": "scripts/sac_torch_reference.py",
        "torch": torch.__version__,
        "cases": [case("fixed_alpha", False, 1), case("auto_alpha", True, 2)],
    }
    path = os.path.join(os.path.dirname(__file__), "..", "testdata", "sac_update_torch.json")
    with open(path, "w") as f:
        json.dump(out, f, indent=1)
    print("wrote", os.path.normpath(path))


if __name__ == "__main__":
    main()
