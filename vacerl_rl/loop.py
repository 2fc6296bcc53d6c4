"""The training loop of ``vacerl-train``, one for every agent (docs/design.md, "The outer loop").

Top to bottom, for one run:

1. the config checked, the agent (``algo=<name>``, :mod:`vacerl_rl.agents`) refusing a task or an
   exploration method it cannot run, all before the run directory exists;
2. the agent builds its envs and networks; the exploration method (``exploration=<name>``,
   :mod:`vacerl_rl.exploration`) is built from the agent's :class:`~vacerl_rl.exploration.RunContext`
   and handed to the agent (its reward transform or its subgoal sampler);
3. then, batch after batch until ``frames``: the agent collects, the method observes, the agent
   updates (nothing in a head phase) and the method runs its own update; a method with rounds runs
   one after ``schedule.head_frames`` and every ``schedule.rebuild_every`` frames (or episodes,
   ``schedule.unit``); evaluations every ``eval.every`` frames; checkpoints every
   ``checkpoint.every`` frames and on SIGINT/SIGTERM;
4. at the end: the last evaluation and ``summary.json``.

The loop names no agent and no method. A checkpoint holds the loop's counters, the metrics and
rounds, the method's and the agent's states (the agent's envs and collector included) and the RNG
states, so ``resume=<run dir>`` ends with the numbers an uninterrupted run gives.
"""

from __future__ import annotations

import csv
import json
import logging
import os
import random
import signal
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from torchrl.record.loggers.csv import CSVLogger

from vacerl_rl.agents import AGENTS, Agent
from vacerl_rl.config import TrainConfig, to_objects
from vacerl_rl.evaluation import episode_successes
from vacerl_rl.exploration import EXPLORATIONS, make_exploration

__all__ = ["TrainLoop", "CHECKPOINT", "CHECKPOINT_FORMAT", "METRIC_FIELDS", "EVAL_KINDS", "ROUND_FIELDS", "check_run", "code_commit"]

log = logging.getLogger(__name__)


def code_commit() -> str:
    """The short commit of the checkout this package runs from, ``+dirty`` when tracked files differ
    from it; the package version outside a git checkout (an installed wheel)."""
    from vacerl_rl import __version__

    here = Path(__file__).resolve().parent
    try:
        head = subprocess.run(["git", "rev-parse", "--short=7", "HEAD"], cwd=here, capture_output=True, text=True,
                              timeout=10)
        if head.returncode != 0 or not head.stdout.strip():
            return __version__
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", str(here)], cwd=here,
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return head.stdout.strip() + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return __version__

CHECKPOINT = "checkpoint.pt"
#: the layout of ``checkpoint.pt``; a checkpoint of another layout is refused with a message
CHECKPOINT_FORMAT = 4
#: the columns of ``metrics.csv``
#: ``eval_return``/``eval_success`` are the configured evaluation's; the ``_greedy`` and ``_stochastic``
#: columns hold both (Fetch's agents act without noise only: their stochastic columns stay empty)
EVAL_KINDS = [f"eval_{k}_{kind}" for kind in ("greedy", "stochastic") for k in ("return", "success")]
METRIC_FIELDS = ["frames", "episodes", "eval_return", "eval_success", "fps", "train_success_episodes", *EVAL_KINDS]
#: the columns of ``rounds.csv``
ROUND_FIELDS = ["round", "frames", "episodes", "nodes", "edges", "height", "tree_nodes", "discovery_s",
                "phase1_s", "phase2_s", "phase3_s", "reward_factor", "tf_epochs_run"]


def seed_everything(seed: int) -> None:
    """Seeds ``random``, numpy and torch."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def check_run(cfg: DictConfig) -> TrainConfig:
    """The config as its dataclasses, every value checked and the agent's and the method's
    requirements met; the first problem raises a ``ValueError`` that names it."""
    algo, method = cfg.algo.name, cfg.exploration.name
    if algo not in AGENTS:
        raise ValueError(f"Unknown algo {algo!r}; valid: {', '.join(AGENTS)}")
    if method not in EXPLORATIONS:
        raise ValueError(f"Unknown exploration {method!r}; valid: {', '.join(EXPLORATIONS)}")
    agent = AGENTS[algo]
    agent.check(cfg)
    if not agent.takes(EXPLORATIONS[method]):
        valid = [name for name, m in EXPLORATIONS.items() if agent.takes(m)]
        raise ValueError(f"algo={algo} takes exploration={' | '.join(valid)}, not {method!r}")
    return to_objects(cfg)


def _extra_logger(kind: str, make):
    try:
        return make()
    except ImportError as err:
        raise ImportError(f"logger.{kind}=true needs the {kind} package: pip install 'vacerl_rl[{kind}]' "
                          f"(or pip install {kind}); {err}") from err


class _Interrupted(Exception):
    """Raised inside the loop when it stops early (signal or ``stop_after_frames``) after its checkpoint."""


class TrainLoop:
    """One training run: the agent and the exploration method of ``cfg``, the rounds, evaluations,
    checkpoints, signals and the run directory.

    Args:
        cfg: the composed config (``conf/config.yaml`` and its groups; see :mod:`vacerl_rl.config`).
        run_dir: where ``metrics.csv``, ``summary.json``, graphs, logs and checkpoints go (created).
        algo_label: the ``algo`` preset the run was composed with (``ppo_small``), for ``summary.json``;
            ``None``: ``algo.name``.

    Raises:
        ValueError: an unknown task, agent or exploration method, a combination the agent does not
            run, or an out-of-range value, named in the message (before ``run_dir`` is created).

    Examples:
        >>> from hydra import compose, initialize_config_dir
        >>> from vacerl_rl.train import CONF_DIR
        >>> with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        ...     cfg = compose("config", overrides=["exploration=count", "frames=512", "logger.progress=false"])
        >>> summary = TrainLoop(cfg, "/tmp/vacerl_example").train()  # doctest: +SKIP
        >>> summary["frames"], summary["algo"]  # doctest: +SKIP
        (512, 'ppo')
    """

    def __init__(self, cfg: DictConfig, run_dir: str | os.PathLike, algo_label: str | None = None) -> None:
        self.cfg = cfg
        self.conf: TrainConfig = check_run(cfg)
        conf = self.conf
        self.algo_label = algo_label or conf.algo.name
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        seed_everything(conf.seed)
        self.generator = torch.Generator().manual_seed(conf.seed)
        self.csv_logger = CSVLogger(exp_name="logs", log_dir=str(self.run_dir))
        self.extra_loggers = self._make_extra_loggers()
        self.agent: Agent = AGENTS[conf.algo.name](conf, self.generator)
        self.exploration = make_exploration(conf.exploration, self.agent.run_context())
        self.agent.attach(self.exploration)
        self.metrics: list[dict] = []
        self.rounds: list[dict] = []
        self.frames = self.episodes = self.train_success_episodes = 0
        self.next_round = conf.schedule.head_frames if self.exploration.uses_rounds else None
        self.next_eval = conf.eval.every if conf.eval.every > 0 else None
        self.next_checkpoint = conf.checkpoint.every if conf.checkpoint.every > 0 else None
        self.wall_before = 0.0  # wall seconds of the run before a resume
        #: the CPU capability torch ran under, once per stretch of the run that changed it (docs/design.md,
        #: "The outer loop": the numbers depend on it)
        self.cpu_capabilities = [torch.backends.cpu.get_cpu_capability()]
        self._signal = None

    # ------------------------------------------------------------------ logging
    def _make_extra_loggers(self) -> list:
        loggers, lc = [], self.conf.logger
        if lc.tensorboard:
            def tensorboard():
                from torchrl.record.loggers.tensorboard import TensorboardLogger

                return TensorboardLogger(exp_name="tb", log_dir=str(self.run_dir))

            loggers.append(_extra_logger("tensorboard", tensorboard))
        if lc.wandb:
            def wandb():
                from torchrl.record.loggers.wandb import WandbLogger

                return WandbLogger(exp_name=self.run_dir.name, project=lc.wandb_project, save_dir=str(self.run_dir))

            loggers.append(_extra_logger("wandb", wandb))
        return loggers

    def _log_scalars(self, values: dict, step: int) -> None:
        for logger in [self.csv_logger, *self.extra_loggers]:
            for k, v in values.items():
                logger.log_scalar(k, float(v), step=step)

    @staticmethod
    def _write_csv(path: Path, fields: list[str], rows: list[dict]) -> None:
        with open(path, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
            w.writeheader()
            w.writerows(rows)

    # ------------------------------------------------------------------ rounds and evaluations
    def run_round(self) -> dict:
        """One round of the exploration method; its row goes to ``rounds.csv``, its graph to ``graphs/``."""
        r = len(self.rounds)
        result = self.exploration.round(r, self.frames)
        info = result.row
        self.rounds.append(info)
        graph = result.graph
        if graph is not None:
            gdir = self.run_dir / "graphs"
            gdir.mkdir(exist_ok=True)
            graph.save(gdir / f"round_{r}.json")
            (gdir / f"round_{r}.dot").write_text(graph.to_dot())
            try:
                graph.draw(gdir / f"round_{r}.png")
            except Exception as err:  # a drawing must never stop training
                log.warning("could not draw graph round %d: %s", r, err)
        self._write_csv(self.run_dir / "rounds.csv", ROUND_FIELDS, self.rounds)
        if graph is not None:
            self._log_scalars({k: info[k] for k in ("nodes", "edges", "height", "discovery_s")}, self.frames)
            log.info("round %d at %d frames: %d episodes, %d nodes, %d edges, tree height %d, %.1f s", r,
                     self.frames, info["episodes"], info["nodes"], info["edges"], info["height"], info["discovery_s"])
        return info

    def _record_eval(self, fps: float) -> dict:
        ev = self.agent.evaluate(self.conf.eval.episodes)
        row = {"frames": self.frames, "episodes": self.episodes, **ev, "fps": fps,
               "train_success_episodes": self.train_success_episodes}
        self.metrics.append(row)
        self._write_csv(self.run_dir / "metrics.csv", METRIC_FIELDS, self.metrics)
        self._log_scalars({k: v for k, v in ev.items() if k in METRIC_FIELDS}, self.frames)
        both = ", ".join(f"{kind} {ev[f'eval_success_{kind}']:.2f}" for kind in ("greedy", "stochastic")
                         if f"eval_success_{kind}" in ev)
        log.info("%d frames, %d episodes: eval success %.2f%s", self.frames, self.episodes, ev["eval_success"],
                 f" ({both})" if both else "")
        return row

    # ------------------------------------------------------------------ checkpoints
    def _components(self) -> dict:
        """Everything with a ``state_dict``, in the order a resume restores them (the method's state
        first: the agent's collector then starts from the restored transform, as it did at first)."""
        return {"exploration": self.exploration, "agent": self.agent}

    def save_checkpoint(self) -> Path:
        """Writes ``checkpoint.pt`` atomically (a crash while saving keeps the previous one): the
        config, the loop's counters with the metrics and rounds, every component's state and the RNG states."""
        state = {
            "format": CHECKPOINT_FORMAT,
            "cfg": OmegaConf.to_container(self.cfg, resolve=True),
            "algo_label": self.algo_label,
            "loop": {"metrics": self.metrics, "rounds": self.rounds, "frames": self.frames, "episodes": self.episodes,
                     "train_success_episodes": self.train_success_episodes, "next_round": self.next_round,
                     "next_eval": self.next_eval, "next_checkpoint": self.next_checkpoint,
                     "cpu_capabilities": self.cpu_capabilities},
            "wall_s": self.wall_before + (time.perf_counter() - self._t0),
            "components": {name: c.state_dict() for name, c in self._components().items()},
            "rng": {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "random": random.getstate(),
                    "generator": self.generator.get_state()},
        }
        path = self.run_dir / CHECKPOINT
        tmp = path.with_suffix(".tmp")
        torch.save(state, tmp)
        os.replace(tmp, path)
        log.info("checkpoint at %d frames: %s", self.frames, path)
        return path

    def load_checkpoint(self) -> None:
        """Restores ``checkpoint.pt`` (refusing another layout): the counters, every component (the
        agent's collector starts from it), then the RNG states."""
        state = torch.load(self.run_dir / CHECKPOINT, weights_only=False)
        if state.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(f"{self.run_dir / CHECKPOINT} has checkpoint format {state.get('format', 1)}, this "
                             f"version reads format {CHECKPOINT_FORMAT}; start a new run")
        here = self.cpu_capabilities[-1]
        self.cpu_capabilities = ["unrecorded"]  # a checkpoint written before the loop recorded it
        for key, value in state["loop"].items():
            setattr(self, key, value)
        if self.cpu_capabilities[-1] != here:
            self.cpu_capabilities = [*self.cpu_capabilities, here]
        self.wall_before = state["wall_s"]
        for name, c in self._components().items():
            c.load_state_dict(state["components"][name])
        rng = state["rng"]
        torch.set_rng_state(rng["torch"])
        np.random.set_state(rng["numpy"])
        random.setstate(rng["random"])
        self.generator.set_state(rng["generator"])
        log.info("resumed %s at %d frames, %d episodes", self.run_dir, self.frames, self.episodes)

    # ------------------------------------------------------------------ signals
    def _on_signal(self, signum, frame) -> None:
        log.warning("signal %d: finishing the batch, saving a checkpoint and stopping", signum)
        self._signal = signum

    def _install_signals(self) -> dict:
        """SIGINT/SIGTERM finish the current batch, checkpoint and stop (main thread only)."""
        if threading.current_thread() is not threading.main_thread():
            return {}
        return {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)}

    # ------------------------------------------------------------------ the loop
    def _step(self, batch: TensorDictBase) -> dict:
        """One batch through the method and the agent, and a round when one is due; the scalars to log."""
        conf = self.conf
        self.frames += batch.numel()
        self.episodes += int(batch["next", "done"].sum())
        self.train_success_episodes += episode_successes(batch)
        self.exploration.observe(batch)
        stats = self.agent.update(batch)
        if stats is not None:
            stats.update(self.exploration.after_update(batch))
        count = self.episodes if conf.schedule.unit == "episodes" else self.frames
        if self.next_round is not None and count >= self.next_round and self.frames < conf.frames:
            self.run_round()
            self.next_round = count + conf.schedule.rebuild_every
        return stats or {}

    def train(self, resume: bool = False) -> dict:
        """Runs the loop to ``frames`` (from the checkpoint with ``resume``).

        Returns:
            The summary (also in ``summary.json``); for a run stopped early, ``{"interrupted": True, ...}``.
        """
        conf = self.conf
        total = conf.frames
        self._t0 = time.perf_counter()
        if resume:
            self.load_checkpoint()
        else:
            self.agent.start()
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
            while self.frames < total:
                before = self.frames
                stats = self._step(self.agent.collect())
                fps = self.frames / (self.wall_before + time.perf_counter() - self._t0)
                self._log_scalars({**stats, "fps": fps, "episodes": self.episodes}, self.frames)
                if self.next_eval is not None and self.frames >= self.next_eval and self.frames < total:
                    last = self._record_eval(fps)
                    while self.next_eval <= self.frames:
                        self.next_eval += conf.eval.every
                if bar is not None:
                    bar.update(self.frames - before)
                    bar.set_postfix(fps=f"{fps:.0f}", eval=f"{last.get('eval_success', float('nan')):.2f}")
                stop = self._signal is not None or (stop_after is not None and self.frames >= stop_after)
                if self.next_checkpoint is not None and self.frames >= self.next_checkpoint:
                    while self.next_checkpoint <= self.frames:
                        self.next_checkpoint += conf.checkpoint.every
                    if not stop:
                        self.save_checkpoint()
                if stop:
                    if self.frames < total:
                        self.save_checkpoint()
                        raise _Interrupted
                    break  # the budget is done: finish as an uninterrupted run
        except _Interrupted:
            interrupted = True
        finally:
            for s, h in old_handlers.items():
                signal.signal(s, h)
            self.agent.shutdown()
            if bar is not None:
                bar.close()
        return self._finish(interrupted)

    def _finish(self, interrupted: bool) -> dict:
        """After an interruption, a note and ``{"interrupted": True, ...}``; otherwise the final
        evaluation and ``summary.json``."""
        conf = self.conf
        wall = self.wall_before + time.perf_counter() - self._t0
        fps = self.frames / max(wall, 1e-9)
        if interrupted:
            log.warning("stopped at %d of %d frames; continue with resume=%s", self.frames, conf.frames, self.run_dir)
            return {"interrupted": True, "frames": self.frames, "run_dir": str(self.run_dir)}
        last = self._record_eval(fps)
        summary = {"eval_return": last["eval_return"], "eval_success": last["eval_success"],
                   **{k: last[k] for k in EVAL_KINDS if k in last}, "frames": self.frames,
                   "episodes": self.episodes, "wall_s": wall, "fps": fps, "seed": conf.seed, "task": conf.task.id,
                   "exploration": conf.exploration.name, "rounds": len(self.rounds), "algo": self.algo_label,
                   "noisy_tv": conf.task.noisy_tv, **self.agent.summary(), "commit": code_commit(),
                   "cpu_capability": "+".join(self.cpu_capabilities)}
        if self.rounds:
            summary["last_round"] = {k: self.rounds[-1].get(k) for k in ("nodes", "edges", "height")}
        (self.run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
        return summary
