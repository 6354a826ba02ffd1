"""The robotic arm as Gymnasium environments: :class:`RoboticArmEnv` (one arm, a
``gymnasium.Env``) and :class:`RoboticArmVectorEnv` (many arms stepped in one Rust call, a
``gymnasium.vector.VectorEnv`` with autoreset).

Both are thin: the physics (rapier2d), observation, reward, termination and truncation are the
Rust ``ArmEnv``'s (``src/rl/env/arm.rs``), so a trajectory here equals the Rust one bit for bit
for the same seed and actions. Observation ``[x_t, y_t, x_e, y_e, theta_1, ..., theta_N]``
(float32), action ``a_i`` in ``[-1, 1]`` (clipped by the env), reward ``-d`` or ``+5`` on
reaching the target (then ``terminated``), ``truncated`` after ``max_steps`` (250) steps.

Seeding follows Gymnasium: ``reset(seed=s)`` reseeds the arm's generator (targets), and
``reset()`` continues its stream, so one seed fixes every later episode. The first reset
without any seed draws one from ``np_random`` (OS entropy).
"""

from __future__ import annotations

import json
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from qsac._native import ArmCore, ArmVectorCore

__all__ = ["RoboticArmEnv", "RoboticArmVectorEnv", "config_json"]

_U64 = 2**64


def config_json(config: dict[str, Any]) -> str | None:
    """The arm config overrides as the JSON text the Rust side parses (None: defaults).
    Field names are ``ArmConfig``'s (``n_links``, ``link_length``, ``max_steps``,
    ``threshold``, ...); an unknown one raises ``ValueError`` naming it."""
    if not config:
        return None
    return json.dumps(config)


def _check_seed(seed: int | None) -> int | None:
    if seed is None:
        return None
    seed = int(seed)
    if not 0 <= seed < _U64:
        raise ValueError(f"seed must be in [0, 2**64), got {seed}")
    return seed


def _spaces(core: ArmCore) -> tuple[spaces.Box, spaces.Box]:
    low, high = core.observation_bounds()
    alow, ahigh = core.action_bounds()
    return (
        spaces.Box(low, high, dtype=np.float32),
        spaces.Box(alow, ahigh, dtype=np.float32),
    )


class RoboticArmEnv(gym.Env):
    """The planar N-link arm of the paper (defaults: its table 1, two links).

    Args:
        render_mode: ``None`` or ``"rgb_array"`` (frames ``(height, width, 3)`` uint8 from
            the Rust renderer: links, joints, target and threshold circle, trail).
        render_width, render_height: frame size in pixels.
        **config: overrides of the arm config (``ArmConfig`` fields).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(
        self,
        render_mode: str | None = None,
        *,
        render_width: int = 480,
        render_height: int = 480,
        **config: Any,
    ):
        """Makes the Rust arm from ``config`` (checked there, errors name the key) and the
        Gymnasium spaces from its bounds; arguments as in the class docstring."""
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, "
                f"got {render_mode!r}"
            )
        self._core = ArmCore(config_json(config), 0)
        self.config: dict[str, Any] = json.loads(self._core.config_json)
        self.observation_space, self.action_space = _spaces(self._core)
        self.render_mode = render_mode
        self.render_size = (int(render_width), int(render_height))
        self.metadata = {**type(self).metadata, "render_fps": self.config["fps"]}
        self._seeded = False

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """A new episode: ``(obs, {})``. ``seed`` seeds the target draw (the Rust env's seed:
        the same seed gives the same episode as ``qsac`` in Rust); ``options`` is unused."""
        super().reset(seed=seed)
        seed = _check_seed(seed)
        if seed is None and not self._seeded:
            seed = int(self.np_random.integers(0, 2**63))
        obs = self._core.reset(seed)
        self._seeded = True
        return obs, {}

    def step(self, action):
        """One step: ``(obs, reward, terminated, truncated, {})``; ``terminated`` when the
        end effector reached the target, ``truncated`` at ``max_steps``."""
        obs, reward, terminated, truncated = self._core.step(action)
        return obs, reward, terminated, truncated, {}

    def render(self):
        """The arm as an ``(height, width, 3)`` uint8 frame (``render_mode="rgb_array"``),
        else None."""
        if self.render_mode == "rgb_array":
            return self._core.render(*self.render_size)
        return None

    @property
    def target(self) -> tuple[float, float]:
        """The current target position."""
        return self._core.target

    @property
    def steps(self) -> int:
        """Steps taken in the current episode."""
        return self._core.steps


class RoboticArmVectorEnv(VectorEnv):
    """``num_envs`` arms stepped together in one Rust call (Gymnasium's vector API).

    ``reset(seed=s)`` seeds arm ``i`` with ``s + i`` (as ``SyncVectorEnv``), or takes a list
    of seeds; ``options={"reset_mask": mask}`` resets only the masked arms. Autoreset:
    ``AutoresetMode.NEXT_STEP`` (default, Gymnasium's), ``SAME_STEP`` (the ending observation
    in ``infos["final_obs"]``) or ``DISABLED``. The trajectories equal those of ``num_envs``
    :class:`RoboticArmEnv` in a ``SyncVectorEnv`` with the same seeds and mode.

    Args:
        num_envs: number of arms.
        autoreset_mode: an ``AutoresetMode`` or its value (``"NextStep"``, ...).
        parallel: step the arms on Rust's thread pool (same results). Off by default: one arm
            step is ~9 us, and on a busy 2-core machine the fork-join did not pay; turn it on
            where cores are idle.
        render_mode, render_width, render_height, **config: as :class:`RoboticArmEnv`.
    """

    metadata = {
        "render_modes": ["rgb_array"],
        "render_fps": 50,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int,
        *,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        parallel: bool = False,
        render_mode: str | None = None,
        render_width: int = 480,
        render_height: int = 480,
        **config: Any,
    ):
        """Makes ``num_envs`` Rust arms from one ``config`` and the batched spaces; arguments
        as in the class docstring."""
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, "
                f"got {render_mode!r}"
            )
        mode = AutoresetMode(autoreset_mode)
        self.num_envs = int(num_envs)
        text = config_json(config)
        probe = ArmCore(text, 0)
        self.config: dict[str, Any] = json.loads(probe.config_json)
        self.single_observation_space, self.single_action_space = _spaces(probe)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._core = ArmVectorCore(self.num_envs, text, mode.value, bool(parallel))
        self.autoreset_mode = mode
        self.render_mode = render_mode
        self.render_size = (int(render_width), int(render_height))
        self.metadata = {
            **type(self).metadata,
            "render_fps": self.config["fps"],
            "autoreset_mode": mode,
        }
        self._seeded = [False] * self.num_envs

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ):
        """Resets every arm (or those of ``options["reset_mask"]``): ``(obs, {})``, obs
        ``(num_envs, 6)``. An int ``seed`` seeds arm ``i`` with ``seed + i``; a list gives
        one seed per arm."""
        super().reset(seed=seed if isinstance(seed, int) else None)
        n = self.num_envs
        if seed is None:
            seeds = [None] * n
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(
                    f"seed: a list of seeds must have num_envs={n} entries, got {len(seeds)}"
                )
        mask = None
        if options is not None and "reset_mask" in options:
            mask = options["reset_mask"]
            if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_ or mask.shape != (n,):
                raise ValueError(
                    f"options['reset_mask'] must be a bool numpy array of shape ({n},)"
                )
            if not mask.any():
                raise ValueError("options['reset_mask'] must reset at least one env")
        seeds = [_check_seed(s) for s in seeds]
        for i in range(n):
            if (mask is None or mask[i]) and seeds[i] is None and not self._seeded[i]:
                seeds[i] = int(self.np_random.integers(0, 2**63))
            if mask is None or mask[i]:
                self._seeded[i] = True
        obs = self._core.reset(seeds, None if mask is None else mask.tolist())
        return obs, {}

    def step(self, actions):
        """Steps every arm with ``actions`` ``(num_envs, 2)``, autoresetting as
        ``autoreset_mode`` says: ``(obs, rewards, terminations, truncations, infos)``."""
        obs, rewards, terminations, truncations, final_obs, final_mask = self._core.step(actions)
        infos: dict[str, Any] = {}
        if self.autoreset_mode == AutoresetMode.SAME_STEP and final_mask.any():
            fo = np.full(self.num_envs, fill_value=None, dtype=object)
            for i in np.flatnonzero(final_mask):
                fo[i] = final_obs[i]
            infos = {
                "final_obs": fo,
                "_final_obs": final_mask,
                "final_info": {},
                "_final_info": final_mask.copy(),
            }
        return obs, rewards, terminations, truncations, infos

    def render(self):
        """The frames of every arm, a tuple (as ``SyncVectorEnv``); None without a render mode."""
        if self.render_mode != "rgb_array":
            return None
        return tuple(self._core.render(i, *self.render_size) for i in range(self.num_envs))
