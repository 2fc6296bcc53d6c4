"""HACLoss: the loss of one level of Hierarchical Actor-Critic (Levy et al. 2019), after torchrl's DDPGLoss.

As HAC's reference code does it: the critic's output is bounded to ``[-H, 0]`` (the value network
ends in :class:`BoundedQValue`), the TD(0) target ``r + gamma * (1 - terminated) * Q(s', pi(s'), g)``
is clipped to ``[-H, 0]``, and a transition that reaches its goal or is a subgoal penalty carries
``terminated=True`` (discount 0). No target networks: the reference code reports better results
without them, so the target is computed with the current parameters, detached, and there is nothing
for ``SoftUpdate`` to update.

The loss calls its two networks on plain tensors, the modules' own parameters in place (no
functional copy swapped in per call): one update of a Fetch level costs a fraction of what the
tensordict path costs (docs/design.md, "Speed").
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule
from tensordict.utils import NestedKey, unravel_key
from torch import nn
from torchrl.objectives.common import LossModule
from torchrl.objectives.utils import distance_loss
from torchrl.objectives.value.functional import td0_return_estimate

__all__ = ["BoundedQValue", "HACLoss"]


class BoundedQValue(nn.Module):
    """``-H * sigmoid(net(...))``: a critic whose values lie in ``[-H, 0]``. With ``concat`` the
    inputs are concatenated for ``net``.

    Examples:
        >>> q = BoundedQValue(nn.Linear(3, 1), horizon=10)
        >>> v = q(torch.randn(5, 3))
        >>> bool(((v <= 0) & (v >= -10)).all())
        True
    """

    def __init__(self, net: nn.Module, horizon: int, concat: bool = True) -> None:
        super().__init__()
        self.net, self.horizon, self.concat = net, float(horizon), bool(concat)

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        if self.concat:  # ``net`` takes one tensor; with ``concat=False`` it takes the inputs as they come
            inputs = (torch.cat(inputs, -1),) if len(inputs) > 1 else inputs
        return -self.horizon * torch.sigmoid(self.net(*inputs))


class HACLoss(LossModule):
    """One HAC level: a deterministic actor and a goal-conditioned critic bounded to ``[-H, 0]``.

    Args:
        actor_network: writes the action (a subgoal for upper levels) from the state and goal.
        value_network: writes ``state_action_value`` from the state, goal and action; its output
            should be bounded (:class:`BoundedQValue`).
        horizon: ``H``, the attempts per level: the bound of the values and of the target.
        gamma: the discount of the TD(0) target.
        loss_function: the critic's distance (``"l2"``, ``"smooth_l1"``, ``"l1"``).

    Examples:
        >>> from tensordict.nn import TensorDictModule
        >>> actor = TensorDictModule(nn.Sequential(nn.Linear(4, 2), nn.Tanh()), ["obs"], ["action"])
        >>> critic = TensorDictModule(BoundedQValue(nn.Linear(6, 1), 5), ["obs", "action"], ["state_action_value"])
        >>> loss = HACLoss(actor, critic, horizon=5, gamma=0.95)
        >>> td = TensorDict({"obs": torch.randn(8, 4), "action": torch.randn(8, 2),
        ...     "next": {"obs": torch.randn(8, 4), "reward": -torch.ones(8, 1),
        ...              "done": torch.zeros(8, 1, dtype=torch.bool), "terminated": torch.zeros(8, 1, dtype=torch.bool)}}, [8])
        >>> out = loss(td)
        >>> sorted(out.keys())[:3]
        ['loss_actor', 'loss_value', 'pred_value']
        >>> bool((out["target_value"] >= -5).all() and (out["target_value"] <= 0).all())
        True
    """

    @dataclass
    class _AcceptedKeys:
        """The tensordict keys ``set_keys`` can change.

        Attributes:
            state_action_value: the critic's output. Defaults to ``"state_action_value"``.
            reward: the reward (under ``"next"``). Defaults to ``"reward"``.
            done: the done flag (under ``"next"``). Defaults to ``"done"``.
            terminated: discount 0 when set: the goal was reached, or a subgoal penalty.
                Defaults to ``"terminated"``.
        """

        state_action_value: NestedKey = "state_action_value"
        reward: NestedKey = "reward"
        done: NestedKey = "done"
        terminated: NestedKey = "terminated"

    tensor_keys: _AcceptedKeys
    default_keys = _AcceptedKeys
    out_keys = ["loss_actor", "loss_value", "pred_value", "target_value"]

    actor_network: TensorDictModule
    value_network: TensorDictModule

    def __init__(self, actor_network: TensorDictModule, value_network: TensorDictModule, *, horizon: int,
                 gamma: float, loss_function: str = "l2") -> None:
        super().__init__()
        if horizon < 1:
            raise ValueError(f"horizon={horizon} is out of range; valid: an integer >= 1")
        self.horizon, self.gamma = float(horizon), float(gamma)
        self.loss_function = loss_function
        self.actor_network, self.value_network = actor_network, value_network
        self.actor_in_keys = list(actor_network.in_keys)
        self._action_keys = set(actor_network.out_keys)

    @property
    def actor_network_params(self) -> TensorDict:
        """The actor's parameters (the module's own tensors, not copies)."""
        return TensorDict.from_module(self.actor_network)

    @property
    def value_network_params(self) -> TensorDict:
        """The critic's parameters (the module's own tensors, not copies)."""
        return TensorDict.from_module(self.value_network)

    @property
    def in_keys(self) -> list:
        keys = {unravel_key(("next", k)) for k in (self.tensor_keys.reward, self.tensor_keys.done,
                                                   self.tensor_keys.terminated)}
        keys |= {*self.actor_in_keys, *self.value_network.in_keys}
        keys |= {unravel_key(("next", k)) for k in self.actor_in_keys}
        return sorted(keys, key=str)

    def _act(self, tensordict: TensorDictBase, prefix: tuple = ()) -> torch.Tensor:
        return self.actor_network.module(*(tensordict.get((*prefix, k)) for k in self.actor_in_keys))

    def _q(self, tensordict: TensorDictBase, prefix: tuple, action: torch.Tensor | None) -> torch.Tensor:
        """The critic on the inputs under ``prefix``, ``action`` in place of the actor's output when given."""
        inputs = [action if action is not None and k in self._action_keys else tensordict.get((*prefix, k))
                  for k in self.value_network.in_keys]
        return self.value_network.module(*inputs).squeeze(-1)

    def target_value(self, tensordict: TensorDictBase) -> torch.Tensor:
        """``clip(r + gamma * (1 - terminated) * Q(s', pi(s'), g), -H, 0)`` with the current
        parameters, detached."""
        with torch.no_grad():
            q_next = self._q(tensordict, ("next",), self._act(tensordict, ("next",)))
            reward = tensordict.get(("next", self.tensor_keys.reward)).reshape(q_next.shape)
            terminated = tensordict.get(("next", self.tensor_keys.terminated)).reshape(q_next.shape)
            target = td0_return_estimate(self.gamma, q_next, reward, terminated=terminated)
        return target.clamp(-self.horizon, 0.0)

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        target = self.target_value(tensordict)
        pred = self._q(tensordict, (), None)
        loss_value = distance_loss(pred, target, loss_function=self.loss_function).mean()
        critic_params = [p for p in self.value_network.parameters() if p.requires_grad]
        for p in critic_params:  # the actor's loss reads the critic without training it
            p.requires_grad_(False)
        try:
            q = self._q(tensordict, (), self._act(tensordict))
        finally:
            for p in critic_params:
                p.requires_grad_(True)
        return TensorDict({"loss_actor": -q.mean(), "loss_value": loss_value, "pred_value": pred.detach(),
                           "target_value": target}, batch_size=[])
