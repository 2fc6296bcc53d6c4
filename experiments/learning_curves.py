"""Learning curves of a Table 1 row: evaluation return against frames, per method and seed.

Reads ``multirun/table1_<row>/*/metrics.csv`` and its variants' ``multirun/table1_<row>_<tag>/`` (finished runs and the evaluations an interrupted
run logged before its checkpoint), writes ``experiments/results/<row>_curves.png`` and a markdown
table of the same points. ``--tags`` keeps only the named sweeps (``""`` for the untagged one) and
``--name`` names the files ``<name>_curves.*``, so one set of runs gets its own figure.

    python experiments/learning_curves.py --row mg1
    python experiments/learning_curves.py --row mg1 --tags defaults baselines --name mg1_defaults
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
from pathlib import Path

from omegaconf import OmegaConf
from table1 import head_commit, method_label, tree_heights  # experiments/ is on sys.path when this runs as a script

log = logging.getLogger("learning_curves")
REPO = Path(__file__).resolve().parent.parent
#: the eval return the summary calls solved
SOLVED = 0.9


def run_dirs(row: str, tags: list[str] | None = None) -> list[tuple[Path, str]]:
    """The run directories of a row and their sweep's tag: ``multirun/table1_<row>/`` (no tag) and
    its variants ``table1_<row>_<tag>/``; only the sweeps of ``tags`` when given."""
    base = REPO / "multirun" / f"table1_{row}"
    sweeps = [(base, ""), *((d, d.name[len(base.name) + 1:]) for d in sorted(base.parent.glob(f"table1_{row}_*")))]
    if tags is not None:
        sweeps = [(d, tag) for d, tag in sweeps if tag in tags]
    return [(m.parent, tag) for s, tag in sweeps for m in sorted(s.glob("*/metrics.csv"))]


def curves(row: str, tags: list[str] | None = None) -> dict[tuple[str, int], tuple[list[tuple[int, float]], bool]]:
    """``(method label, seed) -> (points, finished)``. A VACERL run of a tagged sweep is labelled with
    the tag too (two variants of one method stay apart), a run with the Noisy-TV action says so; a
    baseline's later run replaces an earlier one."""
    out: dict[tuple[str, int], tuple[list[tuple[int, float]], bool]] = {}
    for d, tag in run_dirs(row, tags):
        cfg = OmegaConf.load(d / ".hydra" / "config.yaml")
        with open(d / "metrics.csv") as f:
            points = [(int(r["frames"]), float(r["eval_return"])) for r in csv.DictReader(f)]
        summary = d / "summary.json"
        finished = summary.exists() and "interrupted" not in json.loads(summary.read_text())
        label = method_label(cfg, tree_heights(d))
        if tag and label.startswith("vacerl"):
            label = f"{label} [{tag}]"
        if cfg.task.get("noisy_tv", False):  # any run with the Noisy-TV action is a line of its own (Fig. 2)
            label = f"{label} (Noisy-TV)"
        out[(label, int(cfg.seed))] = (points, finished)
    return out


def main() -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    p = argparse.ArgumentParser()
    p.add_argument("--row", default="mg1")
    p.add_argument("--tags", nargs="+", default=None, help="only these sweeps (\"\" for multirun/table1_<row>/)")
    p.add_argument("--name", default=None, help="write <name>_curves.{png,md} (default: the row)")
    args = p.parse_args()
    name = args.name or args.row
    data = curves(args.row, args.tags)
    if not data:
        where = f" in the sweeps {args.tags}" if args.tags is not None else ""
        raise SystemExit(f"no metrics.csv under multirun/table1_{args.row}*/{where}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colors = {"none": "tab:gray", "count": "tab:blue", "rnd": "tab:orange", "attention": "tab:purple",
              "cai": "tab:brown", "vacerl": "tab:green"}
    tv = " (Noisy-TV)"
    panels = [p for p in (False, True) if any(m.endswith(tv) == p for m, _ in data)]
    fig, axes = plt.subplots(1, len(panels), figsize=(6 * len(panels), 3.5), squeeze=False)
    for ax, noisy in zip(axes[0], panels):
        for (method, seed), (pts, _) in sorted(data.items()):
            if method.endswith(tv) != noisy:
                continue
            base = method.removesuffix(tv)
            key = base.replace("[noisytv_", "[")  # one variant, one color in both panels
            xs, ys = zip(*pts) if pts else ((), ())
            if key not in colors:  # a VACERL variant: the next free color
                colors[key] = ["tab:red", "tab:olive", "tab:cyan", "tab:pink", "k"][min(len(colors) - 6, 4)]
            ax.plot(xs, ys, marker="o", ms=3, color=colors[key], alpha=0.8,
                    label=base if seed == min(s for m, s in data if m == method) else None)
        ax.set_xlabel("frames")
        ax.set_ylabel("eval return (50 episodes)")
        ax.set_ylim(-0.05, 1.05)  # every Table 1 task pays 1 for its goal: runs at 0 read as 0, not as the axis's middle
        ax.set_title(f"{args.row}{' with Noisy-TV' if noisy else ''}: one line per seed")
        ax.legend(fontsize=7)
    fig.tight_layout()
    results = REPO / "experiments" / "results"
    fig.savefig(results / f"{name}_curves.png", dpi=120)
    flags = (" --tags " + " ".join(t or '""' for t in args.tags) if args.tags is not None else "") + (
        f" --name {args.name}" if args.name else "")
    lines = [f"# {name} learning curves: eval return (50 episodes) at each evaluation", "",
             f"`python experiments/learning_curves.py --row {args.row}{flags}`",
             f"Commit: {head_commit()} (the code of each cell: findings.md).", "",
             "| method | seed | finished | frames: return |", "|---|---|---|---|"]
    for (method, seed), (pts, finished) in sorted(data.items()):
        lines.append(f"| {method} | {seed} | {'yes' if finished else 'no'} | "
                     + ", ".join(f"{f // 1000}k: {r:.2f}" for f, r in pts) + " |")
    lines += ["", "Per method: the last evaluation of each seed (its frames; * = finished) and the first "
              f"evaluation at or above {SOLVED} return (- = never).", "",
              f"| method | seeds (finished) | last return per seed | first at or above {SOLVED} |",
              "|---|---|---|---|"]
    for method in sorted({m for m, _ in data}):
        runs = sorted((seed, *data[(method, seed)]) for m, seed in data if m == method)
        last = ", ".join(f"s{seed} {pts[-1][1]:.2f} ({pts[-1][0] // 1000}k{'*' if done else ''})"
                         for seed, pts, done in runs if pts)
        first = ", ".join(f"s{seed} " + next((f"{f // 1000}k" for f, r in pts if r >= SOLVED), "-")
                          for seed, pts, _ in runs)
        lines.append(f"| {method} | {len(runs)} ({sum(done for _, _, done in runs)}) | {last} | {first} |")
    (results / f"{name}_curves.md").write_text("\n".join(lines) + "\n")
    log.info("\n".join(lines))


if __name__ == "__main__":
    main()
