"""HACLoss on a hand-made batch: the bounded critic, the clipped TD(0) target, discount 0 on reached
goals and on subgoal penalties, and which parameters each loss trains."""

import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn

from vacerl_rl.algos.hac import BoundedQValue, HACLoss

H, GAMMA = 5, 0.9


def _modules():
    torch.manual_seed(0)
    actor_net = nn.Linear(3, 2)
    critic_net = nn.Linear(5, 1)
    actor = TensorDictModule(actor_net, ["obs"], ["action"])
    critic = TensorDictModule(BoundedQValue(critic_net, H), ["obs", "action"], ["state_action_value"])
    return actor, critic, actor_net, critic_net


def test_target_is_clipped_td0_with_discount_0_on_reached_goals_and_penalties():
    actor, critic, actor_net, critic_net = _modules()
    loss = HACLoss(actor, critic, horizon=H, gamma=GAMMA)
    obs, nxt = torch.randn(4, 3), torch.randn(4, 3)
    reward = torch.tensor([[-1.0], [0.0], [-float(H)], [-float(H)]])
    terminated = torch.tensor([[False], [True], [True], [False]])  # plain step, goal reached, penalty, deep miss
    td = TensorDict({"obs": obs, "action": torch.randn(4, 2),
                     "next": {"obs": nxt, "reward": reward, "terminated": terminated, "done": terminated.clone()}}, [4])
    out = loss(td)
    with torch.no_grad():
        q_next = -H * torch.sigmoid(critic_net(torch.cat([nxt, actor_net(nxt)], -1))).squeeze(-1)
        expected = (reward.squeeze(-1) + GAMMA * (~terminated.squeeze(-1)).float() * q_next).clamp(-H, 0)
    torch.testing.assert_close(out["target_value"], expected)
    assert out["target_value"][1] == 0.0 and out["target_value"][2] == -H  # reached: 0; penalty: -H
    assert out["target_value"][3] == -H  # -H + gamma * q < -H: clipped
    with torch.no_grad():
        pred = -H * torch.sigmoid(critic_net(torch.cat([obs, td["action"]], -1))).squeeze(-1)
    torch.testing.assert_close(out["pred_value"], pred)
    torch.testing.assert_close(out["loss_value"], ((pred - expected) ** 2).mean())
    assert ((out["pred_value"] <= 0) & (out["pred_value"] >= -H)).all()


def test_each_loss_trains_its_own_network():
    actor, critic, _, _ = _modules()
    loss = HACLoss(actor, critic, horizon=H, gamma=GAMMA)
    td = TensorDict({"obs": torch.randn(6, 3), "action": torch.randn(6, 2),
                     "next": {"obs": torch.randn(6, 3), "reward": -torch.ones(6, 1),
                              "terminated": torch.zeros(6, 1, dtype=torch.bool),
                              "done": torch.zeros(6, 1, dtype=torch.bool)}}, [6])
    out = loss(td)
    out["loss_actor"].backward(retain_graph=True)
    actor_grads = [p.grad for p in loss.actor_network_params.values(True, True)]
    critic_grads = [p.grad for p in loss.value_network_params.values(True, True)]
    assert all(g is not None and g.abs().sum() > 0 for g in actor_grads)
    assert all(g is None for g in critic_grads)  # the actor's loss does not move the critic
    loss.zero_grad()
    out["loss_value"].backward()
    assert all(p.grad is None or p.grad.abs().sum() == 0 for p in loss.actor_network_params.values(True, True))
    assert all(p.grad is not None for p in loss.value_network_params.values(True, True))
