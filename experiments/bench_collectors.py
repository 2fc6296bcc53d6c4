"""Frames per second of the three ``collector.backend`` values, in one command.

For each task, each backend collects ``--frames`` frames with the PPO actor of ``vacerl-train``
(sampled actions, the weights sent to the workers after every batch, as the training loop does)
over ``--envs`` envs (built as the training loop builds them, ``episode_stats=False``), ``--n-steps``
steps per env a batch: ``local`` steps them as one batched env
in this process, ``multi`` in one worker process each, ``ray`` in one remote collector each on a
local Ray instance. Start-up (worker processes, the Ray instance) is timed apart from collection.
Every configuration runs ``--reps`` times, interleaved; medians are printed with the ratio to
``local``.

    python experiments/bench_collectors.py --tasks FL-4x4 MG-2 --envs 2 --frames 8192 --reps 3
"""

from __future__ import annotations

import argparse
import logging
import statistics
import time

import torch

from vacerl_rl.algos.ppo import make_ppo_models
from vacerl_rl.collectors import BACKENDS, CollectorConfig, WorkerEnvFactory, make_collector, sync_policy_weights
from vacerl_rl.envs import TASKS, make_env

log = logging.getLogger("bench_collectors")


def one(task: str, backend: str, envs: int, n_steps: int, frames: int) -> tuple[float, float]:
    """(start-up seconds, collection frames per second) of one backend."""
    torch.manual_seed(0)
    spec_env = make_env(task, seed=0)
    actor, _ = make_ppo_models(spec_env, TASKS[task].obs_kind, 64)
    cfg = CollectorConfig(backend=backend, ray_num_cpus=envs)
    t0 = time.perf_counter()
    if backend == "local":
        collector = make_collector(cfg, policy=actor, frames_per_batch=envs * n_steps, total_frames=frames,
                                   env=make_env(task, seed=0, num_envs=envs, episode_stats=False))
    else:
        workers = [WorkerEnvFactory(make_env, i, task=task, episode_stats=False) for i in range(envs)]
        collector = make_collector(cfg, policy=actor, frames_per_batch=envs * n_steps, total_frames=frames,
                                   worker_envs=workers)
    it = iter(collector)
    first = next(it)  # the first batch waits for every worker to start
    t1 = time.perf_counter()
    n = 0
    for batch in it:
        n += batch.numel()
        sync_policy_weights(collector, actor)
    t2 = time.perf_counter()
    collector.shutdown()
    del first
    return t1 - t0, n / (t2 - t1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tasks", nargs="+", default=["FL-4x4", "MG-2"])
    ap.add_argument("--backends", nargs="+", default=list(BACKENDS), choices=BACKENDS)
    ap.add_argument("--envs", type=int, default=2)
    ap.add_argument("--n-steps", type=int, default=256)
    ap.add_argument("--frames", type=int, default=8192)
    ap.add_argument("--reps", type=int, default=3)
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    torch.set_num_threads(1)
    print(f"{args.envs} envs, {args.n_steps} steps per env a batch, {args.frames} frames, {args.reps} reps, "
          f"1 torch thread per process; medians")
    print("| task | backend | start-up s | frames/s | ratio to local |")
    print("|---|---|---|---|---|")
    for task in args.tasks:
        runs = {b: [] for b in args.backends}
        for _ in range(args.reps):
            for b in args.backends:
                runs[b].append(one(task, b, args.envs, args.n_steps, args.frames))
        base = statistics.median(f for _, f in runs["local"]) if "local" in runs else None
        for b, rs in runs.items():
            start, fps = statistics.median(s for s, _ in rs), statistics.median(f for _, f in rs)
            ratio = f"{fps / base:.2f}" if base else "-"
            print(f"| {task} | {b} | {start:.1f} | {fps:.0f} | {ratio} |", flush=True)


if __name__ == "__main__":
    main()
