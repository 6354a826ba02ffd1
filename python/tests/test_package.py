"""The package itself: what `import qsac` brings in (and what it must not), registration."""

import subprocess
import sys

import gymnasium as gym
import qsac


def test_import_qsac_needs_no_torch():
    code = (
        "import sys, qsac, qsac.envs; "
        "assert 'torch' not in sys.modules, 'import qsac pulled in torch'; "
        "assert 'qsac/RoboticArm-v0' in __import__('gymnasium').registry"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_public_names():
    for name in [
        "Circuit",
        "IkPolicy",
        "ik_benchmark",
        "episode_seed",
        "envs",
        "DEFAULT_C1",
        "DEFAULT_C2",
    ]:
        assert hasattr(qsac, name), name
    assert qsac.__version__.count(".") == 2
    assert (qsac.DEFAULT_C1, qsac.DEFAULT_C2) == (1.0, 4.0)
    assert qsac.envs.ENV_ID in gym.registry
    assert gym.spec(qsac.envs.ENV_ID).vector_entry_point is not None
    assert repr(qsac.IkPolicy()) == "IkPolicy(c1=1, c2=4)"
