"""HAC and DDPG+HER on the Fetch tasks as agents of the training loop (docs/design.md, "HAC").

A :class:`FetchAgent` owns the training env and an evaluation env on disjoint seeds, the goal
space read from the env, and a learner built once the exploration method is known
(:meth:`FetchAgent.attach`): :class:`~vacerl_rl.algos.HACAgent` (whole episodes; the causal
subgoal sampler of VACERL-HAC) or :class:`~vacerl_rl.algos.DDPGHERAgent` (a torchrl ``Collector``
whose batches are whole episodes). Every batch is one episode. Its state holds the learner's and
both envs' MuJoCo states and generators, so a resumed run ends with the numbers an uninterrupted
run gives.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase

from vacerl_rl._torchrl_private import gym_env
from vacerl_rl.agents.base import Agent
from vacerl_rl.agents.ppo import EVAL_SEED_OFFSET
from vacerl_rl.agents.registry import register_agent
from vacerl_rl.algos.ddpg_her import DDPGHERAgent, DDPGHERConfig
from vacerl_rl.algos.hac_agent import HACAgent, HACConfig
from vacerl_rl.data.her import compute_reward_fn
from vacerl_rl.envs import make_env
from vacerl_rl.envs.goal_space import fetch_env_state, fetch_goal_space, load_fetch_env_state
from vacerl_rl.exploration import ExplorationMethod, RunContext

__all__ = ["FetchAgent", "HACFetchAgent", "DDPGHERFetchAgent"]


class FetchAgent(Agent):
    """Base of the goal-conditioned agents: the envs, the goal space and a learner with
    ``collect() -> episode``, ``update(frames)``, ``evaluate(env, episodes)`` and a state.

    Args:
        conf: the run's checked config (a Fetch ``task``).
        generator: the run's torch generator.
    """

    discrete = False

    @classmethod
    def check(cls, conf) -> None:
        super().check(conf)
        if conf.collector.backend != "local":
            raise ValueError(f"algo={cls.name} collects in the training process: collector.backend=local, "
                             f"not {conf.collector.backend!r} (the multi and ray backends are for algo=ppo)")
        if conf.schedule.random_head is not None:
            raise ValueError(f"schedule.random_head={conf.schedule.random_head} is for algo=ppo; algo={cls.name} "
                             "collects its head phase with its own agent: leave schedule.random_head null")

    def __init__(self, conf, generator: torch.Generator) -> None:
        super().__init__(conf, generator)
        t = conf.task
        kwargs = dict(max_steps=t.max_steps, device=conf.device, episode_stats=False)
        self.env = make_env(t.id, seed=conf.seed, **kwargs)
        self.eval_env = make_env(t.id, seed=conf.seed + EVAL_SEED_OFFSET, **kwargs)
        self.goal_space = fetch_goal_space(self.env)
        self.learner = None

    def run_context(self) -> RunContext:
        """The stage compares continuous steps by the task's ``step_match`` (``step_cos``) unless
        ``causal.mode`` says otherwise (:meth:`~vacerl_rl.envs.TaskSpec.steps_config`)."""
        conf, causal = self.conf, self.conf.causal
        obs_dim = int(self.env.observation_spec["observation"].shape[-1])
        return RunContext(obs_kind="goal", obs_shape=(obs_dim,), n_actions=None, max_steps=self.max_steps,
                          seed=conf.seed, generator=self.generator,
                          causal=self.spec.steps_config(causal),
                          schedule=conf.schedule, minibatch=int(conf.algo.batch_size), goal_space=self.goal_space)

    def collect(self) -> TensorDictBase:
        return self.learner.collect()

    def update(self, batch: TensorDictBase) -> dict[str, float]:
        return self.learner.update(int(batch.shape[0]))

    def evaluate(self, episodes: int) -> dict[str, float]:
        """The learner without exploration noise on the evaluation env (its greedy evaluation)."""
        ev = self.learner.evaluate(self.eval_env, episodes)
        return {**ev, "eval_return_greedy": ev["eval_return"], "eval_success_greedy": ev["eval_success"]}

    def shutdown(self) -> None:
        self.learner.shutdown()

    def state_dict(self) -> dict:
        return {"learner": self.learner.state_dict(), "train_env": fetch_env_state(self.env),
                "eval_env": fetch_env_state(self.eval_env)}

    def load_state_dict(self, state: dict) -> None:
        self.learner.load_state_dict(state["learner"])
        load_fetch_env_state(self.env, state["train_env"])
        load_fetch_env_state(self.eval_env, state["eval_env"])


@register_agent
class HACFetchAgent(FetchAgent):
    """HAC (three levels of :class:`~vacerl_rl.algos.HACLoss`); with ``exploration=vacerl`` the
    upper levels draw part of their random subgoals from the causal tree (VACERL-HAC).

    Examples:
        >>> from hydra import compose, initialize_config_dir
        >>> from vacerl_rl.config import to_objects
        >>> from vacerl_rl.exploration import make_exploration
        >>> from vacerl_rl.train import CONF_DIR
        >>> with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        ...     conf = to_objects(compose("config", overrides=["task=FetchReach", "algo=hac", "exploration=none"]))
        >>> agent = HACFetchAgent(conf, torch.Generator().manual_seed(0))
        >>> agent.attach(make_exploration(conf.exploration, agent.run_context()))
        >>> episode = agent.collect()
        >>> bool(episode["next", "done"][-1]), episode.shape[0] <= 100
        (True, True)
    """

    name = "hac"
    config_class = HACConfig
    uses = frozenset({"subgoals"})

    def attach(self, exploration: ExplorationMethod) -> None:
        self.learner = HACAgent(self.env, self.conf.algo, self.goal_space, subgoal_sampler=exploration.subgoal_sampler,
                                generator=self.generator)


@register_agent
class DDPGHERFetchAgent(FetchAgent):
    """DDPG+HER (torchrl's ``DDPGLoss`` and ``HERReplayBuffer``, rl-zoo's Fetch settings); it
    takes no exploration method's output."""

    name = "ddpg_her"
    config_class = DDPGHERConfig

    def attach(self, exploration: ExplorationMethod) -> None:
        self.learner = DDPGHERAgent(self.env, self.conf.algo, compute_reward_fn(gym_env(self.env).unwrapped.compute_reward),
                                    episode_steps=self.max_steps)
