"""Reference trajectories of torch.optim.Adam and torch.optim.SGD in float64.

Writes autodiff/testdata/optim_torch.json, read by the tests in autodiff/src/optim/mod.rs (the
Rust tests never need Python). Needs: torch, numpy (pip install torch numpy).

Run from the repository root:
    python3 scripts/optim_torch_vectors.py

Two kinds of case:
  * "fixed": the gradient of every step is given (seeded normal noise); tests the update rule.
  * "quadratic": the gradient comes from L = 0.5 * sum((p - target)^2) over all parameters,
    computed by torch autograd here and by the qsac tape in the test.
"""

import json
import pathlib

import numpy as np
import torch

torch.set_default_dtype(torch.float64)
SHAPES = [(3, 4), (1, 4), (2, 1)]
STEPS = 40


def tensor_json(t):
    t = t.detach().reshape(t.shape[0], -1)
    return {"rows": t.shape[0], "cols": t.shape[1], "data": t.flatten().tolist()}


def make_opt(kind, params, cfg):
    if kind == "adam":
        return torch.optim.Adam(
            params,
            lr=cfg["lr"],
            betas=(cfg["beta1"], cfg["beta2"]),
            eps=cfg["eps"],
            weight_decay=cfg["weight_decay"],
            foreach=False,
        )
    return torch.optim.SGD(
        params,
        lr=cfg["lr"],
        momentum=cfg["momentum"],
        weight_decay=cfg["weight_decay"],
        foreach=False,
    )


def run_case(name, kind, cfg, mode, seed):
    rng = np.random.default_rng(seed)
    params = [torch.tensor(rng.uniform(-1, 1, s), requires_grad=True) for s in SHAPES]
    targets = [torch.tensor(rng.uniform(-2, 2, s)) for s in SHAPES]
    case = {
        "name": name,
        "optimizer": kind,
        "config": cfg,
        "mode": mode,
        "params0": [tensor_json(p) for p in params],
        "targets": [tensor_json(t) for t in targets],
        "grads": [],
        "trajectory": [],
    }
    opt = make_opt(kind, params, cfg)
    for _ in range(STEPS):
        opt.zero_grad()
        if mode == "fixed":
            grads = [torch.tensor(rng.normal(0, 1, s)) for s in SHAPES]
            for p, g in zip(params, grads):
                p.grad = g.clone()
            case["grads"].append([tensor_json(g) for g in grads])
        else:
            loss = sum(0.5 * ((p - t) ** 2).sum() for p, t in zip(params, targets))
            loss.backward()
        opt.step()
        case["trajectory"].append([tensor_json(p) for p in params])
    return case


def main():
    adam_default = {"lr": 1e-3, "beta1": 0.9, "beta2": 0.999, "eps": 1e-8, "weight_decay": 0.0}
    adam_custom = {"lr": 0.05, "beta1": 0.8, "beta2": 0.99, "eps": 1e-6, "weight_decay": 0.01}
    sgd_mom = {"lr": 0.05, "momentum": 0.9, "weight_decay": 0.001}
    cases = [
        run_case("adam_default_fixed", "adam", adam_default, "fixed", 1),
        run_case("adam_custom_fixed", "adam", adam_custom, "fixed", 2),
        run_case("adam_custom_quadratic", "adam", adam_custom, "quadratic", 3),
        run_case("sgd_momentum_quadratic", "sgd", sgd_mom, "quadratic", 4),
    ]
    out = pathlib.Path(__file__).resolve().parent.parent / "autodiff/testdata/optim_torch.json"
    out.write_text(json.dumps({"torch": torch.__version__, "cases": cases}, indent=None))
    print(f"wrote {out} ({len(cases)} cases, torch {torch.__version__})")


if __name__ == "__main__":
    main()
