"""``vacerl-train``: the Hydra entry point (``python -m vacerl_rl.train`` is the same program).

The path from config to numbers, top to bottom:

1. build the training env (``make_env`` × ``algo.num_envs``, the exploration transform on top) and
   a separate evaluation env on disjoint seeds;
2. build the PPO actor-critic and its :class:`~vacerl_rl.algos.ppo.PPOUpdater`;
3. collect with a torchrl ``Collector``; for causal methods the first ``causal.head_frames`` frames
   use a random policy (no updates) and fill the success buffer, then causal discovery runs every
   ``causal.rebuild_every`` frames and the exploration transform gets the new graph;
4. after every batch: PPO update; every ``eval.every`` frames: evaluation, a row in ``metrics.csv``;
5. at the end: ``summary.json``.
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
from vacerl_rl.runner import CHECKPOINT, Runner

__all__ = ["main", "run", "saved_config", "KEYS_ADDED_LATER"]

log = logging.getLogger(__name__)

#: the Hydra config tree: ``vacerl_rl/conf`` links to the repository's top-level ``conf/`` and ships in the wheel
CONF_DIR = str(Path(__file__).resolve().parent / "conf")

register_configs()

#: config keys added after runs were started, with the behaviour such a run had before them: a run
#: resumed from an older checkpoint keeps it, so it still ends with the numbers of an uninterrupted run
KEYS_ADDED_LATER = {("causal", "tf_length_buckets"): False}


def saved_config(ckpt: dict) -> DictConfig:
    """The config a checkpoint was written with, with :data:`KEYS_ADDED_LATER` filled in where it
    predates them."""
    saved = OmegaConf.create(ckpt["cfg"])
    for (group, key), before in KEYS_ADDED_LATER.items():
        if group in saved and key not in saved[group]:
            saved[group][key] = before
    return saved


def run(cfg: DictConfig, run_dir: str | os.PathLike) -> dict:
    """Runs one training job described by ``cfg`` and writes its outputs in ``run_dir``.

    Returns:
        The summary dict (also written to ``run_dir/summary.json``).
    """
    torch.set_num_threads(int(cfg.torch_threads))
    resume = cfg.get("resume")
    if resume:
        run_dir = Path(resume)
        ckpt = run_dir / CHECKPOINT
        if not ckpt.exists():
            raise FileNotFoundError(f"resume={resume!r}: no {CHECKPOINT} in that directory")
        saved = saved_config(torch.load(ckpt, weights_only=False))
        # the run continues with its own config; only the interruption aid may change
        saved.stop_after_frames = cfg.stop_after_frames
        saved.resume = str(resume)
        cfg = saved
    runner = Runner(cfg, Path(run_dir))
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
