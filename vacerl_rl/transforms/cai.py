"""CAIRewardTransform: the CAI baseline, causal action influence on reaching the goal step.

After Seitzer et al. (2021), adapted as the VACERL paper describes: the influence is measured
against the goal-reaching step instead of known object coordinates. A 2-layer MLP estimates
``p(o, a) = P(the goal step is reached later in the episode | o, a)``; the influence of the action
taken is ``KL(Bern(p(o, a)) || Bern(p̄(o)))`` with ``p̄(o)`` the mean of ``p(o, a')`` over all
actions (the uniform-policy marginal, as in CAI), and ``r+ = alpha * KL``.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torch import nn

from vacerl_rl.causal.steps import step_vectors
from vacerl_rl.transforms._base import IntrinsicRewardTransform

__all__ = ["CAIRewardTransform", "goal_reached_later"]


def goal_reached_later(batch: TensorDictBase) -> torch.Tensor:
    """Label of each step of a collector batch: its trajectory reaches ``success`` at this step
    or later within the batch (a trajectory cut by the batch's end counts as not reaching it).

    Returns:
        bool tensor of the batch's shape.
    """
    traj = batch.get(("collector", "traj_ids")).reshape(-1)
    success = batch.get(("next", "success")).reshape(-1).bool()
    t = torch.arange(traj.numel())
    if batch.batch_dims >= 2:  # positions along time, per env row
        t = torch.arange(batch.shape[-1]).expand(batch.shape).reshape(-1)
    uniq, inv = torch.unique(traj, return_inverse=True)
    last_success = torch.full((uniq.numel(),), -1, dtype=torch.long)
    last_success.scatter_reduce_(0, inv, torch.where(success, t, torch.full_like(t, -1)), "amax")
    return (t <= last_success[inv]).reshape(batch.shape)


class CAIRewardTransform(IntrinsicRewardTransform):
    """``r+ = alpha * KL(Bern(p(o, a)) || Bern(mean_a' p(o, a')))`` from a 2-layer MLP ``p``.

    No bonus until :meth:`fit` has run once.

    Args:
        obs_dim: flat observation size.
        n_actions: number of discrete actions.
        alpha: bonus scale.
        hidden: MLP width.

    Examples:
        >>> t = CAIRewardTransform(obs_dim=4, n_actions=2, alpha=1.0)
        >>> obs = torch.eye(4)[[0, 1, 2, 3] * 8]; act = torch.tensor([0, 1] * 16)
        >>> _ = t.fit(obs, act, (obs[:, 3] == 1) & (act == 1), epochs=200)
        >>> r = t.bonus(obs[:4], torch.tensor([1, 1, 1, 1]))
        >>> bool(r[3] > r[0])
        True
    """

    def __init__(self, obs_dim: int, n_actions: int, alpha: float = 0.001, hidden: int = 64, **kwargs) -> None:
        super().__init__(**kwargs)
        self.alpha, self.n_actions = float(alpha), int(n_actions)
        self.model = nn.Sequential(nn.Linear(obs_dim + n_actions, hidden), nn.ReLU(), nn.Linear(hidden, 1))
        self.register_buffer("fitted", torch.zeros((), dtype=torch.bool))

    def probs(self, obs: torch.Tensor) -> torch.Tensor:
        """``[N, A]``: ``p(o, a)`` for every action."""
        o = obs.reshape(obs.shape[0], -1).float()
        N, A = o.shape[0], self.n_actions
        every = torch.cat([o[:, None].expand(N, A, -1), torch.eye(A).expand(N, A, A)], -1)
        return torch.sigmoid(self.model(every)).squeeze(-1)

    @torch.no_grad()
    def _bonus(self, obs: torch.Tensor, action: torch.Tensor, update: bool = True) -> torch.Tensor:
        if not bool(self.fitted):
            return torch.zeros(obs.shape[0])
        p_all = self.probs(obs).clamp(1e-6, 1 - 1e-6)
        p = p_all.gather(1, action.long().reshape(-1, 1)).squeeze(1)
        q = p_all.mean(1)
        kl = p * (p / q).log() + (1 - p) * ((1 - p) / (1 - q)).log()
        return self.alpha * kl

    def fit(self, obs: torch.Tensor, action: torch.Tensor, label: torch.Tensor, epochs: int = 20,
            lr: float = 1e-3, batch_size: int = 256, generator: torch.Generator | None = None) -> float:
        """Trains ``p`` by class-balanced binary cross-entropy; returns the last loss."""
        x = step_vectors(obs.reshape(obs.shape[0], -1), action.reshape(-1), self.n_actions)
        y = label.reshape(-1).float()
        pos = float(y.sum())
        pos_weight = torch.tensor((y.numel() - pos) / pos) if pos > 0 else torch.tensor(1.0)
        opt = torch.optim.Adam(self.model.parameters(), lr=lr)
        loss_fn = nn.BCEWithLogitsLoss(pos_weight=pos_weight)
        loss = torch.tensor(float("nan"))
        with torch.enable_grad():
            for _ in range(epochs):
                perm = torch.randperm(y.numel(), generator=generator)
                for s in range(0, y.numel(), batch_size):
                    i = perm[s:s + batch_size]
                    loss = loss_fn(self.model(x[i]).squeeze(-1), y[i])
                    opt.zero_grad(set_to_none=True)
                    loss.backward()
                    opt.step()
        self.fitted.fill_(True)
        return float(loss.detach())
