"""Tasks of the paper as TorchRL envs."""

from vacerl_rl.envs.minigrid_layouts import BlockedRoomsEnv, KeyCorridorUnitRewardEnv
from vacerl_rl.envs.registry import MINIGRID_ACTIONS, TASKS, TaskSpec, make_env, make_gym_env
from vacerl_rl.envs.wrappers import NoisyTVWrapper

__all__ = [
    "BlockedRoomsEnv",
    "KeyCorridorUnitRewardEnv",
    "MINIGRID_ACTIONS",
    "NoisyTVWrapper",
    "TASKS",
    "TaskSpec",
    "make_env",
    "make_gym_env",
]
