"""Causal discovery on synthetic episode sets of known structure, per Phase 1 score.

    python experiments/bench_structures.py                       # every structure and score, 10 seeds
    python experiments/bench_structures.py --ranking-only        # Phase 1's node sets only (fast)
    python experiments/bench_structures.py --scores contrast --structures chain5 fork --seeds 0 1 2
    python experiments/bench_structures.py --scores attention --attention-order true --min-precedence none \
        --support-order-tol none --min-contrast none --reduce-shortcuts false     # the paper's stage (causal=paper)

Each set has 40 successful episodes and 40 failed ones (a causal step missing, or the causal steps
out of order, and no goal step), every episode padded with 3-8 of 30 kinds of irrelevant steps
(``vacerl_rl.testing.synthetic_episodes``). Per structure and score it prints, over the seeds: in how
many seeds every causal step is a node (M = causal steps + 3, the root included), the share of
causal steps that are nodes, the share of true edges learned among those whose ends are both nodes,
spurious edges per graph, in how many seeds a non-causal node (the distractor, where there is one)
is in the tree, the share of causal steps at their true depth, whether a Noisy-TV step became a node,
and seconds per round. ``--attention-order``, ``--min-precedence``, ``--support-order-tol``,
``--min-contrast``, ``--min-contrast-z``, ``--reduce-shortcuts`` and ``--scm-failures`` set Phase 2
and Phase 3's rules (``none`` turns a threshold off; unset: the config's default). ``--out`` writes
the Markdown table; ``--detail`` logs each seed's nodes (support among successes and failures,
depth), the root's parents and the tree.
"""

from __future__ import annotations

import argparse
import logging
import statistics
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import torch

from vacerl_rl.causal import CausalDiscovery, CausalDiscoveryConfig
from vacerl_rl.causal.discovery import SCORES
from vacerl_rl.testing import synthetic_episodes

from table1 import head_commit  # experiments/ is on sys.path when this runs as a script  # isort: skip

log = logging.getLogger("bench_structures")

N_ACTIONS = 4
OBS_DIM = 24
G = (23, 3)


@dataclass
class Structure:
    """``routes``: alternative orderings of stages; every step of a stage causes every step of the next."""

    routes: list
    distractor: tuple | None = None
    noisy_tv: bool = False
    jitter: float = 0.0

    @property
    def causal(self) -> list:
        return sorted({s for r in self.routes for st in r for s in st})

    def true_edges(self) -> set:
        edges = set()
        for r in self.routes:
            stages = [*r, [G]]
            for a, b in zip(stages, stages[1:]):
                edges |= {(c, e) for c in a for e in b}
        return edges

    def true_depth(self) -> dict:
        depth = {}
        for r in self.routes:
            for k, st in enumerate(r):
                for s in st:
                    depth[s] = min(depth.get(s, 99), len(r) - k)
        return depth


S = [(i, i % 3) for i in range(1, 12)]  # causal steps: distinct cells, actions 0-2
STRUCTURES = {
    "chain5": Structure([[[S[0]], [S[1]], [S[2]], [S[3]], [S[4]]]]),
    "fork": Structure([[[S[0], S[1]], [S[2]]]]),
    "diamond": Structure([[[S[0]], [S[1], S[2]], [S[3]]]]),
    "two routes": Structure([[[S[0]], [S[1]]], [[S[2]], [S[3]]]]),
    "distractor": Structure([[[S[0]], [S[1]], [S[2]]]], distractor=(20, 1)),
    # each route's steps in half of the successes, the distractor in 9 of 10 episodes, failed ones alike:
    # it outnumbers every causal step among the successes, and only the failures say it causes nothing
    "two routes + distractor": Structure([[[S[0]], [S[1]]], [[S[2]], [S[3]]]], distractor=(20, 1)),
    "noisy-TV": Structure([[[S[0]], [S[1]], [S[2]]]], noisy_tv=True),
    "jitter": Structure([[[S[0]], [S[1]], [S[2]]]], jitter=0.05),
}


def one_round(st: Structure, score: str, seed: int, ranking_only: bool, contrast_weight: float = 0.5,
              detail: bool = False, **extra) -> dict:
    routes = st.routes if len(st.routes) > 1 else None
    eps = synthetic_episodes(st.routes[0], G, 40, obs_dim=OBS_DIM, n_actions=N_ACTIONS, distractor=st.distractor,
                             distractor_prob=0.9 if st.distractor else 0.0, noisy_tv=st.noisy_tv, seed=seed,
                             routes=routes, n_failures=40, jitter=st.jitter)
    causal = st.causal
    M = len(causal) + 3
    schedule = dict(T=1, F_s=1, Q_s=1) if ranking_only else dict(T=5, F_s=300, Q_s=300)
    mode = "obs_cos" if st.jitter else "exact"
    cfg = CausalDiscoveryConfig(M=M, mode=mode, phi_sim=0.9, phi_causal=0.7, score=score,
                                contrast_weight=contrast_weight, **schedule, **extra)
    cd = CausalDiscovery(cfg, n_actions=N_ACTIONS, seed=seed)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        graph = cd(eps).get_non_tensor(("causal", "graph"))
    seconds = time.perf_counter() - t0

    def vec(s):
        o = torch.zeros(OBS_DIM)
        o[s[0]] = 1.0
        return torch.cat([o, torch.eye(N_ACTIONS)[s[1]]])

    node = {s: int(graph.match(vec(s)[None])[0]) for s in [*causal, *([st.distractor] if st.distractor else [])]}
    node[G] = 0
    found = [s for s in causal if node[s] > 0]
    adj, depth = graph.adjacency, graph.depth
    true = st.true_edges()
    judged = [(c, e) for c, e in true if node.get(c, -1) >= 0 and node.get(e, -1) >= 0]
    learned = sum(bool(adj[node[e], node[c]]) for c, e in judged)
    true_pairs = {(node[e], node[c]) for c, e in judged}
    spurious = sum(1 for i, j in adj.nonzero().tolist() if (i, j) not in true_pairs)
    causal_nodes = {node[s] for s in found}
    other_in_tree = any(int(depth[k]) >= 1 and k not in causal_nodes for k in range(1, graph.num_nodes))
    distractor_in_tree = st.distractor is not None and node[st.distractor] > 0 and int(depth[node[st.distractor]]) >= 1
    td = st.true_depth()
    at_depth = sum(1 for s in found if int(depth[node[s]]) == td[s]) / len(causal)
    if detail:
        lab = {0: "goal"}
        for k, s in enumerate(causal):
            lab.setdefault(node[s], f"C{k}")
        if st.distractor and node[st.distractor] > 0:
            lab.setdefault(node[st.distractor], "distractor")
        steps, mask = cd.step_vectors(eps)
        succ = eps["success"][:, 0]
        p_s = cd.support(graph.steps, steps[succ], mask[succ])
        p_f = cd.support(graph.steps, steps[~succ], mask[~succ])
        log.info("seed %d: %s; edges %s; root parents %s; tree %s", seed, ", ".join(
            f"{lab.get(k, f'x{k}')} support {float(p_s[k]):.2f} / failures {float(p_f[k]):.2f} depth {int(depth[k])}"
            for k in range(1, graph.num_nodes)),
            [(lab.get(j, f"x{j}"), lab.get(i, f"x{i}")) for i, j in adj.nonzero().tolist()],
            [lab.get(k, f"x{k}") for k in adj[0].nonzero().flatten().tolist()],
            [(lab.get(a, f"x{a}"), lab.get(b, f"x{b}")) for a, b in graph.tree_edges()])
    tv_node = bool(((graph.obs - graph.obs.round()).abs() > 1e-3).any(-1)[1:].any()) if st.noisy_tv else False
    return {"all_in": len(found) == len(causal), "share_in": len(found) / len(causal),
            "edges": learned / len(judged) if judged else float("nan"), "spurious": spurious,
            "in_tree": distractor_in_tree if st.distractor else other_in_tree, "at_depth": at_depth,
            "tv_node": tv_node, "seconds": seconds}


#: the Phase 2 / Phase 3 rules and settings a run can set (``--attention-order false`` ...), with their types
RULES = {"attention_order": bool, "scm_failures": bool, "reduce_shortcuts": bool, "min_contrast": float,
         "min_contrast_z": float, "contrast_context": bool, "support_order_tol": float, "support_alternatives": bool, "min_precedence": float, "min_precedence_z": float, "explain_away": float,
         "rules_in_phase2": bool, "scm_hidden": int, "tf_max_episodes": int, "tf_stop_tol": float,
         "tf_attn_dropout": float, "tf_bf16": bool, "sparsity": float, "lr_eta": float, "H": int, "empty_parents": str,
         "scm_stratify": str}


def parse(value: str, kind: type):
    if value.lower() == "none":
        return None
    if kind is bool:
        if value.lower() not in ("true", "false"):
            raise SystemExit(f"expected true or false, got {value!r}")
        return value.lower() == "true"
    return kind(value)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--structures", nargs="+", default=list(STRUCTURES), choices=list(STRUCTURES))
    p.add_argument("--scores", nargs="+", default=list(SCORES), choices=list(SCORES))
    p.add_argument("--seeds", nargs="+", type=int, default=list(range(10)))
    p.add_argument("--ranking-only", action="store_true", help="Phase 1's node sets only (T 1, F_s = Q_s = 1)")
    p.add_argument("--contrast-weight", type=float, default=0.5, help="causal.contrast_weight of support_contrast")
    for flag, kind in RULES.items():
        p.add_argument(f"--{flag.replace('_', '-')}", default=None, help=f"causal.{flag} ({kind.__name__} or "
                       "none; default: the config's)")
    p.add_argument("--detail", action="store_true", help="log every seed's nodes: support among the "
                   "successes and the failures, depth, the root's parents, the tree")
    p.add_argument("--out", type=Path, default=None, help="write the Markdown table here")
    args = p.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    logging.getLogger("vacerl_rl").setLevel(logging.WARNING)
    torch.set_num_threads(1)
    causal = {k: parse(getattr(args, k), kind) for k, kind in RULES.items() if getattr(args, k) is not None}
    head = ("| structure | score | all causal in top-M (seeds) | causal in top-M | true edges | spurious edges "
            "| non-causal node in tree (seeds) | at true depth | Noisy-TV node | s/round |")
    rows = [head, "|" + "---|" * 10]
    for name in args.structures:
        for score in args.scores:
            res = [one_round(STRUCTURES[name], score, s, args.ranking_only, args.contrast_weight, args.detail, **causal)
                   for s in args.seeds]
            n = len(res)

            def mean(k):
                vals = [r[k] for r in res if r[k] == r[k]]
                return statistics.mean(vals) if vals else float("nan")

            row = (f"| {name} | {score} | {sum(r['all_in'] for r in res)}/{n} | {mean('share_in'):.2f} | "
                   + ("– | – | – | – |" if args.ranking_only else
                      f"{mean('edges'):.2f} | {mean('spurious'):.1f} | {sum(r['in_tree'] for r in res)}/{n} | "
                      f"{mean('at_depth'):.2f} |")
                   + f" {'yes' if any(r['tv_node'] for r in res) else 'no'} | {mean('seconds'):.1f} |")
            rows.append(row)
            log.info(row)
    if args.out:
        commit = head_commit()
        cmd = "python experiments/bench_structures.py" + (" --ranking-only" if args.ranking_only else "") + (
            f" --scores {' '.join(args.scores)}" if args.scores != list(SCORES) else "") + (
            f" --seeds {' '.join(map(str, args.seeds))}" if args.seeds != list(range(10)) else "") + (
            f" --contrast-weight {args.contrast_weight:g}" if args.contrast_weight != 0.5 else "") + "".join(
            f" --{k.replace('_', '-')} {getattr(args, k)}" for k in causal) + (
            f" --structures {' '.join(map(repr, args.structures))}" if args.structures != list(STRUCTURES) else "")
        text = [f"# Known structures: causal discovery per Phase 1 score ({len(args.seeds)} seeds)", "",
                f"Command: `{cmd}`", f"Commit: {commit}", "", *rows, ""]
        args.out.write_text("\n".join(text))


if __name__ == "__main__":
    main()
