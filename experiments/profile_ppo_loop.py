"""Seconds spent collecting vs updating in the PPO loop (FL-4x4, 1 env, SB3 defaults, seed 0).

    python experiments/profile_ppo_loop.py --frames 8192
"""

from __future__ import annotations

import argparse
import logging
import time

import torch
from torchrl.collectors import Collector

from vacerl_rl.algos.ppo import PPOConfig, PPOUpdater, make_ppo_models
from vacerl_rl.envs import make_env

log = logging.getLogger("profile_ppo_loop")


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--frames", type=int, default=8192)
    args = p.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    torch.set_num_threads(1)
    torch.manual_seed(0)
    env = make_env("FL-4x4", seed=0)
    actor, critic = make_ppo_models(env, "vector")
    up = PPOUpdater(actor, critic, PPOConfig())
    col = Collector(env, actor, frames_per_batch=2048, total_frames=args.frames)
    tc = tu = 0.0
    t = time.perf_counter()
    for b in col:
        tc += time.perf_counter() - t
        t = time.perf_counter()
        up.update(b)
        tu += time.perf_counter() - t
        t = time.perf_counter()
    col.shutdown()
    log.info("collect %.2fs update %.2fs for %d frames", tc, tu, args.frames)


if __name__ == "__main__":
    main()
