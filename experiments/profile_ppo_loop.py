"""Seconds spent collecting vs updating, this project's PPO loop against SB3's (seed 0, SB3 defaults),
each after one warm-up batch of 2,048 frames.

SB3 gets the same networks as in ``bench_throughput.py``; its update is timed around ``PPO.train``.

    python experiments/profile_ppo_loop.py --frames 8192 --task FL-4x4 --num-envs 16
"""

from __future__ import annotations

import argparse
import logging
import time

import torch
from torchrl.collectors import Collector

from vacerl_rl.algos.ppo import PPOConfig, PPOUpdater, make_ppo_models, resolve_compile
from vacerl_rl.envs import TASKS, make_env

log = logging.getLogger("profile_ppo_loop")


def ours(task: str, frames: int, num_envs: int) -> tuple[float, float]:
    """Collection and update seconds over ``frames`` after one warm-up batch, the envs and the
    update as a long training run builds them (no episode statistics; compiled where
    ``algo.compile=null`` compiles a long run)."""
    torch.manual_seed(0)
    env = make_env(task, seed=0, num_envs=num_envs, episode_stats=False)
    actor, critic = make_ppo_models(env, TASKS[task].obs_kind)
    cfg = PPOConfig(num_envs=num_envs, n_steps=2048 // num_envs)
    up = PPOUpdater(actor, critic, cfg, compile=resolve_compile(cfg, TASKS[task].obs_kind, 10 ** 9))
    col = Collector(env, actor, frames_per_batch=2048, total_frames=frames + 2048, auto_register_policy_transforms=False)
    tc = tu = 0.0
    batches = iter(col)
    up.update(next(batches))
    t = time.perf_counter()
    for b in batches:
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
    model.learn(total_timesteps=2048)  # the same warm-up batch
    spent = [0.0]
    train = model.train

    def timed_train() -> None:
        t = time.perf_counter()
        train()
        spent[0] += time.perf_counter() - t

    model.train = timed_train
    t0 = time.perf_counter()
    model.learn(total_timesteps=frames, reset_num_timesteps=False)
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
