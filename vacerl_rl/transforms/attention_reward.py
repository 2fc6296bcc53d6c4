"""AttentionRewardTransform: the ATTENTION baseline, ``alpha * a_s(o, a)`` with Eq. 6's count term."""

from __future__ import annotations

from typing import Any

import torch

from vacerl_rl.causal.graph import CausalGraph
from vacerl_rl.causal.steps import NodeIndex, StepEncoder, match
from vacerl_rl.transforms._base import IntrinsicRewardTransform, count_visits

__all__ = ["AttentionRewardTransform"]


class AttentionRewardTransform(IntrinsicRewardTransform):
    """``r+ = alpha * a_s(o, a) / sqrt(n)`` over the dictionary ``D`` of Phase 1.

    The paper's ATTENTION baseline rewards a step by its attention score and, "for fairness",
    aids early exploration with the count term of Eq. 6; ``n`` counts the visits of the matched
    dictionary entry (this one included). Steps that match no entry get 0. The dictionary comes
    with each round's :class:`~vacerl_rl.causal.CausalGraph` (:meth:`update_graph`), or as a table
    (:meth:`update_table`).

    Args:
        alpha: bonus scale (0.001 in the paper).
        mode, phi_sim, n_actions: the ``is_sim`` used to match a step to an entry.
        count_term: divide by ``sqrt(n)`` (the count augmentation of Eq. 6); ``False`` pays
            ``alpha * a_s(o, a)`` at every visit (the paper's ablation of Phase 2, "attention alone").

    Examples:
        >>> t = AttentionRewardTransform(alpha=1.0, mode="exact", n_actions=2)
        >>> t.update_table(torch.tensor([[1., 0., 1., 0.]]), torch.tensor([0.5]))
        >>> t.bonus(torch.tensor([[1., 0.]] * 2), torch.tensor([0, 0])).tolist()
        [0.5, 0.3535533845424652]
    """

    def __init__(self, alpha: float = 0.001, mode: str = "exact", phi_sim: float = 0.9,
                 n_actions: int | None = None, count_term: bool = True, **kwargs) -> None:
        super().__init__(**kwargs)
        self.alpha, self.mode, self.phi_sim, self.n_actions = float(alpha), mode, float(phi_sim), n_actions
        self.count_term = bool(count_term)
        self.table = torch.zeros(0, 0)
        self.scores = torch.zeros(0)
        self.counts = torch.zeros(0, dtype=torch.long)
        #: how steps are encoded to match the table (the graph's, after :meth:`update_graph`)
        self.encoder = StepEncoder(n_actions)

    counts_visits = True

    def update_graph(self, graph: CausalGraph) -> None:
        """New dictionary from a round's graph (its ``dictionary_steps``, ``dictionary_scores`` and
        step encoder)."""
        self.update_table(graph.dictionary_steps, graph.dictionary_scores, encoder=graph.encoder)

    def update_table(self, steps: torch.Tensor, scores: torch.Tensor, encoder: StepEncoder | None = None) -> None:
        """New dictionary; entries that match an old one keep its visit count. ``encoder`` is how the
        steps were made (:attr:`CausalGraph.encoder`; ``None``: raw observations and one-hot actions)."""
        self.encoder = encoder if encoder is not None else StepEncoder(self.n_actions)
        self.step_input = self.encoder.step_input
        counts = torch.zeros(steps.shape[0], dtype=torch.long)
        if self.table.shape[0] and steps.shape[0]:
            old = match(steps.float(), self.table, self.mode, self.phi_sim, self.n_actions)
            counts = torch.where(old >= 0, self.counts[old.clamp_min(0)], counts)
        self.table, self.scores, self.counts = steps.float(), scores.float(), counts
        self._index = NodeIndex(self.table, self.mode, self.phi_sim, self.n_actions)

    def _bonus(self, obs: torch.Tensor, action: torch.Tensor, update: bool = True) -> torch.Tensor:
        n = obs.shape[0]
        if self.table.shape[0] == 0:
            return torch.zeros(n)
        entry = self._index.match(self.encoder.vectors(obs, action).reshape(n, -1))
        hit = entry >= 0
        ids = entry[hit]
        visits = count_visits(self.counts, ids, update)
        bonus = torch.zeros(n)
        bonus[hit] = self.alpha * self.scores[ids] / (visits.float().sqrt() if self.count_term else 1.0)
        return bonus

    def get_extra_state(self) -> Any:
        e = self.encoder
        return {"table": self.table.clone(), "scores": self.scores.clone(), "counts": self.counts.clone(),
                "count_term": self.count_term,
                "encoder": {"proj": list(e.proj), "step_input": e.step_input, "whiten": e.whiten}}

    def set_extra_state(self, state: Any) -> None:
        self.table, self.scores, self.counts = state["table"], state["scores"], state["counts"]
        self.count_term = state.get("count_term", True)
        self._index = NodeIndex(self.table, self.mode, self.phi_sim, self.n_actions)
        e = state["encoder"]
        self.encoder = StepEncoder(self.n_actions, e["step_input"], tuple(e["proj"]), e["whiten"])
        self.step_input = self.encoder.step_input
