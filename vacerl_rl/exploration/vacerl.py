"""``exploration=vacerl``: the causal intrinsic reward of VACERL (paper Eq. 5-6) from each round's causal tree."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Optional

import torch
from torchrl.envs.transforms import Compose

from vacerl_rl._checks import check, check_choice
from vacerl_rl.exploration._discovery import DiscoveryMethod
from vacerl_rl.exploration.base import ExplorationConfig, Round, RunContext
from vacerl_rl.exploration.registry import register
from vacerl_rl.transforms import AddIntrinsicReward, CausalRewardTransform, CausalSubgoalSampler, SimHashCountTransform

__all__ = ["VACERLConfig", "VACERLExploration", "PRE_TREE", "PRE_TREE_KEY"]

#: how VACERL explores while no tree pays: ``count_idle`` (the default: the Count baseline's SimHash bonus
#: over every step in every round whose tree pays nothing, before the first paying tree and after it),
#: ``count`` (that bonus until the first paying tree, handed over to the causal reward for good) or
#: ``none`` (the paper: the env's reward alone)
PRE_TREE = ("none", "count", "count_idle")
#: where the pre-tree bonus is written (beside the causal ``intrinsic_reward``)
PRE_TREE_KEY = "pre_tree_reward"

log = logging.getLogger(__name__)


@dataclass
class VACERLConfig(ExplorationConfig):
    """The reward (Eq. 5-6; docs/design.md, "The reward"). The defaults are the bounded reward: a
    node pays once per episode at a tenth of its Eq. 5 value, and an episode's intrinsic return stays
    at most 0.9 ``r_g``; ``exploration=vacerl_paper`` is Eq. 5-6 as written.

    Attributes:
        r_goal: ``r_g``, the env's reward at the goal.
        depth_alpha: ``alpha`` of ``r0 = alpha * r_g / h``, the step between two depths.
        scale: a factor on ``r+`` (1: Eq. 5-6 as written).
        once_per_episode: a node pays only on its first visit in an episode.
        episode_cap: with ``once_per_episode``, the most an episode's intrinsic return totals, as a
            fraction of ``r_g`` (``null``: no cap).
        count_term: divide by ``sqrt(n)`` as Eq. 6 does (``false``: ``r_causal`` alone, the
            paper's ablation).
        subgoal_fraction: with ``algo=hac``, the share of the upper levels' random subgoals drawn
            from the causal tree (Eq. 7; 0.5 and 0.7 in the paper); the reward settings, ``pre_tree``
            among them, then do not apply (HAC's random subgoals explore until a tree).
        pre_tree: what rewards exploration while no tree pays (a tree pays with a node under the
            goal step): ``count_idle``, the Count baseline's bonus ``pre_tree_alpha / sqrt(n)`` over
            every step, off while a round's tree pays and on again from a round whose tree pays
            nothing (a later round's stage can find no parent of the goal where an earlier one did);
            ``count``, the same bonus off for good from the first paying tree; or ``none``, the
            paper's (no node, no bonus; docs/design.md, "The reward").
        pre_tree_alpha: the scale of that count bonus (the Count baseline's 0.001).
    """

    name: str = "vacerl"
    r_goal: float = 1.0
    depth_alpha: float = 0.001
    scale: float = 0.1
    once_per_episode: bool = True
    episode_cap: Optional[float] = 0.9
    count_term: bool = True
    subgoal_fraction: float = 0.5
    pre_tree: str = "count_idle"
    pre_tree_alpha: float = 0.001

    def __post_init__(self) -> None:
        check_choice("exploration.pre_tree", self.pre_tree, PRE_TREE)
        check("exploration.pre_tree_alpha", self.pre_tree_alpha, self.pre_tree_alpha >= 0, "a number >= 0")
        check("exploration.depth_alpha", self.depth_alpha, self.depth_alpha >= 0, "a number >= 0")
        check("exploration.scale", self.scale, self.scale >= 0, "a number >= 0")
        check("exploration.subgoal_fraction", self.subgoal_fraction, 0 <= self.subgoal_fraction <= 1,
              "a number in [0, 1]")
        if self.episode_cap is not None:
            check("exploration.episode_cap", self.episode_cap, self.episode_cap > 0, "a number > 0, or null")
            check("exploration.episode_cap", self.episode_cap, self.once_per_episode,
                  "null unless exploration.once_per_episode=true (only then is an episode's return bounded)")


@register
class VACERLExploration(DiscoveryMethod):
    """The ``causal`` stage on the success buffer every round; each new graph goes to the
    :class:`~vacerl_rl.transforms.CausalRewardTransform` (PPO) or, on a goal-conditioned task
    (``ctx.goal_space``: HAC), to the :class:`~vacerl_rl.transforms.CausalSubgoalSampler`."""

    name = "vacerl"
    provides = frozenset({"reward", "subgoals"})
    config_class = VACERLConfig

    def __init__(self, cfg: VACERLConfig, ctx: RunContext) -> None:
        super().__init__(cfg, ctx)
        self.bonus = self.pre_tree = None
        #: whether the count bonus pays now (while the latest tree pays nothing, or before any; never with HAC)
        self.pre_tree_on = cfg.pre_tree in ("count", "count_idle") and ctx.goal_space is None
        if ctx.goal_space is not None:
            gs = ctx.goal_space
            self.subgoal_sampler = CausalSubgoalSampler(goal_index=gs.goal_index, low=gs.low, high=gs.high,
                                                        fraction=cfg.subgoal_fraction, seed=ctx.seed)
            return
        self.bonus = CausalRewardTransform(r_goal=cfg.r_goal, alpha=cfg.depth_alpha, scale=cfg.scale,
                                           once_per_episode=cfg.once_per_episode, episode_cap=cfg.episode_cap,
                                           count_term=cfg.count_term)
        parts = [self.bonus, AddIntrinsicReward()]
        if self.pre_tree_on:
            self.pre_tree = SimHashCountTransform(alpha=cfg.pre_tree_alpha, n_actions=ctx.n_actions, seed=ctx.seed,
                                                  out_key=PRE_TREE_KEY)
            self._pre_tree_mix = AddIntrinsicReward(PRE_TREE_KEY)
            parts += [self.pre_tree, self._pre_tree_mix]
        self.transform = Compose(*parts)

    def _hand_over(self) -> None:
        """The count bonus stops paying; the causal reward alone drives exploration from here."""
        self.pre_tree_on = False
        self._pre_tree_mix.scale = 0.0

    def _take_back(self) -> None:
        """The count bonus pays again (``pre_tree=count_idle``, a round whose tree pays nothing); its
        counts went on while it was off."""
        self.pre_tree_on = True
        self._pre_tree_mix.scale = 1.0

    def round(self, index: int, frames: int) -> Round:
        result = self.rounds.run(index, frames)
        graph = result.graph
        if graph is None:
            return result
        if self.subgoal_sampler is not None:
            self.subgoal_sampler.update_graph(graph)
            return result
        self.bonus.update_graph(graph)
        result.row["reward_factor"] = self.bonus.factor
        if self.pre_tree_on and graph.height > 0:
            self._hand_over()
            log.info("round %d: the tree pays (height %d); the pre-tree count bonus hands over to it", index,
                     graph.height)
        elif self.cfg.pre_tree == "count_idle" and self.pre_tree is not None and not self.pre_tree_on \
                and graph.height == 0:
            self._take_back()
            log.info("round %d: the tree pays nothing; the count bonus pays again (exploration.pre_tree=count_idle)",
                     index)
        if graph.num_nodes > 1 and graph.height == 0:
            strongest = float(torch.sigmoid(graph.eta[0, 1:]).max())
            log.warning("round %d: no node is a parent of the goal step (the strongest has sigma(eta) = %.2f, "
                        "causal.phi_causal = %g), so the causal tree is empty and VACERL pays no causal bonus until "
                        "a later round finds one%s", index, strongest, float(self.ctx.causal.phi_causal),
                        " (the count bonus pays meanwhile)" if self.pre_tree_on else "")
        return result

    def state_dict(self) -> dict:
        return {**super().state_dict(), "pre_tree_on": self.pre_tree_on}

    def load_state_dict(self, state: dict) -> None:
        super().load_state_dict(state)
        if self.pre_tree is not None and not state.get("pre_tree_on", True):
            self._hand_over()
