"""Exploration methods as components of the training loop: one module and one schema per method.

``exploration=<name>`` selects one of :data:`EXPLORATIONS`; a new method is a module with an
:class:`ExplorationMethod` subclass decorated with :func:`register` (imported here) and its config
dataclass, which becomes the ``exploration/<name>`` schema.
"""

from vacerl_rl.exploration.base import ExplorationConfig, ExplorationMethod, Round, RunContext, ScheduleConfig
from vacerl_rl.exploration.registry import EXPLORATIONS, make_exploration, register

# the methods register themselves on import
from vacerl_rl.exploration.none import NoExploration, NoExplorationConfig  # noqa: E402  isort: skip
from vacerl_rl.exploration.count import CountConfig, CountExploration  # noqa: E402  isort: skip
from vacerl_rl.exploration.rnd import RNDConfig, RNDExploration  # noqa: E402  isort: skip
from vacerl_rl.exploration.attention import AttentionConfig, AttentionExploration  # noqa: E402  isort: skip
from vacerl_rl.exploration.cai import CAIConfig, CAIExploration  # noqa: E402  isort: skip
from vacerl_rl.exploration.vacerl import VACERLConfig, VACERLExploration  # noqa: E402  isort: skip

__all__ = [
    "EXPLORATIONS",
    "AttentionConfig",
    "AttentionExploration",
    "CAIConfig",
    "CAIExploration",
    "CountConfig",
    "CountExploration",
    "ExplorationConfig",
    "ExplorationMethod",
    "NoExploration",
    "NoExplorationConfig",
    "RNDConfig",
    "RNDExploration",
    "Round",
    "RunContext",
    "ScheduleConfig",
    "VACERLConfig",
    "VACERLExploration",
    "make_exploration",
    "register",
]
