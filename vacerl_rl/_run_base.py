"""What every training loop of ``vacerl-train`` shares (docs/design.md, "The outer loop"): the run
directory's files, the loggers, the rounds of the exploration method and their graphs, the RNG
states of a checkpoint, and the interruption signal.

:class:`~vacerl_rl.runner.Runner` (PPO) and :class:`~vacerl_rl.goal_runner.GoalRunner` (HAC and
DDPG+HER on the Fetch tasks) build on :class:`RunBase`.
"""

from __future__ import annotations

import csv
import json
import logging
import os
import pickle
import random
import signal
import threading
import time
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from torchrl.envs import TransformedEnv
from torchrl.record.loggers.csv import CSVLogger

from vacerl_rl._torchrl_private import gym_env
from vacerl_rl.config import TrainConfig, to_objects

__all__ = ["RunBase", "EVAL_SEED_OFFSET", "ROUND_FIELDS", "CHECKPOINT", "CHECKPOINT_FORMAT"]

log = logging.getLogger(__name__)

#: evaluation envs are seeded at ``seed + EVAL_SEED_OFFSET``, training envs at ``seed + i``
EVAL_SEED_OFFSET = 1_000_003
CHECKPOINT = "checkpoint.pt"
#: the layout of ``checkpoint.pt``; a checkpoint of another layout is refused with a message
CHECKPOINT_FORMAT = 2
#: the columns of ``rounds.csv``
ROUND_FIELDS = ["round", "frames", "episodes", "nodes", "edges", "height", "tree_nodes", "discovery_s",
                "phase1_s", "phase2_s", "phase3_s", "reward_factor", "tf_epochs_run"]


def seed_everything(seed: int) -> None:
    """Seeds ``random``, numpy and torch."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def pickle_env(env: TransformedEnv) -> bytes | None:
    """The gym env behind ``make_env``'s GymWrapper (one env or a ``SyncVectorEnv``), pickled."""
    try:
        return pickle.dumps(gym_env(env))
    except Exception as err:  # NLE (MiniHack) holds C state and file handles
        log.warning("the gym env cannot be pickled (%s): a resumed run starts fresh episodes", err)
        return None


def _extra_logger(kind: str, make):
    try:
        return make()
    except ImportError as err:
        raise ImportError(f"logger.{kind}=true needs the {kind} package: pip install 'vacerl_rl[{kind}]' "
                          f"(or pip install {kind}); {err}") from err


class Interrupted(Exception):
    """Raised inside a loop that stops early (signal or ``stop_after_frames``) after its checkpoint."""


class RunBase:
    """The parts of a run every loop shares: the checked config, the run directory, the loggers,
    ``metrics.csv``/``rounds.csv``, the exploration method's rounds and the interruption signal.

    Subclasses set :attr:`exploration`, ``frames`` and ``_t0`` (the loop's start), write
    ``_record_eval`` and their own ``train``, and end it with :meth:`_finish`.

    Args:
        cfg: the composed config.
        run_dir: the run's directory (created).
    """

    exploration = None

    def __init__(self, cfg: DictConfig, run_dir: Path) -> None:
        self.cfg = cfg
        self.conf: TrainConfig = to_objects(cfg)  # every value checked
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        seed_everything(self.conf.seed)
        self.generator = torch.Generator().manual_seed(self.conf.seed)
        self.csv_logger = CSVLogger(exp_name="logs", log_dir=str(self.run_dir))
        self.extra_loggers = self._make_extra_loggers()
        self.metrics: list[dict] = []
        self.rounds: list[dict] = []
        self.wall_before = 0.0  # wall seconds of the run before a resume
        self._signal = None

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


    # ------------------------------------------------------------------ rounds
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


    def _rng_state(self) -> dict:
        """The global RNGs' states and the run's generator."""
        return {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "random": random.getstate(),
                "generator": self.generator.get_state()}


    def _on_signal(self, signum, frame) -> None:
        log.warning("signal %d: finishing the batch, saving a checkpoint and stopping", signum)
        self._signal = signum

    def graph_text(self) -> str:
        """The last causal tree as indented text (empty when there is none)."""
        g = self.exploration.graph
        if g is None:
            return ""
        children: dict[int, list[int]] = {}
        for child, parent in g.tree_edges():
            children.setdefault(parent, []).append(child)
        lines: list[str] = []

        def walk(i: int, indent: int) -> None:
            lines.append("  " * indent + g.node_label(i))
            for c in children.get(i, []):
                walk(c, indent + 1)

        walk(0, 0)
        return "\n".join(lines)

    def _components(self) -> dict:
        """Everything with a ``state_dict``: a checkpoint is a loop over these."""
        raise NotImplementedError

    def _write_checkpoint(self, loop: dict, extra: dict) -> Path:
        """Writes ``checkpoint.pt`` atomically (a crash while saving keeps the previous one): the
        config, the loop's counters (``loop``, with the metrics and rounds), every component's state,
        the RNG states and ``extra`` (the loop's own: collector, envs)."""
        state = {
            "format": CHECKPOINT_FORMAT,
            "cfg": OmegaConf.to_container(self.cfg, resolve=True),
            "loop": {"metrics": self.metrics, "rounds": self.rounds, **loop},
            "wall_s": self.wall_before + (time.perf_counter() - self._t0),
            "components": {name: c.state_dict() for name, c in self._components().items()},
            "rng": self._rng_state(),
            **extra,
        }
        path = self.run_dir / CHECKPOINT
        tmp = path.with_suffix(".tmp")
        torch.save(state, tmp)
        os.replace(tmp, path)
        log.info("checkpoint at %d frames: %s", self.frames, path)
        return path

    def _read_checkpoint(self) -> dict:
        """Reads ``checkpoint.pt`` (refusing another layout) and restores the loop's counters and
        every component; returns the state for the loop's own parts."""
        state = torch.load(self.run_dir / CHECKPOINT, weights_only=False)
        if state.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(f"{self.run_dir / CHECKPOINT} has checkpoint format {state.get('format', 1)}, this "
                             f"version reads format {CHECKPOINT_FORMAT}; start a new run")
        for key, value in state["loop"].items():
            setattr(self, key, value)
        self.wall_before = state["wall_s"]
        for name, c in self._components().items():
            c.load_state_dict(state["components"][name])
        return state

    def _finish(self, interrupted: bool, extra: dict) -> dict:
        """The end of a loop: after an interruption, a note and ``{"interrupted": True, ...}``;
        otherwise the final evaluation and ``summary.json`` (the common keys plus ``extra``)."""
        conf = self.conf
        wall = self.wall_before + time.perf_counter() - self._t0
        fps = self.frames / max(wall, 1e-9)
        if interrupted:
            log.warning("stopped at %d of %d frames; continue with resume=%s", self.frames, conf.frames, self.run_dir)
            return {"interrupted": True, "frames": self.frames, "run_dir": str(self.run_dir)}
        last = self._record_eval(fps)
        summary = {"eval_return": last["eval_return"], "eval_success": last["eval_success"], "frames": self.frames,
                   "wall_s": wall, "fps": fps, "seed": conf.seed, "task": conf.task.id,
                   "exploration": conf.exploration.name, "rounds": len(self.rounds), **extra}
        if self.rounds:
            summary["last_round"] = {k: self.rounds[-1].get(k) for k in ("nodes", "edges", "height")}
        (self.run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
        return summary

    def _install_signals(self) -> dict:
        """SIGINT/SIGTERM finish the current step of the loop, checkpoint and stop (main thread only)."""
        if threading.current_thread() is not threading.main_thread():
            return {}
        return {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)}

    @staticmethod
    def _restore_signals(old: dict) -> None:
        for s, h in old.items():
            signal.signal(s, h)

    def _set_rng_state(self, rng: dict) -> None:
        torch.set_rng_state(rng["torch"])
        np.random.set_state(rng["numpy"])
        random.setstate(rng["random"])
        self.generator.set_state(rng["generator"])
