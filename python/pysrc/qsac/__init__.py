"""qsac from Python: the robotic arm of the paper as a Gymnasium environment, the
deterministic inverse-kinematics benchmark, and the statevector simulator with its gradients
on numpy arrays. The Rust library does the work (``qsac._native``); this package adds the
Gymnasium classes (:mod:`qsac.envs`), a circuit builder for custom ansatzes
(:class:`CircuitBuilder`) and a torch layer (:mod:`qsac.torch`, imported on demand:
``import qsac`` does not need torch).

Importing ``qsac`` registers the environment ``qsac/RoboticArm-v0`` with Gymnasium.
"""

from qsac import envs
from qsac.builder import CircuitBuilder
from qsac._native import (
    DEFAULT_C1,
    DEFAULT_C2,
    Circuit,
    CircuitStates,
    IkPolicy,
    __version__,
    episode_seed,
)
from qsac._native import ik_benchmark as _ik_benchmark

__all__ = [
    "DEFAULT_C1",
    "DEFAULT_C2",
    "Circuit",
    "CircuitBuilder",
    "CircuitStates",
    "IkPolicy",
    "__version__",
    "envs",
    "episode_seed",
    "ik_benchmark",
]


def ik_benchmark(
    episodes, seed=0, *, c1=DEFAULT_C1, c2=DEFAULT_C2, episodes_detail=False, **config
):
    """The paper's deterministic inverse-kinematics benchmark, run in Rust on all cores.

    Returns the same object ``qsac benchmark --episodes N --seed S --json`` prints:
    ``{"steps": {...}, "return": {...}, "failed": n}``, each statistic a dict with ``count,
    mean, std, min, p25, p50, p75, max`` (pandas' ``describe``). Episode ``i`` starts from
    ``reset(seed=episode_seed(seed, i))``. ``episodes_detail=True`` adds ``"episodes"``, a list
    of ``{"target", "steps", "return", "solved"}``. Keyword ``config`` entries override the
    arm's config (the paper's table 1), as for :class:`qsac.envs.RoboticArmEnv`.
    """
    return _ik_benchmark(
        episodes,
        seed,
        c1,
        c2,
        envs.config_json(config),
        episodes_detail,
    )
