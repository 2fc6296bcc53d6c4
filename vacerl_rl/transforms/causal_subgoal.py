"""CausalSubgoalSampler: subgoals drawn from the causal tree (paper Eq. 7), for hierarchical RL."""

from __future__ import annotations

from typing import Any, Sequence

import torch
from tensordict import TensorDictBase
from torchrl.envs.transforms import Transform

from vacerl_rl.causal.graph import CausalGraph

__all__ = ["CausalSubgoalSampler"]


class CausalSubgoalSampler(Transform):
    """Draws subgoals from the nodes of the causal tree: a node at depth ``d >= 1`` with probability
    proportional to ``1 / d`` (Eq. 7); its subgoal is its observation projected to goal space.

    An upper HAC level that explores with a random subgoal takes it from here with probability
    ``fraction`` (0.5 and 0.7 in the paper) and uniformly in ``[low, high]`` otherwise
    (:meth:`random_subgoal`). As a transform, ``forward`` writes one such draw per row of a
    tensordict to ``out_key``. With no tree node (no graph yet, or an empty tree) every draw is
    uniform.

    Args:
        graph: the causal graph (``None``: uniform draws until :meth:`update_graph`).
        goal_index: the positions of the goal coordinates in a node's flat observation (for Fetch,
            the achieved-goal coordinates).
        low, high: the bounds of a uniform subgoal (goal-space box).
        fraction: the share of random-subgoal draws that come from the tree.
        seed: seed of the sampler's own generator.
        out_key: where ``forward`` writes the draws.

    Examples:
        >>> steps = torch.eye(4)
        >>> adj = torch.tensor([[0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 0], [0, 0, 0, 0]], dtype=torch.bool)
        >>> g = CausalGraph.from_nodes(steps, steps[:, :3], torch.zeros(4, 1), torch.tensor([float("inf"), .3, .5, .1]),
        ...     adj, "step_cos", None, attention_order=False)
        >>> s = CausalSubgoalSampler(g, goal_index=[0, 1, 2], low=-1.0, high=1.0, fraction=1.0)
        >>> [round(p, 4) for p in s.node_probs().tolist()]  # nodes 1, 2 at depths 1, 2; node 3 outside the tree
        [0.0, 0.6667, 0.3333, 0.0]
        >>> s.subgoals()[1].tolist()
        [0.0, 1.0, 0.0]
    """

    def __init__(self, graph: CausalGraph | None = None, *, goal_index: Sequence[int], low: float | Sequence[float],
                 high: float | Sequence[float], fraction: float = 0.5, seed: int = 0,
                 out_key: str = "causal_subgoal") -> None:
        super().__init__(in_keys=[], out_keys=[out_key])
        if not 0.0 <= fraction <= 1.0:
            raise ValueError(f"fraction={fraction} is out of range; valid: a number in [0, 1]")
        self.goal_index = torch.as_tensor(list(goal_index), dtype=torch.long)
        dim = self.goal_index.numel()
        self.low = torch.as_tensor(low, dtype=torch.float32).expand(dim).clone()
        self.high = torch.as_tensor(high, dtype=torch.float32).expand(dim).clone()
        self.fraction = float(fraction)
        self.out_key = out_key
        self.generator = torch.Generator().manual_seed(int(seed))
        self.graph: CausalGraph | None = None
        self._probs = torch.zeros(0)
        self._subgoals = torch.zeros(0, dim)
        if graph is not None:
            self.update_graph(graph)

    def update_graph(self, graph: CausalGraph) -> None:
        """Switches to a new graph: the tree nodes and their 1/d weights."""
        self.graph = graph
        depth = graph.depth.float()
        weight = torch.where(depth >= 1, 1.0 / depth.clamp_min(1.0), torch.zeros_like(depth))
        self._probs = weight / weight.sum() if weight.sum() > 0 else weight
        self._subgoals = graph.obs[:, self.goal_index].float()

    def node_probs(self) -> torch.Tensor:
        """``[K]``: the probability of drawing each node (0 for the root and nodes outside the tree)."""
        return self._probs.clone()

    def subgoals(self) -> torch.Tensor:
        """``[K, goal_dim]``: each node's subgoal."""
        return self._subgoals.clone()

    def sample(self, n: int) -> torch.Tensor:
        """``[n, goal_dim]`` subgoals drawn from the tree (Eq. 7); uniform when the tree is empty."""
        if self._probs.numel() == 0 or float(self._probs.sum()) == 0.0:
            return self._uniform(n)
        idx = torch.multinomial(self._probs, n, replacement=True, generator=self.generator)
        return self._subgoals[idx]

    def _uniform(self, n: int) -> torch.Tensor:
        u = torch.rand(n, self.low.numel(), generator=self.generator)
        return self.low + u * (self.high - self.low)

    def random_subgoal(self, n: int) -> torch.Tensor:
        """``[n, goal_dim]`` random subgoals: from the tree with probability ``fraction``, else uniform."""
        from_tree = torch.rand(n, generator=self.generator) < self.fraction
        out = self._uniform(n)
        if from_tree.any():
            out[from_tree] = self.sample(int(from_tree.sum()))
        return out

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Writes ``random_subgoal`` draws, one per row, to ``out_key`` (``[*B, goal_dim]``)."""
        n = int(torch.Size(tensordict.batch_size).numel())
        tensordict.set(self.out_key, self.random_subgoal(n).reshape(*tensordict.batch_size, -1))
        return tensordict

    def get_extra_state(self) -> Any:
        return {"graph": self.graph.to_dict() if self.graph is not None else None,
                "generator": self.generator.get_state(), "fraction": self.fraction}

    def set_extra_state(self, state: Any) -> None:
        self.fraction = float(state["fraction"])
        self.generator.set_state(state["generator"])
        if state["graph"] is not None:
            self.update_graph(CausalGraph.from_dict(state["graph"]))
