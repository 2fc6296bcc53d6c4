"""Step vectors, the ``is_sim`` grouping and the abstraction map I (docs/design.md, "Steps").

A *step* is ``(o, a)``; its step vector is ``concat(flatten(o), a)`` with ``a`` one-hot for
discrete actions, made by one :class:`StepEncoder` that the discovery stage fits and every
transform reuses through the graph. Three similarity modes:

* ``"exact"`` (FrozenLake): equal step vectors;
* ``"obs_cos"`` (other discrete tasks): same action and ``cos(o, o') > phi_sim``;
* ``"step_cos"`` (continuous actions): ``cos((o, a), (o', a')) > phi_sim``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, List, Optional

import numpy as np
import torch

from vacerl_rl._checks import check, check_choice

__all__ = ["StepsConfig", "StepEncoder", "step_vectors", "step_observation", "obs_projection", "similarity_matrix", "NodeIndex",
           "match", "greedy_group", "SIM_MODES", "STEP_INPUTS", "WHITEN_MIN_STD"]

SIM_MODES = ("exact", "obs_cos", "step_cos")
#: what a step's observation part is made of (``causal.step_input``; docs/design.md, "Steps")
STEP_INPUTS = ("observation", "delta")
#: the smallest std a whitened dimension is divided by (a constant dimension stays near 0)
WHITEN_MIN_STD = 1e-3


@dataclass
class StepsConfig:
    """How the discovery stage makes and compares steps (part of the ``causal`` schema).

    Attributes:
        phi_sim: cosine threshold of ``is_sim``.
        mode: ``"exact" | "obs_cos" | "step_cos"`` (see above); ``None``: the task's for its
            steps (:meth:`vacerl_rl.envs.TaskSpec.step_match_for`) when ``vacerl-train`` builds the stage,
            ``exact`` for a stage built directly.
        encode_above: observations with more values than this (MiniHack pixels) are encoded by a
            fixed random projection to ``encode_dim`` values (docs/design.md, "Steps"); the graph
            carries the encoding so the transforms match raw observations.
        encode_dim: size of that encoding.
        whiten: standardise every dimension of the step vectors by the round's mean and std over
            the real steps before ``is_sim`` (docs/design.md, "Steps"); ``None``: on for
            ``step_cos``, off otherwise. Raw Fetch steps share a large offset (positions near 1 m
            that differ by centimetres), so their raw cosines all exceed 0.9 and every step falls
            into the goal step's group. The graph carries the statistics; its ``obs`` and
            ``actions`` stay raw.
        action_names: labels of the discrete actions, for the graph drawings.
        step_input: the observation part of a step ``(o_t, a_t)``: ``"observation"`` (``o_t``, the
            paper's) or ``"delta"`` (``o_{t+1} - o_t``, what the action changed; the episodes then
            need ``("next", "observation")``). The same act seen from different places (a key
            picked up in any cell of an egocentric view) has one delta but many views
            (docs/design.md, "Steps"). The graph records the choice, so the transforms build the
            same vectors; its ``obs`` holds the view ``o_t`` of each node's first occurrence.
            ``None``: the task's (:attr:`vacerl_rl.envs.TaskSpec.step_input`: ``"delta"`` on
            MiniGrid) when ``vacerl-train`` builds the stage, ``"observation"`` for a stage built
            directly.
    """

    phi_sim: float = 0.9
    mode: Optional[str] = None
    encode_above: int = 1024
    encode_dim: int = 128
    whiten: Optional[bool] = None
    action_names: List[str] = field(default_factory=list)
    step_input: Optional[str] = None

    def __post_init__(self) -> None:
        self.check_steps()

    def check_steps(self) -> None:
        """Raises a ``ValueError`` naming the first out-of-range field."""
        if self.step_input is not None:
            check_choice("causal.step_input", self.step_input, STEP_INPUTS)
        check("causal.phi_sim", self.phi_sim, 0.0 < self.phi_sim < 1.0, "a number in (0, 1)")
        if self.mode is not None:
            check_choice("causal.mode", self.mode, SIM_MODES)
        for name in ("encode_above", "encode_dim"):
            v = getattr(self, name)
            check(f"causal.{name}", v, int(v) >= 1, "an integer >= 1")

    @property
    def whitens(self) -> bool:
        """Whether the step vectors are whitened (``whiten``, or ``step_cos`` when it is ``None``)."""
        return bool(self.whiten or (self.whiten is None and self.mode == "step_cos"))


_PROJ_CACHE: dict[tuple[int, int, int], torch.Tensor] = {}


def obs_projection(obs_dim: int, dim: int, seed: int = 0) -> torch.Tensor:
    """A fixed ``[obs_dim, dim]`` Gaussian projection (entries N(0, 1/dim)), the same for the same
    arguments: the "encoded image" of a large observation (MiniHack pixels). Random projections
    preserve inner products, so cosine similarity (``is_sim``) survives up to about
    ``1/sqrt(dim)``."""
    key = (int(obs_dim), int(dim), int(seed))
    if key not in _PROJ_CACHE:
        g = torch.Generator().manual_seed(int(seed))
        _PROJ_CACHE[key] = torch.randn(obs_dim, dim, generator=g) / dim ** 0.5
    return _PROJ_CACHE[key]


def step_observation(obs: torch.Tensor, next_obs: torch.Tensor | None, step_input: str) -> torch.Tensor:
    """The observation part of the steps ``(o_t, a_t)``: ``obs`` itself (``"observation"``), or
    ``next_obs - obs`` (``"delta"``, what the action changed), as floats.

    Examples:
        >>> step_observation(torch.tensor([[1, 0]]), torch.tensor([[0, 1]]), "delta").tolist()
        [[-1.0, 1.0]]
    """
    if step_input == "observation":
        return obs
    if next_obs is None:
        raise ValueError("steps made of observation differences (step_input='delta'): pass next_obs, "
                         "the observation after each step")
    return next_obs.float() - obs.float()


def step_vectors(obs: torch.Tensor, action: torch.Tensor, n_actions: int | None,
                 proj: torch.Tensor | None = None) -> torch.Tensor:
    """``concat(flatten(o), a)``: ``obs`` is ``[*B, *obs_shape]``, ``action`` ``[*B]`` (discrete,
    one-hot encoded with ``n_actions``) or ``[*B, A]`` (continuous, ``n_actions=None``); with
    ``proj`` (:func:`obs_projection`) the flat observation is encoded as ``o @ proj`` first."""
    lead = action.shape if n_actions is not None else action.shape[:-1]
    o = obs.reshape(*lead, -1).float()
    if proj is not None:
        o = o @ proj
    if n_actions is not None:
        a = torch.nn.functional.one_hot(action.long().clamp_min(0), n_actions).to(o.dtype)
    else:
        a = action.float()
    return torch.cat([o, a], dim=-1)


@dataclass(frozen=True)
class StepEncoder:
    """How raw ``(o, a)`` pairs become step vectors, written once (docs/design.md, "Steps").

    A step vector is ``concat(obs_part, a)``: the observation part is ``o_t`` (``step_input=
    "observation"``) or ``o_{t+1} - o_t`` (``"delta"``), flattened and, above
    ``causal.encode_above`` dimensions, projected (:func:`obs_projection`, spec ``proj``); the
    action is one-hot with ``n_actions`` (raw for continuous actions, ``n_actions=None``); with
    ``whiten`` (``[2, D]``: mean and std) every dimension is standardised. The discovery stage fits
    it on a round's episodes (:meth:`fit`) and the round's :class:`~vacerl_rl.causal.CausalGraph`
    carries it (``graph.encoder``), so every transform encodes steps as the stage did.

    Examples:
        >>> enc = StepEncoder(n_actions=2)
        >>> enc.encode(torch.tensor([[1.0, 0.0]]), torch.tensor([1])).tolist()
        [[1.0, 0.0, 0.0, 1.0]]
        >>> StepEncoder(n_actions=2, step_input="delta").encode(
        ...     torch.tensor([[1.0, 0.0]]), torch.tensor([0]), next_obs=torch.tensor([[0.0, 1.0]])).tolist()
        [[-1.0, 1.0, 1.0, 0.0]]
    """

    n_actions: Optional[int]
    step_input: str = "observation"
    #: ``(obs_dim, dim, seed)`` of the observation projection, ``()`` for raw observations
    proj: tuple = ()
    #: ``[2, D]`` mean and std of the whitening, ``None`` for none
    whiten: Optional[torch.Tensor] = None

    @classmethod
    def fit(cls, obs: torch.Tensor, action: torch.Tensor, mask: torch.Tensor, n_actions: int | None,
            step_input: str = "observation", next_obs: torch.Tensor | None = None, encode_above: int = 4096,
            encode_dim: int = 128, whiten: bool = False) -> tuple["StepEncoder", torch.Tensor]:
        """The encoder of a set of padded episodes ``[E, L, ...]`` (``mask`` True on real steps)
        and their step vectors ``[E, L, D]`` (padding steps zero before whitening)."""
        part = step_observation(obs.float(), next_obs, step_input)
        if step_input == "delta":  # padding steps have no next observation
            part = part * mask.reshape(*mask.shape, *([1] * (part.dim() - mask.dim())))
        flat = part.reshape(*mask.shape, -1)
        if not torch.isfinite(flat[mask]).all():
            e, t = ((~torch.isfinite(flat)).any(-1) & mask).nonzero()[0].tolist()
            raise ValueError(f"NaN or inf in observations (episode {e}, step {t}); clean the buffer first")
        obs_dim = int(flat.shape[-1])
        proj = (obs_dim, int(encode_dim), 0) if obs_dim > encode_above else ()
        enc = cls(n_actions, step_input, proj)
        steps = enc.vectors(part, action)
        if whiten:
            real = steps[mask]
            std = real.std(0, unbiased=False).clamp_min(WHITEN_MIN_STD)
            enc = cls(n_actions, step_input, proj, torch.stack([real.mean(0), std]))
            steps = enc.whiten_steps(steps)
        return enc, steps

    @property
    def projection(self) -> torch.Tensor | None:
        """The ``[obs_dim, dim]`` projection matrix, or ``None``."""
        return obs_projection(*self.proj) if self.proj else None

    def observation(self, obs: torch.Tensor, next_obs: torch.Tensor | None = None) -> torch.Tensor:
        """The observation part of the steps (:func:`step_observation`)."""
        return step_observation(obs, next_obs, self.step_input)

    def vectors(self, obs_part: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Step vectors of observation parts (:meth:`observation`) and actions, whitened."""
        return self.whiten_steps(step_vectors(obs_part, action, self.n_actions, self.projection))

    def encode(self, obs: torch.Tensor, action: torch.Tensor, next_obs: torch.Tensor | None = None) -> torch.Tensor:
        """Step vectors of raw ``(obs, action)`` (``next_obs`` too for ``step_input="delta"``)."""
        return self.vectors(self.observation(obs, next_obs), action)

    def whiten_steps(self, steps: torch.Tensor) -> torch.Tensor:
        """``steps`` standardised (unchanged without ``whiten``)."""
        return steps if self.whiten is None else (steps - self.whiten[0]) / self.whiten[1]

    def unwhiten(self, steps: torch.Tensor) -> torch.Tensor:
        """The inverse of :meth:`whiten_steps`."""
        return steps if self.whiten is None else steps * self.whiten[1] + self.whiten[0]

    def numpy_one(self) -> Callable[[torch.Tensor, torch.Tensor], np.ndarray]:
        """:meth:`vectors` of one step as a float32 numpy vector, for a transform's one-env path
        (free of torch's per-op dispatch; the same float32 arithmetic)."""
        proj = self.projection.numpy() if self.proj else None
        white = self.whiten.numpy() if self.whiten is not None else None
        n_actions = self.n_actions

        def one(obs_part: torch.Tensor, action: torch.Tensor) -> np.ndarray:
            o = obs_part.detach().cpu().numpy().ravel().astype(np.float32, copy=False)
            if proj is not None:
                o = o @ proj
            if n_actions is None:
                v = np.concatenate([o, action.detach().cpu().numpy().ravel().astype(np.float32, copy=False)])
            else:
                a = np.zeros(n_actions, dtype=np.float32)
                a[max(int(action.item()), 0)] = 1.0
                v = np.concatenate([o, a])
            return v if white is None else (v - white[0]) / white[1]

        return one


def similarity_matrix(steps: torch.Tensor, nodes: torch.Tensor, mode: str, phi_sim: float,
                      n_actions: int | None) -> torch.Tensor:
    """Boolean ``[N, K]``: ``is_sim(steps[n], nodes[k])`` (see :class:`NodeIndex`)."""
    return NodeIndex(nodes, mode, phi_sim, n_actions).sim(steps)


class NodeIndex:
    """:func:`similarity_matrix` against fixed nodes, with the nodes' side precomputed (norms,
    actions): the per-step path of the reward transforms.

    Examples:
        >>> idx = NodeIndex(torch.eye(3), "exact", 0.9, None)
        >>> idx.match(torch.tensor([[0., 1., 0.], [1., 1., 0.]])).tolist()
        [1, -1]
    """

    def __init__(self, nodes: torch.Tensor, mode: str, phi_sim: float, n_actions: int | None) -> None:
        if mode not in SIM_MODES:
            raise ValueError(f"Unknown similarity mode {mode!r}; valid: {', '.join(SIM_MODES)}")
        self.nodes, self.mode, self.phi, self.n_actions = nodes.float(), mode, float(phi_sim), n_actions
        self._nodes_np = self.nodes.numpy()  # numpy views of the same memory, for match_one
        self.num_nodes = int(nodes.shape[0])
        if mode == "exact":
            self._sq = (self.nodes * self.nodes).sum(-1)
            self._sq_np = self._sq.numpy()
            self._tol = 1e-6 * max(1.0, float(nodes.shape[-1]))
        elif mode == "obs_cos":
            if n_actions is None:
                raise ValueError("mode 'obs_cos' needs n_actions (a discrete action space)")
            o = self.nodes[:, :-n_actions]
            self._on = (o / o.norm(dim=-1, keepdim=True).clamp_min(1e-8)).T.contiguous()
            self._act = self.nodes[:, -n_actions:].argmax(-1)
            self._on_np, self._act_np = self._on.numpy(), self._act.numpy()
        else:
            self._on = (self.nodes / self.nodes.norm(dim=-1, keepdim=True).clamp_min(1e-8)).T.contiguous()
            self._on_np = self._on.numpy()

    def sim(self, steps: torch.Tensor) -> torch.Tensor:
        """Boolean ``[N, K]``, as :func:`similarity_matrix`."""
        if self.mode == "exact":
            d2 = (steps * steps).sum(-1, keepdim=True) + self._sq - 2 * steps @ self.nodes.T
            return d2 <= self._tol
        if self.mode == "obs_cos":
            o = steps[:, :-self.n_actions]
            cos = (o @ self._on) / o.norm(dim=-1, keepdim=True).clamp_min(1e-8)
            return (cos > self.phi) & (steps[:, -self.n_actions:].argmax(-1, keepdim=True) == self._act)
        cos = (steps @ self._on) / steps.norm(dim=-1, keepdim=True).clamp_min(1e-8)
        return cos > self.phi

    def match(self, steps: torch.Tensor) -> torch.Tensor:
        """Node of each step (the first similar one: the highest score), or -1."""
        if self.num_nodes == 0:
            return torch.full(steps.shape[:1], -1, dtype=torch.long)
        sim = self.sim(steps)
        return torch.where(sim.any(-1), sim.to(torch.uint8).argmax(-1), -1)

    def match_one(self, step: np.ndarray) -> int:
        """:meth:`match` of one float32 step vector ``[D]`` in numpy (the one-env ``env.step`` path).

        The same float32 formulas as :meth:`sim`, so the node is the same; only a cosine within
        float32 rounding of ``phi_sim`` could fall the other way.
        """
        if self.num_nodes == 0:
            return -1
        if self.mode == "exact":
            hits = (step @ step + self._sq_np - 2 * (self._nodes_np @ step)) <= self._tol
        elif self.mode == "obs_cos":
            o = step[:-self.n_actions]
            cos = (o @ self._on_np) / max(np.float32(np.sqrt(o @ o)), np.float32(1e-8))
            hits = (cos > self.phi) & (self._act_np == int(step[-self.n_actions:].argmax()))
        else:
            cos = (step @ self._on_np) / max(np.float32(np.sqrt(step @ step)), np.float32(1e-8))
            hits = cos > self.phi
        k = int(hits.argmax())
        return k if hits[k] else -1


def match(steps: torch.Tensor, nodes: torch.Tensor, mode: str, phi_sim: float, n_actions: int | None,
          chunk: int = 65536) -> torch.Tensor:
    """The map I in one batched call: node index of each step, or -1.

    Nodes are ordered by descending attention score, so a step similar to several nodes maps to
    the first one (the highest score).

    Args:
        steps: ``[N, D]`` step vectors.
        nodes: ``[K, D]`` node step vectors.
        mode: one of :data:`SIM_MODES`.
        phi_sim: cosine threshold.
        n_actions: number of discrete actions (``None`` for continuous).

    Returns:
        ``[N]`` int64.
    """
    index = NodeIndex(nodes, mode, phi_sim, n_actions)
    out = [index.match(steps[start:start + chunk]) for start in range(0, steps.shape[0], chunk)]
    return torch.cat(out) if out else torch.zeros(0, dtype=torch.long)


def greedy_group(candidates: torch.Tensor, max_nodes: int, mode: str, phi_sim: float,
                 n_actions: int | None, exclude: torch.Tensor | None = None,
                 support: torch.Tensor | None = None, min_support: int = 1) -> torch.Tensor:
    """Walks candidates (sorted by descending score) and keeps each one not similar to a kept one.

    Each kept candidate marks every candidate similar to it as covered in one vectorised call, so
    the loop runs once per kept node, never per candidate.

    Args:
        candidates: ``[U, D]`` sorted by descending score.
        max_nodes: the most candidates to keep.
        mode, phi_sim, n_actions: the similarity (see :func:`similarity_matrix`).
        exclude: ``[E, D]`` steps whose similar candidates may not be kept (the goal steps).
        support: ``[U]`` in how many episodes each candidate occurs.
        min_support: a candidate is kept only if the candidates similar to it (itself included,
            not yet covered) occur in at least this many episodes in all: a step seen once, such
            as a Noisy-TV frame of fresh noise, can neither recur nor be learned as a cause.

    Returns:
        Indices into ``candidates`` of the kept ones, in score order.
    """
    covered = torch.zeros(candidates.shape[0], dtype=torch.bool)
    if exclude is not None and exclude.shape[0] > 0:
        covered |= similarity_matrix(candidates, exclude, mode, phi_sim, n_actions).any(-1)
    kept: list[int] = []
    while len(kept) < max_nodes:
        free = (~covered).nonzero()
        if free.numel() == 0:
            break
        k = int(free[0])
        group = similarity_matrix(candidates, candidates[k:k + 1], mode, phi_sim, n_actions)[:, 0]
        group[k] = True
        if support is None or int(support[group & ~covered].sum()) >= min_support:
            kept.append(k)
        covered |= group
    return torch.tensor(kept, dtype=torch.long)
