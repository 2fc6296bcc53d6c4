"""Hindsight relabelling through torchrl's ``HERReplayBuffer``, with the keys that give SB3's offsets.

With its default keys, torchrl 0.15's ``HERReplayBuffer`` reads the "future" goal from the achieved
goal *before* the step: the relabelled goal is the transition's own starting point (offset 0) with
probability 1/(steps left in the episode), and the episode's final achieved goal is never drawn. Reading it from
``("next", "achieved_goal")`` gives offsets 1..T as stable-baselines3 and baselines do
(``tests/test_her.py`` pins both). The buffer relabels the reward, not ``terminated``:
:class:`SuccessTerminates`, applied to a sample, sets it where a learner built on this buffer needs
a reached goal to end the bootstrap (a HAC-style level; :class:`~vacerl_rl.algos.HACAgent` writes
its own relabelled transitions with ``terminated`` and does not use the buffer). DDPG+HER on Fetch
keeps the time-limit semantics and does not use it.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import HERReplayBuffer, LazyTensorStorage
from torchrl.envs.transforms import Transform

__all__ = ["make_her_buffer", "compute_reward_fn", "SuccessTerminates"]


def compute_reward_fn(compute_reward: Callable) -> Callable[[TensorDictBase], torch.Tensor]:
    """The reward of a relabelled transition from a gymnasium-robotics ``compute_reward(achieved,
    desired, info)``, reading the achieved goal after the step.

    Examples:
        >>> from tensordict import TensorDict
        >>> fn = compute_reward_fn(lambda a, d, info: -(np.linalg.norm(a - d, axis=-1) > 0.05).astype(np.float32))
        >>> td = TensorDict({"desired_goal": torch.zeros(2, 3), "next": {"achieved_goal": torch.tensor([[0., 0, 0], [1, 0, 0]])}}, [2])
        >>> fn(td).squeeze(-1).tolist()
        [-0.0, -1.0]
    """

    def reward_fn(td: TensorDictBase) -> torch.Tensor:
        achieved = td.get(("next", "achieved_goal")).detach().cpu().numpy()
        desired = td.get("desired_goal").detach().cpu().numpy()
        r = np.asarray(compute_reward(achieved, desired, None), dtype=np.float32)
        return torch.from_numpy(r).reshape(*td.batch_size, 1)

    return reward_fn


def make_her_buffer(reward_fn: Callable[[TensorDictBase], torch.Tensor], capacity: int, batch_size: int,
                    her_ratio: float = 0.8, strategy: str = "future") -> HERReplayBuffer:
    """A 1-D ``HERReplayBuffer`` of transitions that relabels with the achieved goal after the step.

    Args:
        reward_fn: the relabelled transition's reward (e.g. :func:`compute_reward_fn`).
        capacity: transitions kept.
        batch_size: transitions per ``sample()``.
        her_ratio: the relabelled share of a sample (0.8: 4 relabelled goals per real one).
        strategy: torchrl's hindsight strategy (``future``, ``final``, ``episode``, ``random``).
    """
    if not 0.0 <= her_ratio <= 1.0:
        raise ValueError(f"her_ratio={her_ratio} is out of range; valid: a number in [0, 1]")
    return HERReplayBuffer(reward_fn=reward_fn, her_ratio=her_ratio, strategy=strategy,
                           achieved_goal_key=("next", "achieved_goal"), storage=LazyTensorStorage(capacity),
                           batch_size=batch_size)


class SuccessTerminates(Transform):
    """Sets ``("next", "terminated")`` where the (relabelled) reward equals ``success_reward``: for a
    goal-conditioned learner whose reached goals end the value's bootstrap (discount 0).

    Apply it to a sample (``SuccessTerminates()(rb.sample())``): a transform appended to a
    ``HERReplayBuffer`` runs before the relabelling and would see the stored rewards.

    Examples:
        >>> from tensordict import TensorDict
        >>> td = TensorDict({"next": {"reward": torch.tensor([[0.], [-1.]]), "terminated": torch.zeros(2, 1, dtype=torch.bool)}}, [2])
        >>> SuccessTerminates()(td)["next", "terminated"].squeeze(-1).tolist()
        [True, False]
    """

    def __init__(self, success_reward: float = 0.0) -> None:
        super().__init__(in_keys=[("next", "reward")], out_keys=[("next", "terminated")])
        self.success_reward = float(success_reward)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        reward = tensordict.get(("next", "reward"))
        reached = (reward == self.success_reward).reshape(reward.shape)
        old = tensordict.get(("next", "terminated"), torch.zeros_like(reached))
        tensordict.set(("next", "terminated"), reached | old.bool().reshape(reached.shape))
        return tensordict
