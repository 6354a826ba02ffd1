#!/usr/bin/env python3
"""Speed of the Python package against its anchors, for the README's table.

Subcommands (each prints one JSON object; every row has median, min, max and the quartiles of
its repeats):

  env       env steps per second from Python: qsac's vector env (``--num-envs`` arms, random
            actions, serial and on Rust's thread pool), one qsac env, and Gymnasium's Box2D
            envs (LunarLanderContinuous-v3, BipedalWalker-v3) stepped from Python, alone and
            in a SyncVectorEnv of the same size.
  circuits  the re-uploading critic circuit (``--qubits 8 --layers 20 --batch 256``, float32,
            one thread): forward, and forward + adjoint gradient from Python, against the Rust
            CLI's ``qsac bench gradients ... --method adjoint --json`` run interleaved with it.
  tools     the same circuit in the Python simulators of ``benches/compare/circuits_tools.py``
            (tensorcircuit-ng with jax.lax.scan, PennyLane lightning adjoint), with the CLI as
            the anchor in the same window.

Run it with the background load paused (see ``python/bench/paused.sh``) and the package
installed (``pip install ./python``); the CLI from ``cargo build --release --bin qsac``.
"""

import argparse
import json
import os
import platform
import subprocess
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("JAX_PLATFORMS", "cpu")

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def stats(samples):
    s = np.asarray(samples, dtype=np.float64)
    q1, med, q3 = np.percentile(s, [25, 50, 75])
    return {
        "median": float(med),
        "min": float(s.min()),
        "max": float(s.max()),
        "q1": float(q1),
        "q3": float(q3),
        "n": len(s),
    }


def steps_per_second(step_block, steps, repeats):
    """Runs `step_block()` (which takes `steps` env steps) `repeats` times after a warm-up."""
    step_block()
    rates = []
    for _ in range(repeats):
        t = time.perf_counter()
        step_block()
        rates.append(steps / (time.perf_counter() - t))
    return stats(rates)


def bench_env(a):
    import gymnasium as gym
    from qsac.envs import RoboticArmEnv, RoboticArmVectorEnv

    rows = []
    n, t = a.num_envs, a.steps
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (t, n, 2)).astype(np.float32)

    for parallel in (False, True):
        vec = RoboticArmVectorEnv(n, parallel=parallel)
        vec.reset(seed=0)

        def block(vec=vec):
            for act in actions:
                vec.step(act)

        rows.append(
            {
                "name": f"qsac RoboticArmVectorEnv({n}), {'rayon' if parallel else 'serial'}",
                "steps_per_s": steps_per_second(block, t * n, a.repeats),
            }
        )

    from qsac._native import arm_rollout

    flat_actions = actions.reshape(-1, 2)
    rows.append(
        {
            "name": "qsac ArmEnv in Rust alone (arm_rollout, no Python per step)",
            "steps_per_s": steps_per_second(
                lambda: arm_rollout(0, flat_actions), len(flat_actions), a.repeats
            ),
        }
    )

    single = RoboticArmEnv()
    single.reset(seed=0)
    flat = actions.reshape(-1, 2)[: t * 4]

    def single_block():
        for act in flat:
            _, _, te, tr, _ = single.step(act)
            if te or tr:
                single.reset()

    rows.append(
        {
            "name": "qsac RoboticArmEnv (one env)",
            "steps_per_s": steps_per_second(single_block, len(flat), a.repeats),
        }
    )

    for env_id in ("LunarLanderContinuous-v3", "BipedalWalker-v3"):
        try:
            env = gym.make(env_id)
        except Exception as e:  # box2d missing: say so
            rows.append({"name": env_id, "error": str(e)})
            continue
        env.reset(seed=0)
        env.action_space.seed(0)
        acts = [env.action_space.sample() for _ in range(t * 4)]

        def box_block(env=env, acts=acts):
            for act in acts:
                _, _, te, tr, _ = env.step(act)
                if te or tr:
                    env.reset()

        rows.append(
            {
                "name": f"{env_id} (one env, gymnasium.make)",
                "steps_per_s": steps_per_second(box_block, len(acts), a.repeats),
            }
        )
        venv = gym.vector.SyncVectorEnv([lambda env_id=env_id: gym.make(env_id) for _ in range(n)])
        venv.reset(seed=0)
        venv.action_space.seed(0)
        vacts = [venv.action_space.sample() for _ in range(max(t // 4, 10))]

        def sync_block(venv=venv, vacts=vacts):
            for act in vacts:
                venv.step(act)

        rows.append(
            {
                "name": f"{env_id} SyncVectorEnv({n})",
                "steps_per_s": steps_per_second(sync_block, len(vacts) * n, a.repeats),
            }
        )
    return rows


def cli_gradients(exe, n, layers, batch, repeats):
    out = subprocess.run(
        [
            exe,
            "bench",
            "gradients",
            "--qubits",
            str(n),
            "--layers",
            str(layers),
            "--batch",
            str(batch),
            "--method",
            "adjoint",
            "--precision",
            "f32",
            "--repeats",
            str(repeats),
            "--json",
        ],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    r = json.loads(out)
    return r["forward_ms"], r["gradient_ms"]


def time_ms(f, repeats):
    f()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        ts.append((time.perf_counter() - t) * 1e3)
    return float(np.median(ts))


def bench_circuits(a):
    from qsac import Circuit

    n, layers, batch = a.qubits, a.layers, a.batch
    circ = Circuit.reuploading(n, layers)
    # The CLI's inputs: uniform in [-1, 1] (its own generator; the values do not change the cost).
    rng = np.random.default_rng(7)
    p = rng.uniform(-1, 1, circ.n_params).astype(np.float32)
    x = rng.uniform(-1, 1, (batch, n)).astype(np.float32)
    g = rng.uniform(-1, 1, (batch, n)).astype(np.float32)

    def kept():
        _, s = circ.forward(p, x)
        circ.gradient(p, x, g, states=s)

    series = {
        k: []
        for k in (
            "cli_forward",
            "cli_gradient",
            "py_forward",
            "py_gradient",
            "py_forward_then_gradient_from_states",
        )
    }
    for _ in range(a.rounds):  # interleaved, so drift hits both alike
        f, gr = cli_gradients(a.cli, n, layers, batch, a.repeats)
        series["cli_forward"].append(f)
        series["cli_gradient"].append(gr)
        series["py_forward"].append(time_ms(lambda: circ.expectations(p, x), a.repeats))
        series["py_gradient"].append(time_ms(lambda: circ.gradient(p, x, g), a.repeats))
        series["py_forward_then_gradient_from_states"].append(time_ms(kept, a.repeats))
    out = {k: stats(v) for k, v in series.items()}
    med = {k: v["median"] for k, v in out.items()}
    out["ratio_py_gradient_to_cli"] = med["py_gradient"] / med["cli_gradient"]
    out["ratio_py_forward_to_cli"] = med["py_forward"] / med["cli_forward"]
    return out


def bench_tools(a):
    sys.path.insert(0, os.path.join(ROOT, "benches", "compare"))
    import circuits_tools as ct
    from qsac import Circuit

    circ = Circuit.reuploading(a.qubits, a.layers)
    rng = np.random.default_rng(7)
    p = rng.uniform(-1, 1, circ.n_params).astype(np.float32)
    x = rng.uniform(-1, 1, (a.batch, a.qubits)).astype(np.float32)
    g = np.ones((a.batch, a.qubits), np.float32)
    py = []

    rows = []
    anchor = [cli_gradients(a.cli, a.qubits, a.layers, a.batch, a.repeats)]
    py.append(time_ms(lambda: circ.gradient(p, x, g), a.repeats))
    for tool in a.tools.split(","):
        t0 = time.perf_counter()
        try:
            f, gr = ct.run_isolated(tool, "critic", a.batch, "complex64", a.repeats, a.timeout)
        except Exception as e:  # a missing tool or a time-out is reported, not fatal
            rows.append({"tool": tool, "error": str(e)})
            continue
        rows.append(
            {
                "tool": tool,
                "name": ct.TOOLS[tool][0],
                "forward_ms": f,
                "gradient_ms": gr,
                "wall_s": time.perf_counter() - t0,
            }
        )
        anchor.append(cli_gradients(a.cli, a.qubits, a.layers, a.batch, a.repeats))
        py.append(time_ms(lambda: circ.gradient(p, x, g), a.repeats))
    cli = {
        "forward_ms": stats([r[0] for r in anchor]),
        "gradient_ms": stats([r[1] for r in anchor]),
        "python_gradient_ms": stats(py),
    }
    for r in rows:
        if "gradient_ms" in r:
            r["gradient_ratio_to_cli"] = r["gradient_ms"] / cli["gradient_ms"]["median"]
    return {"cli": cli, "tools": rows}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=["env", "circuits", "tools"])
    ap.add_argument("--num-envs", type=int, default=64)
    ap.add_argument("--steps", type=int, default=200, help="vector steps per timed block")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--rounds", type=int, default=5, help="interleaved CLI / Python rounds")
    ap.add_argument("--qubits", type=int, default=8)
    ap.add_argument("--layers", type=int, default=20)
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--cli", default=os.path.join(ROOT, "target", "release", "qsac"))
    ap.add_argument("--tools", default="tc_scan,lightning")
    ap.add_argument("--timeout", type=float, default=200)
    a = ap.parse_args()
    result = {
        "what": a.what,
        "argv": sys.argv[1:],
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "machine": f"{platform.node()}, {os.cpu_count()} cpus, {platform.machine()}",
        "python": platform.python_version(),
    }
    result["results"] = {"env": bench_env, "circuits": bench_circuits, "tools": bench_tools}[
        a.what
    ](a)
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
