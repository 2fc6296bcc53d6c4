"""The private torchrl attributes the project relies on, in one place (private).

Exact resume needs two things torchrl keeps private: the tensordict a ``Collector`` carries from one
batch to the next (the envs' current step), and the gym env behind a ``GymWrapper``. The Ray
backend needs a third: the time torchrl's Ray weight sync waits for a remote collector to join
(a fixed 60 s, too short on a loaded machine). ``tests/test_torchrl_private.py`` fails loudly when
an upgrade renames them.
"""

from __future__ import annotations

from datetime import timedelta

from tensordict import TensorDictBase
from torchrl.collectors import Collector
from torchrl.envs import EnvBase

__all__ = ["collector_carrier", "set_collector_carrier", "gym_env", "set_gym_env", "ray_weight_sync_timeout",
           "set_ray_weight_sync_timeout"]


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


def ray_weight_sync_timeout() -> timedelta:
    """How long torchrl's Ray weight sync (in this process) waits for a remote collector to join."""
    from torchrl.weight_update import _ray

    return _ray._DIST_TIMEOUT


def set_ray_weight_sync_timeout(seconds: float) -> None:
    """Sets that wait, for the weight-sync schemes this process builds afterwards."""
    from torchrl.weight_update import _ray

    _ray._DIST_TIMEOUT = timedelta(seconds=seconds)
