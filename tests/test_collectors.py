"""``collector.backend``: worker processes and Ray give the same numbers per seed, resume, refusals."""

from __future__ import annotations

import csv
import sys
from datetime import timedelta

import pytest
import torch
from hydra import compose, initialize_config_dir

from vacerl_rl._torchrl_private import ray_weight_sync_timeout
from vacerl_rl.collectors import CollectorConfig, WorkerEnvFactory, make_collector
from vacerl_rl.envs import make_env
from vacerl_rl.loop import TrainLoop
from vacerl_rl.train import CONF_DIR, run

# 2 envs, 2 x 128 frames a batch; one VACERL round at 768 frames (seed 0 has successes by then and
# its tree pays), so the graph update reaches the exploration transform that runs as the collector's postproc
BASE = ["exploration=vacerl", "algo=ppo_small", "algo.num_envs=2", "algo.n_steps=128", "algo.n_epochs=2",
        "frames=1280", "schedule.head_frames=768", "schedule.rebuild_every=100000", "eval.episodes=5",
        "eval.every=768", "logger.progress=false", "causal.T=1", "causal.F_s=20", "causal.Q_s=20",
        "causal.tf_epochs=2", "causal.H=4", "causal.phi_causal=0.3", "collector.ray_num_cpus=2"]


def _cfg(overrides):
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        return compose(config_name="config", overrides=overrides)


def _scalars(run_dir, name):
    with open(run_dir / "logs" / "scalars" / f"{name}.csv") as f:
        return list(csv.reader(f))


def _metrics(run_dir):
    with open(run_dir / "metrics.csv") as f:
        return [{k: v for k, v in r.items() if k != "fps"} for r in csv.DictReader(f)]


@pytest.mark.timeout(900)  # Ray workers start slowly on a loaded machine
def test_ray_workers_give_the_numbers_of_local_worker_processes(tmp_path):
    """The same seed, config and batch layout ([2 envs, 128 steps]): two remote Ray collectors and a
    MultiSyncCollector of two processes collect the same steps, so PPO's losses, the bonus, the
    discovery round and the final policy are identical."""
    pytest.importorskip("ray")
    runners = {}
    for backend in ("multi", "ray"):
        runners[backend] = TrainLoop(_cfg([*BASE, f"collector.backend={backend}"]), tmp_path / backend)
        summary = runners[backend].train()
        assert summary["frames"] == 1280 and summary["rounds"] == 1
    assert ray_weight_sync_timeout() == timedelta(seconds=600)  # the driver waits as configured, not 60 s
    multi, ray_dir = tmp_path / "multi", tmp_path / "ray"
    for name in ("loss_objective", "loss_critic", "intrinsic_reward"):
        assert _scalars(multi, name) == _scalars(ray_dir, name), name
    assert any(float(v) > 0 for _, v in _scalars(multi, "intrinsic_reward")[1:])  # the tree pays through postproc
    assert _metrics(multi) == _metrics(ray_dir)
    assert (multi / "rounds.csv").read_text().split("\n")[1].split(",")[:7] == \
        (ray_dir / "rounds.csv").read_text().split("\n")[1].split(",")[:7]
    for (name, a), (_, b) in zip(runners["multi"].agent.actor.state_dict().items(),
                                 runners["ray"].agent.actor.state_dict().items()):
        assert torch.equal(a, b), name


@pytest.mark.timeout(300)
def test_worker_processes_resume_from_a_checkpoint(tmp_path):
    """An interrupted ``multi`` run resumes with its components and counters and collects only the
    frames left (its workers start fresh episodes); resuming it with another backend is refused."""
    cfg = [*BASE, "collector.backend=multi", "exploration=count"]
    part = run(_cfg([*cfg, "stop_after_frames=512"]), tmp_path / "part")
    assert part["interrupted"] and part["frames"] == 512
    with pytest.raises(ValueError, match="another collector.backend than 'local'"):
        TrainLoop(_cfg([*BASE, "exploration=count", f"resume={tmp_path / 'part'}"]), tmp_path / "part").train(resume=True)
    resumed = TrainLoop(_cfg([*cfg, f"resume={tmp_path / 'part'}"]), tmp_path / "part")
    summary = resumed.train(resume=True)
    assert summary["frames"] == 1280
    frames = [int(r["frames"]) for r in _metrics(tmp_path / "part")]
    assert frames == [768, 1280]  # the evaluation before the stop was kept, none was repeated


def test_worker_env_factory_seeds_the_env_and_the_worker_generator():
    env_a = WorkerEnvFactory(make_env, seed=5, task="FL-4x4")()
    a = torch.rand(3)
    env_b = WorkerEnvFactory(make_env, seed=5, task="FL-4x4")()
    assert torch.equal(a, torch.rand(3))  # the factory reseeds the generator at each call
    torch.manual_seed(0)
    ra = env_a.rollout(20, break_when_any_done=False)
    torch.manual_seed(0)
    rb = env_b.rollout(20, break_when_any_done=False)
    assert torch.equal(ra["next", "observation"], rb["next", "observation"])


def test_bad_backend_and_combinations_are_refused(tmp_path, monkeypatch):
    with pytest.raises(ValueError, match=r"collector.backend='spark' is not valid; valid: local, multi, ray"):
        TrainLoop(_cfg(["collector.backend=spark"]), tmp_path / "a")
    with pytest.raises(ValueError, match="collector.cpus_per_worker"):
        CollectorConfig(backend="ray", cpus_per_worker=0)
    with pytest.raises(ValueError, match=r"collector.ray_connect_timeout_s=0 .*a number of seconds > 0"):
        CollectorConfig(backend="ray", ray_connect_timeout_s=0)
    with pytest.raises(ValueError, match="collector.backend=local, not 'multi'"):
        run(_cfg(["task=FetchReach", "algo=hac", "exploration=none", "collector.backend=multi"]), tmp_path / "b")
    with pytest.raises(ValueError, match="does not divide among 3 workers"):
        make_collector(CollectorConfig(backend="multi"), policy=None, frames_per_batch=256, total_frames=512,
                       worker_envs=[lambda: None] * 3)
    monkeypatch.setitem(sys.modules, "ray", None)  # Ray not installed
    with pytest.raises(ImportError, match=r"pip install 'vacerl_rl\[ray\]'"):
        make_collector(CollectorConfig(backend="ray"), policy=None, frames_per_batch=256, total_frames=512,
                       worker_envs=[lambda: None] * 2)
