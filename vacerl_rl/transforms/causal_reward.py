"""CausalRewardTransform: the causal intrinsic reward of VACERL (paper Eq. 5 and 6; docs/design.md, "The reward")."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase

from vacerl_rl._torchrl_private import reset_mask
from vacerl_rl.causal.graph import CausalGraph
from vacerl_rl.causal.steps import NodeIndex
from vacerl_rl.transforms._base import IntrinsicRewardTransform, count_visits, occurrence_rank

__all__ = ["CausalRewardTransform"]


class CausalRewardTransform(IntrinsicRewardTransform):
    """Rewards the steps of the causal tree: ``r+ = (r_g - (d - 1) r0) / sqrt(n)``.

    For a step ``(o_t, a_t)`` that maps (by the graph's ``I``) to a tree node at depth ``d >= 1``:
    ``r_causal = r_g - (d - 1) r0`` with ``r0 = alpha * r_g / h`` (``h`` the tree height), divided
    by ``sqrt(n)``, ``n`` the visits of that node so far, this one included. The root (the goal
    step, rewarded by the env), nodes outside the tree and steps that map to no node get 0. A whole
    batch of steps is matched against the nodes in one tensor operation. Visit counts live in the
    transform's ``state_dict`` and survive :meth:`update_graph` for nodes that persist.

    With ``once_per_episode=True`` a node pays only on its first visit in an episode; later visits
    in the same episode still count in ``n`` but get 0. This bounds an episode's intrinsic return
    by the tree's ``sum_k r_causal(k) / sqrt(n_k)``, so a repeatable node (a wall bump, a
    self-loop) cannot be farmed (docs/design.md, "The reward"). In ``env.step`` the transform keeps one row
    of "paid this episode" flags per env, cleared at that env's reset; applied to a batch ``[*B,
    T]`` it reads the last dim as time and starts an episode at ``t = 0`` and after every
    ``("next", "done")``, so a rollout from a reset gets the same values both ways.

    Args:
        graph: the causal graph (``None``: no bonus until :meth:`update_graph`).
        r_goal: ``r_g``, the env's reward at the goal.
        alpha: ``alpha`` of ``r0``.
        scale: a factor on ``r+`` (1: Eq. 5-6 as written).
        once_per_episode: pay each node at most once per episode (False: Eq. 6 as written).
        episode_cap: with ``once_per_episode``, the most an episode's intrinsic return can total,
            as a fraction of ``r_g``: when ``scale * sum_k r_causal(k)`` over the tree exceeds
            ``episode_cap * r_g``, the factor becomes ``episode_cap * r_g / sum_k r_causal(k)``
            (``None``: no cap).
        count_term: divide by ``sqrt(n)`` (Eq. 6); ``False`` pays ``r_causal`` at every paying visit
            (the paper's ablation "without the count term").
        obs_key, action_key, out_key: see :class:`IntrinsicRewardTransform`.

    Examples:
        >>> import torch
        >>> from torchrl.envs import Compose
        >>> from vacerl_rl.causal import CausalGraph
        >>> from vacerl_rl.envs import make_env
        >>> obs = torch.eye(16)
        >>> steps = torch.cat([obs[[15, 14, 10]], torch.eye(4)[[2, 2, 1]]], -1)  # goal, 2 nodes
        >>> adj = torch.tensor([[0, 1, 0], [0, 0, 1], [0, 0, 0]], dtype=torch.bool)
        >>> g = CausalGraph.from_nodes(steps, steps[:, :16], torch.tensor([2, 2, 1]),
        ...     torch.tensor([float("inf"), .5, .4]), adj, "exact", 4, attention_order=False)
        >>> t = CausalRewardTransform(g)
        >>> t.node_rewards().tolist()  # depth 1 pays r_g, depth 2 r_g - r0 with r0 = alpha r_g / h
        [0.0, 1.0, 0.9994999766349792]
        >>> t.bonus(obs[[14, 14]], torch.tensor([2, 2])).tolist()  # read only: first and second visit
        [1.0, 0.7071067690849304]
        >>> from vacerl_rl.transforms import AddIntrinsicReward
        >>> env = make_env("FL-4x4", seed=0).append_transform(Compose(t, AddIntrinsicReward()))
        >>> td = env.rollout(20, break_when_any_done=False)
        >>> td["next", "intrinsic_reward"].shape
        torch.Size([20, 1])
    """

    counts_visits = True

    def __init__(self, graph: CausalGraph | None = None, *, r_goal: float = 1.0, alpha: float = 0.001,
                 scale: float = 1.0, obs_key: str = "observation", action_key: str = "action",
                 out_key: str = "intrinsic_reward", once_per_episode: bool = False,
                 episode_cap: float | None = None, count_term: bool = True) -> None:
        super().__init__(obs_key, action_key, out_key)
        self.r_goal, self.alpha, self.scale = float(r_goal), float(alpha), float(scale)
        self.once_per_episode = bool(once_per_episode)
        if episode_cap is not None and not self.once_per_episode:
            raise ValueError(f"episode_cap={episode_cap} bounds an episode's intrinsic return only when a node pays "
                             "once per episode: set once_per_episode=True, or episode_cap=None")
        self.episode_cap = None if episode_cap is None else float(episode_cap)
        self.count_term = bool(count_term)
        self._factor = self.scale
        self.graph: CausalGraph | None = None
        self._k = 0  # nodes of the graph, as a plain int (a tensorclass attribute costs µs per step)
        self.counts = torch.zeros(0, dtype=torch.long)
        self.paid = torch.zeros(0, 0, dtype=torch.bool)  # [envs, nodes]: paid in the current episode
        if graph is not None:
            self.update_graph(graph)

    # ------------------------------------------------------------------ graph and counts
    def update_graph(self, graph: CausalGraph) -> None:
        """Switches to a new graph; a node that persists (its step maps to an old node) keeps the
        old node's visit count."""
        counts = torch.zeros(graph.num_nodes, dtype=torch.long)
        paid = torch.zeros(self.paid.shape[0], graph.num_nodes, dtype=torch.bool)
        if self.graph is not None and self.graph.num_nodes and graph.num_nodes:
            old = self.graph.match(self.graph.whiten_steps(graph.raw_steps()))  # in the old graph's space
            counts = torch.where(old >= 0, self.counts[old.clamp_min(0)], counts)
            if paid.numel():
                paid = self.paid[:, old.clamp_min(0)] & (old >= 0)
        self.graph, self.counts, self.paid = graph, counts, paid
        self._k = int(graph.num_nodes)
        self.step_input = graph.step_input
        # the graph's step encoder, kept out of the tensorclass for the per-step path (a tensorclass
        # attribute costs tens of µs), and its numpy form for the one-env path
        self._encoder = graph.encoder
        self._encode_one = self._encoder.numpy_one()
        self._index = NodeIndex(graph.steps, graph.mode, graph.phi_sim, self._encoder.n_actions)
        depth = graph.depth
        h = max(graph.height, 1)
        r0 = self.alpha * self.r_goal / h
        self._node_reward = torch.where(depth >= 1, self.r_goal - (depth - 1).clamp_min(0) * r0,
                                        torch.zeros(depth.shape))
        self._factor = self.scale
        total = float(self._node_reward.sum())
        if self.episode_cap is not None and self.scale * total > self.episode_cap * self.r_goal:
            self._factor = self.episode_cap * self.r_goal / total

    @property
    def factor(self) -> float:
        """The factor on ``r_causal / sqrt(n)`` for the current graph: ``scale``, or less under ``episode_cap``."""
        return self._factor

    def node_rewards(self) -> torch.Tensor:
        """``r_causal`` of each node (0 for the root and nodes outside the tree)."""
        return self._node_reward.clone() if self.graph is not None else torch.zeros(0)

    # ------------------------------------------------------------------ the bonus
    def _match(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """The node of each step (-1: none), one tensor operation for the whole batch."""
        return self._index.match(self._encoder.vectors(obs, action).reshape(obs.shape[0], -1))

    def _step_one(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        """``env.step`` of one unbatched env: the batch path's float32 arithmetic on numpy scalars and
        views of the counts, free of torch's per-op dispatch (a few µs instead of tens)."""
        r = np.float32(0.0)
        if self._k:
            k = self._index.match_one(self._encode_one(self._obs(tensordict, next_tensordict),
                                                           tensordict.get(self.action_key)))
            if k >= 0:
                counts = self.counts.numpy()
                counts[k] += 1
                pays = True
                if self.once_per_episode:
                    if self.paid.shape != (1, self._k):  # first step, or a new number of envs
                        self.paid = torch.zeros(1, self._k, dtype=torch.bool)
                    paid = self.paid.numpy()
                    pays = not paid[0, k]
                    paid[0, k] = True
                if pays:
                    r = self._r_plus(self._node_reward.numpy()[k:k + 1], counts[k:k + 1])[0]
        self._write(next_tensordict, float(r))
        return next_tensordict

    def _r_plus(self, node_reward: np.ndarray, visits: np.ndarray) -> np.ndarray:
        """``scale * r_causal / sqrt(n)`` in float32 numpy: one formula for every path, so the
        one-env ``env.step`` path and the batch path agree to the bit (torch's vectorised sqrt can
        differ from numpy's by an ulp)."""
        if not self.count_term:
            return np.float32(self._factor) * node_reward
        return np.float32(self._factor) * node_reward / np.sqrt(visits.astype(np.float32))

    def _pay(self, node: torch.Tensor, first: torch.Tensor | None = None, update: bool = True) -> torch.Tensor:
        """Counts every visit of ``node`` (in order; ``update=False``: reads the counts only) and
        returns ``r+``; ``first`` (bool) marks the visits that may pay (``None``: all)."""
        n = node.shape[0]
        hit = node >= 0
        ids = node[hit]
        visits = count_visits(self.counts, ids, update)
        r = torch.from_numpy(self._r_plus(self._node_reward.numpy()[ids.numpy()], visits.numpy()))
        if first is not None:
            r = torch.where(first[hit], r, torch.zeros_like(r))
        bonus = torch.zeros(n)
        bonus[hit] = r
        return bonus

    def _bonus(self, obs: torch.Tensor, action: torch.Tensor, update: bool = True) -> torch.Tensor:
        if self._k == 0:
            return torch.zeros(obs.shape[0])
        return self._pay(self._match(obs, action), update=update)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        if tensordict.batch_dims == 0:
            return self._step_one(tensordict, next_tensordict)
        if not self.once_per_episode or self._k == 0:
            return super()._step(tensordict, next_tensordict)
        obs, action, lead = self._flat(tensordict, time_major=False, next_td=next_tensordict)
        node = self._match(obs, action)
        n = node.shape[0]
        if self.paid.shape != (n, self._k):  # first step, or a new number of envs
            self.paid = torch.zeros(n, self._k, dtype=torch.bool)
        rows = torch.arange(n)
        first = (node >= 0) & ~self.paid[rows, node.clamp_min(0)]
        self.paid[rows[first], node[first]] = True
        self._write(next_tensordict, self._pay(node, first).reshape(lead))
        return next_tensordict

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Applies the transform to a batch ``[*B, T]`` (or a flat sample, read as one sequence)
        that has ``"next"``; with ``once_per_episode`` an episode starts at ``t = 0`` and after
        each ``("next", "done")``."""
        self._check_forward()
        if not self.once_per_episode or self._k == 0:
            return super().forward(tensordict)
        obs, action, lead = self._flat(tensordict, time_major=True)  # lead = [T, *B]
        node = self._match(obs, action)
        bd = tensordict.batch_dims
        done = tensordict.get(("next", "done"), None)
        if done is None:
            raise KeyError("CausalRewardTransform(once_per_episode=True) splits a batch into episodes at "
                           "('next', 'done'), which this tensordict lacks; its keys: "
                           f"{sorted(map(str, tensordict.keys(True, True)))}")
        done = done.reshape(*tensordict.batch_size)
        if bd >= 2:
            done = done.movedim(bd - 1, 0)
        done = done.reshape(lead[0], -1)  # [T, B]
        start = torch.zeros_like(done)
        start[0] = True
        start[1:] = done[:-1]
        episode = start.long().cumsum(0) - 1  # per column, 0.. along time
        column = torch.arange(done.shape[1]).expand_as(done)
        key = (column * done.shape[0] + episode).reshape(-1)  # one id per (column, episode)
        hit = node >= 0
        first = torch.zeros_like(hit)
        pair = key[hit] * self._k + node[hit]
        first[hit] = occurrence_rank(pair) == 1
        bonus = self._pay(node, first).reshape(lead)
        if bd >= 2:
            bonus = bonus.movedim(0, bd - 1)
        self._write(tensordict.get("next"), bonus)
        return tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        if self.paid.numel():  # torchrl's reading of the reset mask: all envs when "_reset" is absent
            self.paid[reset_mask(tensordict).reshape(-1)] = False
        return tensordict_reset

    # ------------------------------------------------------------------ state
    def get_extra_state(self) -> Any:
        return {"graph": self.graph.to_dict() if self.graph is not None else None,
                "counts": self.counts.clone(), "r_goal": self.r_goal, "alpha": self.alpha, "scale": self.scale,
                "episode_cap": self.episode_cap, "count_term": self.count_term,
                "once_per_episode": self.once_per_episode, "paid": self.paid.clone()}

    def set_extra_state(self, state: Any) -> None:
        self.r_goal, self.alpha = float(state["r_goal"]), float(state["alpha"])
        self.scale = float(state.get("scale", 1.0))
        self.episode_cap = state.get("episode_cap")
        self.count_term = bool(state.get("count_term", True))
        self._factor = self.scale
        self.once_per_episode = bool(state.get("once_per_episode", False))
        self.graph, self._k = None, 0
        self.paid = torch.zeros(0, 0, dtype=torch.bool)
        if state["graph"] is not None:
            self.update_graph(CausalGraph.from_dict(state["graph"]))
            self.counts = state["counts"].clone()
            self.paid = state.get("paid", self.paid).clone()

    def __repr__(self) -> str:
        k = self.graph.num_nodes if self.graph is not None else 0
        h = self.graph.height if self.graph is not None else 0
        return (f"{type(self).__name__}(nodes={k}, height={h}, r_goal={self.r_goal}, alpha={self.alpha}, "
                f"once_per_episode={self.once_per_episode})")

    @staticmethod
    def expected(depth: int, height: int, visits: int, r_goal: float = 1.0, alpha: float = 0.001) -> float:
        """Eq. 5-6 for one step, in plain arithmetic (for tests and docs)."""
        if depth < 1:
            return 0.0
        return (r_goal - (depth - 1) * alpha * r_goal / max(height, 1)) / math.sqrt(visits)
