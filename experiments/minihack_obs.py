"""MiniHack's observation keys side by side: how fast the raw env steps with each, and whether the
count bonus can tell its steps apart.

For each key and task: the gymnasium env's frames/s under random actions (``--frames`` steps, one
core, the median of ``--reps``), and over one random rollout of 8 envs × 500 steps (seed 0) the
number of distinct steps ``(o, a)`` against the number of distinct 256-bit SimHash codes that
:class:`~vacerl_rl.transforms.SimHashCountTransform` gives them (equal numbers: every step its own
count; fewer codes: steps lumped together).

    python experiments/minihack_obs.py --tasks MH-1 MH-2 --keys glyphs_crop pixel_crop chars_crop
    python experiments/minihack_obs.py --tasks MH-2 --keys glyphs_crop --raw-ids   # ids as floats, no codes
"""

from __future__ import annotations

import argparse
import logging
import time

import numpy as np
import torch

from vacerl_rl.causal import step_vectors
from vacerl_rl.envs import make_env, make_gym_env, registry
from vacerl_rl.transforms import SimHashCountTransform

log = logging.getLogger("minihack_obs")


def raw_fps(task: str, key: str, frames: int) -> float:
    env = make_gym_env(task, minihack_obs_key=key)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    for _ in range(frames):
        _, _, term, trunc, _ = env.step(int(rng.integers(env.action_space.n)))
        if term or trunc:
            env.reset()
    return frames / (time.perf_counter() - t0)


def distinct(task: str, key: str) -> tuple[int, int]:
    """(distinct steps, distinct SimHash codes) over 8 envs × 500 random steps, seed 0."""
    env = make_env(task, seed=0, minihack_obs_key=key, num_envs=8)
    torch.manual_seed(0)
    td = env.rollout(500, break_when_any_done=False).reshape(-1)
    obs, act = td["observation"].reshape(len(td), -1), td["action"]
    n_actions = int(env.action_spec.space.n)
    vectors = step_vectors(obs, act, n_actions)  # the step vectors the count bonus hashes
    codes = SimHashCountTransform(k=256, n_actions=n_actions, seed=0).fingerprint(vectors)
    return len(torch.unique(vectors, dim=0)), len(torch.unique(codes))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", default=["MH-1", "MH-2"])
    p.add_argument("--keys", nargs="+", default=["glyphs_crop", "pixel_crop"])
    p.add_argument("--frames", type=int, default=5000)
    p.add_argument("--reps", type=int, default=3)
    p.add_argument("--raw-ids", action="store_true", help="symbolic keys as raw ids (no SymbolCodes)")
    args = p.parse_args()
    torch.set_num_threads(1)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    if args.raw_ids:  # the ids as floats, as a symbolic key reads without its codes
        from vacerl_rl.envs.wrappers import FloatObservation

        registry.SymbolCodes = FloatObservation
    for task in args.tasks:
        for key in args.keys:
            fps = float(np.median([raw_fps(task, key, args.frames) for _ in range(args.reps)]))
            steps, codes = distinct(task, key)
            log.info("%-5s %-12s raw env %6.0f f/s   distinct steps %5d   SimHash codes %5d", task, key, fps,
                     steps, codes)


if __name__ == "__main__":
    main()
