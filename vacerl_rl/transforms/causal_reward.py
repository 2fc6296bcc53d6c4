"""CausalRewardTransform: the causal intrinsic reward of VACERL (paper Eq. 5 and 6, DESIGN section 4)."""

from __future__ import annotations

import math
from typing import Any

import torch

from vacerl_rl.causal.graph import CausalGraph
from vacerl_rl.causal.steps import NodeIndex, obs_projection, step_vectors
from vacerl_rl.transforms._base import IntrinsicRewardTransform, occurrence_rank

__all__ = ["CausalRewardTransform"]


class CausalRewardTransform(IntrinsicRewardTransform):
    """Rewards the steps of the causal tree: ``r+ = (r_g - (d - 1) r0) / sqrt(n)``.

    For a step ``(o_t, a_t)`` that maps (by the graph's ``I``) to a tree node at depth ``d >= 1``:
    ``r_causal = r_g - (d - 1) r0`` with ``r0 = alpha * r_g / h`` (``h`` the tree height), divided
    by ``sqrt(n)``, ``n`` the visits of that node so far, this one included. The root (the goal
    step, rewarded by the env), nodes outside the tree and steps that map to no node get 0. A whole
    batch of steps is matched against the nodes in one tensor operation. Visit counts live in the
    transform's ``state_dict`` and survive :meth:`update_graph` for nodes that persist.

    Args:
        graph: the causal graph (``None``: no bonus until :meth:`update_graph`).
        r_goal: ``r_g``, the env's reward at the goal.
        alpha: ``alpha`` of ``r0``.
        scale: a factor on ``r+`` (1: Eq. 5-6 as written; the paper's "intrinsic coefficient"
            0.001 may be meant here, see README "Decisions").
        obs_key, action_key, out_key, add_to_reward: see :class:`IntrinsicRewardTransform`.

    Examples:
        >>> import torch
        >>> from torchrl.envs import TransformedEnv
        >>> from vacerl_rl.causal import CausalGraph
        >>> from vacerl_rl.envs import make_env
        >>> obs = torch.eye(16)
        >>> steps = torch.cat([obs[[15, 14, 10]], torch.eye(4)[[2, 2, 1]]], -1)  # goal, 2 nodes
        >>> adj = torch.tensor([[0, 1, 0], [0, 0, 1], [0, 0, 0]], dtype=torch.bool)
        >>> g = CausalGraph.from_nodes(steps, steps[:, :16], torch.tensor([2, 2, 1]),
        ...     torch.tensor([float("inf"), .5, .4]), adj, "exact", 4)
        >>> env = make_env("FL-4x4", seed=0).append_transform(CausalRewardTransform(g))
        >>> td = env.rollout(20, break_when_any_done=False)
        >>> td["next", "intrinsic_reward"].shape
        torch.Size([20, 1])
    """

    def __init__(self, graph: CausalGraph | None = None, *, r_goal: float = 1.0, alpha: float = 0.001,
                 scale: float = 1.0, obs_key: str = "observation", action_key: str = "action",
                 out_key: str = "intrinsic_reward", add_to_reward: bool = True) -> None:
        super().__init__(obs_key, action_key, out_key, add_to_reward)
        self.r_goal, self.alpha, self.scale = float(r_goal), float(alpha), float(scale)
        self.graph: CausalGraph | None = None
        self.counts = torch.zeros(0, dtype=torch.long)
        if graph is not None:
            self.update_graph(graph)

    # ------------------------------------------------------------------ graph and counts
    def update_graph(self, graph: CausalGraph) -> None:
        """Switches to a new graph; a node that persists (its step maps to an old node) keeps the
        old node's visit count."""
        counts = torch.zeros(graph.num_nodes, dtype=torch.long)
        if self.graph is not None and self.graph.num_nodes and graph.num_nodes:
            old = self.graph.match(graph.steps)
            counts = torch.where(old >= 0, self.counts[old.clamp_min(0)], counts)
        self.graph, self.counts = graph, counts
        # plain tensors for the per-step path (a tensorclass attribute costs tens of µs)
        spec = graph.proj_spec
        self._n_actions = int(graph.n_actions) or None
        self._index = NodeIndex(graph.steps, graph.mode, graph.phi_sim, self._n_actions)
        self._proj = obs_projection(*spec) if spec else None
        depth = graph.depth
        h = max(graph.height, 1)
        r0 = self.alpha * self.r_goal / h
        self._node_reward = torch.where(depth >= 1, self.r_goal - (depth - 1).clamp_min(0) * r0,
                                        torch.zeros(depth.shape))

    def node_rewards(self) -> torch.Tensor:
        """``r_causal`` of each node (0 for the root and nodes outside the tree)."""
        return self._node_reward.clone() if self.graph is not None else torch.zeros(0)

    # ------------------------------------------------------------------ the bonus
    def _bonus(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        n = obs.shape[0]
        if self.graph is None or self.graph.num_nodes == 0:
            return torch.zeros(n)
        node = self._index.match(step_vectors(obs, action, self._n_actions, self._proj).reshape(n, -1))
        if n == 1:  # one env step: no sort, no scatter
            k = int(node[0])
            if k < 0:
                return torch.zeros(1)
            self.counts[k] += 1
            return (self.scale * self._node_reward[k] / float(self.counts[k]) ** 0.5).reshape(1)
        hit = node >= 0
        ids = node[hit]
        visits = self.counts[ids] + occurrence_rank(ids)
        self.counts += torch.bincount(ids, minlength=self.counts.numel())
        bonus = torch.zeros(n)
        bonus[hit] = self.scale * self._node_reward[ids] / visits.float().sqrt()
        return bonus

    # ------------------------------------------------------------------ state
    def get_extra_state(self) -> Any:
        return {"graph": self.graph.to_dict() if self.graph is not None else None,
                "counts": self.counts.clone(), "r_goal": self.r_goal, "alpha": self.alpha, "scale": self.scale}

    def set_extra_state(self, state: Any) -> None:
        self.r_goal, self.alpha = float(state["r_goal"]), float(state["alpha"])
        self.scale = float(state.get("scale", 1.0))
        self.graph = None
        if state["graph"] is not None:
            self.update_graph(CausalGraph.from_dict(state["graph"]))
            self.counts = state["counts"].clone()

    def __repr__(self) -> str:
        k = self.graph.num_nodes if self.graph is not None else 0
        h = self.graph.height if self.graph is not None else 0
        return f"{type(self).__name__}(nodes={k}, height={h}, r_goal={self.r_goal}, alpha={self.alpha})"

    @staticmethod
    def expected(depth: int, height: int, visits: int, r_goal: float = 1.0, alpha: float = 0.001) -> float:
        """Eq. 5-6 for one step, in plain arithmetic (for tests and docs)."""
        if depth < 1:
            return 0.0
        return (r_goal - (depth - 1) * alpha * r_goal / max(height, 1)) / math.sqrt(visits)
