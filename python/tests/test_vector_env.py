"""The vector env equals N single envs in Gymnasium's SyncVectorEnv (same seeds, same
autoreset mode), step for step; make_vec, masked resets, threads, errors."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from qsac.envs import ENV_ID, RoboticArmEnv, RoboticArmVectorEnv

N = 5
# Short episodes so that autoresets happen often within the test.
CONFIG = {"max_steps": 23}


def pair(mode, **kw):
    vec = RoboticArmVectorEnv(N, autoreset_mode=mode, **CONFIG, **kw)
    ref = SyncVectorEnv([lambda: RoboticArmEnv(**CONFIG) for _ in range(N)], autoreset_mode=mode)
    return vec, ref


def assert_same(got, want):
    for g, w in zip(got[:4], want[:4]):
        assert g.shape == w.shape
        np.testing.assert_array_equal(g, w)


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
@pytest.mark.parametrize("parallel", [False, True])
def test_vector_env_equals_sync_vector_env_of_single_envs(mode, parallel):
    vec, ref = pair(mode, parallel=parallel)
    o1, _ = vec.reset(seed=42)
    o2, _ = ref.reset(seed=42)
    np.testing.assert_array_equal(o1, o2)
    assert o1.dtype == np.float32 and o1.shape == (N, 6)
    rng = np.random.default_rng(0)
    ended = 0
    for t in range(120):
        a = rng.uniform(-1, 1, (N, 2)).astype(np.float32)
        got, want = vec.step(a), ref.step(a)
        assert_same(got, want)
        assert got[1].dtype == np.float64 and got[2].dtype == np.bool_
        ended += int(got[2].sum() + got[3].sum())
        if mode == AutoresetMode.SAME_STEP:
            gi, wi = got[4], want[4]
            assert ("final_obs" in gi) == ("final_obs" in wi)
            if "final_obs" in wi:
                np.testing.assert_array_equal(gi["_final_obs"], wi["_final_obs"])
                for i in np.flatnonzero(wi["_final_obs"]):
                    np.testing.assert_array_equal(gi["final_obs"][i], wi["final_obs"][i])
        if t == 60:
            # Unseeded resets continue every arm's stream in both.
            np.testing.assert_array_equal(vec.reset()[0], ref.reset()[0])
    assert ended >= N, "autoresets were exercised"


def test_list_seeds_and_reset_mask():
    vec, ref = pair(AutoresetMode.NEXT_STEP)
    seeds = [3, 1, 4, 1, 5]
    np.testing.assert_array_equal(vec.reset(seed=seeds)[0], ref.reset(seed=seeds)[0])
    a = np.full((N, 2), 0.5, np.float32)
    assert_same(vec.step(a), ref.step(a))
    mask = np.array([True, False, True, False, False])
    got, _ = vec.reset(options={"reset_mask": mask})
    want, _ = ref.reset(options={"reset_mask": mask})
    np.testing.assert_array_equal(got, want)
    assert_same(vec.step(a), ref.step(a))
    with pytest.raises(ValueError, match="reset_mask"):
        vec.reset(options={"reset_mask": np.zeros(N, bool)})
    with pytest.raises(ValueError, match="num_envs=5"):
        vec.reset(seed=[1, 2])


def test_make_vec_uses_the_vector_entry_point():
    envs = gym.make_vec(ENV_ID, num_envs=3)
    assert isinstance(envs.unwrapped, RoboticArmVectorEnv)
    assert envs.observation_space.shape == (3, 6) and envs.action_space.shape == (3, 2)
    assert envs.single_action_space.shape == (2,)
    assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, _ = envs.reset(seed=0)
    assert obs in envs.observation_space
    obs, *_ = envs.step(envs.action_space.sample())
    assert obs in envs.observation_space
    envs.close()


def test_disabled_autoreset_and_bad_actions():
    vec = RoboticArmVectorEnv(2, autoreset_mode="Disabled", max_steps=2)
    vec.reset(seed=0)
    a = np.zeros((2, 2), np.float32)
    vec.step(a)
    _, _, _, trunc, _ = vec.step(a)
    assert trunc.all()
    with pytest.raises(RuntimeError, match="env 0: step called after its episode ended"):
        vec.step(a)
    vec.reset(options={"reset_mask": np.array([True, True])})
    with pytest.raises(ValueError, match=r"actions\[1, 0\] is NaN"):
        vec.step(np.float32([[0, 0], [np.nan, 0]]))
    with pytest.raises(ValueError, match=r"actions: expected shape \(2, 2\), got \(3, 2\)"):
        vec.step(np.zeros((3, 2), np.float32))
    with pytest.raises(ValueError, match="not a valid AutoresetMode"):
        RoboticArmVectorEnv(2, autoreset_mode="Sometimes")


def test_vector_frames():
    vec = RoboticArmVectorEnv(2, render_mode="rgb_array", render_width=64, render_height=48)
    vec.reset(seed=0)
    frames = vec.render()
    assert len(frames) == 2 and frames[0].shape == (48, 64, 3) and frames[0].dtype == np.uint8
    assert RoboticArmVectorEnv(2).render() is None
