"""Causal discovery on scripted successful MG-2 episodes; writes the graph under experiments/results/.

    python experiments/mg2_scripted_graph.py --episodes 20 --T 2 --F_s 200 --Q_s 200
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

import torch

from vacerl_rl.causal import CausalDiscovery, CausalDiscoveryConfig
from vacerl_rl.envs import MINIGRID_ACTIONS
from vacerl_rl.envs.scripted import scripted_episodes

log = logging.getLogger("mg2_scripted_graph")


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--M", type=int, default=20)
    p.add_argument("--T", type=int, default=2)
    p.add_argument("--F_s", type=int, default=200)
    p.add_argument("--Q_s", type=int, default=200)
    p.add_argument("--out", default="experiments/results")
    args = p.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    torch.set_num_threads(1)
    eps = scripted_episodes("MG-2", list(range(args.episodes)))
    cfg = CausalDiscoveryConfig(M=args.M, mode="obs_cos", phi_sim=0.9, T=args.T, F_s=args.F_s, Q_s=args.Q_s,
                                attention_source="decoder", action_names=list(MINIGRID_ACTIONS))
    cd = CausalDiscovery(cfg, n_actions=6, seed=0)
    cd(eps)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cd.graph.save(out / "mg2_scripted_graph.json")
    (out / "mg2_scripted_graph.dot").write_text(cd.graph.to_dot())
    cd.graph.draw(out / "mg2_scripted_graph.png")
    log.info("%s", cd.last_info)


if __name__ == "__main__":
    main()
