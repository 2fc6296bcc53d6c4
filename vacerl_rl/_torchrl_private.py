"""The private torchrl (and torch) attributes the project relies on, in one place (private).

Exact resume needs three things torchrl keeps private: the tensordict a ``Collector`` carries from
one batch to the next (the envs' current step), the gym env behind a ``GymWrapper``, and whether a
lazy storage's saved state holds data (an empty one cannot be loaded). The Ray backend needs the
time torchrl's Ray weight sync waits for a remote collector to join (a fixed 60 s, too short on a
loaded machine), and a per-episode transform the mask of the envs a partial reset resets.
``algo.compile`` asks torch's inductor whether it finds its C++ compiler.
``tests/test_torchrl_private.py`` fails loudly when an upgrade renames them.
"""

from __future__ import annotations

from datetime import timedelta

import torch
from tensordict import TensorDictBase
from torchrl.collectors import Collector
from torchrl.envs import EnvBase
from torchrl.envs.transforms.utils import _get_reset

__all__ = ["collector_carrier", "set_collector_carrier", "gym_env", "set_gym_env", "ray_weight_sync_timeout",
           "set_ray_weight_sync_timeout", "reset_mask", "buffer_state_holds_data", "have_cpp_compiler"]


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


def reset_mask(tensordict: TensorDictBase) -> torch.Tensor:
    """The envs a (partial) reset resets, from the ``"_reset"`` entry torchrl passes a transform's ``_reset``."""
    return _get_reset("_reset", tensordict)


def buffer_state_holds_data(state: dict) -> bool:
    """Whether a replay buffer's ``state_dict()`` holds stored data (a lazy storage that was never
    written has no shape, and loading it fails)."""
    return bool(state["_storage"].get("initialized", False))


def have_cpp_compiler() -> bool:
    """Whether ``torch.compile``'s CPU backend (inductor) finds its C++ compiler (``CXX``, else ``g++``)."""
    from torch._inductor.cpp_builder import get_cpp_compiler
    from torch._inductor.exc import InvalidCxxCompiler

    try:
        get_cpp_compiler()
    except InvalidCxxCompiler:
        return False
    return True
