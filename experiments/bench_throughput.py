"""Frames per second: (a) raw env with random actions, (b) this project's PPO loop, (c) SB3 PPO.

Same hyperparameters for (b) and (c) (SB3 defaults, entropy 0.001; batch of 2048 frames, 10 epochs
of minibatches of 64), one torch thread per process. Prints (b)/(a) and (b)/(c) per task.

    python experiments/bench_throughput.py --frames 8192 --tasks FL-4x4 MG-2
"""

from __future__ import annotations

import argparse
import logging
import tempfile
import time

import numpy as np
import torch
from hydra import compose, initialize_config_dir

from vacerl_rl.envs import make_gym_env
from vacerl_rl.train import CONF_DIR, run

log = logging.getLogger("bench_throughput")


def raw_env_fps(task: str, frames: int) -> float:
    env = make_gym_env(task)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    n = env.action_space.n
    t0 = time.perf_counter()
    for _ in range(frames):
        _, _, term, trunc, _ = env.step(int(rng.integers(n)))
        if term or trunc:
            env.reset()
    return frames / (time.perf_counter() - t0)


def ours_fps(task: str, frames: int, num_envs: int) -> float:
    n_steps = 2048 // num_envs
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose(config_name="config", overrides=[
            f"task={task}", f"frames={frames}", "eval.episodes=1", "logger.progress=false",
            f"algo.num_envs={num_envs}", f"algo.n_steps={n_steps}"])
    with tempfile.TemporaryDirectory() as d:
        return run(cfg, d)["fps"]


def sb3_fps(task: str, frames: int) -> float:
    from stable_baselines3 import PPO

    env = make_gym_env(task)
    model = PPO("MlpPolicy", env, ent_coef=0.001, seed=0, device="cpu", verbose=0)
    t0 = time.perf_counter()
    model.learn(total_timesteps=frames)
    return frames / (time.perf_counter() - t0)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--frames", type=int, default=8192)
    p.add_argument("--tasks", nargs="+", default=["FL-4x4", "MG-2"])
    p.add_argument("--num-envs", type=int, nargs="+", default=[1, 8])
    args = p.parse_args()
    torch.set_num_threads(1)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    rows = []
    for task in args.tasks:
        a = raw_env_fps(task, 20000)
        c = sb3_fps(task, args.frames)
        for n in args.num_envs:
            b = ours_fps(task, args.frames, n)
            rows.append((task, n, a, b, c))
            log.info("%-8s num_envs=%d  raw %8.0f f/s  ours %6.0f f/s  sb3 %6.0f f/s  ours/raw %.3f  ours/sb3 %.2f",
                     task, n, a, b, c, b / a, b / c)


if __name__ == "__main__":
    main()
