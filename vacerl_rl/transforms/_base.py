"""The shared mechanics of the exploration reward transforms (private).

Every exploration transform computes a bonus for the step ``(o_t, a_t)`` (the observation the
action was taken in), writes it to ``("next", out_key)`` and, unless told to keep it apart, adds it
to ``("next", "reward")``. The same code runs in ``env.step`` (``_step``) and on a collected batch
or a replay-buffer sample (``forward``): batches ``[*B, T]`` are read time-major, the order in which
the envs produced them, so visit counts and rewards come out identical.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import Unbounded
from torchrl.envs.transforms import Transform

__all__ = ["IntrinsicRewardTransform", "occurrence_rank", "AddIntrinsicReward"]


def occurrence_rank(ids: torch.Tensor) -> torch.Tensor:
    """1-based rank of each entry among the earlier entries with the same id (one sort, no loop).

    Examples:
        >>> occurrence_rank(torch.tensor([3, 1, 3, 3, 1])).tolist()
        [1, 1, 2, 3, 2]
    """
    n = ids.shape[0]
    if n == 0:
        return torch.zeros(0, dtype=torch.long)
    order = torch.sort(ids, stable=True).indices
    s = ids[order]
    pos = torch.arange(n)
    start = torch.ones(n, dtype=torch.bool)
    start[1:] = s[1:] != s[:-1]
    group_start = torch.cummax(torch.where(start, pos, torch.zeros_like(pos)), 0).values
    rank = torch.empty(n, dtype=torch.long)
    rank[order] = pos - group_start + 1
    return rank


class IntrinsicRewardTransform(Transform):
    """Base of the bonus transforms: subclasses implement ``_bonus(obs [N, ...], action [N, ...])``.

    Args:
        obs_key: observation the step is made of.
        action_key: action of the step.
        out_key: where the bonus goes (under ``"next"``).
        add_to_reward: also add the bonus to ``("next", "reward")``.

    Examples:
        >>> class Constant(IntrinsicRewardTransform):
        ...     def _bonus(self, obs, action):
        ...         return torch.full((obs.shape[0],), 0.5)
        >>> from vacerl_rl.envs import make_env
        >>> td = make_env("FL-4x4", seed=0).append_transform(Constant()).rollout(3, break_when_any_done=False)
        >>> td["next", "intrinsic_reward"].squeeze(-1).tolist()
        [0.5, 0.5, 0.5]
    """

    def __init__(self, obs_key: str = "observation", action_key: str = "action",
                 out_key: str = "intrinsic_reward", add_to_reward: bool = True) -> None:
        super().__init__(in_keys=[obs_key, action_key], out_keys=[out_key])
        self.obs_key, self.action_key, self.out_key = obs_key, action_key, out_key
        self.add_to_reward = add_to_reward

    # subclasses -----------------------------------------------------------------------------
    def _bonus(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:  # pragma: no cover
        raise NotImplementedError

    # the transform contract -----------------------------------------------------------------
    def _flat(self, td: TensorDictBase, time_major: bool):
        obs, action = td.get(self.obs_key), td.get(self.action_key)
        bd = td.batch_dims
        if time_major and bd >= 2:  # [*B, T] -> [T, *B]: the order the envs produced the steps
            obs, action = obs.movedim(bd - 1, 0), action.movedim(bd - 1, 0)
        lead = obs.shape[:bd]
        n = int(torch.Size(lead).numel())
        return obs.reshape(n, *obs.shape[bd:]), action.reshape(n, *action.shape[bd:]), lead

    def _write(self, next_td: TensorDictBase, bonus: torch.Tensor | float) -> None:
        """Writes the bonus (a tensor of the steps, or one step's number) on the reward's shape,
        dtype and device, and adds it to the reward unless kept apart."""
        reward = next_td.get("reward", None)
        if reward is not None:
            shape, dtype, device = reward.shape, reward.dtype, reward.device
        else:
            shape, dtype, device = (*next_td.batch_size, 1), torch.float32, next_td.device
        if isinstance(bonus, float):
            bonus = torch.full(shape, bonus, dtype=dtype, device=device)
        else:
            bonus = bonus.reshape(shape).to(device or bonus.device, dtype)
        next_td.set(self.out_key, bonus)
        if self.add_to_reward and reward is not None:
            next_td.set("reward", reward + bonus)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        obs, action, lead = self._flat(tensordict, time_major=False)
        self._write(next_tensordict, self._bonus(obs, action).reshape(lead))
        return next_tensordict

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Applies the transform to a batch ``[*B, T]`` (or a flat sample) that has ``"next"``."""
        obs, action, lead = self._flat(tensordict, time_major=True)
        bonus = self._bonus(obs, action).reshape(lead)
        if tensordict.batch_dims >= 2:
            bonus = bonus.movedim(0, tensordict.batch_dims - 1)
        self._write(tensordict.get("next"), bonus)
        return tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return tensordict_reset

    def transform_reward_spec(self, reward_spec):
        shape = reward_spec["reward"].shape if "reward" in reward_spec.keys() else (1,)
        reward_spec[self.out_key] = Unbounded(shape=shape, dtype=torch.float32, device=reward_spec.device)
        return reward_spec


class AddIntrinsicReward(Transform):
    """Adds ``scale * ("next", in_key)`` to the reward (for torchrl's ``RNDTransform``, which only
    writes its bonus).

    Examples:
        >>> from torchrl.envs import TransformedEnv, Compose
        >>> t = AddIntrinsicReward(scale=0.5)
    """

    def __init__(self, in_key: str = "intrinsic_reward", scale: float = 1.0) -> None:
        super().__init__(in_keys=[in_key], out_keys=["reward"])
        self.scale = float(scale)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        reward = next_tensordict.get("reward")
        bonus = next_tensordict.get(self.in_keys[0]).reshape(reward.shape)
        next_tensordict.set("reward", reward + self.scale * bonus)
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return tensordict_reset
