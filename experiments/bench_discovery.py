"""One causal discovery round at the paper's schedule (T 10, F_s 600, Q_s 600), seconds per phase.

(a) a FrozenLake-sized buffer: 50 episodes of about 10 steps, 20-dim steps, M 8;
(b) a MiniGrid-sized buffer: 40 episodes of up to 500 steps, 154-dim steps, M 70.

    python experiments/bench_discovery.py --case a
    python experiments/bench_discovery.py --case b --T 1      # one alternation, to extrapolate
"""

from __future__ import annotations

import argparse
import logging
import resource
import time

import torch

from vacerl_rl.causal import CausalDiscovery, CausalDiscoveryConfig, synthetic_episodes

log = logging.getLogger("bench_discovery")


def buffer(case: str):
    if case == "a":  # 16 obs + 4 actions = 20-dim steps
        eps = synthetic_episodes([[(1, 0)], [(5, 1)], [(9, 2)]], (15, 3), 50, obs_dim=16, n_actions=4,
                                 noise_per_episode=(4, 9), seed=0)
        return eps, 4, "exact", 8
    # 147-dim observation + 7 actions = 154-dim steps; long episodes whose views recur, as
    # MiniGrid's do: each step is one of 60 views (random 7x7x3 codes) with one of 7 actions, so
    # the top-M nodes match thousands of steps and Phase 2 gets a realistic sample count
    g = torch.Generator().manual_seed(0)
    E, L = 40, 500
    vocab = torch.randint(0, 11, (60, 147), generator=g).float()
    obs = vocab[torch.randint(0, 60, (E, L), generator=g)]
    act = torch.randint(0, 7, (E, L), generator=g)
    lengths = torch.randint(100, L + 1, (E,), generator=g)
    mask = torch.arange(L)[None] < lengths[:, None]
    from tensordict import TensorDict

    return TensorDict({"observation": obs, "action": act, "mask": mask}, batch_size=[E, L]), 7, "obs_cos", 70


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--case", choices=["a", "b"], default="a")
    p.add_argument("--T", type=int, default=10)
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    torch.set_num_threads(args.threads)
    eps, n_actions, mode, M = buffer(args.case)
    cd = CausalDiscovery(CausalDiscoveryConfig(M=M, mode=mode, T=args.T, F_s=600, Q_s=600), n_actions, seed=0)
    t0 = time.perf_counter()
    cd(eps)
    wall = time.perf_counter() - t0
    info = cd.last_info
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    log.info("case %s: T=%d  phase1 %.1fs  phase2 %.1fs  phase3 %.2fs  total %.1fs  samples %d (raw %d)  "
             "peak RSS %.0f MiB  nodes %d edges %d height %d", args.case, args.T, info["phase1_s"],
             info["phase2_s"], info["phase3_s"], wall, info["scm_samples"], info["scm_raw_samples"], peak,
             info["nodes"], info["edges"], info["height"])


if __name__ == "__main__":
    main()
