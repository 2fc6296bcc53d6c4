"""``exploration=attention``: the ATTENTION baseline, ``alpha * a_s(o, a) / sqrt(n)`` from Phase 1's dictionary
(``count_term=false``: ``alpha * a_s(o, a)``, the paper's ablation of Phase 2)."""

from __future__ import annotations

from dataclasses import dataclass, replace

from torchrl.envs.transforms import Compose

from vacerl_rl._checks import check
from vacerl_rl.exploration._discovery import DiscoveryMethod
from vacerl_rl.exploration.base import ExplorationConfig, Round, RunContext
from vacerl_rl.exploration.registry import register
from vacerl_rl.transforms import AddIntrinsicReward, AttentionRewardTransform

__all__ = ["AttentionConfig", "AttentionExploration"]


@dataclass
class AttentionConfig(ExplorationConfig):
    """Attributes:
        alpha: bonus scale (0.001 in the paper).
        count_term: divide by ``sqrt(n)`` as the paper's ATTENTION baseline does ("for fairness",
            Eq. 6's count); ``false``: ``alpha * a_s(o, a)`` alone, the paper's ablation of Phase 2
            (``experiment=ablation/mg2_attention_only``).
    """

    name: str = "attention"
    alpha: float = 0.001
    count_term: bool = True

    def __post_init__(self) -> None:
        check("exploration.alpha", self.alpha, self.alpha >= 0, "a number >= 0")


@register
class AttentionExploration(DiscoveryMethod):
    """Rounds as VACERL's (the ``causal`` stage on the success buffer); the bonus reads the round's
    attention dictionary, not its graph's edges. The bonus is the attention itself, so the stage's
    Transformer trains every one of ``causal.tf_epochs`` epochs (``causal.tf_stop_tol`` is not
    applied; docs/design.md, "Speed")."""

    name = "attention"
    provides = frozenset({"reward"})
    config_class = AttentionConfig

    def __init__(self, cfg: AttentionConfig, ctx: RunContext) -> None:
        super().__init__(cfg, replace(ctx, causal=replace(ctx.causal, tf_stop_tol=None)))
        self.bonus = AttentionRewardTransform(alpha=cfg.alpha, mode=ctx.causal.mode, phi_sim=ctx.causal.phi_sim,
                                              n_actions=ctx.n_actions, count_term=cfg.count_term)
        self.transform = Compose(self.bonus, AddIntrinsicReward())

    def round(self, index: int, frames: int) -> Round:
        result = self.rounds.run(index, frames)
        if result.graph is not None:
            self.bonus.update_graph(result.graph)
        return result
