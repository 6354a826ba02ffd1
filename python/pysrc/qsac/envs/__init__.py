"""Gymnasium environments of qsac, registered on import:

- ``qsac/RoboticArm-v0``: :class:`RoboticArmEnv` (``gymnasium.make``), and through its vector
  entry point :class:`RoboticArmVectorEnv` (``gymnasium.make_vec``, one Rust call per step).
"""

import gymnasium

from qsac.envs.arm import RoboticArmEnv, RoboticArmVectorEnv, config_json

__all__ = ["ENV_ID", "RoboticArmEnv", "RoboticArmVectorEnv", "config_json"]

ENV_ID = "qsac/RoboticArm-v0"

if ENV_ID not in gymnasium.registry:
    # No max_episode_steps: the arm truncates itself after its config's `max_steps`.
    gymnasium.register(
        id=ENV_ID,
        entry_point="qsac.envs.arm:RoboticArmEnv",
        vector_entry_point="qsac.envs.arm:RoboticArmVectorEnv",
    )
