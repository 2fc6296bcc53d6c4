"""``vacerl-train``: the Hydra entry point (``python -m vacerl_rl.train`` is the same program).

The path from config to numbers: Hydra composes ``conf/config.yaml`` with its groups (schemas in
:mod:`vacerl_rl.config`), :class:`~vacerl_rl.runner.Runner` (PPO) or :class:`~vacerl_rl.goal_runner.GoalRunner`
(HAC, DDPG+HER) builds the env, the agent and the exploration method from it and runs the loop, and the run directory receives ``metrics.csv``, ``rounds.csv``,
``graphs/`` and ``summary.json``.

``resume=<run dir>`` continues an interrupted run in its own directory, with the config it was
started with; a finished run (one with ``summary.json``) is reported and left untouched.
"""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path

import hydra
import torch
from omegaconf import DictConfig, OmegaConf

from vacerl_rl.config import register_configs
from vacerl_rl.goal_runner import AGENTS, GoalRunner
from vacerl_rl.runner import CHECKPOINT, Runner

__all__ = ["main", "run", "make_runner", "CONF_DIR", "resume_dir"]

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


def make_runner(cfg: DictConfig, run_dir: str | os.PathLike) -> Runner | GoalRunner:
    """The loop of ``cfg.algo.name``: :class:`~vacerl_rl.runner.Runner` for PPO,
    :class:`~vacerl_rl.goal_runner.GoalRunner` for the goal-conditioned algorithms (HAC, DDPG+HER)."""
    return GoalRunner(cfg, Path(run_dir)) if cfg.algo.name in AGENTS else Runner(cfg, Path(run_dir))


def run(cfg: DictConfig, run_dir: str | os.PathLike) -> dict:
    """Runs one training job described by ``cfg`` and writes its outputs in ``run_dir``.

    With ``cfg.resume`` set, ``run_dir`` is ignored and the run continues in that directory.

    Returns:
        The summary dict (also written to ``run_dir/summary.json``); for a run stopped early,
        ``{"interrupted": True, ...}``.

    Raises:
        FileNotFoundError: ``resume`` names a directory with no run in it.
    """
    torch.set_num_threads(int(cfg.torch_threads))
    resume = cfg.get("resume")
    if resume:
        run_dir = Path(resume)
        summary_path, ckpt = run_dir / "summary.json", run_dir / CHECKPOINT
        if summary_path.exists():
            summary = json.loads(summary_path.read_text())
            log.warning("resume=%s: this run finished at %d frames; nothing to do (its files are left as they "
                        "are; start a new run to train again)", resume, summary.get("frames", -1))
            return {**summary, "already_finished": True}
        if not ckpt.exists():
            raise FileNotFoundError(f"resume={str(resume)!r}: no {CHECKPOINT} in that directory")
        saved = OmegaConf.create(torch.load(ckpt, weights_only=False)["cfg"])
        # the run continues with its own config; only the interruption aid may change
        saved.stop_after_frames = cfg.stop_after_frames
        saved.resume = str(resume)
        cfg = saved
    runner = make_runner(cfg, run_dir)
    summary = runner.train(resume=bool(resume))
    if runner.graph_text():
        log.info("causal tree of the last round:\n%s", runner.graph_text())
    return summary


@hydra.main(version_base="1.3", config_path=CONF_DIR, config_name="config")
def main(cfg: DictConfig) -> float:
    """Hydra main: returns the final evaluation success (for sweepers; NaN for a run stopped early,
    which leaves its checkpoint and exits normally)."""
    run_dir = hydra.core.hydra_config.HydraConfig.get().runtime.output_dir
    log.info("run dir: %s", run_dir)
    summary = run(cfg, run_dir)
    log.info("summary: %s", json.dumps(summary))
    return float(summary.get("eval_success", float("nan")))


if __name__ == "__main__":
    main()
