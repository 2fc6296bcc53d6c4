"""SimHashCountTransform: the count-based baseline (Tang et al. 2017 SimHash over (o, a))."""

from __future__ import annotations

from typing import Any

import torch

from vacerl_rl.causal.steps import step_vectors
from vacerl_rl.transforms._base import IntrinsicRewardTransform, occurrence_rank

__all__ = ["SimHashCountTransform"]

_FP_BITS = 55  # fingerprint weights < 2**55: a sum over 256 bits stays below 2**63
_SIDE_CAPACITY = 1 << 15


def _find(keys: torch.Tensor, query: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Positions of ``query`` in the sorted ``keys`` and whether each is there."""
    if keys.numel() == 0:
        return torch.zeros_like(query), torch.zeros_like(query, dtype=torch.bool)
    pos = torch.searchsorted(keys, query).clamp_max(keys.numel() - 1)
    return pos, keys[pos] == query


def _merge(keys: torch.Tensor, counts: torch.Tensor, new_keys: torch.Tensor,
           new_counts: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Merge sorted ``new_keys`` (none of them in ``keys``) into sorted ``keys`` in one pass, no sort."""
    at = torch.searchsorted(keys, new_keys) + torch.arange(new_keys.numel())
    old = torch.ones(keys.numel() + new_keys.numel(), dtype=torch.bool)
    old[at] = False
    out_keys, out_counts = keys.new_empty(old.shape), counts.new_empty(old.shape)
    out_keys[at], out_counts[at] = new_keys, new_counts
    out_keys[old], out_counts[old] = keys, counts
    return out_keys, out_counts


class SimHashCountTransform(IntrinsicRewardTransform):
    """``r+ = alpha / sqrt(n(phi(o, a)))`` with ``phi`` the ``k``-bit SimHash ``sign(A [o; a])``.

    ``A`` is a fixed ``k × D`` standard-normal matrix drawn from ``seed`` on the first call. A code
    is stored as an exact-enough 64-bit fingerprint ``sum_i bit_i w_i`` (random ``w_i < 2**55``,
    so no overflow; two distinct codes collide with probability about ``2**-55``). Counts are a
    sorted table searched with ``searchsorted`` (batches need no Python loop); new codes enter a
    small side table that is merged into it now and then, so under a Noisy-TV, where almost every
    TV step is a new code, a step does not re-sort the whole table.

    Args:
        k: bits of the hash (256 in the paper).
        alpha: bonus scale (0.001 in the paper).
        n_actions: number of discrete actions (``None``: continuous actions are used raw).
        seed: seed of ``A`` and of the fingerprint weights.

    Examples:
        >>> from vacerl_rl.envs import make_env
        >>> env = make_env("FL-4x4", seed=0).append_transform(SimHashCountTransform(n_actions=4))
        >>> td = env.rollout(5)
        >>> bool((td["next", "intrinsic_reward"] > 0).all())
        True
    """

    def __init__(self, k: int = 256, alpha: float = 0.001, n_actions: int | None = None, seed: int = 0,
                 **kwargs) -> None:
        super().__init__(**kwargs)
        self.k, self.alpha, self.n_actions, self.seed = int(k), float(alpha), n_actions, int(seed)
        self.A: torch.Tensor | None = None
        g = torch.Generator().manual_seed(self.seed + 7)
        self.fp_weights = torch.randint(0, 2 ** _FP_BITS, (self.k,), generator=g, dtype=torch.long)
        self.keys = torch.zeros(0, dtype=torch.long)  # sorted fingerprints
        self.key_counts = torch.zeros(0, dtype=torch.long)
        # new codes go to a small sorted side table, merged into the main one when it outgrows
        # side_capacity, so a step that meets new codes costs O(side) and not a re-sort of every code
        self._side_keys, self._side_counts = self.keys.clone(), self.key_counts.clone()
        self.side_capacity = _SIDE_CAPACITY

    def fingerprint(self, steps: torch.Tensor) -> torch.Tensor:
        """``[N, D]`` step vectors → ``[N]`` int64 fingerprints of their SimHash codes."""
        if self.A is None:
            g = torch.Generator().manual_seed(self.seed)
            self.A = torch.randn(self.k, steps.shape[-1], generator=g)
        bits = (steps.float() @ self.A.T) > 0
        return (bits.long() * self.fp_weights).sum(-1)

    def _tables(self) -> tuple[tuple[torch.Tensor, torch.Tensor], ...]:
        """The main and the side table as ``(sorted keys, counts)``; a code is in at most one of them."""
        return (self.keys, self.key_counts), (self._side_keys, self._side_counts)

    counts_visits = True

    def _bonus(self, obs: torch.Tensor, action: torch.Tensor, update: bool = True) -> torch.Tensor:
        fp = self.fingerprint(step_vectors(obs, action, self.n_actions))
        uniq, inv = torch.unique(fp, return_inverse=True)
        batch_counts = torch.bincount(inv, minlength=uniq.numel())
        prior = torch.zeros_like(uniq)
        new = torch.ones_like(uniq, dtype=torch.bool)
        for keys, counts in self._tables():
            pos, found = _find(keys, uniq)
            if found.any():
                prior[found] = counts[pos[found]]
                if update:
                    counts[pos[found]] += batch_counts[found]  # in place: the table's own tensor
                new &= ~found
        n = prior[inv] + occurrence_rank(inv)
        if update and new.any():
            self._side_keys, self._side_counts = _merge(self._side_keys, self._side_counts, uniq[new],
                                                        batch_counts[new])
            if self._side_keys.numel() > self.side_capacity:
                self._flush()
        return self.alpha / n.float().sqrt()

    def _flush(self) -> None:
        """Merge the side table into the main one."""
        if self._side_keys.numel():
            self.keys, self.key_counts = _merge(self.keys, self.key_counts, self._side_keys, self._side_counts)
            self._side_keys, self._side_counts = self._side_keys[:0], self._side_counts[:0]

    def count(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Current counts of the given steps (read only)."""
        fp = self.fingerprint(step_vectors(obs, action, self.n_actions))
        out = torch.zeros_like(fp)
        for keys, counts in self._tables():
            pos, found = _find(keys, fp)
            if found.any():
                out[found] = counts[pos[found]]
        return out

    def get_extra_state(self) -> Any:
        self._flush()
        return {"A": self.A, "keys": self.keys.clone(), "key_counts": self.key_counts.clone()}

    def set_extra_state(self, state: Any) -> None:
        self.A = state["A"]
        self.keys, self.key_counts = state["keys"].clone(), state["key_counts"].clone()
        self._side_keys, self._side_counts = self.keys[:0], self.key_counts[:0]
