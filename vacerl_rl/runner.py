"""The training loop behind ``vacerl-train`` (docs/design.md, "The outer loop").

Top to bottom, for one run:

1. the training env (``make_env`` × ``algo.num_envs``) with the exploration method's transform
   appended, and an evaluation env on disjoint seeds without it;
2. the PPO actor-critic and its :class:`~vacerl_rl.algos.ppo.PPOUpdater`;
3. the exploration method (:mod:`vacerl_rl.exploration`, chosen by ``exploration=<name>``);
4. a torchrl ``Collector``. A method with rounds first collects ``schedule.head_frames`` frames with
   a random policy (counted in the budget, no update) and then runs a round every
   ``schedule.rebuild_every`` frames;
5. after every batch: the method observes it, PPO updates on ``r_env + r+``, the method's own update;
   evaluations and checkpoints on schedule;
6. at the end: ``summary.json``.

A checkpoint (every ``checkpoint.every`` frames, and on SIGINT/SIGTERM) holds every component's
state, the collector's state and carried tensordict, the gym envs themselves (pickled) and the RNG
states, so ``resume=<run dir>`` ends with the numbers an uninterrupted run gives.
"""

from __future__ import annotations

import dataclasses
import logging
import pickle
import time
from pathlib import Path

from omegaconf import DictConfig
from torchrl.collectors import Collector
from torchrl.envs import EnvBase

from vacerl_rl._run_base import CHECKPOINT, CHECKPOINT_FORMAT, EVAL_SEED_OFFSET, Interrupted, RunBase, pickle_env
from vacerl_rl._torchrl_private import collector_carrier, set_collector_carrier, set_gym_env
from vacerl_rl.algos.ppo import PPOUpdater, evaluate_policy, make_ppo_models
from vacerl_rl.envs import TASKS, make_env
from vacerl_rl.exploration import RunContext, make_exploration

__all__ = ["Runner", "CHECKPOINT", "CHECKPOINT_FORMAT", "EVAL_SEED_OFFSET", "ACTION_NAMES", "check_task"]

log = logging.getLogger(__name__)

#: labels of the discrete actions, for the graph drawings
ACTION_NAMES = {
    "frozenlake": ["left", "down", "right", "up"],
    "minigrid": ["left", "right", "forward", "pickup", "drop", "toggle", "watch TV"],
    "minihack": [f"a{i}" for i in range(16)],
}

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
        self.env = self._make_env(conf.seed, conf.algo.num_envs)
        self.eval_env = self._make_env(conf.seed + EVAL_SEED_OFFSET)
        self.n_actions = int(self.env.action_spec.space.n)
        self.obs_shape = tuple(self.env.observation_spec["observation"].shape[len(self.env.batch_size):])
        self.actor, self.critic = make_ppo_models(self.env, self.spec.obs_kind, self.ppo_cfg.hidden)
        self.updater = PPOUpdater(self.actor, self.critic, self.ppo_cfg, generator=self.generator)
        self.exploration = make_exploration(conf.exploration, self._context())
        if self.exploration.transform is not None:
            self.env.append_transform(self.exploration.transform)
        self.frames = 0
        self.train_success_episodes = 0
        self.next_round = conf.schedule.head_frames if self.exploration.uses_rounds else None
        self.next_eval = conf.eval.every if conf.eval.every > 0 else None
        self.next_checkpoint = conf.checkpoint.every if conf.checkpoint.every > 0 else None

    # ------------------------------------------------------------------ building blocks
    def _make_env(self, seed: int, num_envs: int = 1) -> EnvBase:
        t = self.conf.task
        return make_env(t.id, seed=seed, noisy_tv=t.noisy_tv, minihack_obs_key=t.minihack_obs_key,
                        downsample=t.downsample, max_steps=t.max_steps, device=self.conf.device,
                        num_envs=num_envs)

    def _context(self) -> RunContext:
        """What the exploration method reads of this run; the stage's ``mode`` defaults by task
        (``exact`` for FrozenLake, ``obs_cos`` otherwise) and its ``action_names`` to the task's."""
        causal = self.conf.causal
        mode = causal.mode or ("exact" if self.spec.family == "frozenlake" else "obs_cos")
        names = list(causal.action_names) or ACTION_NAMES.get(self.spec.family, [])[: self.n_actions]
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

    def save_checkpoint(self, collector: Collector) -> Path:
        """Writes ``checkpoint.pt``: the components, the collector's state and carried tensordict,
        the gym envs (pickled)."""
        return self._write_checkpoint(
            {"frames": self.frames, "train_success_episodes": self.train_success_episodes,
             "next_round": self.next_round, "next_eval": self.next_eval, "next_checkpoint": self.next_checkpoint},
            {"collector": collector.state_dict(), "carrier": collector_carrier(collector).clone(),
             "train_env": pickle_env(self.env), "eval_env": pickle_env(self.eval_env)})

    def load_checkpoint(self, collector: Collector) -> None:
        state = self._read_checkpoint()
        for env, blob in ((self.env, state["train_env"]), (self.eval_env, state["eval_env"])):
            if blob is not None:
                set_gym_env(env, pickle.loads(blob))
        collector.load_state_dict(state["collector"])
        if state["train_env"] is not None:
            set_collector_carrier(collector, state["carrier"])
        self._set_rng_state(state["rng"])
        log.info("resumed %s at %d frames", self.run_dir, self.frames)

    # ------------------------------------------------------------------ loop
    def train(self, resume: bool = False) -> dict:
        conf = self.conf
        total = conf.frames
        fpb = self.ppo_cfg.n_steps * self.ppo_cfg.num_envs
        head = conf.schedule.head_frames if self.exploration.uses_rounds else 0
        collector = Collector(self.env, self.actor, frames_per_batch=fpb, total_frames=total,
                              init_random_frames=head or None)
        collector.set_seed(conf.seed)
        self._t0 = time.perf_counter()
        if resume:
            self.load_checkpoint(collector)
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
                n = batch.numel()
                random_batch = self.frames < head
                self.frames += n
                self.train_success_episodes += int(batch["next", "success"].sum())
                self.exploration.observe(batch)
                if not random_batch:
                    stats = self.updater.update(batch)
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
