"""The training loop behind ``vacerl-train``: collector → PPO update → evaluation → metrics."""

from __future__ import annotations

import csv
import json
import logging
import random
import time
from functools import partial
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from torchrl.collectors import Collector
from torchrl.envs import EnvBase, SerialEnv, TransformedEnv
from torchrl.record.loggers.csv import CSVLogger

from vacerl_rl.algos.ppo import PPOConfig, PPOUpdater, evaluate_policy, make_ppo_models
from vacerl_rl.envs import TASKS, make_env

__all__ = ["Runner", "EVAL_SEED_OFFSET"]

log = logging.getLogger(__name__)

#: evaluation envs are seeded at ``seed + EVAL_SEED_OFFSET``, training envs at ``seed + i``
EVAL_SEED_OFFSET = 1_000_003

_METRIC_FIELDS = ["frames", "eval_return", "eval_success", "fps", "train_success_episodes"]


def _seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


class Runner:
    """Builds the components of one run from its config and drives the loop.

    Args:
        cfg: the resolved :class:`~vacerl_rl.config.TrainConfig`.
        run_dir: where ``metrics.csv``, ``summary.json``, logs and checkpoints go.
    """

    def __init__(self, cfg: DictConfig, run_dir: Path) -> None:
        self.cfg = cfg
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        if cfg.task.id not in TASKS:
            raise ValueError(f"Unknown task id {cfg.task.id!r}. Valid ids: {', '.join(TASKS)}")
        if not TASKS[cfg.task.id].discrete:
            raise ValueError(f"algo=ppo needs a discrete task; {cfg.task.id!r} is a Fetch task")
        if cfg.exploration.name != "none":
            raise ValueError(
                f"exploration={cfg.exploration.name!r} is not available yet; valid: none"
            )
        _seed_everything(int(cfg.seed))
        self.spec = TASKS[cfg.task.id]
        self.max_steps = int(cfg.task.max_steps or self.spec.max_steps)
        self.ppo_cfg = PPOConfig(**{k: v for k, v in OmegaConf.to_container(cfg.algo).items() if k != "name"})
        self.env = self._make_train_env()
        self.eval_env = self._make_env(int(cfg.seed) + EVAL_SEED_OFFSET)
        self.actor, self.critic = make_ppo_models(self.env, self.spec.obs_kind, self.ppo_cfg.hidden)
        self.generator = torch.Generator().manual_seed(int(cfg.seed))
        self.updater = PPOUpdater(self.actor, self.critic, self.ppo_cfg, generator=self.generator)
        self.csv_logger = CSVLogger(exp_name="logs", log_dir=str(self.run_dir))
        self.extra_loggers = self._make_extra_loggers()
        self.metrics: list[dict] = []
        self.frames = 0
        self.train_success_episodes = 0

    # ------------------------------------------------------------------ building blocks
    def _make_env(self, seed: int) -> EnvBase:
        t = self.cfg.task
        return make_env(t.id, seed=seed, noisy_tv=t.noisy_tv, minihack_obs_key=t.minihack_obs_key,
                        downsample=t.downsample, max_steps=t.max_steps, device=self.cfg.device)

    def _make_train_env(self) -> EnvBase:
        n = int(self.ppo_cfg.num_envs)
        seed = int(self.cfg.seed)
        if n == 1:
            return self._make_env(seed)
        fns = [partial(self._make_env, seed + i) for i in range(n)]
        return TransformedEnv(SerialEnv(n, fns))

    def _make_extra_loggers(self) -> list:
        loggers = []
        if self.cfg.logger.tensorboard:
            from torchrl.record.loggers.tensorboard import TensorboardLogger

            loggers.append(TensorboardLogger(exp_name="tb", log_dir=str(self.run_dir)))
        if self.cfg.logger.wandb:
            from torchrl.record.loggers.wandb import WandbLogger

            loggers.append(WandbLogger(exp_name=self.run_dir.name, project=self.cfg.logger.wandb_project,
                                       save_dir=str(self.run_dir)))
        return loggers

    def _log_scalars(self, values: dict, step: int) -> None:
        for logger in [self.csv_logger, *self.extra_loggers]:
            for k, v in values.items():
                logger.log_scalar(k, float(v), step=step)

    # ------------------------------------------------------------------ loop
    def evaluate(self) -> dict:
        return evaluate_policy(self.eval_env, self.actor, int(self.cfg.eval.episodes), self.max_steps,
                               deterministic=bool(self.cfg.eval.deterministic))

    def _record_eval(self, fps: float) -> dict:
        ev = self.evaluate()
        row = {"frames": self.frames, **ev, "fps": fps, "train_success_episodes": self.train_success_episodes}
        self.metrics.append(row)
        with open(self.run_dir / "metrics.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=_METRIC_FIELDS)
            w.writeheader()
            w.writerows(self.metrics)
        self._log_scalars({"eval_return": ev["eval_return"], "eval_success": ev["eval_success"]}, self.frames)
        return row

    def train(self) -> dict:
        cfg = self.cfg
        total = int(cfg.frames)
        fpb = int(self.ppo_cfg.n_steps * self.ppo_cfg.num_envs)
        collector = Collector(self.env, self.actor, frames_per_batch=fpb, total_frames=total)
        collector.set_seed(int(cfg.seed))
        bar = None
        if cfg.logger.progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=total, desc=f"{cfg.task.id}/{cfg.exploration.name}", unit="f", leave=False)
        eval_every = int(cfg.eval.every)
        next_eval = eval_every if eval_every > 0 else None
        t0 = time.perf_counter()
        last = {}
        try:
            for batch in collector:
                n = batch.numel()
                self.frames += n
                self.train_success_episodes += int(batch["next", "success"].sum())
                stats = self.updater.update(batch)
                fps = self.frames / (time.perf_counter() - t0)
                self._log_scalars({**stats, "fps": fps}, self.frames)
                if next_eval is not None and self.frames >= next_eval and self.frames < total:
                    last = self._record_eval(fps)
                    next_eval += eval_every
                if bar is not None:
                    bar.update(n)
                    bar.set_postfix(fps=f"{fps:.0f}", eval=f"{last.get('eval_return', float('nan')):.2f}")
        finally:
            collector.shutdown()
            if bar is not None:
                bar.close()
        wall = time.perf_counter() - t0
        fps = self.frames / max(wall, 1e-9)
        last = self._record_eval(fps)
        summary = {
            "eval_return": last["eval_return"], "eval_success": last["eval_success"],
            "frames": self.frames, "wall_s": wall, "fps": fps, "seed": int(cfg.seed),
            "task": cfg.task.id, "exploration": cfg.exploration.name,
        }
        (self.run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
        return summary
