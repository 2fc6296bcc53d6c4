"""What the discovery rounds of MG-2 training runs found: per round, the acts among the nodes and the tree.

    python experiments/mg2_round_graphs.py RUN_DIR [RUN_DIR ...] --out experiments/results/mg2_round_graphs.md

Reads each run's ``rounds.csv``, ``metrics.csv`` and ``graphs/round_<k>.json`` (``vacerl-train
task=MG-2 exploration=vacerl ...``). Per round it counts the nodes that pick up, drop or toggle
(named by the object in front of the agent, or, for a ``causal.step_input=delta`` graph, by what
the act changed: "nothing" is the act that moved nothing), lists the tree's nodes, whether a key
pickup is an ancestor of a door toggle there (pick-up-key → open-door → goal) and the strongest
``sigma(eta)`` into the root. For the run's latest checkpoint it also gives, for each node of the
last round's tree, the share of the buffer's successful and failed episodes that hold it.
"""

from __future__ import annotations

import argparse
import csv
import logging
from collections import Counter
from pathlib import Path

import torch

from vacerl_rl.causal import CausalGraph
from vacerl_rl.data import SuccessBuffer

from mg2_scripted_graph import ancestors, changed, describe  # experiments/ is on sys.path when this runs as a script  # isort: skip

log = logging.getLogger("mg2_round_graphs")

ACTS = ("pickup", "drop", "toggle")


def act_of(graph: CausalGraph, i: int) -> tuple[str, str]:
    a, front = describe(graph, i)
    return a, changed(graph, i) if graph.step_input == "delta" else front


def key_before_door(graph: CausalGraph) -> str:
    """Whether a key pickup is an ancestor of a door toggle in the tree (so pick-up-key → open-door →
    goal holds there): "yes", "no", or "–" when the tree holds no door toggle."""
    doors = [i for i in range(1, graph.num_nodes) if int(graph.depth[i]) >= 0 and act_of(graph, i) == ("toggle", "door")]
    if not doors:
        return "–"
    keys = {i for i in range(1, graph.num_nodes) if act_of(graph, i) == ("pickup", "key")}
    return "yes" if any(keys & ancestors(graph, d) for d in doors) else "no"


def holding(run: Path, graph: CausalGraph) -> tuple[dict, str]:
    """Per tree node of ``graph``: (share of successes, share of failures) of the checkpoint's buffer."""
    ck = torch.load(run / "checkpoint.pt", weights_only=False)
    state = ck["components"]["exploration"]["rounds"]["buffer"]
    keys = ("observation", "action") + ((("next", "observation"),) if graph.step_input == "delta" else ())
    sched = ck["cfg"]["schedule"]
    buf = SuccessBuffer(int(sched["buffer_capacity"]), 1, keys=keys, failure_capacity=int(sched["failure_capacity"]))
    buf.load_checkpoint_state(state)
    eps = buf.episodes(with_failures=True)
    m, succ = eps["mask"], eps["success"][:, 0]
    nxt = eps["next", "observation"][m] if graph.step_input == "delta" else None
    node = torch.full(m.shape, -1, dtype=torch.long)
    node[m] = graph.match(graph.encode(eps["observation"][m], eps["action"][m], nxt))
    out = {}
    for i in range(1, graph.num_nodes):
        if int(graph.depth[i]) >= 0:
            held = (node == i).any(-1).float()
            out[i] = (float(held[succ].mean()), float(held[~succ].mean()) if (~succ).any() else float("nan"))
    return out, f"{int(succ.sum())} successes, {int((~succ).sum())} failures at {ck['loop'].get('frames', '?')} frames"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--out", type=Path, default=Path("experiments/results/mg2_round_graphs.md"))
    p.add_argument("--command", default="", help="the training command the runs were made with (for the header)")
    p.add_argument("--commit", default="", help="the commit the runs were made at (for the header)")
    args = p.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    lines = ["# MG-2 training: what each discovery round found", "",
             "Command: `python experiments/mg2_round_graphs.py " + " ".join(str(r) for r in args.runs) + "`",
             f"Commit: {args.commit}", ""]
    if args.command:
        lines += [f"The runs: {args.command}", ""]
    for run in args.runs:
        rounds = list(csv.DictReader(open(run / "rounds.csv")))
        metrics = list(csv.DictReader(open(run / "metrics.csv")))
        where = run.resolve()
        lines += [f"## `{where.parent.name}/{where.name}`", "",
                  "Evaluations (frames: success): " + ", ".join(
                      f"{int(r['frames']) // 1000}k: {float(r['eval_success']):.2f}" for r in metrics), "",
                  "| round | frames | successes | step input | pickup/drop/toggle nodes | tree (depth: node) "
                  "| key pickup → door toggle in the tree | max σ(η) into the root | s |",
                  "|---|---|---|---|---|---|---|---|---|"]
        last = None
        for r in rounds:
            k = int(r["round"])
            path = run / "graphs" / f"round_{k}.json"
            if not path.exists():
                continue
            g = CausalGraph.load(path)
            last = g
            acts = Counter(act_of(g, i) for i in range(1, g.num_nodes) if act_of(g, i)[0] in ACTS)
            acts_s = ", ".join(f"{a} {o} ×{n}" for (a, o), n in sorted(acts.items()))
            tree = ", ".join(f"{int(g.depth[i])}: #{i} {' '.join(act_of(g, i))}" for i in range(1, g.num_nodes)
                             if int(g.depth[i]) >= 0) or "root alone"
            sigma = float(torch.sigmoid(g.eta[0, 1:]).max()) if g.num_nodes > 1 else float("nan")
            lines.append(f"| {k} | {int(r['frames']) // 1000}k | {r['episodes']} | {g.step_input} | {acts_s} | {tree} | "
                         f"{key_before_door(g)} | {sigma:.2f} | {float(r['discovery_s']):.0f} |")
        if last is not None and (run / "checkpoint.pt").exists() and int((last.depth >= 1).sum()):
            held, where = holding(run, last)
            lines += ["", f"The last round's tree nodes in the latest checkpoint's buffer ({where}): "
                      + "; ".join(f"#{i} {' '.join(act_of(last, i))}: successes {ps:.2f}, failures {pf:.2f}"
                                  for i, (ps, pf) in held.items())]
        lines.append("")
    args.out.write_text("\n".join(lines))
    log.info("%s", "\n".join(lines))


if __name__ == "__main__":
    main()
