"""The training loop behind ``vacerl-train`` (docs/design.md, "The outer loop").

Top to bottom, for one run:

1. the training env (``make_env`` × ``algo.num_envs``) with the exploration method's transform
   appended, and an evaluation env on disjoint seeds without it;
2. the PPO actor-critic and its :class:`~vacerl_rl.algos.ppo.PPOUpdater`;
3. the exploration method (:mod:`vacerl_rl.exploration`, chosen by ``exploration=<name>``);
4. a torchrl collector (``collector.backend``: in this process, in worker processes or on Ray;
   :mod:`vacerl_rl.collectors`). A method with rounds first collects ``schedule.head_frames`` frames
   with a random policy (counted in the budget, no update; ``schedule.random_head`` turns this head
   phase on or off for any method) and then runs a round every ``schedule.rebuild_every`` frames;
5. after every batch: the method observes it, PPO updates on ``r_env + r+``, the method's own update;
   evaluations and checkpoints on schedule;
6. at the end: ``summary.json``.

A checkpoint (every ``checkpoint.every`` frames, and on SIGINT/SIGTERM) holds every component's
state, the collector's state and carried tensordict, the gym envs themselves (pickled) and the RNG
states, so ``resume=<run dir>`` ends with the numbers an uninterrupted run gives (with
``collector.backend=local``; the workers of the other backends restart on fresh episodes).
"""

from __future__ import annotations

import dataclasses
import logging
import pickle
import time
from pathlib import Path

from omegaconf import DictConfig
from torchrl.collectors import BaseCollector
from torchrl.envs import EnvBase

from vacerl_rl._run_base import CHECKPOINT, CHECKPOINT_FORMAT, EVAL_SEED_OFFSET, Interrupted, RunBase, pickle_env
from vacerl_rl._torchrl_private import collector_carrier, set_collector_carrier, set_gym_env
from vacerl_rl.algos.ppo import PPOUpdater, evaluate_policy, make_ppo_models
from vacerl_rl.collectors import EpisodeIds, WorkerEnvFactory, make_collector, sync_policy_weights
from vacerl_rl.envs import MINIGRID_ACTIONS, TASKS, NoisyTVWrapper, make_env
from vacerl_rl.exploration import RunContext, make_exploration

__all__ = ["Runner", "CHECKPOINT", "CHECKPOINT_FORMAT", "EVAL_SEED_OFFSET", "ACTION_NAMES", "task_action_names", "check_task"]

log = logging.getLogger(__name__)

#: labels of each task family's discrete actions, for the graph drawings (Noisy-TV's added by
#: :func:`task_action_names`)
ACTION_NAMES = {
    "frozenlake": ("left", "down", "right", "up"),
    "minigrid": MINIGRID_ACTIONS,
    "minihack": tuple(f"a{i}" for i in range(16)),
}


def task_action_names(family: str, n_actions: int, noisy_tv: bool) -> list[str]:
    """The labels of a task's ``n_actions`` actions; with Noisy-TV the last one is "watch TV".

    Examples:
        >>> task_action_names("frozenlake", 5, noisy_tv=True)
        ['left', 'down', 'right', 'up', 'watch TV']
    """
    if not noisy_tv:
        return list(ACTION_NAMES.get(family, ()))[:n_actions]
    return list(ACTION_NAMES.get(family, ()))[: n_actions - 1] + [NoisyTVWrapper.ACTION_NAME]


_METRIC_FIELDS = ["frames", "eval_return", "eval_success", "fps", "train_success_episodes"]


def check_task(cfg: DictConfig, discrete: bool) -> None:
    """Refuses an unknown task id, or a task of the wrong kind for the algorithm, naming the valid ones
    (before any directory is made)."""
    task, algo = cfg.task.id, cfg.algo.name
    if task not in TASKS:
        raise ValueError(f"Unknown task id {task!r}. Valid ids: {', '.join(TASKS)}")
    if TASKS[task].discrete != discrete:
        valid = [t for t, spec in TASKS.items() if spec.discrete == discrete]
        raise ValueError(f"algo={algo} does not run task {task!r}; its tasks: {', '.join(valid)}")


class Runner(RunBase):
    """Builds the components of one PPO run from its config and drives the loop.

    Args:
        cfg: the composed config (``conf/config.yaml`` and its groups; see :mod:`vacerl_rl.config`).
        run_dir: where ``metrics.csv``, ``summary.json``, graphs, logs and checkpoints go.

    Raises:
        ValueError: an unknown task id or exploration method, or an out-of-range value, named in
            the message (before ``run_dir`` is created).

    Examples:
        >>> from hydra import compose, initialize_config_dir
        >>> from vacerl_rl.train import CONF_DIR
        >>> with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        ...     cfg = compose("config", overrides=["exploration=count", "algo=ppo_small", "frames=512"])
        >>> summary = Runner(cfg, "/tmp/vacerl_example").train()  # doctest: +SKIP
        >>> sorted(summary)[:3]  # doctest: +SKIP
        ['eval_return', 'eval_success', 'exploration']
    """

    def __init__(self, cfg: DictConfig, run_dir: Path) -> None:
        check_task(cfg, discrete=True)
        if cfg.schedule.unit != "frames":
            raise ValueError(f"schedule.unit={cfg.schedule.unit!r} counts HAC episodes; algo=ppo counts "
                             "schedule.head_frames and schedule.rebuild_every in frames (schedule.unit=frames)")
        super().__init__(cfg, run_dir)
        conf = self.conf
        self.spec = TASKS[conf.task.id]
        self.max_steps = int(conf.task.max_steps or self.spec.max_steps)
        self.ppo_cfg = conf.algo
        self.local = conf.collector.backend == "local"
        # with the other backends the workers step their own envs; this one gives the specs
        self.env = self._make_env(conf.seed, conf.algo.num_envs if self.local else 1)
        self.episode_ids = None if self.local else EpisodeIds(conf.algo.num_envs)
        self.eval_env = self._make_env(conf.seed + EVAL_SEED_OFFSET)
        self.n_actions = int(self.env.action_spec.space.n)
        self.obs_shape = tuple(self.env.observation_spec["observation"].shape[len(self.env.batch_size):])
        self.actor, self.critic = make_ppo_models(self.env, self.spec.obs_kind, self.ppo_cfg.hidden)
        self.updater = PPOUpdater(self.actor, self.critic, self.ppo_cfg, generator=self.generator)
        self.exploration = make_exploration(conf.exploration, self._context())
        if self.exploration.transform is not None and self.local:
            self.env.append_transform(self.exploration.transform)
        self.frames = 0
        self.train_success_episodes = 0
        random_head = self.exploration.uses_rounds if conf.schedule.random_head is None else conf.schedule.random_head
        #: frames collected with a random policy and no update before PPO trains
        self.head_frames = conf.schedule.head_frames if random_head else 0
        self.next_round = conf.schedule.head_frames if self.exploration.uses_rounds else None
        self.next_eval = conf.eval.every if conf.eval.every > 0 else None
        self.next_checkpoint = conf.checkpoint.every if conf.checkpoint.every > 0 else None

    # ------------------------------------------------------------------ building blocks
    def _env_kwargs(self) -> dict:
        t = self.conf.task
        return dict(noisy_tv=t.noisy_tv, minihack_obs_key=t.minihack_obs_key, downsample=t.downsample,
                    max_steps=t.max_steps, device=self.conf.device)

    def _make_env(self, seed: int, num_envs: int = 1) -> EnvBase:
        return make_env(self.conf.task.id, seed=seed, num_envs=num_envs, **self._env_kwargs())

    def _make_collector(self) -> BaseCollector:
        """The collector of ``collector.backend`` for the frames still to collect: workers ``i``
        (``multi``, ``ray``) step ``make_env(seed + i)`` and the exploration transform is their
        ``postproc``; ``local`` steps :attr:`env`, the transform appended."""
        conf = self.conf
        fpb = self.ppo_cfg.n_steps * self.ppo_cfg.num_envs
        head = self.head_frames
        if self.local:
            collector = make_collector(conf.collector, policy=self.actor, frames_per_batch=fpb, total_frames=conf.frames,
                                       init_random_frames=head, env=self.env)
            collector.set_seed(conf.seed)
            return collector
        workers = [WorkerEnvFactory(make_env, conf.seed + i, conf.torch_threads, task=conf.task.id, **self._env_kwargs())
                   for i in range(self.ppo_cfg.num_envs)]
        left = conf.frames - self.frames
        random_left = max(head - self.frames, 0)
        return make_collector(conf.collector, policy=self.actor, frames_per_batch=fpb, total_frames=left,
                              init_random_frames=random_left, worker_envs=workers, postproc=self.exploration.transform)

    def _context(self) -> RunContext:
        """What the exploration method reads of this run; the stage's ``mode`` defaults by task
        (``exact`` for FrozenLake, ``obs_cos`` otherwise) and its ``action_names`` to the task's."""
        causal = self.conf.causal
        mode = causal.mode or ("exact" if self.spec.family == "frozenlake" else "obs_cos")
        names = list(causal.action_names) or task_action_names(self.spec.family, self.n_actions,
                                                               self.conf.task.noisy_tv)
        return RunContext(obs_kind=self.spec.obs_kind, obs_shape=self.obs_shape, n_actions=self.n_actions,
                          max_steps=self.max_steps, seed=self.conf.seed, generator=self.generator,
                          causal=dataclasses.replace(causal, mode=mode, action_names=names),
                          schedule=self.conf.schedule, minibatch=self.ppo_cfg.batch_size)

    # ------------------------------------------------------------------ evaluation
    def evaluate(self) -> dict:
        ev = self.conf.eval
        return evaluate_policy(self.eval_env, self.actor, ev.episodes, self.max_steps, deterministic=ev.deterministic)

    def _record_eval(self, fps: float) -> dict:
        ev = self.evaluate()
        row = {"frames": self.frames, **ev, "fps": fps, "train_success_episodes": self.train_success_episodes}
        self.metrics.append(row)
        self._write_csv(self.run_dir / "metrics.csv", _METRIC_FIELDS, self.metrics)
        self._log_scalars({"eval_return": ev["eval_return"], "eval_success": ev["eval_success"]}, self.frames)
        return row

    # ------------------------------------------------------------------ checkpoints
    def _components(self) -> dict:
        """Everything with a ``state_dict``: a checkpoint is a loop over these."""
        return {"actor": self.actor, "critic": self.critic, "ppo": self.updater, "exploration": self.exploration}

    def save_checkpoint(self, collector: BaseCollector) -> Path:
        """Writes ``checkpoint.pt``: the components, the gym envs (pickled) and, with
        ``collector.backend=local``, the collector's state and carried tensordict."""
        own = {"collector": None, "carrier": None, "train_env": None, "episode_ids": None}
        if self.local:
            own = {"collector": collector.state_dict(), "carrier": collector_carrier(collector).clone(),
                   "train_env": pickle_env(self.env)}
        else:
            own["episode_ids"] = self.episode_ids.state_dict()
        return self._write_checkpoint(
            {"frames": self.frames, "train_success_episodes": self.train_success_episodes,
             "next_round": self.next_round, "next_eval": self.next_eval, "next_checkpoint": self.next_checkpoint},
            {**own, "eval_env": pickle_env(self.eval_env)})

    def load_checkpoint(self) -> BaseCollector:
        """Restores ``checkpoint.pt`` and returns the collector that goes on from it."""
        state = self._read_checkpoint()
        if self.local != (state["collector"] is not None):
            raise ValueError(f"{self.run_dir} was checkpointed with another collector.backend than "
                             f"{self.conf.collector.backend!r}: resume it with the backend it ran with")
        collector = self._make_collector()  # before the envs are restored: it seeds and resets them
        for env, blob in ((self.env, state["train_env"]), (self.eval_env, state["eval_env"])):
            if blob is not None:
                set_gym_env(env, pickle.loads(blob))
        if self.local:
            collector.load_state_dict(state["collector"])
            if state["train_env"] is not None:
                set_collector_carrier(collector, state["carrier"])
        else:
            self.episode_ids.load_state_dict(state["episode_ids"])
            self.episode_ids.restart()  # fresh episodes: an episode cut by the interruption never completes
            log.warning("collector.backend=%s: the resumed workers start fresh episodes", self.conf.collector.backend)
        self._set_rng_state(state["rng"])
        log.info("resumed %s at %d frames", self.run_dir, self.frames)
        return collector

    # ------------------------------------------------------------------ loop
    def train(self, resume: bool = False) -> dict:
        conf = self.conf
        total = conf.frames
        head = self.head_frames
        self._t0 = time.perf_counter()
        collector = self.load_checkpoint() if resume else self._make_collector()
        bar = None
        if conf.logger.progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=total, initial=self.frames, desc=f"{conf.task.id}/{conf.exploration.name}", unit="f",
                       leave=False)
        old_handlers = self._install_signals()
        stop_after = conf.stop_after_frames
        last = self.metrics[-1] if self.metrics else {}
        interrupted = False
        try:
            for batch in collector:
                if self.episode_ids is not None:
                    batch = self.episode_ids(batch)
                n = batch.numel()
                random_batch = self.frames < head
                self.frames += n
                self.train_success_episodes += int(batch["next", "success"].sum())
                self.exploration.observe(batch)
                if not random_batch:
                    stats = self.updater.update(batch)
                    sync_policy_weights(collector, self.actor)
                    stats.update(self.exploration.after_update(batch))
                    if self.exploration.transform is not None:
                        stats["intrinsic_reward"] = float(batch["next", "intrinsic_reward"].mean())
                    self._log_scalars(stats, self.frames)
                if self.next_round is not None and self.frames >= self.next_round and self.frames < total:
                    self.run_round()
                    self.next_round = self.frames + conf.schedule.rebuild_every
                fps = self.frames / (self.wall_before + time.perf_counter() - self._t0)
                self._log_scalars({"fps": fps}, self.frames)
                if self.next_eval is not None and self.frames >= self.next_eval and self.frames < total:
                    last = self._record_eval(fps)
                    self.next_eval += conf.eval.every
                if bar is not None:
                    bar.update(n)
                    bar.set_postfix(fps=f"{fps:.0f}", eval=f"{last.get('eval_return', float('nan')):.2f}")
                stop = self._signal is not None or (stop_after is not None and self.frames >= stop_after)
                if self.next_checkpoint is not None and self.frames >= self.next_checkpoint:
                    self.next_checkpoint += conf.checkpoint.every
                    if not stop:
                        self.save_checkpoint(collector)
                if stop:
                    if self.frames < total:
                        self.save_checkpoint(collector)
                        raise Interrupted
                    break  # the budget is done: finish as an uninterrupted run
        except Interrupted:
            interrupted = True
        finally:
            self._restore_signals(old_handlers)
            collector.shutdown()
            if bar is not None:
                bar.close()
        return self._finish(interrupted, {"n_steps": self.ppo_cfg.n_steps, "num_envs": self.ppo_cfg.num_envs,
                                          "algo": conf.algo.name, "noisy_tv": conf.task.noisy_tv})
