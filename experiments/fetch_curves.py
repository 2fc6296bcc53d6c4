"""The Fetch learning curves: test success against training episodes for DDPG+HER, HAC and VACERL-HAC.

    python experiments/fetch_curves.py run --task reach --seeds 0 1 2 --jobs 2 frames=30000
    python experiments/fetch_curves.py curves --task reach    # results/fetch_reach_curves.{md,png}, fetch_reach_subgoals.png

``run`` is one Hydra multirun (joblib launcher) per method, from the presets
``conf/experiment/fetch/<task>_<method>.yaml`` (``vacerl_hac70`` is the VACERL-HAC preset at
``exploration.subgoal_fraction=0.7``), into ``multirun/fetch_<task>_<method>/``; the trailing Hydra
overrides go to every method. ``curves`` reads every run's ``metrics.csv`` and writes the curves
(mean and band of min..max over seeds), the episodes at which each seed first reaches 0.5 and 0.9
test success, and, for the HAC runs, the mean coordinates of the subgoals the top level proposed in
successive windows of training episodes (the paper's appendix figure).
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

from table1 import head_commit

log = logging.getLogger("fetch_curves")

REPO = Path(__file__).resolve().parent.parent
TASKS = {"reach": "FetchReach", "pick_and_place": "FetchPickAndPlace"}
#: method label -> (preset suffix, extra overrides)
METHODS = {
    "ddpg_her": ("ddpg_her", []),
    "hac": ("hac", []),
    "vacerl_hac50": ("vacerl_hac", ["exploration.subgoal_fraction=0.5"]),
    "vacerl_hac70": ("vacerl_hac", ["exploration.subgoal_fraction=0.7"]),
}
WINDOWS = 4  # windows of training episodes for the subgoal coordinates


def sweep_dir(task: str, method: str) -> Path:
    return REPO / "multirun" / f"fetch_{task}_{method}"


def run(args) -> None:
    for method in args.methods:
        preset, extra = METHODS[method]
        cmd = [sys.executable, "-m", "vacerl_rl.train", "-m", f"experiment=fetch/{args.task}_{preset}", *extra,
               f"seed={','.join(map(str, args.seeds))}", "hydra/launcher=joblib", f"hydra.launcher.n_jobs={args.jobs}",
               "logger.progress=false", f"hydra.sweep.dir={sweep_dir(args.task, method)}",
               "hydra.sweep.subdir=s${seed}", *args.extra]
        log.info("%s", " ".join(cmd))
        subprocess.run(cmd, check=True, cwd=REPO)


def _read(path: Path) -> list[dict]:
    with open(path) as f:
        return list(csv.DictReader(f))


def _first(rows: list[dict], level: float) -> str:
    for r in rows:
        if float(r["eval_success"]) >= level:
            return r["episodes"]
    return "never"


def _subgoal_series(run_dir: Path) -> list[list[float]]:
    """Per training episode, the mean (x, y, z) of the subgoals the top level proposed ([] for DDPG+HER)."""
    scalars = run_dir / "logs" / "scalars"
    if not (scalars / "top_subgoal_x.csv").exists():
        return []
    return [[float(r[1]) for r in csv.reader(open(scalars / f"top_subgoal_{a}.csv"))] for a in "xyz"]


def _subgoal_windows(run_dir: Path) -> list[str]:
    """Mean (x, y, z) of the top level's proposed subgoals in WINDOWS windows of training episodes."""
    cols = _subgoal_series(run_dir)
    if not cols:
        return []
    n = min(len(c) for c in cols)
    out = []
    for w in range(WINDOWS):
        lo, hi = w * n // WINDOWS, (w + 1) * n // WINDOWS
        if hi > lo:
            means = [sum(c[lo:hi]) / (hi - lo) for c in cols]
            out.append(f"({', '.join(f'{m:.3f}' for m in means)}) [{lo + 1}-{hi}]")
    return out


def curves(args) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    task = TASKS[args.task]
    lines = [f"# {task}: test success (50 episodes) against training episodes", "",
             f"Command: `python experiments/fetch_curves.py run --task {args.task} ...` (the budget below) then "
             f"`python experiments/fetch_curves.py curves --task {args.task}`.",
             f"Commit: {head_commit()}.", "",
             "| method | seed | frames | episodes | wall s | final success | episodes to 0.5 | episodes to 0.9 |",
             "|---|---|---|---|---|---|---|---|"]
    fig, ax = plt.subplots(figsize=(6, 4))
    sfig, sax = plt.subplots(1, 3, figsize=(12, 3.5))
    subgoals = []
    for method in METHODS:
        runs = sorted(p.parent for p in sweep_dir(args.task, method).glob("*/metrics.csv"))
        finished = [d for d in runs if (d / "summary.json").exists()]
        for d in sorted(set(runs) - set(finished)):
            lines.append(f"| {method} | {d.name} | unfinished | | | | | |")
        if not finished:
            continue
        per_seed = defaultdict(list)
        for d in finished:
            rows, s = _read(d / "metrics.csv"), json.loads((d / "summary.json").read_text())
            lines.append(f"| {method} | {s['seed']} | {s['frames']} | {s['episodes']} | {s['wall_s']:.0f} | "
                         f"{s['eval_success']:.2f} | {_first(rows, 0.5)} | {_first(rows, 0.9)} |")
            for i, r in enumerate(rows):
                per_seed[i].append((int(r["episodes"]), float(r["eval_success"])))
            for text in _subgoal_windows(d):
                subgoals.append(f"| {method} | {s['seed']} | {text} |")
            series = _subgoal_series(d)
            if series and s["seed"] == min(json.loads((f / "summary.json").read_text())["seed"] for f in finished):
                window = 25
                for axis, (name, col) in enumerate(zip("xyz", series)):
                    smooth = [sum(col[max(0, i - window + 1):i + 1]) / len(col[max(0, i - window + 1):i + 1])
                              for i in range(len(col))]
                    sax[axis].plot(range(1, len(col) + 1), smooth, label=method)
                    sax[axis].set_title(f"top-level subgoal {name} (seed {s['seed']}, mean of {window} episodes)",
                                        fontsize=8)
        points = [per_seed[i] for i in sorted(per_seed) if len(per_seed[i]) == len(finished)]
        x = [sum(e for e, _ in p) / len(p) for p in points]
        ys = [[v for _, v in p] for p in points]
        ax.plot(x, [sum(y) / len(y) for y in ys], label=f"{method} ({len(finished)} seeds)")
        ax.fill_between(x, [min(y) for y in ys], [max(y) for y in ys], alpha=0.2)
    if subgoals:
        lines += ["", "Mean coordinates (x, y, z) of the subgoals the top level proposed, in windows of "
                  "training episodes [first-last]:", "", "| method | seed | window means |", "|---|---|---|", *subgoals]
    ax.set_xlabel("training episodes")
    ax.set_ylabel("test success (50 episodes)")
    ax.set_title(task)
    ax.legend(fontsize=8)
    fig.tight_layout()
    out = REPO / "experiments" / "results" / f"fetch_{args.task}_curves"
    fig.savefig(out.with_suffix(".png"), dpi=120)
    for a in sax:
        a.set_xlabel("training episodes")
    sax[0].legend(fontsize=8)
    sfig.tight_layout()
    sfig.savefig(out.parent / f"fetch_{args.task}_subgoals.png", dpi=120)
    out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    log.info("%s\nwritten to %s.{md,png}", "\n".join(lines), out)


def main() -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    p = argparse.ArgumentParser()
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("--task", choices=sorted(TASKS), required=True)
    r.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    r.add_argument("--methods", nargs="+", default=list(METHODS), choices=list(METHODS))
    r.add_argument("--jobs", type=int, default=2)
    r.add_argument("extra", nargs="*", help="further Hydra overrides for every method (before the flags)")
    c = sub.add_parser("curves")
    c.add_argument("--task", choices=sorted(TASKS), required=True)
    args = p.parse_args()
    run(args) if args.cmd == "run" else curves(args)


if __name__ == "__main__":
    main()
