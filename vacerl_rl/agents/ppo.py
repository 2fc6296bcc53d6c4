"""PPO on the discrete-action tasks as an agent of the training loop (docs/design.md, "PPO").

The agent owns the training env (``make_env`` × ``algo.num_envs``, the exploration method's
transform appended), an evaluation env on disjoint seeds without it, the actor-critic and its
:class:`~vacerl_rl.algos.ppo.PPOUpdater`, and a torchrl collector (``collector.backend``: in this
process, in worker processes or on Ray; :mod:`vacerl_rl.collectors`). A method with rounds first
collects ``schedule.head_frames`` frames with a random policy and no update
(``schedule.random_head`` turns this head phase on or off for any method).

Its state holds the networks, the optimiser, the collector's state and carried tensordict and the
gym envs themselves (pickled), so a resumed run ends with the numbers an uninterrupted run gives
(with ``collector.backend=local``; the workers of the other backends restart on fresh episodes).
"""

from __future__ import annotations

import dataclasses
import logging
import pickle

import torch
from tensordict import TensorDictBase
from torchrl.collectors import BaseCollector
from torchrl.envs import EnvBase, TransformedEnv

from vacerl_rl._torchrl_private import collector_carrier, gym_env, set_collector_carrier, set_gym_env
from vacerl_rl.agents.base import Agent
from vacerl_rl.agents.registry import register_agent
from vacerl_rl.algos.ppo import PPOConfig, PPOUpdater, make_ppo_models, resolve_compile
from vacerl_rl.collectors import EpisodeIds, WorkerEnvFactory, make_collector, sync_policy_weights
from vacerl_rl.envs import TASKS, make_env, task_action_names
from vacerl_rl.evaluation import evaluate_policy
from vacerl_rl.exploration import ExplorationMethod, RunContext

__all__ = ["PPOAgent", "EVAL_SEED_OFFSET"]

log = logging.getLogger(__name__)

#: evaluation envs are seeded at ``seed + EVAL_SEED_OFFSET``, training envs at ``seed + i``
EVAL_SEED_OFFSET = 1_000_003


def pickle_env(env: TransformedEnv) -> bytes | None:
    """The gym env behind ``make_env``'s GymWrapper (one env or a vector env), pickled."""
    try:
        return pickle.dumps(gym_env(env))
    except Exception as err:  # NLE (MiniHack) holds C state and file handles
        log.warning("the gym env cannot be pickled (%s): a resumed run starts fresh episodes", err)
        return None


@register_agent
class PPOAgent(Agent):
    """PPO (torchrl's ``ClipPPOLoss`` and ``GAE``) with a collector over ``algo.num_envs`` envs.

    Args:
        conf: the run's checked config (``algo=ppo`` or ``algo=ppo_small``, a discrete task).
        generator: the run's torch generator (minibatch order).

    Examples:
        >>> from hydra import compose, initialize_config_dir
        >>> from vacerl_rl.config import to_objects
        >>> from vacerl_rl.train import CONF_DIR
        >>> with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        ...     conf = to_objects(compose("config", overrides=["exploration=none", "algo.n_steps=64"]))
        >>> agent = PPOAgent(conf, torch.Generator().manual_seed(0))
        >>> agent.start()
        >>> batch = agent.collect()
        >>> batch.shape, sorted(agent.update(batch))[:2]
        (torch.Size([64]), ['loss_critic', 'loss_entropy'])
        >>> agent.shutdown()
    """

    name = "ppo"
    config_class = PPOConfig
    discrete = True
    uses = frozenset({"reward"})

    @classmethod
    def check(cls, conf) -> None:
        super().check(conf)
        if conf.schedule.unit != "frames":
            raise ValueError(f"schedule.unit={conf.schedule.unit!r} counts HAC episodes; algo=ppo counts "
                             "schedule.head_frames and schedule.rebuild_every in frames (schedule.unit=frames)")
        if conf.algo.compile:  # true without a C++ compiler raises
            resolve_compile(conf.algo, TASKS[conf.task.id].obs_kind_for(conf.task.minihack_obs_key), conf.frames)

    def __init__(self, conf, generator: torch.Generator) -> None:
        super().__init__(conf, generator)
        self.cfg: PPOConfig = conf.algo
        self.local = conf.collector.backend == "local"
        # with the other backends the workers step their own envs; this one gives the specs
        self.env = self._make_env(conf.seed, self.cfg.num_envs if self.local else 1)
        self.episode_ids = None if self.local else EpisodeIds(self.cfg.num_envs)
        eval_envs = min(conf.eval.num_envs, conf.eval.episodes)
        self.eval_env = self._make_env(conf.seed + EVAL_SEED_OFFSET, eval_envs)
        # the greedy evaluation plays the same evaluation episodes on a twin, so the sampled one's
        # episodes and random draws stay what they were without it
        self.greedy_eval_env = self._make_env(conf.seed + EVAL_SEED_OFFSET, eval_envs)
        self.n_actions = int(self.env.action_spec.space.n)
        self.obs_shape = tuple(self.env.observation_spec["observation"].shape[len(self.env.batch_size):])
        #: the observation's encoder kind (MiniHack's depends on ``task.minihack_obs_key``)
        self.obs_kind = self.spec.obs_kind_for(conf.task.minihack_obs_key)
        self.actor, self.critic = make_ppo_models(self.env, self.obs_kind, self.cfg.hidden)
        self.updater = PPOUpdater(self.actor, self.critic, self.cfg, generator=generator,
                                  compile=resolve_compile(self.cfg, self.obs_kind, conf.frames))
        #: frames collected so far
        self.frames = 0
        #: frames collected with a random policy and no update before PPO trains (set by :meth:`attach`)
        self.head_frames = 0
        self.transform = None
        self.collector: BaseCollector | None = None

    # ------------------------------------------------------------------ building blocks
    def _env_kwargs(self) -> dict:
        t = self.conf.task
        return dict(noisy_tv=t.noisy_tv, minihack_obs_key=t.minihack_obs_key, downsample=t.downsample,
                    max_steps=t.max_steps, device=self.conf.device, episode_stats=False)

    def _make_env(self, seed: int, num_envs: int = 1) -> EnvBase:
        return make_env(self.conf.task.id, seed=seed, num_envs=num_envs, **self._env_kwargs())

    def run_context(self) -> RunContext:
        """The stage's ``step_input`` and ``mode`` default to the task's
        (:meth:`~vacerl_rl.envs.TaskSpec.steps_config`) and its ``action_names`` to the task's labels."""
        conf = self.conf
        causal = conf.causal
        names = list(causal.action_names) or task_action_names(self.spec.family, self.n_actions, conf.task.noisy_tv)
        return RunContext(obs_kind=self.obs_kind, obs_shape=self.obs_shape, n_actions=self.n_actions,
                          max_steps=self.max_steps, seed=conf.seed, generator=self.generator,
                          causal=dataclasses.replace(self.spec.steps_config(causal), action_names=names),
                          schedule=conf.schedule, minibatch=self.cfg.batch_size)

    def attach(self, exploration: ExplorationMethod) -> None:
        """Appends the method's transform to the training env (``local``) or keeps it as the
        workers' ``postproc``; sets the random head phase."""
        schedule = self.conf.schedule
        random_head = exploration.uses_rounds if schedule.random_head is None else schedule.random_head
        self.head_frames = schedule.head_frames if random_head else 0
        self.transform = exploration.transform
        if self.transform is not None and self.local:
            self.env.append_transform(self.transform)

    def start(self) -> None:
        """The collector of ``collector.backend`` for the frames still to collect: workers ``i``
        (``multi``, ``ray``) step ``make_env(seed + i)`` and the exploration transform is their
        ``postproc``; ``local`` steps :attr:`env`, the transform appended."""
        conf, fpb = self.conf, self.cfg.n_steps * self.cfg.num_envs
        if self.local:
            collector = make_collector(conf.collector, policy=self.actor, frames_per_batch=fpb,
                                       total_frames=conf.frames, init_random_frames=self.head_frames, env=self.env)
            collector.set_seed(conf.seed)
        else:
            workers = [WorkerEnvFactory(make_env, conf.seed + i, conf.torch_threads, task=conf.task.id,
                                        **self._env_kwargs()) for i in range(self.cfg.num_envs)]
            collector = make_collector(conf.collector, policy=self.actor, frames_per_batch=fpb,
                                       total_frames=conf.frames - self.frames,
                                       init_random_frames=max(self.head_frames - self.frames, 0),
                                       worker_envs=workers, postproc=self.transform)
        self.collector = collector
        self._batches = iter(collector)

    # ------------------------------------------------------------------ the loop's hooks
    def collect(self) -> TensorDictBase:
        batch = next(self._batches)
        return self.episode_ids(batch) if self.episode_ids is not None else batch

    def update(self, batch: TensorDictBase) -> dict[str, float] | None:
        """A PPO update on ``batch``, the workers' weights synced; ``None`` during the head phase."""
        random_batch = self.frames < self.head_frames
        self.frames += batch.numel()
        if random_batch:
            return None
        stats = self.updater.update(batch)
        sync_policy_weights(self.collector, self.actor)
        if self.transform is not None:
            stats["intrinsic_reward"] = float(batch["next", "intrinsic_reward"].mean())
        return stats

    def evaluate(self, episodes: int) -> dict[str, float]:
        """The policy on the evaluation episodes both ways: sampled (``eval_*_stochastic``) and by its
        mode (``eval_*_greedy``, the scale of the paper's Table 1); ``eval_return`` and
        ``eval_success`` are the sampled ones, or the greedy ones with ``eval.deterministic``."""
        out = {}
        for kind, env, det in (("stochastic", self.eval_env, False), ("greedy", self.greedy_eval_env, True)):
            ev = evaluate_policy(env, self.actor, episodes, self.max_steps, deterministic=det)
            out.update({f"{k}_{kind}": v for k, v in ev.items()})
        main = "greedy" if self.conf.eval.deterministic else "stochastic"
        return {"eval_return": out[f"eval_return_{main}"], "eval_success": out[f"eval_success_{main}"], **out}

    def summary(self) -> dict:
        return {"n_steps": self.cfg.n_steps, "num_envs": self.cfg.num_envs, "compiled": self.updater.compiled}

    def shutdown(self) -> None:
        if self.collector is not None:
            self.collector.shutdown()

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict:
        state = {"actor": self.actor.state_dict(), "critic": self.critic.state_dict(),
                 "ppo": self.updater.state_dict(), "frames": self.frames, "eval_env": pickle_env(self.eval_env),
                 "greedy_eval_env": pickle_env(self.greedy_eval_env),
                 "collector": None, "carrier": None, "train_env": None, "episode_ids": None}
        if self.local:
            state.update(collector=self.collector.state_dict(), carrier=collector_carrier(self.collector).clone(),
                         train_env=pickle_env(self.env))
        else:
            state["episode_ids"] = self.episode_ids.state_dict()
        return state

    def load_state_dict(self, state: dict) -> None:
        """Restores the networks, then starts the collector and puts the envs back where they were."""
        if self.local != (state["collector"] is not None):
            raise ValueError(f"this run was checkpointed with another collector.backend than "
                             f"{self.conf.collector.backend!r}: resume it with the backend it ran with")
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.updater.load_state_dict(state["ppo"])
        self.frames = int(state["frames"])
        self.start()  # before the envs are restored: it seeds and resets them
        for env, blob in ((self.env, state["train_env"]), (self.eval_env, state["eval_env"]),
                          (self.greedy_eval_env, state.get("greedy_eval_env"))):
            if blob is not None:
                set_gym_env(env, pickle.loads(blob))
        if self.local:
            self.collector.load_state_dict(state["collector"])
            if state["train_env"] is not None:
                set_collector_carrier(self.collector, state["carrier"])
        else:
            self.episode_ids.load_state_dict(state["episode_ids"])
            self.episode_ids.restart()  # fresh episodes: an episode cut by the interruption never completes
            log.warning("collector.backend=%s: the resumed workers start fresh episodes", self.conf.collector.backend)
