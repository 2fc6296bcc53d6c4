"""``vacerl-train``: the Hydra entry point (``python -m vacerl_rl.train`` is the same program).

The path from config to numbers: Hydra composes ``conf/config.yaml`` with its groups (schemas in
:mod:`vacerl_rl.config`), :class:`~vacerl_rl.loop.TrainLoop` builds the agent (``algo=``) and the
exploration method (``exploration=``) from it and runs the loop, and the run directory receives
``metrics.csv``, ``rounds.csv``, ``graphs/`` and ``summary.json``.

``resume=<run dir>`` continues an interrupted run in its own directory, with the config it was
started with; a finished run (one with ``summary.json``) is reported on the console and left
untouched, every file of it.

A config the run refuses (an out-of-range value, a task the agent does not run) prints one line
that names it and leaves no run directory behind; ``HYDRA_FULL_ERROR=1`` shows the traceback.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import sys
from pathlib import Path

import hydra
import torch
from omegaconf import DictConfig, OmegaConf

from vacerl_rl.config import register_configs
from vacerl_rl.loop import CHECKPOINT, TrainLoop

__all__ = ["main", "run", "CONF_DIR", "resume_dir", "finished_summary"]

log = logging.getLogger(__name__)

#: the Hydra config tree: ``vacerl_rl/conf`` links to the repository's top-level ``conf/`` and ships in the wheel
CONF_DIR = str(Path(__file__).resolve().parent / "conf")

register_configs()


def resume_dir(resume: str | None, default: str) -> str:
    """``hydra.run.dir``: the run's own directory when resuming (so its log continues there),
    ``default`` otherwise. A resume directory that does not exist fails here, before Hydra creates
    any directory."""
    if not resume:
        return default
    if not Path(resume).is_dir():
        raise FileNotFoundError(f"resume={resume!r}: no such run directory")
    return str(resume)


if not OmegaConf.has_resolver("vacerl_run_dir"):
    OmegaConf.register_new_resolver("vacerl_run_dir", resume_dir)
    OmegaConf.register_new_resolver("vacerl_hydra_subdir", lambda resume: ".hydra/resume" if resume else ".hydra")


def finished_summary(run_dir: str | os.PathLike) -> dict | None:
    """The summary of a finished run in ``run_dir`` (``None``: not finished)."""
    path = Path(run_dir) / "summary.json"
    return json.loads(path.read_text()) if path.exists() else None


def _finished_notice(resume: str, summary: dict) -> str:
    return (f"resume={resume}: this run finished at {summary.get('frames', -1)} frames; nothing to do (its files are "
            "left as they are; start a new run to train again)")


def run(cfg: DictConfig, run_dir: str | os.PathLike, algo_label: str | None = None) -> dict:
    """Runs one training job described by ``cfg`` and writes its outputs in ``run_dir``.

    With ``cfg.resume`` set, ``run_dir`` is ignored and the run continues in that directory.

    Args:
        cfg: the composed config.
        run_dir: the run directory (created).
        algo_label: the ``algo`` preset name for ``summary.json`` (``ppo_small``); ``None``: ``algo.name``.

    Returns:
        The summary dict (also written to ``run_dir/summary.json``); for a run stopped early,
        ``{"interrupted": True, ...}``.

    Raises:
        FileNotFoundError: ``resume`` names a directory with no run in it.
        ValueError: a value or a combination the run refuses, named in the message.
    """
    torch.set_num_threads(int(cfg.torch_threads))
    resume = cfg.get("resume")
    if resume:
        run_dir = Path(resume)
        summary = finished_summary(run_dir)
        if summary is not None:
            log.warning(_finished_notice(resume, summary))
            return {**summary, "already_finished": True}
        ckpt = run_dir / CHECKPOINT
        if not ckpt.exists():
            raise FileNotFoundError(f"resume={str(resume)!r}: no {CHECKPOINT} in that directory")
        state = torch.load(ckpt, weights_only=False)
        saved = OmegaConf.create(state["cfg"])
        # the run continues with its own config; only the interruption aid may change
        saved.stop_after_frames = cfg.stop_after_frames
        saved.resume = str(resume)
        cfg, algo_label = saved, state.get("algo_label")
    loop = TrainLoop(cfg, run_dir, algo_label=algo_label)
    log.info("run dir: %s", loop.run_dir)
    summary = loop.train(resume=bool(resume))
    graph = loop.exploration.graph
    if graph is not None:
        log.info("causal tree of the last round:\n%s", graph.tree_text())
    return summary


def _remove_refused_run_dir(run_dir: Path) -> None:
    """Removes the directory Hydra made for a refused run, if it holds only Hydra's own files."""
    if run_dir.is_dir() and {p.name for p in run_dir.iterdir()} <= {".hydra", "train.log"}:
        root = logging.getLogger()
        for handler in list(root.handlers):  # Hydra's file handler writes train.log
            if isinstance(handler, logging.FileHandler) and Path(handler.baseFilename).parent == run_dir.resolve():
                root.removeHandler(handler)
                handler.close()
        shutil.rmtree(run_dir, ignore_errors=True)
        stop = Path.cwd().resolve()
        for parent in run_dir.resolve().parents:  # the empty folders above it that Hydra made (outputs/<date>/)
            if parent == stop or stop.is_relative_to(parent) or any(parent.iterdir()):
                break
            parent.rmdir()


@hydra.main(version_base="1.3", config_path=CONF_DIR, config_name="config")
def hydra_main(cfg: DictConfig) -> float:
    """Hydra main: returns the final evaluation success (for sweepers; NaN for a run stopped early,
    which leaves its checkpoint and exits normally)."""
    hc = hydra.core.hydra_config.HydraConfig.get()
    run_dir = Path(hc.runtime.output_dir)
    try:
        summary = run(cfg, run_dir, algo_label=hc.runtime.choices.get("algo"))
    except (ValueError, FileNotFoundError) as err:
        full = os.environ.get("HYDRA_FULL_ERROR") == "1"
        if not full:
            log.error("%s", err)
        if cfg.get("resume") is None:
            _remove_refused_run_dir(run_dir)
        if full:
            raise
        sys.exit(1)
    log.info("summary: %s", json.dumps(summary))
    return float(summary.get("eval_success", float("nan")))


def _resume_arg(argv: list[str]) -> str | None:
    for arg in argv:
        if arg.startswith("resume=") and arg != "resume=null":
            return arg.split("=", 1)[1]
    return None


def main() -> None:
    """The console entry point: a ``resume=`` of a missing directory is one line (exit status 2)
    and one of a finished run a console notice, both before Hydra writes anything; everything else
    goes to :func:`hydra_main`."""
    resume = _resume_arg(sys.argv[1:])
    if resume and "-m" not in sys.argv[1:] and "--multirun" not in sys.argv[1:]:
        if not Path(resume).is_dir():
            log.error("vacerl-train: resume=%r: no such run directory", resume)  # before logging is set up: stderr
            sys.exit(2)
        summary = finished_summary(resume)
        if summary is not None:
            log.warning("vacerl-train: %s", _finished_notice(resume, summary))
            return
    hydra_main()


if __name__ == "__main__":
    main()
