"""Goal-conditioned actor and critic networks for the Fetch tasks (DDPG+HER and every HAC level)."""

from __future__ import annotations

from typing import Sequence

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.modules import MLP, ValueOperator
from torchrl.objectives.common import LossModule

from vacerl_rl.algos.hac import BoundedQValue

__all__ = ["RunningNorm", "BoxTanh", "ConcatMLP", "make_goal_actor", "make_goal_critic", "ActorCriticOptimizer"]


class RunningNorm(nn.Module):
    """Whitens its input with a running mean and std, clipped to ``[-clip, clip]`` (Plappert et al.
    2018 normalise observations and goals so): Fetch positions differ by centimetres around ~1 m,
    which an unnormalised critic cannot tell apart. The statistics change only through
    :meth:`update` and travel in ``state_dict``.

    Examples:
        >>> norm = RunningNorm(2)
        >>> norm.update(torch.tensor([[1.0, 10.0], [3.0, 30.0]]))
        >>> norm(torch.tensor([[2.0, 20.0]])).tolist()
        [[0.0, 0.0]]
    """

    def __init__(self, dim: int, clip: float = 5.0, eps: float = 1e-2) -> None:
        super().__init__()
        self.clip, self.eps = float(clip), float(eps)
        self.register_buffer("count", torch.zeros(()))
        self.register_buffer("total", torch.zeros(dim))
        self.register_buffer("total_sq", torch.zeros(dim))

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        x = x.reshape(-1, x.shape[-1]).double()
        self.count += x.shape[0]
        self.total += x.sum(0).float()
        self.total_sq += (x * x).sum(0).float()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if float(self.count) == 0:
            return x.clamp(-self.clip, self.clip)
        mean = self.total / self.count
        std = (self.total_sq / self.count - mean * mean).clamp_min(self.eps ** 2).sqrt()
        return ((x - mean) / std).clamp(-self.clip, self.clip)


class ConcatMLP(nn.Module):
    """An MLP on the concatenation of its inputs (``[*B, sum(d_i)] -> [*B, out]``); ``norms``
    whiten the first inputs (observation, goal) before the concatenation."""

    def __init__(self, in_features: int, out_features: int, hidden: int, layers: int,
                 norms: Sequence[RunningNorm] = ()) -> None:
        super().__init__()
        self.mlp = MLP(in_features=in_features, out_features=out_features, num_cells=[hidden] * layers,
                       activation_class=nn.ReLU)
        self.norms = nn.ModuleList(norms)

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        inputs = [norm(x) for norm, x in zip(self.norms, inputs)] + list(inputs[len(self.norms):])
        return self.mlp(torch.cat(inputs, -1))


class BoxTanh(nn.Module):
    """``center + half_range * tanh(net(...))``: an output inside the box ``[low, high]``.

    Examples:
        >>> m = BoxTanh(ConcatMLP(2, 3, 8, 1), low=[-1, 0, 1], high=[1, 2, 5])
        >>> y = m(torch.randn(4, 2) * 100)
        >>> bool(((y >= torch.tensor([-1., 0, 1])) & (y <= torch.tensor([1., 2, 5]))).all())
        True
    """

    def __init__(self, net: nn.Module, low: Sequence[float] | torch.Tensor, high: Sequence[float] | torch.Tensor) -> None:
        super().__init__()
        low, high = torch.as_tensor(low, dtype=torch.float32), torch.as_tensor(high, dtype=torch.float32)
        self.net = net
        self.register_buffer("center", (high + low) / 2)
        self.register_buffer("half_range", (high - low) / 2)

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        return self.center + self.half_range * torch.tanh(self.net(*inputs))


def make_goal_actor(obs_dim: int, goal_dim: int, low: torch.Tensor, high: torch.Tensor, hidden: int,
                    layers: int, out_key: str = "action", norms: Sequence[RunningNorm] = ()) -> TensorDictModule:
    """A deterministic actor ``(observation, desired_goal) -> action`` inside ``[low, high]``."""
    net = BoxTanh(ConcatMLP(obs_dim + goal_dim, int(low.numel()), hidden, layers, norms), low, high)
    return TensorDictModule(net, in_keys=["observation", "desired_goal"], out_keys=[out_key])


def make_goal_critic(obs_dim: int, goal_dim: int, act_dim: int, hidden: int, layers: int,
                     horizon: int | None = None, norms: Sequence[RunningNorm] = ()) -> TensorDictModule:
    """A critic ``(observation, desired_goal, action) -> state_action_value``; with ``horizon``
    its values are bounded to ``[-horizon, 0]`` (:class:`~vacerl_rl.algos.hac.BoundedQValue`)."""
    net: nn.Module = ConcatMLP(obs_dim + goal_dim + act_dim, 1, hidden, layers, norms)
    if horizon is not None:
        net = BoundedQValue(net, horizon, concat=False)
    return ValueOperator(net, in_keys=["observation", "desired_goal", "action"])


class ActorCriticOptimizer:
    """Adam on a loss module's actor and critic parameters, and one update on a batch: one backward
    pass through both losses (the actor's loss reads the critic with detached parameters, so each
    optimiser sees only its own loss's gradients), then both steps.

    Examples:
        >>> from tensordict import TensorDict
        >>> from vacerl_rl.algos.hac import HACLoss
        >>> lo, hi = -torch.ones(2), torch.ones(2)
        >>> loss = HACLoss(make_goal_actor(3, 1, lo, hi, 8, 1), make_goal_critic(3, 1, 2, 8, 1, horizon=5),
        ...                horizon=5, gamma=0.9)
        >>> opt = ActorCriticOptimizer(loss, lr=1e-3)
        >>> batch = TensorDict({"observation": torch.randn(4, 3), "desired_goal": torch.randn(4, 1),
        ...     "action": torch.rand(4, 2), "next": {"observation": torch.randn(4, 3), "desired_goal": torch.randn(4, 1),
        ...     "reward": -torch.ones(4, 1), "done": torch.zeros(4, 1, dtype=torch.bool),
        ...     "terminated": torch.zeros(4, 1, dtype=torch.bool)}}, [4])
        >>> loss_actor, loss_value = opt.step(batch)
        >>> loss_value > 0
        True
    """

    def __init__(self, loss: LossModule, lr: float) -> None:
        self.loss = loss
        # foreach: one kernel per op over all parameters, the same numbers as the per-tensor loop
        self.actor = torch.optim.Adam(self._trainable(loss.actor_network_params), lr=lr, foreach=True)
        self.critic = torch.optim.Adam(self._trainable(loss.value_network_params), lr=lr, foreach=True)

    @staticmethod
    def _trainable(params) -> list[torch.Tensor]:
        """The tensors that take gradients, each once (the networks' buffers, such as the running
        statistics of a shared :class:`RunningNorm`, are in ``params`` too)."""
        return list({id(p): p for p in params.values(True, True) if p.requires_grad}.values())

    def step(self, batch) -> tuple[float, float]:
        """One update; returns ``(loss_actor, loss_value)``."""
        out = self.loss(batch)
        self.critic.zero_grad()
        self.actor.zero_grad()
        (out["loss_value"] + out["loss_actor"]).backward()
        self.critic.step()
        self.actor.step()
        return out["loss_actor"].item(), out["loss_value"].item()

    def state_dict(self) -> dict:
        return {"actor": self.actor.state_dict(), "critic": self.critic.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
