"""Seconds per evaluation: the episodes one after another against the same episodes split over a batch
of envs (``eval.num_envs``), in one command.

Each task's PPO actor of ``vacerl-train`` (untrained, so most episodes run to the time limit, as a
run's early evaluations do) plays ``--episodes`` sampled evaluation episodes on an unbatched env and on
batches of ``--num-envs`` envs; every configuration runs ``--reps`` times, interleaved, and the medians
are printed with the ratio to one env.

    python experiments/bench_eval.py --tasks MG-2 MH-2 --episodes 50 --num-envs 1 10 25 --reps 2
"""

from __future__ import annotations

import argparse
import logging
import statistics
import time

import torch

from vacerl_rl.agents.ppo import EVAL_SEED_OFFSET
from vacerl_rl.algos.ppo import make_ppo_models
from vacerl_rl.envs import TASKS, make_env
from vacerl_rl.evaluation import evaluate_policy

log = logging.getLogger("bench_eval")


def one(task: str, num_envs: int, episodes: int) -> tuple[float, dict[str, float]]:
    """(seconds, result) of one evaluation of the seed-0 actor on ``num_envs`` envs."""
    torch.manual_seed(0)
    spec = TASKS[task]
    env = make_env(task, seed=EVAL_SEED_OFFSET, num_envs=num_envs)  # seed 0's evaluation envs
    actor, _ = make_ppo_models(make_env(task, seed=0), spec.obs_kind_for(), 64)
    t0 = time.perf_counter()
    result = evaluate_policy(env, actor, episodes, spec.max_steps)
    return time.perf_counter() - t0, result


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", default=["MG-2"], choices=sorted(TASKS))
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--num-envs", type=int, nargs="+", default=[1, 10])
    p.add_argument("--reps", type=int, default=2)
    args = p.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    torch.set_num_threads(1)
    for task in args.tasks:
        times = {n: [] for n in args.num_envs}
        results = {}
        for _ in range(args.reps):
            for n in args.num_envs:
                dt, results[n] = one(task, n, args.episodes)
                times[n].append(dt)
        base = statistics.median(times[args.num_envs[0]])
        for n in args.num_envs:
            t = statistics.median(times[n])
            log.info("%-6s %3d episodes  num_envs=%-3d %7.2f s  ratio to num_envs=%d %.2f  success %.2f  return %.2f",
                     task, args.episodes, n, t, args.num_envs[0], t / base, results[n]["eval_success"],
                     results[n]["eval_return"])


if __name__ == "__main__":
    main()
