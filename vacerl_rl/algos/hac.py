"""HACLoss: the loss of one level of Hierarchical Actor-Critic (Levy et al. 2019), after torchrl's DDPGLoss.

As HAC's reference code does it: the critic's output is bounded to ``[-H, 0]`` (the value network
ends in :class:`BoundedQValue`), the TD(0) target ``r + gamma * (1 - terminated) * Q(s', pi(s'), g)``
is clipped to ``[-H, 0]``, and a transition that reaches its goal or is a subgoal penalty carries
``terminated=True`` (discount 0). No target networks: the reference code reports better results
without them, so the target is computed with the current parameters, detached, and there is nothing
for ``SoftUpdate`` to update.
"""

from __future__ import annotations

from copy import deepcopy
from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import TensorDictModule
from tensordict.utils import NestedKey, unravel_key
from torch import nn
from torchrl.modules.tensordict_module.actors import ActorCriticWrapper
from torchrl.objectives.common import LossModule
from torchrl.objectives.utils import ValueEstimators, distance_loss
from torchrl.objectives.value import TD0Estimator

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
    default_value_estimator = ValueEstimators.TD0
    out_keys = ["loss_actor", "loss_value", "pred_value", "target_value"]

    actor_network: TensorDictModule
    value_network: TensorDictModule
    actor_network_params: TensorDictParams
    value_network_params: TensorDictParams
    target_actor_network_params: TensorDictParams | None  # None: no target networks
    target_value_network_params: TensorDictParams | None

    def __init__(self, actor_network: TensorDictModule, value_network: TensorDictModule, *, horizon: int,
                 gamma: float, loss_function: str = "l2") -> None:
        super().__init__()
        if horizon < 1:
            raise ValueError(f"horizon={horizon} is out of range; valid: an integer >= 1")
        self.horizon = float(horizon)
        self.loss_function = loss_function
        actor_critic = ActorCriticWrapper(actor_network, value_network)
        params = TensorDict.from_module(actor_critic)
        meta = params.apply(self._make_meta_params, device=torch.device("meta"), filter_empty=False)
        with meta.to_module(actor_critic, preserve_module_state=False):
            self.__dict__["actor_critic"] = deepcopy(actor_critic)
        self.convert_to_functional(actor_network, "actor_network", create_target_params=False)
        self.convert_to_functional(value_network, "value_network", create_target_params=False,
                                   compare_against=list(actor_network.parameters()))
        self.actor_critic.module[0] = self.actor_network
        self.actor_critic.module[1] = self.value_network
        self.actor_in_keys = actor_network.in_keys
        self.make_value_estimator(ValueEstimators.TD0, gamma=gamma)

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        if self._value_estimator is not None:
            self._value_estimator.set_keys(value=self.tensor_keys.state_action_value, reward=self.tensor_keys.reward,
                                           done=self.tensor_keys.done, terminated=self.tensor_keys.terminated)

    @property
    def in_keys(self) -> list:
        keys = {unravel_key(("next", k)) for k in (self.tensor_keys.reward, self.tensor_keys.done,
                                                   self.tensor_keys.terminated)}
        keys |= {*self.actor_in_keys, *self.value_network.in_keys}
        keys |= {unravel_key(("next", k)) for k in self.actor_in_keys}
        return sorted(keys, key=str)

    def make_value_estimator(self, value_type: ValueEstimators = None, **hyperparams) -> None:
        if value_type not in (None, ValueEstimators.TD0):
            raise NotImplementedError(f"HACLoss uses a TD(0) target; got {value_type}")
        self._value_estimator = TD0Estimator(value_network=self.actor_critic, **hyperparams)
        self._forward_value_estimator_keys()

    def target_value(self, tensordict: TensorDictBase) -> torch.Tensor:
        """``clip(r + gamma * (1 - terminated) * Q(s', pi(s'), g), -H, 0)`` with the current
        parameters, detached."""
        params = TensorDict({"module": {"0": self.actor_network_params.detach(),
                                        "1": self.value_network_params.detach()}}, batch_size=[])
        with torch.no_grad():
            target = self.value_estimator.value_estimate(tensordict.copy(), target_params=params).squeeze(-1)
        return target.clamp(-self.horizon, 0.0)

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        target = self.target_value(tensordict)
        td = tensordict.select(*self.value_network.in_keys, strict=False).detach()
        with self.value_network_params.to_module(self.value_network):
            pred = self.value_network(td).get(self.tensor_keys.state_action_value).squeeze(-1)
        loss_value = distance_loss(pred, target, loss_function=self.loss_function).mean()
        td_actor = tensordict.select(*self.actor_in_keys, *self.value_network.in_keys, strict=False).detach()
        with self.actor_network_params.to_module(self.actor_network):
            td_actor = self.actor_network(td_actor)
        with self.value_network_params.detach().to_module(self.value_network):
            q = self.value_network(td_actor).get(self.tensor_keys.state_action_value).squeeze(-1)
        return TensorDict({"loss_actor": -q.mean(), "loss_value": loss_value, "pred_value": pred.detach(),
                           "target_value": target}, batch_size=[])
