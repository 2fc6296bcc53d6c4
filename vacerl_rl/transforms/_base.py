"""The shared mechanics of the exploration bonus transforms (private).

Every bonus transform computes a bonus for the step ``(o_t, a_t)`` (the observation the action was
taken in) and writes it to ``("next", out_key)``; it never touches the reward.
:class:`AddIntrinsicReward`, the one mixer, adds bonuses to ``("next", "reward")``. The same code runs
in ``env.step`` (``_step``) and on a collected batch (``forward``): batches ``[*B, T]`` are read
time-major, the order in which the envs produced them, so visit counts and bonuses come out
identical. Which layouts give identical values is listed in :class:`IntrinsicRewardTransform`.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import Unbounded
from torchrl.envs.transforms import Transform

from vacerl_rl.causal.steps import step_observation

__all__ = ["IntrinsicRewardTransform", "occurrence_rank", "count_visits", "AddIntrinsicReward"]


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


def count_visits(counts: torch.Tensor, ids: torch.Tensor, update: bool = True) -> torch.Tensor:
    """The visit number of each entry of ``ids`` (``counts`` so far plus its rank in the batch, this
    visit included); with ``update`` the visits are added to ``counts`` in place.

    The one place where a matched batch of steps is counted (the causal and the attention bonus).

    Examples:
        >>> counts = torch.tensor([2, 0])
        >>> count_visits(counts, torch.tensor([1, 0, 1]), update=False).tolist(), counts.tolist()
        ([1, 3, 2], [2, 0])
        >>> count_visits(counts, torch.tensor([1, 0, 1])).tolist(), counts.tolist()
        ([1, 3, 2], [3, 2])
    """
    visits = counts[ids] + occurrence_rank(ids)
    if update:
        counts += torch.bincount(ids, minlength=counts.numel())
    return visits


class IntrinsicRewardTransform(Transform):
    """Base of the bonus transforms: subclasses implement ``_bonus(obs [N, ...], action [N, ...], update)``.

    A transform writes its bonus to ``("next", out_key)`` only; compose it with
    :class:`AddIntrinsicReward` to add the bonus to the reward. :meth:`bonus` gives the values a
    batch of steps would get now without counting them.

    Identical values, for a transform that counts visits (``counts_visits``): in ``env.step`` of one
    env or of a batched env (``SerialEnv``, ``ParallelEnv`` with the transform on the parent, a
    vectorised ``GymEnv``), and in ``forward`` on the collected ``[*B, T]`` batch of the same steps
    (read time-major) or a flat ``[N]`` batch in the order the steps happened. A replay buffer
    samples steps out of order and would count them again: a counting transform in eval mode (which
    ``ReplayBuffer.append_transform`` sets) refuses ``forward`` with an error; store
    ``("next", out_key)`` at collection time and mix it in with :class:`AddIntrinsicReward`, which
    works on a replay buffer. A transform held by a multi-process collector's workers is a copy per
    worker: pass it as the collector's ``postproc`` (it then runs in the main process on each batch)
    so that a graph update reaches it.

    Args:
        obs_key: observation the step is made of.
        action_key: action of the step.
        out_key: where the bonus goes (under ``"next"``).

    Examples:
        >>> class Constant(IntrinsicRewardTransform):
        ...     def _bonus(self, obs, action, update=True):
        ...         return torch.full((obs.shape[0],), 0.5)
        >>> from vacerl_rl.envs import make_env
        >>> env = make_env("FL-4x4", seed=0).append_transform(Constant())
        >>> td = env.rollout(3, break_when_any_done=False)
        >>> td["next", "intrinsic_reward"].squeeze(-1).tolist()
        [0.5, 0.5, 0.5]
    """

    #: the bonus depends on visit counts that every call updates
    counts_visits: bool = False
    #: a step's observation part: ``"observation"`` (``o_t``) or ``"delta"`` (``o_{t+1} - o_t``,
    #: read from ``("next", obs_key)``); a graph-driven transform takes it from its graph
    step_input: str = "observation"

    def __init__(self, obs_key: str = "observation", action_key: str = "action",
                 out_key: str = "intrinsic_reward") -> None:
        super().__init__(in_keys=[obs_key, action_key], out_keys=[out_key])
        self.obs_key, self.action_key, self.out_key = obs_key, action_key, out_key

    # subclasses -----------------------------------------------------------------------------
    def _bonus(self, obs: torch.Tensor, action: torch.Tensor, update: bool = True) -> torch.Tensor:  # pragma: no cover
        raise NotImplementedError

    def bonus(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """``[N]`` bonuses of the steps ``(obs [N, ...], action [N, ...])``, in order, as if they came
        next; counts nothing and changes no state."""
        return self._bonus(obs, action, update=False)

    # the transform contract -----------------------------------------------------------------
    def _obs(self, td: TensorDictBase, next_td: TensorDictBase | None = None) -> torch.Tensor:
        """The step's observation part: ``o_t``, or ``o_{t+1} - o_t`` (``next_td``, or ``td["next"]``)."""
        if self.step_input == "observation":
            return td.get(self.obs_key)
        nxt = (next_td if next_td is not None else td.get("next")).get(self.obs_key)
        return step_observation(td.get(self.obs_key), nxt, self.step_input)

    def _flat(self, td: TensorDictBase, time_major: bool, next_td: TensorDictBase | None = None):
        obs, action = self._obs(td, next_td), td.get(self.action_key)
        bd = td.batch_dims
        if time_major and bd >= 2:  # [*B, T] -> [T, *B]: the order the envs produced the steps
            obs, action = obs.movedim(bd - 1, 0), action.movedim(bd - 1, 0)
        lead = obs.shape[:bd]
        n = int(torch.Size(lead).numel())
        return obs.reshape(n, *obs.shape[bd:]), action.reshape(n, *action.shape[bd:]), lead

    def _write(self, next_td: TensorDictBase, bonus: torch.Tensor | float) -> None:
        """Writes the bonus (a tensor of the steps, or one step's number) on the reward's shape,
        dtype and device."""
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

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        obs, action, lead = self._flat(tensordict, time_major=False, next_td=next_tensordict)
        self._write(next_tensordict, self._bonus(obs, action).reshape(lead))
        return next_tensordict

    def _check_forward(self) -> None:
        if self.counts_visits and not self.training:
            raise RuntimeError(
                f"{type(self).__name__} counts visits, so recomputing it on a replay-buffer sample (random "
                "order, steps counted again) would give other values than at collection time. Store "
                f"('next', {self.out_key!r}) when collecting and add it with AddIntrinsicReward on the buffer, "
                "or call .bonus(obs, action) for read-only values. (This transform is in eval mode, which "
                "ReplayBuffer.append_transform sets; call .train() to apply it to a batch in step order.)")

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Applies the transform to a batch ``[*B, T]`` (or a flat batch in step order) that has ``"next"``."""
        self._check_forward()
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
    """The mixer: adds ``scale * ("next", in_key)`` to ``("next", "reward")``.

    Works in an env (after a bonus transform, e.g. in a ``Compose``), on a collected batch and on a
    replay-buffer sample that stored the bonus. torchrl's ``RNDTransform`` writes its bonus to the
    same default key.

    Args:
        in_key: the bonus key (under ``"next"``).
        scale: factor on the bonus (1: the bonus as written).

    Examples:
        >>> from tensordict import TensorDict
        >>> td = TensorDict({"next": {"reward": torch.ones(2, 1), "intrinsic_reward": torch.full((2, 1), .5)}}, [2])
        >>> AddIntrinsicReward(scale=2.0)(td)["next", "reward"].squeeze(-1).tolist()
        [2.0, 2.0]
    """

    def __init__(self, in_key: str = "intrinsic_reward", scale: float = 1.0) -> None:
        super().__init__(in_keys=[in_key], out_keys=["reward"])
        self.in_key = in_key
        self.scale = float(scale)

    def _mix(self, next_td: TensorDictBase) -> TensorDictBase:
        reward = next_td.get("reward")
        bonus = next_td.get(self.in_key).reshape(reward.shape)
        next_td.set("reward", reward + self.scale * bonus)
        return next_td

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        return self._mix(next_tensordict)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Mixes the bonus into the reward of a batch (or a replay-buffer sample) that has ``"next"``."""
        self._mix(tensordict.get("next"))
        return tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return tensordict_reset
