"""Tasks of the paper as TorchRL envs."""

from vacerl_rl.envs.minigrid_layouts import BlockedRoomsEnv, KeyCorridorUnitRewardEnv
from vacerl_rl.envs.registry import (
    ACTION_NAMES,
    MINIGRID_ACTIONS,
    MINIHACK_SYMBOLIC_KEYS,
    TASKS,
    TaskSpec,
    make_env,
    make_gym_env,
    task_action_names,
)
from vacerl_rl.envs.wrappers import NoisyTVWrapper

__all__ = [
    "ACTION_NAMES",
    "BlockedRoomsEnv",
    "KeyCorridorUnitRewardEnv",
    "MINIGRID_ACTIONS",
    "MINIHACK_SYMBOLIC_KEYS",
    "NoisyTVWrapper",
    "TASKS",
    "TaskSpec",
    "make_env",
    "make_gym_env",
    "task_action_names",
]
