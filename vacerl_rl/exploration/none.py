"""``exploration=none``: PPO on the environment's reward alone (entropy 0.001 is the only exploration)."""

from __future__ import annotations

from dataclasses import dataclass

from vacerl_rl.exploration.base import ExplorationConfig, ExplorationMethod
from vacerl_rl.exploration.registry import register

__all__ = ["NoExplorationConfig", "NoExploration"]


@dataclass
class NoExplorationConfig(ExplorationConfig):
    """No settings."""

    name: str = "none"


@register
class NoExploration(ExplorationMethod):
    """No bonus, no rounds: every hook of :class:`~vacerl_rl.exploration.base.ExplorationMethod` as it is."""

    name = "none"
    config_class = NoExplorationConfig
