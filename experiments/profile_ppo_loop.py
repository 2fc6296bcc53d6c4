"""Seconds spent collecting vs updating, this project's PPO loop against SB3's (seed 0, SB3 defaults).

SB3 gets the same networks as in ``bench_throughput.py``; its update is timed around ``PPO.train``.

    python experiments/profile_ppo_loop.py --frames 8192 --task FL-4x4 --num-envs 16
"""

from __future__ import annotations

import argparse
import logging
import time

import torch
from torchrl.collectors import Collector

from vacerl_rl.algos.ppo import PPOConfig, PPOUpdater, make_ppo_models
from vacerl_rl.envs import TASKS, make_env

log = logging.getLogger("profile_ppo_loop")


def ours(task: str, frames: int, num_envs: int) -> tuple[float, float]:
    torch.manual_seed(0)
    env = make_env(task, seed=0, num_envs=num_envs)
    actor, critic = make_ppo_models(env, TASKS[task].obs_kind)
    up = PPOUpdater(actor, critic, PPOConfig(num_envs=num_envs, n_steps=2048 // num_envs))
    col = Collector(env, actor, frames_per_batch=2048, total_frames=frames)
    tc = tu = 0.0
    t = time.perf_counter()
    for b in col:
        tc += time.perf_counter() - t
        t = time.perf_counter()
        up.update(b)
        tu += time.perf_counter() - t
        t = time.perf_counter()
    col.shutdown()
    return tc, tu


def sb3(task: str, frames: int, num_envs: int) -> tuple[float, float]:
    from bench_throughput import sb3_model

    model = sb3_model(task, num_envs)
    spent = [0.0]
    train = model.train

    def timed_train() -> None:
        t = time.perf_counter()
        train()
        spent[0] += time.perf_counter() - t

    model.train = timed_train
    t0 = time.perf_counter()
    model.learn(total_timesteps=frames)
    total = time.perf_counter() - t0
    return total - spent[0], spent[0]


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--frames", type=int, default=8192)
    p.add_argument("--task", default="FL-4x4")
    p.add_argument("--num-envs", type=int, default=1)
    args = p.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    torch.set_num_threads(1)
    for name, fn in (("ours", ours), ("sb3", sb3)):
        tc, tu = fn(args.task, args.frames, args.num_envs)
        log.info("%s  %s num_envs=%d: collect %.2fs update %.2fs for %d frames", name, args.task, args.num_envs,
                 tc, tu, args.frames)


if __name__ == "__main__":
    main()
