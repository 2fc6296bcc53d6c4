"""Task registry: every task id of the paper as a TorchRL env (docs/design.md, "Tasks")."""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import partial
from typing import TYPE_CHECKING

import gymnasium as gym
import torch
from gymnasium.wrappers import TimeLimit
from torchrl.data import Categorical, Composite
from torchrl.envs import (
    Compose,
    DoubleToFloat,
    InitTracker,
    RewardSum,
    StepCounter,
    TransformedEnv,
    default_info_dict_reader,
)
from torchrl.envs.libs.gym import GymWrapper

from vacerl_rl.envs.wrappers import (
    DownsampleImage,
    FloatObservation,
    NoisyTVWrapper,
    OneHotObservation,
    RestrictActions,
    SuccessInfo,
    SymbolCodes,
)

if TYPE_CHECKING:
    from vacerl_rl.causal import CausalDiscoveryConfig

__all__ = ["TaskSpec", "TASKS", "STEP_MATCH", "DELTA_FAMILIES", "make_env", "make_gym_env", "MINIGRID_ACTIONS", "ACTION_NAMES", "task_action_names"]

MINIGRID_ACTIONS = ("left", "right", "forward", "pickup", "drop", "toggle")
#: labels of each task family's discrete actions, for the graph drawings (Noisy-TV's added by
#: :func:`task_action_names`)
ACTION_NAMES = {
    "frozenlake": ("left", "down", "right", "up"),
    "minigrid": MINIGRID_ACTIONS,
    "minihack": tuple(f"a{i}" for i in range(16)),
}
#: how the discovery stage compares steps on each family's tasks when ``causal.mode`` is unset
#: (docs/design.md, "Steps"): FrozenLake's one-hot cells exactly, image and grid views by the
#: cosine of the observations under the same action, Fetch's continuous steps by the cosine of the
#: whole step vectors
STEP_MATCH = {"frozenlake": "exact", "minigrid": "obs_cos", "minihack": "obs_cos", "fetch": "step_cos"}
#: families whose steps are what the action changed (``o_{t+1} - o_t``), matched exactly, when
#: ``causal.step_input`` is unset (docs/design.md, "Steps"): one act seen from different cells of
#: MiniGrid's egocentric view is one step
DELTA_FAMILIES = ("minigrid",)
#: MiniHack's symbolic observations (NLE ids per map cell), observed through :class:`SymbolCodes`
MINIHACK_SYMBOLIC_KEYS = ("glyphs", "glyphs_crop", "chars", "chars_crop", "colors", "colors_crop",
                          "specials", "specials_crop")


@dataclass(frozen=True)
class TaskSpec:
    """Static description of one task id.

    Attributes:
        id: the paper's task id (``"MG-2"``).
        family: ``"frozenlake" | "minihack" | "minigrid" | "fetch"``.
        max_steps: episode length limit.
        obs_kind: ``"vector"`` (flat float), ``"grid"`` (7×7×3 MiniGrid view), ``"pixels"``
            (H×W×3 image scaled to [0, 1]) or ``"goal"`` (Fetch dict observation); MiniHack's
            depends on its observation key (:meth:`obs_kind_for`).
        source: the underlying gymnasium id or layout name.
    """

    id: str
    family: str
    max_steps: int
    obs_kind: str
    source: str

    @property
    def discrete(self) -> bool:
        """Whether the task has discrete actions (every family but Fetch)."""
        return self.family != "fetch"

    @property
    def step_input(self) -> str:
        """The discovery stage's ``causal.step_input`` for this task when the config leaves it unset."""
        return "delta" if self.family in DELTA_FAMILIES else "observation"

    @property
    def step_match(self) -> str:
        """The discovery stage's ``causal.mode`` for this task when the config leaves both unset."""
        return self.step_match_for(self.step_input)

    def step_match_for(self, step_input: str) -> str:
        """The discovery stage's ``causal.mode`` for this task's steps made from ``step_input`` when
        the config leaves it unset: a family's view differences exactly, its observations as
        :data:`STEP_MATCH` says.

        Examples:
            >>> TASKS["MG-2"].step_match, TASKS["MG-2"].step_match_for("observation"), TASKS["FL-4x4"].step_match
            ('exact', 'obs_cos', 'exact')
        """
        return "exact" if step_input == "delta" and self.family in DELTA_FAMILIES else STEP_MATCH[self.family]

    def steps_config(self, causal: CausalDiscoveryConfig) -> CausalDiscoveryConfig:
        """``causal`` (a :class:`~vacerl_rl.causal.CausalDiscoveryConfig`) with its unset
        ``step_input`` and ``mode`` set to this task's."""
        step_input = causal.step_input or self.step_input
        return replace(causal, step_input=step_input, mode=causal.mode or self.step_match_for(step_input))

    def obs_kind_for(self, minihack_obs_key: str = "glyphs_crop") -> str:
        """:attr:`obs_kind` with MiniHack's observation key: ``"grid"`` for a symbolic key
        (:data:`MINIHACK_SYMBOLIC_KEYS`, an ``H×W×16`` view of :class:`SymbolCodes`), ``"pixels"``
        for an image; other families ignore the key.

        Examples:
            >>> TASKS["MH-2"].obs_kind_for("glyphs_crop"), TASKS["MH-2"].obs_kind_for("pixel_crop")
            ('grid', 'pixels')
        """
        if self.family != "minihack":
            return self.obs_kind
        return "grid" if minihack_obs_key in MINIHACK_SYMBOLIC_KEYS else "pixels"


def task_action_names(family: str, n_actions: int, noisy_tv: bool) -> list[str]:
    """The labels of a task's ``n_actions`` actions; with Noisy-TV the last one is "watch TV".

    Examples:
        >>> task_action_names("frozenlake", 5, noisy_tv=True)
        ['left', 'down', 'right', 'up', 'watch TV']
    """
    if not noisy_tv:
        return list(ACTION_NAMES.get(family, ()))[:n_actions]
    return list(ACTION_NAMES.get(family, ()))[: n_actions - 1] + [NoisyTVWrapper.ACTION_NAME]


TASKS: dict[str, TaskSpec] = {
    t.id: t
    for t in [
        TaskSpec("FL-4x4", "frozenlake", 100, "vector", "4x4"),
        TaskSpec("FL-8x8", "frozenlake", 2000, "vector", "8x8"),
        TaskSpec("MH-1", "minihack", 100, "grid", "MiniHack-Room-5x5-v0"),
        TaskSpec("MH-2", "minihack", 100, "grid", "MiniHack-Room-Monster-5x5-v0"),
        TaskSpec("MH-3", "minihack", 100, "grid", "MiniHack-Room-Ultimate-5x5-v0"),
        TaskSpec("MH-4", "minihack", 350, "grid", "MiniHack-River-Narrow-v0"),
        TaskSpec("MG-1", "minigrid", 270, "grid", "KeyCorridor"),
        TaskSpec("MG-2", "minigrid", 500, "grid", "Blocked-2x2x2"),
        TaskSpec("MG-3", "minigrid", 1000, "grid", "Blocked-2x3x3-distractors"),
        TaskSpec("MG-4", "minigrid", 5000, "grid", "Blocked-3x2x2"),
        TaskSpec("MG-2-vec", "minigrid", 500, "vector", "Blocked-2x2x2"),
        TaskSpec("FetchReach", "fetch", 100, "goal", "FetchReach-v4"),
        TaskSpec("FetchPush", "fetch", 100, "goal", "FetchPush-v4"),
        TaskSpec("FetchPickAndPlace", "fetch", 100, "goal", "FetchPickAndPlace-v4"),
    ]
}


def _task(task: str) -> TaskSpec:
    if task not in TASKS:
        raise ValueError(f"Unknown task id {task!r}. Valid ids: {', '.join(TASKS)}")
    return TASKS[task]


class _SelectKey(gym.ObservationWrapper):
    def __init__(self, env: gym.Env, key: str) -> None:
        super().__init__(env)
        self.key = key
        self.observation_space = env.observation_space[key]

    def observation(self, observation):
        return observation[self.key]

    def reset(self, *, seed=None, options=None):
        # a vector env with auto-reset disabled passes ``options={}`` to the envs it resets; NLE reads
        # ``options["wizkit_items"]`` from any options dict it gets
        return super().reset(seed=seed, options=options or None)


def _minigrid_base(spec: TaskSpec) -> gym.Env:
    from minigrid.wrappers import ImgObsWrapper

    from vacerl_rl.envs.minigrid_layouts import BlockedRoomsEnv, KeyCorridorUnitRewardEnv

    if spec.id == "MG-1":
        env = KeyCorridorUnitRewardEnv(num_rows=1, room_size=3, max_steps=spec.max_steps)
    elif spec.id in ("MG-2", "MG-2-vec"):
        env = BlockedRoomsEnv(num_rooms=2, interior=2, max_steps=spec.max_steps)
    elif spec.id == "MG-3":
        env = BlockedRoomsEnv(num_rooms=2, interior=3, distractors=True, max_steps=spec.max_steps)
    else:
        env = BlockedRoomsEnv(num_rooms=3, interior=2, max_steps=spec.max_steps)
    env = ImgObsWrapper(env)
    env = RestrictActions(env, len(MINIGRID_ACTIONS))
    return FloatObservation(env, flatten=spec.obs_kind == "vector")


def make_gym_env(
    task: str,
    *,
    noisy_tv: bool = False,
    minihack_obs_key: str = "glyphs_crop",
    downsample: int = 4,
    max_steps: int | None = None,
) -> gym.Env:
    """Builds the gymnasium env of a task id (before torchrl wrapping).

    Args:
        task: a key of :data:`TASKS`.
        noisy_tv: add the "watch TV" action (discrete tasks only).
        minihack_obs_key: the MiniHack observation: an image (``pixel_crop``, downsampled and
            scaled to [0, 1]) or a symbolic key of :data:`MINIHACK_SYMBOLIC_KEYS` (each id a fixed
            unit code, :class:`~vacerl_rl.envs.wrappers.SymbolCodes`).
        downsample: stride of the MiniHack image downsampling.
        max_steps: override the task's episode length.

    Returns:
        A gymnasium env whose ``info["success"]`` marks the goal-reaching step.
    """
    spec = _task(task)
    limit = int(max_steps or spec.max_steps)
    if spec.family == "frozenlake":
        from gymnasium.envs.toy_text.frozen_lake import FrozenLakeEnv

        env = OneHotObservation(FrozenLakeEnv(map_name=spec.source, is_slippery=False))
    elif spec.family == "minigrid":
        env = _minigrid_base(spec)
    elif spec.family == "minihack":
        import minihack  # noqa: F401  (registers the MiniHack ids)

        env = gym.make(spec.source, observation_keys=(minihack_obs_key,), penalty_step=0.0, max_episode_steps=limit)
        env = _SelectKey(env, minihack_obs_key)
        if minihack_obs_key in MINIHACK_SYMBOLIC_KEYS:
            env = SymbolCodes(env)
        else:
            if downsample > 1:
                env = DownsampleImage(env, downsample)
            env = FloatObservation(env, scale=1.0 / 255.0)
    elif spec.family == "fetch":
        import gymnasium_robotics

        gym.register_envs(gymnasium_robotics)
        if noisy_tv:
            raise ValueError(f"noisy_tv is defined for discrete tasks only, not {task!r}")
        env = gym.make(spec.source, max_episode_steps=limit)
        return SuccessInfo(env, goal_conditioned=True)
    else:  # pragma: no cover - the table above is closed
        raise AssertionError(spec.family)
    env = SuccessInfo(env)
    if noisy_tv:
        env = NoisyTVWrapper(env)
    return TimeLimit(env, max_episode_steps=limit)


def make_env(
    task: str,
    *,
    seed: int | None = 0,
    noisy_tv: bool = False,
    device: str | torch.device = "cpu",
    minihack_obs_key: str = "glyphs_crop",
    downsample: int = 4,
    max_steps: int | None = None,
    transforms: list | None = None,
    num_envs: int = 1,
    episode_stats: bool = True,
) -> TransformedEnv:
    """Returns the TorchRL env of a task id.

    The env is a ``GymWrapper`` (categorical actions) followed by ``StepCounter``,
    ``InitTracker``, ``RewardSum`` (with ``episode_stats``; and ``DoubleToFloat`` for Fetch). Every step carries a boolean
    ``("next", "success")``. Observations are float32 under ``"observation"`` (Fetch adds
    ``"achieved_goal"`` and ``"desired_goal"``).

    Args:
        task: one of :data:`TASKS` (``"FL-4x4"``, ``"MG-2"``, ``"FetchReach"``, ...).
        seed: seed of the env (maps, noise). ``None`` leaves it unseeded.
        noisy_tv: add the Noisy-TV action (docs/design.md, "Tasks").
        device: device of the env's tensors.
        minihack_obs_key: MiniHack observation (see :func:`make_gym_env`).
        downsample: MiniHack image stride.
        max_steps: override the episode length.
        transforms: extra torchrl transforms appended after the standard ones (an exploration
            reward transform, for instance).
        num_envs: with more than one, a batched env of batch size ``[num_envs]``: one gymnasium
            ``SyncVectorEnv`` (auto-reset disabled, so torchrl resets finished envs itself) behind
            one ``GymWrapper``, stepped with a single tensordict per step. Env ``i`` is seeded
            with ``seed + i``, so it replays ``make_env(task, seed=seed + i)``.
        episode_stats: add ``StepCounter``, ``InitTracker`` and ``RewardSum`` (``"step_count"``,
            ``"is_init"``, ``"episode_reward"``). The training loop reads none of them and builds
            its envs without (docs/design.md, "Speed"); the steps are the same either way.

    Examples:
        >>> from vacerl_rl.envs import make_env
        >>> env = make_env("FL-4x4", seed=0)
        >>> env.observation_spec["observation"].shape
        torch.Size([16])
    """
    spec = _task(task)
    if num_envs < 1:
        raise ValueError(f"num_envs must be >= 1, got {num_envs}")
    make = partial(make_gym_env, task, noisy_tv=noisy_tv, minihack_obs_key=minihack_obs_key,
                   downsample=downsample, max_steps=max_steps)
    if num_envs == 1:
        genv, batch = make(), ()
    else:
        genv = gym.vector.SyncVectorEnv([make] * num_envs, autoreset_mode=gym.vector.AutoresetMode.DISABLED)
        batch = (num_envs,)
    base = GymWrapper(genv, categorical_action_encoding=True, device=device)
    reader = default_info_dict_reader(
        ["success"], spec=Composite(success=Categorical(2, shape=batch, dtype=torch.bool), shape=batch)
    )
    base.set_info_dict_reader(reader)
    tlist = []
    if spec.family == "fetch":
        tlist.append(DoubleToFloat())
    if episode_stats:
        tlist += [StepCounter(), InitTracker(), RewardSum()]
    tlist += list(transforms or [])
    env = TransformedEnv(base, Compose(*tlist))
    if seed is not None:
        env.set_seed(int(seed))
    return env
