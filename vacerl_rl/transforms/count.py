"""SimHashCountTransform: the count-based baseline (Tang et al. 2017 SimHash over (o, a))."""

from __future__ import annotations

from typing import Any

import torch

from vacerl_rl.causal.steps import step_vectors
from vacerl_rl.transforms._base import IntrinsicRewardTransform, occurrence_rank

__all__ = ["SimHashCountTransform"]

_FP_BITS = 55  # fingerprint weights < 2**55: a sum over 256 bits stays below 2**63


class SimHashCountTransform(IntrinsicRewardTransform):
    """``r+ = alpha / sqrt(n(phi(o, a)))`` with ``phi`` the ``k``-bit SimHash ``sign(A [o; a])``.

    ``A`` is a fixed ``k × D`` standard-normal matrix drawn from ``seed`` on the first call. A code
    is stored as an exact-enough 64-bit fingerprint ``sum_i bit_i w_i`` (random ``w_i < 2**55``,
    so no overflow; two distinct codes collide with probability about ``2**-55``). Counts are a
    sorted table searched with ``searchsorted``: batches need no Python loop.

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

    def fingerprint(self, steps: torch.Tensor) -> torch.Tensor:
        """``[N, D]`` step vectors → ``[N]`` int64 fingerprints of their SimHash codes."""
        if self.A is None:
            g = torch.Generator().manual_seed(self.seed)
            self.A = torch.randn(self.k, steps.shape[-1], generator=g)
        bits = (steps.float() @ self.A.T) > 0
        return (bits.long() * self.fp_weights).sum(-1)

    def _bonus(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        fp = self.fingerprint(step_vectors(obs, action, self.n_actions))
        uniq, inv = torch.unique(fp, return_inverse=True)
        if self.keys.numel():
            pos = torch.searchsorted(self.keys, uniq).clamp_max(self.keys.numel() - 1)
            known = self.keys[pos] == uniq
            prior = torch.where(known, self.key_counts[pos], 0)
        else:
            pos = torch.zeros_like(uniq)
            known = torch.zeros_like(uniq, dtype=torch.bool)
            prior = torch.zeros_like(uniq)
        n = prior[inv] + occurrence_rank(inv)
        batch_counts = torch.bincount(inv, minlength=uniq.numel())
        if known.any():
            self.key_counts[pos[known]] += batch_counts[known]
        if (~known).any():
            keys = torch.cat([self.keys, uniq[~known]])
            counts = torch.cat([self.key_counts, batch_counts[~known]])
            order = torch.argsort(keys)
            self.keys, self.key_counts = keys[order], counts[order]
        return self.alpha / n.float().sqrt()

    def count(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Current counts of the given steps (read only)."""
        fp = self.fingerprint(step_vectors(obs, action, self.n_actions))
        if self.keys.numel() == 0:
            return torch.zeros_like(fp)
        pos = torch.searchsorted(self.keys, fp).clamp_max(self.keys.numel() - 1)
        return torch.where(self.keys[pos] == fp, self.key_counts[pos], 0)

    def get_extra_state(self) -> Any:
        return {"A": self.A, "keys": self.keys.clone(), "key_counts": self.key_counts.clone()}

    def set_extra_state(self, state: Any) -> None:
        self.A = state["A"]
        self.keys, self.key_counts = state["keys"].clone(), state["key_counts"].clone()
