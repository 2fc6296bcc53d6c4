"""Causal discovery on MG-2: scripted successful episodes and random failed ones, through the whole stage.

    python experiments/mg2_scripted_graph.py                       # 20 successes, 20 failures, M 70
    python experiments/mg2_scripted_graph.py --steps observation   # steps as views, matched by cosine
    python experiments/mg2_scripted_graph.py --episodes 10 --failures 10 --T 2 --F_s 200 --Q_s 200

Writes ``mg2_scripted_graph.{json,dot,png}`` (the tree drawn with MiniGrid's tiles) and
``mg2_scripted_graph.md`` (every node with its action and the object in front of the agent, its
depth, and whether the task's key steps are nodes and ancestors of one another) under ``--out``.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

import torch
import yaml

from vacerl_rl.causal import CausalDiscovery, CausalDiscoveryConfig
from vacerl_rl.causal.steps import SIM_MODES, STEP_INPUTS
from vacerl_rl.envs import MINIGRID_ACTIONS, TASKS
from vacerl_rl.testing.scripted import random_episodes, scripted_episodes, with_failures

from table1 import head_commit  # experiments/ is on sys.path when this runs as a script  # isort: skip

log = logging.getLogger("mg2_scripted_graph")

#: the task whose default steps the script uses (``causal.step_input`` and ``causal.mode`` unset)
TASK = TASKS["MG-2"]
#: MiniGrid's object indices (minigrid.core.constants.OBJECT_TO_IDX)
OBJECTS = {1: "empty", 2: "wall", 4: "door", 5: "key", 6: "ball", 7: "box"}
#: the task's key steps: (action, object in front of the agent)
KEY_STEPS = {"pick up the ball": ("pickup", "ball"), "drop (the ball)": ("drop", None),
             "pick up the key": ("pickup", "key"), "open the door": ("toggle", "door"),
             "pick up the box": ("pickup", "box")}
#: ancestor relations the tree should hold (cause, effect)
CHAIN = [("pick up the key", "open the door"), ("open the door", "pick up the box")]


def dataclass_settings(items: list[str], fields, what: str) -> dict:
    """``--set FIELD=VALUE ...`` as ``{field: value}`` (YAML values), each field one of ``fields``; a bad
    item ends the script with one line naming it and ``what`` a valid field is."""
    extra = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or key not in fields:
            raise SystemExit(f"--set {item!r}: expected FIELD=VALUE with FIELD {what}")
        extra[key] = yaml.safe_load(value)
    return extra


def causal_settings(items: list[str]) -> dict:
    """``--set FIELD=VALUE ...`` of causal settings (:class:`~vacerl_rl.causal.CausalDiscoveryConfig`)."""
    return dataclass_settings(items, CausalDiscoveryConfig.__dataclass_fields__,
                              "a causal setting (vacerl_rl.causal.CausalDiscoveryConfig)")


def describe(graph, i: int) -> tuple[str, str]:
    """(action name, object in the cell in front of the agent) of node ``i`` (from the node's view
    ``graph.obs``, which a ``"delta"`` graph holds too)."""
    view = graph.obs[i].reshape([int(x) for x in graph.obs_shape])
    names = graph.action_names or MINIGRID_ACTIONS  # a training run's graph names its task's actions (Noisy-TV's too)
    return names[int(graph.actions[i])], OBJECTS.get(int(round(float(view[3, 5, 0]))), "other")


def changed(graph, i: int) -> str:
    """What node ``i``'s view difference (a ``"delta"`` graph's step) shows: the object that appeared
    in or left the cell in front of the agent or the agent's own (what it carries)."""
    n_obs = graph.steps.shape[-1] - int(graph.n_actions)
    view = graph.raw_steps()[i, :n_obs].reshape([int(x) for x in graph.obs_shape])
    codes = [int(round(abs(float(view[3, r, 0])))) for r in (5, 6)]
    moved = {c + 1 for c in codes if c > 0}  # object index minus empty's (1)
    if float(view[3, 5, 2]) != 0:  # a state changed in front: only doors have one
        moved.add(4)
    return "/".join(sorted(OBJECTS.get(c, "other") for c in moved)) or "nothing"


def ancestors(graph, i: int) -> set:
    """Nodes below ``i`` in the tree (its causes, their causes, ...)."""
    out, frontier = set(), {i}
    tree = graph.tree_edges()  # (cause, effect)
    while frontier:
        frontier = {c for c, e in tree if e in frontier} - out
        out |= frontier
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=20, help="scripted successes (env seeds 0..)")
    p.add_argument("--failures", type=int, default=20, help="random-policy episodes (env seeds from --failure-seed)")
    p.add_argument("--failure-seed", type=int, default=1000, help="the first failed episode's env seed")
    p.add_argument("--M", type=int, default=70, help="causal.M (MG-2's Table A.4 value)")
    p.add_argument("--T", type=int, default=10)
    p.add_argument("--F_s", type=int, default=600)
    p.add_argument("--Q_s", type=int, default=600)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--scm-hidden", type=int, default=None, help="causal.scm_hidden (default: the config's)")
    p.add_argument("--empty-parents", default=None, choices=["marginal", "learned"],
                   help="causal.empty_parents (default: the config's)")
    p.add_argument("--steps", default=TASK.step_input, choices=list(STEP_INPUTS),
                   help="causal.step_input: delta, what the action changed (the next view minus this one), "
                        f"or observation, the view (MiniGrid's default: {TASK.step_input})")
    p.add_argument("--mode", default=None, choices=list(SIM_MODES),
                   help="causal.mode, how steps are matched (MiniGrid's default: exact for delta, obs_cos for views)")
    p.add_argument("--set", nargs="+", default=[], metavar="FIELD=VALUE",
                   help="further causal settings (YAML values: --set min_contrast_z=2 contrast_context=true)")
    p.add_argument("--stem", default=None, help="the output files' name (default: from --steps and --mode where they are not MG-2's)")
    p.add_argument("--out", default="experiments/results")
    args = p.parse_args()
    extra = causal_settings(args.set)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    torch.set_num_threads(1)
    eps = scripted_episodes("MG-2", list(range(args.episodes)))
    if args.failures:
        eps = with_failures(eps, random_episodes("MG-2", list(range(args.failure_seed, args.failure_seed + args.failures))))
    options = {k: v for k, v in (("scm_hidden", args.scm_hidden), ("empty_parents", args.empty_parents))
               if v is not None}
    options.update(extra)
    default_mode = TASK.step_match_for(args.steps)
    args.mode = args.mode or default_mode
    delta = args.steps == "delta"
    cfg = CausalDiscoveryConfig(M=args.M, mode=args.mode, T=args.T, F_s=args.F_s, Q_s=args.Q_s,
                                action_names=list(MINIGRID_ACTIONS), step_input=args.steps, **options)
    cd = CausalDiscovery(cfg, n_actions=len(MINIGRID_ACTIONS), seed=args.seed)
    cd(eps)
    g = cd.graph
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    stem = args.stem or "mg2_scripted_graph" + ("" if args.steps == TASK.step_input else f"_{args.steps}") + (
        f"_{args.mode}" if args.mode != default_mode else "")
    g.save(out / f"{stem}.json")
    (out / f"{stem}.dot").write_text(g.to_dot())
    g.draw(out / f"{stem}.png")
    desc = [describe(g, i) for i in range(g.num_nodes)]
    # the root (node 0) is the goal step, the box's pickup: it counts for the relations into it
    # a delta node is the act by what it changed (its first view may show an object it failed to move)
    seen = [(a, changed(g, i)) for i, (a, _) in enumerate(desc)] if delta else desc
    nodes = {name: [i for i in range(g.num_nodes) if seen[i][0] == a and (o is None or o in seen[i][1])]
             for name, (a, o) in KEY_STEPS.items()}
    cmd = (f"python experiments/mg2_scripted_graph.py --episodes {args.episodes} --failures {args.failures} "
           f"--M {args.M} --T {args.T} --F_s {args.F_s} --Q_s {args.Q_s} --seed {args.seed}"
           + (f" --failure-seed {args.failure_seed}" if args.failure_seed != 1000 else "")
           + (f" --scm-hidden {args.scm_hidden}" if args.scm_hidden is not None else "")
           + (f" --empty-parents {args.empty_parents}" if args.empty_parents is not None else "")
           + (f" --steps {args.steps}" if args.steps != TASK.step_input else "") + (f" --mode {args.mode}" if args.mode != default_mode else "") + (f" --set {' '.join(args.set)}" if args.set else "") + (f" --stem {args.stem}" if args.stem else "")
           + (f" --out {args.out}" if args.out != "experiments/results" else ""))
    info = cd.last_info
    lines = ["# MG-2: the graph of scripted successes and random failures", "", f"Command: `{cmd}`",
             f"Commit: {head_commit()}", "",
             f"{info['episodes']} successful and {info['failures']} failed episodes; score `{info['score']}`; "
             f"{g.num_nodes} nodes, {g.num_edges} edges, {int((g.depth >= 0).sum())} in the tree, height {g.height}; "
             f"{info['phase1_s'] + info['phase2_s'] + info['phase3_s']:.0f} s. The picture: `{stem}.png`"
             + (" (each node drawn with the view of its first occurrence)." if delta else "."),
             "", "| key step | nodes (#0: the root) | in the tree (depth) |", "|---|---|---|"]
    for name, idx in nodes.items():
        tree = [f"#{i} ({int(g.depth[i])})" for i in idx if int(g.depth[i]) >= 0]
        lines.append(f"| {name} | {len(idx)} | {', '.join(tree) or '–'} |")
    lines += ["", "| cause → effect (ancestor in the tree) | holds |", "|---|---|"]
    for c, e in CHAIN:
        held = any(ci in ancestors(g, ei) for ei in nodes[e] for ci in nodes[c])
        lines.append(f"| {c} → {e} | {'yes' if held else 'no'} |")
    succ = eps["success"][:, 0] if "success" in eps.keys() else torch.ones(eps.batch_size[0], dtype=torch.bool)
    s_eps = eps[succ]
    m = s_eps["mask"]
    matched = torch.full(m.shape, -1, dtype=torch.long)
    matched[m] = g.match(g.encode(s_eps["observation"][m], s_eps["action"][m], s_eps["next", "observation"][m]))
    held = [int((matched == i).any(-1).sum()) for i in range(g.num_nodes)]
    extra = " changed |" if delta else ""
    lines += ["", f"| node | action | in front |{extra} depth | score "
              "| successes holding it | its effects (learned edges out of it) |", "|---|---|---|" + "---|" * (4 + bool(extra))]
    for i in range(1, g.num_nodes):
        a, o = desc[i]
        effects = ", ".join(f"#{j}" for j in g.adjacency[:, i].nonzero().flatten().tolist()) or "–"
        ch = f" {changed(g, i)} |" if delta else ""
        lines.append(f"| #{i} | {a} | {o} |{ch} {int(g.depth[i])} | {float(g.scores[i]):.3f} | {held[i]} | {effects} |")
    (out / f"{stem}.md").write_text("\n".join(lines) + "\n")
    log.info("%s", "\n".join(lines[:20]))


if __name__ == "__main__":
    main()
