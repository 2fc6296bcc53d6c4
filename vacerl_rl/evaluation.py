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
    """:func:`evaluate_episodes` of a TensorDict policy on a single env.

    Args:
        env: an unbatched env from :func:`vacerl_rl.envs.make_env` (seeded with evaluation seeds).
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
    with set_exploration_type(etype):
        return evaluate_episodes(lambda: env.rollout(max_steps, policy, break_when_any_done=True), episodes)
