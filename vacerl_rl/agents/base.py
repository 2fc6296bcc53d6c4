"""The shape every agent has: what the training loop calls, and what an agent declares it supports.

An agent is one class with a config dataclass (its ``algo`` schema), registered with
:func:`~vacerl_rl.agents.register_agent`. The loop (:class:`~vacerl_rl.loop.TrainLoop`) names no
agent: it asks the agent for the exploration method's :class:`~vacerl_rl.exploration.RunContext`,
hands it the method (:meth:`Agent.attach`), then repeats :meth:`Agent.collect` and
:meth:`Agent.update`, evaluates with :meth:`Agent.evaluate` and checkpoints :meth:`Agent.state_dict`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar

import torch
from tensordict import TensorDictBase

from vacerl_rl.envs import TASKS

if TYPE_CHECKING:  # the schemas import the agents' configs
    from vacerl_rl.config import TrainConfig
    from vacerl_rl.exploration import ExplorationMethod, RunContext

__all__ = ["Agent"]


class Agent:
    """Base of the agents of ``vacerl-train`` (``algo=<name>``).

    Subclasses set :attr:`name`, :attr:`config_class`, :attr:`discrete` and :attr:`uses`, build
    their envs and networks in ``__init__`` and implement the hooks.

    Args:
        conf: the run's checked config.
        generator: the run's torch generator (minibatch order, exploration draws).

    Examples:
        >>> from vacerl_rl.agents import AGENTS
        >>> sorted(AGENTS), AGENTS["ppo"].discrete, sorted(AGENTS["hac"].uses)
        (['ddpg_her', 'hac', 'ppo'], True, ['subgoals'])
    """

    #: the ``algo=`` value
    name: ClassVar[str] = ""
    #: the ``algo`` schema
    config_class: ClassVar[type] = object
    #: ``True``: the discrete-action tasks; ``False``: the goal-conditioned (Fetch) tasks
    discrete: ClassVar[bool] = True
    #: what the agent takes from an exploration method: ``"reward"`` (a transform that adds an
    #: intrinsic reward), ``"subgoals"`` (a subgoal sampler); a method that gives none of these
    #: (``exploration=none``) runs with every agent
    uses: ClassVar[frozenset[str]] = frozenset()

    def __init__(self, conf: "TrainConfig", generator: torch.Generator) -> None:
        self.conf, self.generator = conf, generator
        self.spec = TASKS[conf.task.id]
        #: the task's episode cap
        self.max_steps = int(conf.task.max_steps or self.spec.max_steps)

    # ------------------------------------------------------------------ checks (before the run dir exists)
    @classmethod
    def check(cls, conf: Any) -> None:
        """Refuses a task of the wrong kind, naming the valid ones; subclasses add their own checks
        (each a ``ValueError`` that names the bad value and what would be valid)."""
        task = conf.task.id
        if task not in TASKS:
            raise ValueError(f"Unknown task id {task!r}. Valid ids: {', '.join(TASKS)}")
        if TASKS[task].discrete != cls.discrete:
            valid = [t for t, spec in TASKS.items() if spec.discrete == cls.discrete]
            raise ValueError(f"algo={cls.name} does not run task {task!r}; its tasks: {', '.join(valid)}")

    @classmethod
    def takes(cls, method: type["ExplorationMethod"]) -> bool:
        """Whether the agent can use what ``method`` gives (nothing, or one of :attr:`uses`)."""
        return not method.provides or bool(method.provides & cls.uses)

    # ------------------------------------------------------------------ building
    def run_context(self) -> "RunContext":
        """What the exploration method may read of the run (its ``causal`` config filled in for the task)."""
        raise NotImplementedError

    def attach(self, exploration: "ExplorationMethod") -> None:
        """Takes the exploration method's transform or subgoal sampler."""

    def start(self) -> None:
        """Starts collecting (a fresh run); a resumed run starts in :meth:`load_state_dict`."""

    # ------------------------------------------------------------------ the loop's hooks
    def collect(self) -> TensorDictBase:
        """The next batch of transitions (PPO: a rollout of every env; Fetch: one episode)."""
        raise NotImplementedError

    def update(self, batch: TensorDictBase) -> dict[str, float] | None:
        """Learns from ``batch``; returns scalars to log, or ``None`` when it made no update (a head phase)."""
        raise NotImplementedError

    def evaluate(self, episodes: int) -> dict[str, float]:
        """``eval_return`` and ``eval_success`` over ``episodes`` evaluation episodes
        (:func:`~vacerl_rl.evaluation.evaluate_episodes`), and the same as ``eval_*_greedy`` (the
        policy's mode) and ``eval_*_stochastic`` (sampled) where the agent has them."""
        raise NotImplementedError

    def summary(self) -> dict:
        """Keys the agent adds to ``summary.json``."""
        return {}

    def shutdown(self) -> None:
        """Releases the collector's workers, if any."""

    def state_dict(self) -> dict:
        """Everything the next frame depends on, envs included."""
        raise NotImplementedError

    def load_state_dict(self, state: dict) -> None:
        """Restores :meth:`state_dict` and resumes collecting from it."""
        raise NotImplementedError
