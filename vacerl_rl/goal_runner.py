"""The training loop of ``algo=hac`` and ``algo=ddpg_her`` on the Fetch tasks (docs/design.md, "HAC").

Top to bottom, for one run:

1. the training env and an evaluation env on disjoint seeds; the goal space read from the env;
2. the exploration method: ``none``, or ``vacerl`` with HAC (causal subgoals for the upper levels);
3. the agent, from :data:`AGENTS`: :class:`~vacerl_rl.algos.hac_agent.HACAgent` (whole
   episodes) or :class:`~vacerl_rl.algos.ddpg_her.DDPGHERAgent` (a torchrl ``Collector`` whose
   batches are whole episodes);
4. after every episode: the method observes it, the agent updates, a round every
   ``schedule.rebuild_every`` episodes (``schedule.unit=episodes``) or frames, evaluations of
   ``eval.episodes`` test episodes every ``eval.every`` frames, checkpoints;
5. at the end: ``summary.json``.

The run directory follows the PPO runner's contract (``metrics.csv`` with ``frames`` and
``episodes``, ``rounds.csv``, ``graphs/``, ``summary.json``, ``checkpoint.pt``); a checkpoint is
taken between episodes and holds the envs' MuJoCo states and generators, so ``resume=<run dir>``
ends with the numbers an uninterrupted run gives.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from pathlib import Path
from typing import Any, Callable

import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase
from torchrl.envs import EnvBase

from vacerl_rl._run_base import EVAL_SEED_OFFSET, Interrupted, RunBase
from vacerl_rl._torchrl_private import gym_env
from vacerl_rl.algos.ddpg_her import DDPGHERAgent
from vacerl_rl.algos.hac_agent import HACAgent
from vacerl_rl.data.her import compute_reward_fn
from vacerl_rl.envs import TASKS, make_env
from vacerl_rl.envs.goal_space import GoalSpace, fetch_env_state, fetch_goal_space, load_fetch_env_state
from vacerl_rl.exploration import ExplorationMethod, RunContext, make_exploration
from vacerl_rl.runner import check_task

__all__ = ["GoalRunner", "AGENTS"]

log = logging.getLogger(__name__)

_METRIC_FIELDS = ["frames", "episodes", "eval_return", "eval_success", "fps", "train_success_episodes"]


def _hac(env: EnvBase, cfg: Any, goal_space: GoalSpace, exploration: ExplorationMethod, max_steps: int,
         generator: torch.Generator) -> HACAgent:
    return HACAgent(env, cfg, goal_space, subgoal_sampler=exploration.subgoal_sampler, generator=generator)


def _ddpg_her(env: EnvBase, cfg: Any, goal_space: GoalSpace, exploration: ExplorationMethod, max_steps: int,
              generator: torch.Generator) -> DDPGHERAgent:
    return DDPGHERAgent(env, cfg, compute_reward_fn(gym_env(env).unwrapped.compute_reward), episode_steps=max_steps)


#: ``algo.name`` -> (the agent's builder, the exploration methods it takes)
AGENTS: dict[str, tuple[Callable[..., Any], tuple[str, ...]]] = {
    "hac": (_hac, ("none", "vacerl")),
    "ddpg_her": (_ddpg_her, ("none",)),
}


class GoalRunner(RunBase):
    """Builds the components of one goal-conditioned run (HAC or DDPG+HER on a Fetch task) and drives the loop.

    Args:
        cfg: the composed config (``algo=hac`` or ``algo=ddpg_her``, a Fetch ``task``).
        run_dir: the run's directory.

    Raises:
        ValueError: a task that is not a Fetch task, or an exploration method the algorithm does
            not take, named in the message (before ``run_dir`` is created).

    Examples:
        >>> from hydra import compose, initialize_config_dir
        >>> from vacerl_rl.train import CONF_DIR
        >>> with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        ...     cfg = compose("config", overrides=["task=FetchReach", "algo=hac", "exploration=none", "frames=300"])
        >>> summary = GoalRunner(cfg, "/tmp/vacerl_hac_example").train()  # doctest: +SKIP
        >>> summary["episodes"] >= 3  # doctest: +SKIP
        True
    """

    def __init__(self, cfg: DictConfig, run_dir: Path) -> None:
        check_task(cfg, discrete=False)
        algo, method = cfg.algo.name, cfg.exploration.name
        if algo not in AGENTS:
            raise ValueError(f"Unknown goal-conditioned algo {algo!r}; valid: {', '.join(AGENTS)}")
        build, methods = AGENTS[algo]
        if method not in methods:
            raise ValueError(f"algo={algo} takes exploration={' | '.join(methods)}, not {method!r}")
        if cfg.collector.backend != "local":
            raise ValueError(f"algo={algo} collects in the training process: collector.backend=local, "
                             f"not {cfg.collector.backend!r} (the multi and ray backends are for algo=ppo)")
        if cfg.schedule.random_head is not None:
            raise ValueError(f"schedule.random_head={cfg.schedule.random_head} is for algo=ppo; algo={algo} collects "
                             "its head phase with its own agent: leave schedule.random_head null")
        super().__init__(cfg, run_dir)
        conf = self.conf
        t = conf.task
        self.spec = TASKS[t.id]
        self.max_steps = int(t.max_steps or self.spec.max_steps)
        self.env = make_env(t.id, seed=conf.seed, max_steps=t.max_steps, device=conf.device)
        self.eval_env = make_env(t.id, seed=conf.seed + EVAL_SEED_OFFSET, max_steps=t.max_steps, device=conf.device)
        self.goal_space = fetch_goal_space(self.env)
        self.exploration = make_exploration(conf.exploration, self._context())
        self.agent = build(self.env, conf.algo, self.goal_space, self.exploration, self.max_steps, self.generator)
        self.frames = self.episodes = self.train_success_episodes = 0
        self.unit = conf.schedule.unit
        self.next_round = conf.schedule.head_frames if self.exploration.uses_rounds else None
        self.next_eval = conf.eval.every if conf.eval.every > 0 else None
        self.next_checkpoint = conf.checkpoint.every if conf.checkpoint.every > 0 else None

    def _context(self) -> RunContext:
        """The stage compares continuous steps by cosine (``step_cos``) unless ``causal.mode`` says otherwise."""
        causal = self.conf.causal
        causal = dataclasses.replace(causal, mode=causal.mode or "step_cos")
        obs_dim = int(self.env.observation_spec["observation"].shape[-1])
        return RunContext(obs_kind="goal", obs_shape=(obs_dim,), n_actions=None, max_steps=self.max_steps,
                          seed=self.conf.seed, generator=self.generator, causal=causal,
                          schedule=self.conf.schedule, minibatch=int(self.conf.algo.batch_size),
                          goal_space=self.goal_space)

    # ------------------------------------------------------------------ evaluation
    def evaluate(self) -> dict:
        return self.agent.evaluate(self.eval_env, self.conf.eval.episodes)

    def _record_eval(self, fps: float) -> dict:
        ev = self.evaluate()
        row = {"frames": self.frames, "episodes": self.episodes, **ev, "fps": fps,
               "train_success_episodes": self.train_success_episodes}
        self.metrics.append(row)
        self._write_csv(self.run_dir / "metrics.csv", _METRIC_FIELDS, self.metrics)
        self._log_scalars({"eval_return": ev["eval_return"], "eval_success": ev["eval_success"]}, self.frames)
        log.info("%d episodes, %d frames: eval success %.2f", self.episodes, self.frames, ev["eval_success"])
        return row

    # ------------------------------------------------------------------ checkpoints
    def _components(self) -> dict:
        return {"agent": self.agent, "exploration": self.exploration}

    def save_checkpoint(self) -> Path:
        """Writes ``checkpoint.pt`` between two episodes, with both envs' states."""
        return self._write_checkpoint(
            {"frames": self.frames, "episodes": self.episodes, "train_success_episodes": self.train_success_episodes,
             "next_round": self.next_round, "next_eval": self.next_eval, "next_checkpoint": self.next_checkpoint},
            {"train_env": fetch_env_state(self.env), "eval_env": fetch_env_state(self.eval_env)})

    def load_checkpoint(self) -> None:
        state = self._read_checkpoint()
        load_fetch_env_state(self.env, state["train_env"])
        load_fetch_env_state(self.eval_env, state["eval_env"])
        self._set_rng_state(state["rng"])
        log.info("resumed %s at %d episodes, %d frames", self.run_dir, self.episodes, self.frames)

    # ------------------------------------------------------------------ loop
    def _after_episode(self, episode: TensorDictBase) -> dict:
        n = int(episode.shape[0])
        self.frames += n
        self.episodes += 1
        self.train_success_episodes += int(bool(episode["next", "success"][-1]))
        self.exploration.observe(episode)
        stats = self.agent.update(n)
        count = self.episodes if self.unit == "episodes" else self.frames
        if self.next_round is not None and count >= self.next_round and self.frames < self.conf.frames:
            self.run_round()
            self.next_round = count + self.conf.schedule.rebuild_every
        return stats

    def train(self, resume: bool = False) -> dict:
        conf = self.conf
        total = conf.frames
        self._t0 = time.perf_counter()
        if resume:
            self.load_checkpoint()
        old_handlers = self._install_signals()
        stop_after = conf.stop_after_frames
        interrupted = False
        try:
            while self.frames < total:
                stats = self._after_episode(self.agent.collect())
                fps = self.frames / (self.wall_before + time.perf_counter() - self._t0)
                self._log_scalars({**stats, "fps": fps, "episodes": self.episodes}, self.frames)
                if self.next_eval is not None and self.frames >= self.next_eval and self.frames < total:
                    self._record_eval(fps)
                    while self.next_eval <= self.frames:
                        self.next_eval += conf.eval.every
                stop = self._signal is not None or (stop_after is not None and self.frames >= stop_after)
                if self.next_checkpoint is not None and self.frames >= self.next_checkpoint:
                    while self.next_checkpoint <= self.frames:
                        self.next_checkpoint += conf.checkpoint.every
                    if not stop:
                        self.save_checkpoint()
                if stop and self.frames < total:
                    self.save_checkpoint()
                    raise Interrupted
                if stop:
                    break
        except Interrupted:
            interrupted = True
        finally:
            self._restore_signals(old_handlers)
            self.agent.shutdown()
        return self._finish(interrupted, {"episodes": self.episodes, "algo": conf.algo.name, "noisy_tv": False})
