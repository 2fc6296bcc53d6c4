"""The private torchrl attributes the project relies on, in one place (private).

Exact resume needs two things torchrl keeps private: the tensordict a ``Collector`` carries from one
batch to the next (the envs' current step), and the gym env behind a ``GymWrapper``.
``tests/test_torchrl_private.py`` fails loudly when an upgrade renames them.
"""

from __future__ import annotations

from tensordict import TensorDictBase
from torchrl.collectors import Collector
from torchrl.envs import EnvBase

__all__ = ["collector_carrier", "set_collector_carrier", "gym_env", "set_gym_env"]


def collector_carrier(collector: Collector) -> TensorDictBase:
    """The tensordict the collector resumes stepping from."""
    return collector._carrier


def set_collector_carrier(collector: Collector, carrier: TensorDictBase) -> None:
    collector._carrier = carrier


def gym_env(env: EnvBase):
    """The gymnasium env (one env or a vector env) behind the ``GymWrapper`` at the base of ``env``."""
    return env.base_env._env


def set_gym_env(env: EnvBase, gym) -> None:
    env.base_env._env = gym
