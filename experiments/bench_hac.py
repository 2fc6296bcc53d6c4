"""HAC's training speed on a Fetch task against the raw env stepping, in one process.

    python experiments/bench_hac.py --frames 3000 > experiments/results/bench_hac.txt

Four measurements, each over about ``--frames`` env frames: the gymnasium env stepped with random
actions (the raw env), the same env through ``make_env``'s torchrl transforms (as the training
loop builds it: ``episode_stats=False``), HAC acting with no
update (``algo.updates=0``), and HAC training with its defaults (40 updates per level per episode).
Printed: frames per second and each one's ratio to the raw env.
"""

from __future__ import annotations

import argparse
import subprocess
import time
from pathlib import Path

import torch

from vacerl_rl._torchrl_private import gym_env
from vacerl_rl.algos.hac_agent import HACAgent, HACConfig
from vacerl_rl.envs import make_env
from vacerl_rl.envs.goal_space import fetch_goal_space

REPO = Path(__file__).resolve().parent.parent


def raw_fps(task: str, frames: int) -> float:
    env = gym_env(make_env(task, seed=0))
    env.reset(seed=0)
    t0 = time.perf_counter()
    for _ in range(frames):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            env.reset()
    return frames / (time.perf_counter() - t0)


def torchrl_fps(task: str, frames: int) -> float:
    env = make_env(task, seed=0, episode_stats=False)
    t0 = time.perf_counter()
    env.rollout(frames, break_when_any_done=False)
    return frames / (time.perf_counter() - t0)


def hac_fps(task: str, frames: int, **cfg) -> float:
    env = make_env(task, seed=0, episode_stats=False)
    agent = HACAgent(env, HACConfig(**cfg), fetch_goal_space(env), generator=torch.Generator().manual_seed(0))
    done = 0
    t0 = time.perf_counter()
    while done < frames:
        done += agent.collect().shape[0]
        agent.update()
    return done / (time.perf_counter() - t0)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--task", default="FetchReach")
    p.add_argument("--frames", type=int, default=3000)
    args = p.parse_args()
    torch.set_num_threads(1)
    commit = subprocess.run(["git", "rev-parse", "--short=7", "HEAD"], cwd=REPO, capture_output=True,
                            text=True).stdout.strip()
    print(f"# HAC frames per second on {args.task} against the raw env, {args.frames} frames each, 1 torch thread")
    print(f"# command: python experiments/bench_hac.py --task {args.task} --frames {args.frames}")
    print(f"# commit: {commit}")
    raw = raw_fps(args.task, args.frames)
    rows = [("raw gymnasium env, random actions", raw), ("torchrl env (make_env), random actions",
                                                         torchrl_fps(args.task, args.frames)),
            ("HAC acting, no update", hac_fps(args.task, args.frames, updates=0)),
            ("HAC training (40 updates per level per episode)", hac_fps(args.task, args.frames))]
    for name, fps in rows:
        print(f"{name:<50} {fps:8.0f} frames/s   {fps / raw:5.2f} x raw")


if __name__ == "__main__":
    main()
