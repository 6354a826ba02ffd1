"""The Gymnasium arm: Gymnasium's checker, seeding, equality with the Rust env (through a
Rust-only rollout, through the raw binding, and through the IK benchmark of the CLI), the
episode rules, errors and frames."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
import qsac
from gymnasium.utils.env_checker import check_env
from qsac._native import ArmCore, arm_rollout
from qsac.envs import ENV_ID, RoboticArmEnv


def random_actions(steps, n_links=2, seed=99):
    return np.random.default_rng(seed).uniform(-1, 1, (steps, n_links)).astype(np.float32)


@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
def test_check_env_passes_without_warnings(render_mode):
    env = gym.make(ENV_ID, render_mode=render_mode).unwrapped
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    assert [str(w.message) for w in caught] == []


def test_spaces_are_the_rust_envs():
    env = RoboticArmEnv()
    assert env.observation_space.shape == (6,) and env.observation_space.dtype == np.float32
    # Target and end effector within the reach N L = 1 m, angles in [0, 2 pi].
    np.testing.assert_array_equal(env.observation_space.low, [-1, -1, -1, -1, 0, 0])
    np.testing.assert_array_equal(
        env.observation_space.high, np.float32([1, 1, 1, 1, 2 * np.pi, 2 * np.pi])
    )
    np.testing.assert_array_equal(env.action_space.low, [-1, -1])
    np.testing.assert_array_equal(env.action_space.high, [1, 1])
    assert env.config["max_steps"] == 250 and env.metadata["render_fps"] == 50


def test_reset_seed_is_deterministic_and_none_continues_the_stream():
    a, b = RoboticArmEnv(), RoboticArmEnv()
    first = [a.reset(seed=7)[0]] + [a.reset()[0] for _ in range(3)]
    again = [b.reset(seed=7)[0]] + [b.reset()[0] for _ in range(3)]
    for x, y in zip(first, again):
        np.testing.assert_array_equal(x, y)
    # Reset hangs the arm straight down at rest: end effector (0, -1), angles 0.
    np.testing.assert_array_equal(first[0][2:], [0, -1, 0, 0])
    assert not np.array_equal(first[0], first[1])
    assert not np.array_equal(a.reset(seed=8)[0], first[0])


def test_unseeded_first_reset_draws_a_seed():
    a, b = RoboticArmEnv(), RoboticArmEnv()
    assert not np.array_equal(a.reset()[0], b.reset()[0])


def run_gym(env, seed, actions):
    """Steps `env` through `actions`, resetting (unseeded) when an episode ends; the same
    bookkeeping as `arm_rollout`."""
    obs, _ = env.reset(seed=seed)
    resets, out, rew, term, trunc = [obs], [], [], [], []
    for a in actions:
        o, r, te, tr, _ = env.step(a)
        out.append(o), rew.append(r), term.append(te), trunc.append(tr)
        if te or tr:
            resets.append(env.reset()[0])
    return np.array(out), np.array(rew), np.array(term), np.array(trunc), np.array(resets)


def test_trajectory_equals_the_rust_rollout_bit_for_bit():
    actions = random_actions(800)
    got = run_gym(gym.make(ENV_ID), 5, actions)
    want = arm_rollout(5, actions)
    assert got[2].any() or got[3].any(), "episodes ended and were reset in between"
    for g, w in zip(got, want):
        assert g.dtype == w.dtype or g.dtype == np.float64
        np.testing.assert_array_equal(g, w)


def test_trajectory_through_the_raw_binding_equals_the_gym_env():
    actions = random_actions(300, seed=3)
    env = RoboticArmEnv()
    core = ArmCore(None, 0)
    o_env, _ = env.reset(seed=11)
    np.testing.assert_array_equal(o_env, core.reset(11))
    for a in actions:
        got = env.step(a)
        want = core.step(a)
        np.testing.assert_array_equal(got[0], want[0])
        assert got[1:4] == want[1:4]
        if got[2] or got[3]:
            np.testing.assert_array_equal(env.reset()[0], core.reset(None))


def test_three_links_config_matches_its_rollout():
    actions = random_actions(200, n_links=3, seed=4)
    env = RoboticArmEnv(n_links=3, max_steps=60)
    assert env.observation_space.shape == (7,) and env.action_space.shape == (3,)
    got = run_gym(env, 2, actions)
    want = arm_rollout(2, actions, qsac.envs.config_json({"n_links": 3, "max_steps": 60}))
    for g, w in zip(got, want):
        np.testing.assert_array_equal(g, w)


def test_actions_are_clipped_float64_accepted_bad_actions_raise():
    a, b = RoboticArmEnv(), RoboticArmEnv()
    a.reset(seed=4), b.reset(seed=4)
    sa, sb = a.step(np.array([5.0, -7.0])), b.step(np.float32([1, -1]))
    np.testing.assert_array_equal(sa[0], sb[0])
    assert sa[1] == sb[1]
    with pytest.raises(ValueError, match="action component 0 is NaN"):
        a.step([np.nan, 0.0])
    with pytest.raises(ValueError, match=r"action: expected shape \(2,\), got \(3,\)"):
        a.step([0.0, 0.0, 0.0])
    assert a.steps == 1, "failed steps do not advance the episode"


def test_truncation_after_max_steps_and_no_step_after_the_end():
    env = RoboticArmEnv(max_steps=5)
    obs, _ = env.reset(seed=0)
    d = np.hypot(obs[0] - obs[2], obs[1] - obs[3])
    assert d > env.config["threshold"], "a target out of reach of the resting arm"
    for k in range(1, 6):
        obs, r, te, tr, _ = env.step(np.zeros(2, np.float32))
        # Zero actions hold the arm: the reward stays -d.
        assert not te and tr == (k == 5)
        assert r == pytest.approx(-d, abs=1e-4)
        assert type(te) is bool and type(tr) is bool and type(r) is float
    with pytest.raises(RuntimeError, match="call reset first"):
        env.step(np.zeros(2, np.float32))


def test_config_overrides_and_unknown_keys():
    env = RoboticArmEnv(threshold=0.1, link_length=0.4)
    assert env.config["threshold"] == pytest.approx(0.1)
    assert env.observation_space.high[0] == pytest.approx(0.8)
    with pytest.raises(ValueError, match="treshold"):
        RoboticArmEnv(treshold=0.1)
    with pytest.raises(ValueError, match="link_length"):
        RoboticArmEnv(link_length=-1.0)
    with pytest.raises(ValueError, match="render_mode"):
        RoboticArmEnv(render_mode="human")


def test_rgb_array_frames():
    env = RoboticArmEnv(render_mode="rgb_array", render_width=200, render_height=150)
    env.reset(seed=1)
    f0 = env.render()
    assert f0.shape == (150, 200, 3) and f0.dtype == np.uint8
    assert (f0 < 200).any() and (f0 == 255).any(), "drawn on a white background"
    for _ in range(20):
        env.step(np.float32([1, 1]))
    assert not np.array_equal(env.render(), f0), "the arm moved"
    assert RoboticArmEnv().render() is None


def describe(x):
    """pandas' describe(): sample std, linear-interpolation quantiles."""
    x = np.asarray(x, dtype=np.float64)
    q = np.quantile(x, [0.25, 0.5, 0.75])
    return {
        "count": len(x),
        "mean": x.mean(),
        "std": x.std(ddof=1),
        "min": x.min(),
        "p25": q[0],
        "p50": q[1],
        "p75": q[2],
        "max": x.max(),
    }


def test_ik_benchmark_equals_the_cli(cli):
    for episodes, seed in [(200, 0), (77, 5)]:
        assert qsac.ik_benchmark(episodes, seed) == cli.benchmark(episodes, seed)


def test_python_env_driven_by_the_ik_policy_reproduces_the_cli_benchmark(cli):
    """The paper's benchmark replayed episode by episode through the Gymnasium env."""
    episodes, seed = 64, 3
    policy = qsac.IkPolicy()
    env = gym.make(ENV_ID)
    steps, returns = [], []
    for i in range(episodes):
        obs, _ = env.reset(seed=qsac.episode_seed(seed, i))
        ret, n, done = 0.0, 0, False
        while not done:
            obs, r, te, tr, _ = env.step(policy.act(obs))
            ret += r
            n += 1
            done = te or tr
        steps.append(n), returns.append(ret)
    detail = qsac.ik_benchmark(episodes, seed, episodes_detail=True)["episodes"]
    assert steps == [e["steps"] for e in detail]
    assert returns == [e["return"] for e in detail]
    want = cli.benchmark(episodes, seed)
    for name, values in [("steps", steps), ("return", returns)]:
        for k, v in describe(values).items():
            assert v == pytest.approx(want[name][k], rel=1e-12, abs=1e-12), (name, k)
    assert want["failed"] == 0


def test_ik_benchmark_arguments():
    r = qsac.ik_benchmark(10, 1, episodes_detail=True)
    assert r["steps"]["count"] == 10 and len(r["episodes"]) == 10
    assert r["failed"] == sum(not e["solved"] for e in r["episodes"])
    assert qsac.ik_benchmark(10, 1, c1=0.5) != qsac.ik_benchmark(10, 1)
    with pytest.raises(ValueError, match="episodes must be at least 1"):
        qsac.ik_benchmark(0)
    with pytest.raises(ValueError, match="c2 must be a finite positive number"):
        qsac.ik_benchmark(5, c2=-1.0)
    with pytest.raises(ValueError, match="two links"):
        qsac.ik_benchmark(5, n_links=3)
