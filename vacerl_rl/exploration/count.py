"""``exploration=count``: the SimHash count-based bonus ``alpha / sqrt(n(phi(o, a)))`` (Tang et al. 2017)."""

from __future__ import annotations

from dataclasses import dataclass

from torchrl.envs.transforms import Compose

from vacerl_rl._checks import check
from vacerl_rl.exploration.base import ExplorationConfig, ExplorationMethod, RunContext
from vacerl_rl.exploration.registry import register
from vacerl_rl.transforms import AddIntrinsicReward, SimHashCountTransform

__all__ = ["CountConfig", "CountExploration"]


@dataclass
class CountConfig(ExplorationConfig):
    """Attributes:
        alpha: bonus scale (0.001 in the paper).
        simhash_k: bits of the SimHash code (256 in the paper).
    """

    name: str = "count"
    alpha: float = 0.001
    simhash_k: int = 256

    def __post_init__(self) -> None:
        check("exploration.alpha", self.alpha, self.alpha >= 0, "a number >= 0")
        check("exploration.simhash_k", self.simhash_k, int(self.simhash_k) >= 1, "an integer >= 1")


@register
class CountExploration(ExplorationMethod):
    """A :class:`~vacerl_rl.transforms.SimHashCountTransform` on every step; its counts are its state."""

    name = "count"
    provides = frozenset({"reward"})
    config_class = CountConfig

    def __init__(self, cfg: CountConfig, ctx: RunContext) -> None:
        super().__init__(cfg, ctx)
        self.bonus = SimHashCountTransform(k=cfg.simhash_k, alpha=cfg.alpha, n_actions=ctx.n_actions, seed=ctx.seed)
        self.transform = Compose(self.bonus, AddIntrinsicReward())
