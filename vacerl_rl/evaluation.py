"""Evaluation with one definition of success for every agent (docs/design.md, "The outer loop").

An episode succeeds when the env's ``("next", "success")`` flag is set at its last step (the step
whose ``("next", "done")`` ends it). On the discrete tasks reaching the goal ends the episode, so
this is the goal step; on the Fetch tasks, whose episodes end only at their time limit, it is the
gripper's or the object's place at the end, as gymnasium-robotics reports ``is_success``.
"""

from __future__ import annotations

from typing import Callable

import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase, ExplorationType, set_exploration_type

__all__ = ["episode_successes", "evaluate_episodes", "evaluate_policy"]


def episode_successes(batch: TensorDictBase) -> int:
    """The number of episodes in ``batch`` that end in success (success at their last step).

    Examples:
        >>> from tensordict import TensorDict
        >>> td = TensorDict({"next": {"success": torch.tensor([True, False, True]),
        ...                           "done": torch.tensor([False, True, True])}}, [3])
        >>> episode_successes(td)
        1
    """
    return int((batch["next", "success"].reshape(-1) & batch["next", "done"].reshape(-1)).sum())


def evaluate_episodes(rollout: Callable[[], TensorDictBase], episodes: int) -> dict[str, float]:
    """Mean return and success rate over ``episodes`` calls of ``rollout``.

    Args:
        rollout: plays one whole episode and returns its steps as a ``[T]`` TensorDict whose last
            step carries ``("next", "done")``.
        episodes: how many episodes.

    Returns:
        ``{"eval_return": ..., "eval_success": ...}``.
    """
    returns = successes = 0.0
    for _ in range(episodes):
        td = rollout()
        done = td["next", "done"].reshape(-1).clone()
        done[-1] = True  # a rollout cut at its step cap ends there
        successes += float((td["next", "success"].reshape(-1) & done).any())
        returns += float(td["next", "reward"].sum())
    return {"eval_return": returns / episodes, "eval_success": successes / episodes}


@torch.no_grad()
def evaluate_policy(env: EnvBase, policy: Callable, episodes: int, max_steps: int,
                    deterministic: bool = False) -> dict[str, float]:
    """Mean return and success rate of a TensorDict policy over ``episodes`` episodes.

    On an unbatched env the episodes are played one after another (:func:`evaluate_episodes`); on a
    batched env of ``E`` envs (``make_env(..., num_envs=E)``) they are split as evenly as they go, env
    ``i`` playing the first ``episodes // E`` (one more for ``i < episodes % E``) of its own episodes,
    all envs stepped as one batch: every env's quota is fixed beforehand, so short episodes are not
    favoured. The evaluation draws its random actions from a fork of torch's generator, so training
    after it draws what it would have drawn without it.

    Args:
        env: an env from :func:`vacerl_rl.envs.make_env` (seeded with evaluation seeds), unbatched or
            batched ``[E]``; its time limit ends an episode.
        policy: the actor.
        episodes: number of episodes.
        max_steps: rollout cap per episode (the task's max steps).
        deterministic: take the mode of the policy instead of sampling.

    Examples:
        >>> from vacerl_rl.algos.ppo import make_ppo_models
        >>> from vacerl_rl.envs import make_env
        >>> env = make_env("FL-4x4", seed=0)
        >>> actor, _ = make_ppo_models(env, "vector")
        >>> sorted(evaluate_policy(env, actor, episodes=2, max_steps=100))
        ['eval_return', 'eval_success']
    """
    etype = ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM
    device = env.device
    cuda = [device.index or 0] if device is not None and device.type == "cuda" else []
    with torch.random.fork_rng(devices=cuda), set_exploration_type(etype):
        if env.batch_size:
            return _evaluate_batched(env, policy, episodes, max_steps)
        return evaluate_episodes(lambda: env.rollout(max_steps, policy, break_when_any_done=True), episodes)


def _evaluate_batched(env: EnvBase, policy: Callable, episodes: int, max_steps: int) -> dict[str, float]:
    """:func:`evaluate_policy` on a batched env: each env plays its quota of whole episodes."""
    (n,) = env.batch_size
    quota = torch.full((n,), episodes // n) + (torch.arange(n) < episodes % n)
    ended = torch.zeros(n, dtype=torch.long)
    ret, steps = torch.zeros(n), torch.zeros(n, dtype=torch.long)
    total_return = successes = 0.0
    td = env.reset()
    for _ in range(max_steps * int(quota.max())):
        if bool((ended >= quota).all()):
            break
        td, root = env.step_and_maybe_reset(policy(td))
        nxt = td["next"]
        playing = ended < quota
        ret += nxt["reward"].reshape(n) * playing
        steps += 1
        # make_env's time limit ends an episode at max_steps; the cap scores one there as the unbatched path's does
        end = playing & (nxt["done"].reshape(n) | (steps >= max_steps))
        if bool(end.any()):
            total_return += float(ret[end].sum())
            successes += float((nxt["success"].reshape(n) & end).sum())
            ret[end], steps[end] = 0.0, 0
            ended += end
        td = root
    return {"eval_return": total_return / episodes, "eval_success": successes / episodes}
