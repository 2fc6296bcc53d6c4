"""The shape every exploration method has: the hooks the training loop calls, and what it may read of the run.

A method is one class with a config dataclass (its ``exploration`` schema). The loop in
:mod:`vacerl_rl.loop` names no method: the agent takes :attr:`ExplorationMethod.transform` (or
:attr:`ExplorationMethod.subgoal_sampler`), and the loop calls :meth:`~ExplorationMethod.observe` on every batch,
:meth:`~ExplorationMethod.after_update` after every update and, for methods with rounds,
:meth:`~ExplorationMethod.round` after the head phase and every ``schedule.rebuild_every`` frames;
a checkpoint holds :meth:`~ExplorationMethod.state_dict`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any, ClassVar, Optional

import torch
from tensordict import TensorDictBase
from torchrl.envs.transforms import Transform

from vacerl_rl._checks import check, check_choice
from vacerl_rl.causal import CausalDiscoveryConfig, CausalGraph

__all__ = ["ExplorationConfig", "ScheduleConfig", "RunContext", "Round", "ExplorationMethod"]

log = logging.getLogger(__name__)


@dataclass
class ExplorationConfig:
    """Base of the ``exploration`` schemas.

    Attributes:
        name: the method (``exploration=<name>``, one of :data:`~vacerl_rl.exploration.EXPLORATIONS`).
    """

    name: str = "none"


@dataclass
class ScheduleConfig:
    """The outer loop of methods with rounds (the ``schedule`` group).

    Attributes:
        head_frames: H_s, frames collected with a random policy before the first round (counted
            in the budget, no update).
        rebuild_every: T_s, frames between rounds.
        buffer_capacity: successful episodes kept for discovery (the oldest go first).
        failure_capacity: failed episodes kept beside them (the most recent), the evidence of the
            rules that read them (the contrast scores, ``causal.scm_failures``, ``causal.min_contrast``);
            they reach the stage only for those rules.
        failures_per_success: ``None``: the failure ring keeps the most recent failed episodes.
            ``k``: it keeps only the (at most ``k``) failed episodes that ended since the previous
            success, each time a success is kept, so the failures come from the same stretch of
            training, and the same policy, as the successes they are contrasted with
            (docs/design.md, "Phase 1").
        unit: what ``head_frames`` and ``rebuild_every`` count: ``frames`` (PPO), or ``episodes``
            (HAC on the Fetch tasks, as the paper counts H_s and T_s there; the head phase is then
            collected by the HAC agent itself).
        random_head: whether PPO collects the first ``head_frames`` with a random policy and no
            update. ``None``: the methods with rounds do, the others train from the first frame.
            ``true`` gives a method without rounds the same head phase (e.g. ``exploration=none``
            as the control of a method with rounds); ``false`` trains a method with rounds from the
            first frame, its first round still at ``head_frames``. ``algo=ppo`` only.
    """

    head_frames: int = 2000
    rebuild_every: int = 4000
    buffer_capacity: int = 500
    failure_capacity: int = 100
    failures_per_success: Optional[int] = None
    unit: str = "frames"
    random_head: Optional[bool] = None

    def __post_init__(self) -> None:
        check("schedule.head_frames", self.head_frames, int(self.head_frames) >= 0, "an integer >= 0")
        check("schedule.rebuild_every", self.rebuild_every, int(self.rebuild_every) >= 1, "an integer >= 1")
        check("schedule.buffer_capacity", self.buffer_capacity, int(self.buffer_capacity) >= 1, "an integer >= 1")
        check("schedule.failure_capacity", self.failure_capacity, int(self.failure_capacity) >= 0, "an integer >= 0")
        if self.failures_per_success is not None:
            check("schedule.failures_per_success", self.failures_per_success, int(self.failures_per_success) >= 1,
                  "an integer >= 1, or null (the most recent failures)")
        check_choice("schedule.unit", self.unit, ("frames", "episodes"))


@dataclass
class RunContext:
    """What an exploration method may read of the run it is part of.

    Attributes:
        obs_kind: ``"vector" | "grid" | "pixels"`` (the task's observation encoder).
        obs_shape: shape of one observation.
        n_actions: number of discrete actions.
        max_steps: the task's episode cap (padding length of stored episodes).
        seed: the run's seed.
        generator: the run's torch generator (minibatch order of the methods' own updates).
        causal: the discovery stage's config, its ``mode`` and ``action_names`` filled in for the task.
        schedule: the outer loop's config.
        minibatch: the algorithm's minibatch size.
        goal_space: a goal-conditioned task's goal space (HAC on Fetch); ``None`` for the others.
    """

    obs_kind: str
    obs_shape: tuple
    n_actions: int
    max_steps: int
    seed: int
    generator: torch.Generator
    causal: CausalDiscoveryConfig
    schedule: ScheduleConfig = field(default_factory=ScheduleConfig)
    minibatch: int = 64
    goal_space: Any = None


@dataclass
class Round:
    """What one round gives the loop: a row of ``rounds.csv`` and the new graph (``None``: none)."""

    row: dict
    graph: CausalGraph | None = None


class ExplorationMethod:
    """Base of the exploration methods: every hook does nothing.

    Subclasses set :attr:`name` (the ``exploration=`` value), :attr:`config_class` (the schema) and
    :attr:`uses_rounds`, and build their transform in ``__init__``.

    Args:
        cfg: the method's config (an instance of :attr:`config_class`).
        ctx: the run.

    Examples:
        >>> from vacerl_rl.exploration import make_exploration
        >>> from vacerl_rl.exploration.none import NoExplorationConfig
        >>> ctx = RunContext("vector", (16,), 4, 100, 0, torch.Generator(), CausalDiscoveryConfig())
        >>> m = make_exploration(NoExplorationConfig(), ctx)
        >>> m.transform is None, m.uses_rounds
        (True, False)
    """

    name: ClassVar[str] = ""
    config_class: ClassVar[type] = ExplorationConfig
    #: the method collects ``schedule.head_frames`` with a random policy and then runs rounds
    uses_rounds: ClassVar[bool] = False
    #: what the method gives an agent: ``"reward"`` (:attr:`transform` adds an intrinsic reward),
    #: ``"subgoals"`` (:attr:`subgoal_sampler`, on a goal-conditioned task); an agent runs the
    #: methods that give nothing or something it uses (:attr:`vacerl_rl.agents.Agent.uses`)
    provides: ClassVar[frozenset[str]] = frozenset()

    def __init__(self, cfg: Any, ctx: RunContext) -> None:
        self.cfg, self.ctx = cfg, ctx
        #: the transform appended to the training env (``None``: the reward is the env's)
        self.transform: Transform | None = None
        #: the upper HAC levels' source of random subgoals (``None``: uniform in the goal space)
        self.subgoal_sampler: Transform | None = None

    @property
    def graph(self) -> CausalGraph | None:
        """The latest causal graph, if the method learns one."""
        return None

    def observe(self, batch: TensorDictBase) -> None:
        """Sees every collected batch (head phase included)."""

    def after_update(self, batch: TensorDictBase) -> dict[str, float]:
        """Runs after the policy update on ``batch``; returns scalars to log."""
        return {}

    def round(self, index: int, frames: int) -> Round:  # pragma: no cover - methods with rounds override
        """One round of the outer loop at ``frames`` frames."""
        raise NotImplementedError(f"{type(self).__name__} has no rounds")

    def state_dict(self) -> dict:
        """Everything the next frame depends on."""
        return {"transform": self.transform.state_dict() if self.transform is not None else None,
                "subgoal_sampler": self.subgoal_sampler.state_dict() if self.subgoal_sampler is not None else None}

    def load_state_dict(self, state: dict) -> None:
        if self.transform is not None:
            self.transform.load_state_dict(state["transform"])
        if self.subgoal_sampler is not None:
            self.subgoal_sampler.load_state_dict(state["subgoal_sampler"])
