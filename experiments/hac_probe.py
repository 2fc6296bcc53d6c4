"""A quick probe of HAC settings on FetchReach: success of deterministic test episodes as training goes.

    python experiments/hac_probe.py --episodes 300                       # HACConfig() defaults
    python experiments/hac_probe.py --episodes 150 levels=2 horizon=10   # any HACConfig field

Seed 0 for torch, the env and the agent's generator; after each training episode, ``update()``;
every 25 episodes, 10 test episodes on the training env (every level without noise). Prints the
episode, the frames so far, the test success, the last update's losses and the seconds so far.
"""

from __future__ import annotations

import argparse
import time

import torch

from vacerl_rl.algos.hac_agent import HACAgent, HACConfig
from vacerl_rl.envs import make_env
from vacerl_rl.envs.goal_space import fetch_goal_space


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--episodes", type=int, default=300)
    p.add_argument("overrides", nargs="*", help="HACConfig fields as key=value")
    args = p.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    kw = {}
    for item in args.overrides:
        key, value = item.split("=", 1)
        kw[key] = type(getattr(HACConfig, key))(value)
    env = make_env("FetchReach", seed=0)
    agent = HACAgent(env, HACConfig(**kw), fetch_goal_space(env), generator=torch.Generator().manual_seed(0))
    t0 = time.perf_counter()
    for ep in range(1, args.episodes + 1):
        agent.run_episode(train=True)
        stats = agent.update()
        if ep % 25 == 0:
            wins = sum(bool(agent.run_episode(train=False)["next", "success"][-1]) for _ in range(10))
            losses = {k: round(v, 2) for k, v in stats.items() if "loss" in k}
            print(ep, agent.frames, wins / 10, losses, round(time.perf_counter() - t0, 1), flush=True)


if __name__ == "__main__":
    main()
