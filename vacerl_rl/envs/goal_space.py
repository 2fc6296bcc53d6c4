"""The goal space of a Fetch task: where goals and subgoals live, and when one is reached."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import torch
from torchrl.envs import EnvBase

from vacerl_rl._gym_private import elapsed_steps, set_elapsed_steps, time_limits
from vacerl_rl._torchrl_private import gym_env

__all__ = ["GoalSpace", "fetch_goal_space", "fetch_env_state", "load_fetch_env_state"]

#: margin (metres) added around the box the task draws its goals from
GOAL_MARGIN = 0.05
#: FetchPickAndPlace draws goals up to this height above the table (gymnasium-robotics ``fetch/pick_and_place``)
AIR_HEIGHT = 0.45


@dataclass
class GoalSpace:
    """Where goals live and when one is reached.

    Attributes:
        goal_index: positions of the achieved-goal coordinates in the flat ``observation`` (the
            gripper for FetchReach, the object for Push and PickAndPlace).
        low, high: the box of subgoals (the task's goal box plus :data:`GOAL_MARGIN`).
        threshold: a goal is reached within this distance (the task's ``distance_threshold``).

    Examples:
        >>> gs = GoalSpace([0, 1, 2], torch.zeros(3), torch.ones(3), 0.05)
        >>> gs.reached(torch.tensor([[0., 0, 0], [0.1, 0, 0]]), torch.zeros(2, 3)).tolist()
        [True, False]
    """

    goal_index: list
    low: torch.Tensor
    high: torch.Tensor
    threshold: float

    def reached(self, achieved: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        """``[*B]``: the env's own test (``compute_reward == 0``: distance at most the threshold)."""
        return torch.linalg.vector_norm(achieved - goal, dim=-1) <= self.threshold

    def uniform(self, n: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """``[n, goal_dim]`` subgoals drawn uniformly in the box."""
        u = torch.rand(n, self.low.numel(), generator=generator)
        return self.low + u * (self.high - self.low)


def fetch_goal_space(env: EnvBase) -> GoalSpace:
    """The goal space of a Fetch env built by :func:`~vacerl_rl.envs.make_env`, read from the
    gymnasium-robotics env: goals are drawn within ``target_range`` of the initial gripper position
    (PickAndPlace: up to :data:`AIR_HEIGHT` above the table)."""
    u = gym_env(env).unwrapped
    center = torch.as_tensor(u.initial_gripper_xpos[:3], dtype=torch.float32) + float(u.target_offset)
    r = float(u.target_range) + GOAL_MARGIN
    low, high = center - r, center + r
    if u.has_object:
        low[2] = float(u.height_offset) - GOAL_MARGIN
        high[2] = max(float(high[2]), float(u.height_offset) + (AIR_HEIGHT if u.target_in_the_air else 0.0))
    index = [3, 4, 5] if u.has_object else [0, 1, 2]
    return GoalSpace(index, low, high, float(u.distance_threshold))


_SIM_FIELDS = ("qpos", "qvel", "act", "ctrl", "mocap_pos", "mocap_quat", "qacc_warmstart")


def _time_limits(env: EnvBase) -> list:
    return time_limits(gym_env(env))


def fetch_env_state(env: EnvBase) -> dict:
    """Everything the next step of a Fetch env depends on: the MuJoCo state, the goal, the env's
    random generator and its time limit's counter (a gymnasium-robotics env pickles by rebuilding
    itself from its arguments, which loses all of them)."""
    u = gym_env(env).unwrapped
    return {"sim": {k: getattr(u.data, k).copy() for k in _SIM_FIELDS}, "time": float(u.data.time),
            "goal": u.goal.copy(), "np_random": u.np_random.bit_generator.state,
            "elapsed": [elapsed_steps(w) for w in _time_limits(env)]}


def load_fetch_env_state(env: EnvBase, state: dict) -> None:
    """Restores :func:`fetch_env_state` into an env built with the same arguments."""
    u = gym_env(env).unwrapped
    for k, v in state["sim"].items():
        getattr(u.data, k)[...] = v
    u.data.time = state["time"]
    mujoco.mj_forward(u.model, u.data)
    u.goal = state["goal"].copy()
    u.np_random.bit_generator.state = state["np_random"]
    for w, n in zip(_time_limits(env), state["elapsed"]):
        set_elapsed_steps(w, n)
