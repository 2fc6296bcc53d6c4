"""Which steps Phase 1 ranks top-M, and which edges Phase 2 learns, on the synthetic chain
A -> B -> C -> goal or the fork A -> C <- B (50 episodes, 30 irrelevant step kinds, F_s 600, Q_s 600).

    python experiments/synthetic_chain.py --source encoder --T 2 --seeds 0 1 2
    python experiments/synthetic_chain.py --source decoder --T 10 --seeds 0 1 2
    python experiments/synthetic_chain.py --M 40 --T 10 --seeds 0 1 2   # every distinct step a node:
                                                                          # Phase 2 alone
"""

from __future__ import annotations

import argparse
import logging

import torch

from vacerl_rl.causal import SCORES, CausalDiscovery, CausalDiscoveryConfig
from vacerl_rl.testing import synthetic_episodes

log = logging.getLogger("synthetic_chain")
A, B, C, G = (1, 0), (5, 1), (9, 2), (15, 3)
NAMES = {A: "A", B: "B", C: "C", G: "G"}


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--source", choices=["encoder", "decoder"], default="decoder")
    p.add_argument("--T", type=int, default=10)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--M", type=int, default=8, help="nodes; above the 34 distinct steps, all of them")
    p.add_argument("--structure", choices=["chain", "fork"], default="chain")
    p.add_argument("--score", choices=list(SCORES), default="attention",
                   help="Phase 1's ranking score (the paper's attention by default: what this script studies)")
    args = p.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    torch.set_num_threads(1)
    for seed in args.seeds:
        structure = [[A], [B], [C]] if args.structure == "chain" else [[A, B], [C]]
        eps = synthetic_episodes(structure, G, 50, seed=seed)
        cfg = CausalDiscoveryConfig(M=args.M, T=args.T, F_s=600, Q_s=600, attention_source=args.source,
                                    score=args.score)
        cd = CausalDiscovery(cfg, n_actions=4, seed=seed)
        cd(eps)
        g = cd.graph
        lab = [NAMES.get((o, a), f"{o},{a}") for o, a in zip(g.obs.argmax(-1).tolist(), g.actions.tolist())]
        causal_in_top = sum(x in lab for x in "ABC")
        edges = [(lab[j], lab[i]) for i, j in g.adjacency.nonzero().tolist()]
        named = [e for e in edges if e[0] in NAMES.values() and e[1] in NAMES.values()]
        depth = {x: int(g.depth[lab.index(x)]) for x in "ABC" if x in lab}
        into_goal = sum(1 for e in edges if e[1] == "G")
        log.info("seed %d: %d nodes (causal in top-M: %d/3), %d edges; among A, B, C, G: %s; depths %s; "
                 "%d edges into G", seed, len(lab), causal_in_top, len(edges), named, depth, into_goal)


if __name__ == "__main__":
    main()
