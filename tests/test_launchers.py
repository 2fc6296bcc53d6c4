"""Sweeps through the optional Hydra plugins: submitit's local executor and the Optuna sweeper.

Each test runs only where its plugin is installed (``pip install -e ".[sweep]"``); CI runs the
joblib sweep (``tests/test_cli.py``). Every sweep ends in ``vacerl-aggregate``.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ENV = {**os.environ, "HYDRA_FULL_ERROR": "1"}
TINY = ["frames=512", "algo.n_steps=128", "algo.n_epochs=1", "eval.episodes=2", "logger.progress=false",
        "schedule.head_frames=256", "schedule.rebuild_every=256", "causal.T=1", "causal.F_s=5", "causal.Q_s=5",
        "causal.tf_epochs=1"]


def _train(args, cwd, timeout=600):
    return subprocess.run([sys.executable, "-m", "vacerl_rl.train", *args], cwd=cwd, env=ENV, capture_output=True,
                          text=True, timeout=timeout)


def _aggregate(sweep, out):
    r = subprocess.run([sys.executable, "-m", "vacerl_rl.aggregate", str(sweep), "--out", str(out),
                        "--expected-seeds", "0", "1"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    return Path(f"{out}.md").read_text()


@pytest.mark.timeout(900)
def test_submitit_local_sweep_two_methods_two_seeds(tmp_path):
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    sweep = tmp_path / "mr"
    r = _train(["-m", "hydra/launcher=submitit_local", "hydra.launcher.timeout_min=10", "hydra.launcher.cpus_per_task=1",
                "exploration=none,count", "seed=0,1", f"hydra.sweep.dir={sweep}", *TINY], cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    summaries = sorted(sweep.glob("*/summary.json"))
    assert len(summaries) == 4
    assert {(json.loads(p.read_text())["exploration"], json.loads(p.read_text())["seed"]) for p in summaries} == {
        ("none", 0), ("none", 1), ("count", 0), ("count", 1)}
    md = _aggregate(sweep, tmp_path / "table")
    assert "(2)" in md and "missing" not in md and "unfinished" not in md


@pytest.mark.timeout(900)
def test_optuna_preset_tunes_the_reward(tmp_path):
    pytest.importorskip("hydra_plugins.hydra_optuna_sweeper")
    sweep = tmp_path / "study"
    r = _train(["-m", "experiment=tune/reward_fl4x4", "hydra.sweeper.n_trials=2", f"hydra.sweep.dir={sweep}", *TINY],
               cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    assert len(list(sweep.glob("*/summary.json"))) == 2
    best = (sweep / "optimization_results.yaml").read_text()
    assert "best_params" in best and "exploration.scale" in best


@pytest.mark.timeout(900)
def test_ray_launcher_on_a_local_ray_instance(tmp_path):
    pytest.importorskip("hydra_plugins.hydra_ray_launcher")
    sweep = tmp_path / "mr"
    r = _train(["-m", "hydra/launcher=ray_cluster", "+hydra.launcher.ray.init.num_cpus=2",
                "exploration=none,count", "seed=0,1", f"hydra.sweep.dir={sweep}", *TINY], cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    assert len(list(sweep.glob("*/summary.json"))) == 4
    md = _aggregate(sweep, tmp_path / "table")
    assert "(2)" in md and "missing" not in md
