"""HAC's training speed on a Fetch task against the raw env stepping, in one process.

    python experiments/bench_hac.py --frames 3000 > experiments/results/bench_hac.txt

Four measurements, each over about ``--frames`` env frames: the gymnasium env stepped with random
actions (the raw env), the same env through ``make_env``'s torchrl transforms (as the training
loop builds it: ``episode_stats=False``), HAC acting with no
update (``algo.updates=0``), and HAC training with its defaults (40 updates per level per episode).
Printed: frames per second and each one's ratio to the raw env.

``--level`` instead times one level's update (``HACLevel.update``, 200 gradient steps on batches of
256 from 2,000 stored transitions of a FetchReach-sized level: 10-dim observations, 3-dim goals,
4-dim actions) as it runs, with fused Adam, and with the loss through ``torch.compile``,
interleaved, and prints milliseconds per gradient step and the ratios:

    python experiments/bench_hac.py --level --reps 3
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import time
from pathlib import Path

import torch
from tensordict import TensorDict

from vacerl_rl._torchrl_private import gym_env
from vacerl_rl.algos.hac_agent import HACAgent, HACConfig, HACLevel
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


def level_ms(variant: str, steps: int = 200) -> float:
    """Milliseconds per gradient step of one level (median of 5 calls of ``update(steps, 256)``
    after a first one); ``variant``: ``eager``, ``fused`` (fused Adam) or ``compiled`` (the loss)."""
    torch.manual_seed(0)
    cfg = HACConfig()
    level = HACLevel(10, 3, -torch.ones(4), torch.ones(4), cfg)
    if variant == "fused":
        for name in ("actor", "critic"):
            params = getattr(level.optim, name).param_groups[0]["params"]
            setattr(level.optim, name, torch.optim.Adam(params, lr=cfg.lr, fused=True))
    elif variant == "compiled":
        level.optim.loss = torch.compile(level.loss, dynamic=False)
    n, g = 2000, torch.Generator().manual_seed(1)
    level.store(TensorDict({
        "observation": torch.randn(n, 10, generator=g), "desired_goal": torch.randn(n, 3, generator=g),
        "action": torch.rand(n, 4, generator=g) * 2 - 1,
        "next": {"observation": torch.randn(n, 10, generator=g), "desired_goal": torch.randn(n, 3, generator=g),
                 "reward": -torch.ones(n, 1), "done": torch.zeros(n, 1, dtype=torch.bool),
                 "terminated": torch.rand(n, 1, generator=g) < 0.1}}, [n]))
    times = []
    for _ in range(6):
        t0 = time.perf_counter()
        level.update(steps, 256)
        times.append((time.perf_counter() - t0) / steps * 1e3)
    return statistics.median(times[1:])


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--task", default="FetchReach")
    p.add_argument("--frames", type=int, default=3000)
    p.add_argument("--level", action="store_true", help="one level's update: eager, fused Adam, compiled loss")
    p.add_argument("--reps", type=int, default=3, help="with --level: interleaved repetitions")
    args = p.parse_args()
    torch.set_num_threads(1)
    if args.level:
        runs: dict[str, list[float]] = {}
        for _ in range(args.reps):
            for v in ("eager", "fused", "compiled"):
                runs.setdefault(v, []).append(level_ms(v))
        med = {v: statistics.median(t) for v, t in runs.items()}
        print(f"# one HAC level's update, ms per gradient step (batch 256), medians of {args.reps} interleaved reps")
        for v, ms in med.items():
            print(f"{v:<10} {ms:6.2f} ms   {ms / med['eager']:5.2f} x eager")
        return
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
