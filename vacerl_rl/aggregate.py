"""``vacerl-aggregate``: the paper-format table and learning curves from run directories.

    vacerl-aggregate multirun/table1_mg2 multirun/table1_mg2_noisytv --out experiments/results/mg2
    vacerl-aggregate multirun/2026-12-15/10-00-00 --expected-seeds 0 1 2

Every directory below the given ones that holds ``.hydra/config.yaml`` is a run. A run is
*finished* when it has ``summary.json`` without ``"interrupted"``, *unfinished* when it has a
checkpoint or metrics but no final summary, and *failed* otherwise. Only finished runs enter the
table: final evaluation return ×100, mean ± std over seeds (their number in parentheses), the best
mean of a row in bold. Unfinished and failed runs are named, and with ``--expected-seeds`` so are the
missing ones. Writes ``<out>.md``, ``<out>.csv`` and ``<out>_curves.png`` (eval return against frames,
mean and min-max band over finished seeds, one panel per row).
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import statistics
import sys
from dataclasses import dataclass, field
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

__all__ = ["Run", "collect", "method_label", "row_label", "table", "write", "main"]

log = logging.getLogger(__name__)

#: the columns of the paper's Table 1, in its order; other labels (VACERL variants) follow
METHOD_ORDER = ["none", "count", "rnd", "attention", "cai", "vacerl"]
TITLES = {"none": "PPO", "count": "Count", "rnd": "RND", "attention": "ATTENTION", "cai": "CAI", "vacerl": "VACERL"}


def method_label(cfg: DictConfig) -> str:
    """The column of a run: its exploration name, with VACERL's reward variant when it is not the
    default bounded one (``vacerl_paper``: Eq. 5-6 as written; ``vacerl×s``, ``1/ep``, ``capc`` otherwise),
    and `` +head`` / `` -head`` when ``schedule.random_head`` was set (``none +head``: PPO alone with the
    random head phase of the methods with rounds).

    Runs made before the reward keys moved to the exploration group read them from the causal group.
    """
    head = cfg.get("schedule", {}).get("random_head", None)
    return _reward_label(cfg) + ("" if head is None else " +head" if head else " -head")


def _reward_label(cfg: DictConfig) -> str:
    name = str(cfg.exploration.name)
    if name != "vacerl":
        return name
    old = cfg.get("causal", {})
    scale = float(cfg.exploration.get("scale", old.get("bonus_scale", 1.0)))
    once = bool(cfg.exploration.get("once_per_episode", old.get("once_per_episode", False)))
    cap = cfg.exploration.get("episode_cap", None)
    count = bool(cfg.exploration.get("count_term", True))
    if (scale, once, cap, count) == (0.1, True, 0.9, True):
        return "vacerl"
    if (scale, once, cap, count) == (1.0, False, None, True):
        return "vacerl_paper"
    label = f"vacerl×{scale:g}" + (" 1/ep" if once else "") + (f" cap{float(cap):g}" if cap is not None else "")
    return label + ("" if count else " no count")


def row_label(cfg: DictConfig) -> str:
    """The row of a run: its task (with Noisy-TV) and its PPO setting."""
    algo = cfg.algo
    setting = f"n_steps {int(algo.n_steps)}" + (f" × {int(algo.num_envs)} envs" if int(algo.num_envs) > 1 else "")
    return f"{cfg.task.id}{' Noisy-TV' if cfg.task.get('noisy_tv', False) else ''}, {setting}"


@dataclass
class Run:
    """One run directory and what it left."""

    path: Path
    row: str
    method: str
    seed: int
    status: str  # finished | unfinished | failed
    eval_return: float | None = None
    curve: list[tuple[int, float]] = field(default_factory=list)
    summary: dict = field(default_factory=dict)  # summary.json as written (empty when there is none)


def _read_run(path: Path) -> Run:
    cfg = OmegaConf.load(path / ".hydra" / "config.yaml")
    metrics = path / "metrics.csv"
    curve = []
    if metrics.exists():
        with open(metrics) as f:
            curve = [(int(r["frames"]), float(r["eval_return"])) for r in csv.DictReader(f)]
    summary = path / "summary.json"
    s = json.loads(summary.read_text()) if summary.exists() else {}
    if s and not s.get("interrupted"):
        status, value = "finished", float(s["eval_return"])
    elif s or curve or (path / "checkpoint.pt").exists():
        status, value = "unfinished", None
    else:
        status, value = "failed", None
    return Run(path, row_label(cfg), method_label(cfg), int(cfg.seed), status, value, curve, s)


def collect(dirs: list[Path]) -> list[Run]:
    """Every run below ``dirs`` (a directory with ``.hydra/config.yaml``, resumes' records excluded)."""
    runs = []
    for d in dirs:
        if not Path(d).is_dir():
            raise FileNotFoundError(f"{d}: no such directory")
        for cfg in sorted(Path(d).rglob(".hydra/config.yaml")):
            if cfg.parent.parent.name == ".hydra":  # .hydra/resume/config.yaml of a resumed run
                continue
            runs.append(_read_run(cfg.parent.parent))
    return runs


def _methods(runs: list[Run]) -> list[str]:
    seen = {r.method for r in runs}
    return [m for m in METHOD_ORDER if m in seen] + sorted(seen - set(METHOD_ORDER))


def table(runs: list[Run]) -> tuple[list[str], list[tuple[str, list[str]]]]:
    """``(columns, rows)``: each row's cells as ``mean ± std (n)`` of the finished seeds, the best in
    bold; ``–`` where no seed finished."""
    methods = _methods(runs)
    rows = []
    for row in sorted({r.row for r in runs}):
        stats = {}
        for m in methods:
            vals = [100 * r.eval_return for r in runs if r.row == row and r.method == m and r.status == "finished"]
            if vals:
                stats[m] = (statistics.mean(vals), statistics.stdev(vals) if len(vals) > 1 else 0.0, len(vals))
        best = max((v[0] for v in stats.values()), default=None)
        cells = []
        for m in methods:
            if m not in stats:
                cells.append("–")
                continue
            mean, sd, n = stats[m]
            cell = f"{mean:.0f} ± {sd:.0f} ({n})"
            cells.append(f"**{cell}**" if best is not None and round(mean) == round(best) else cell)
        rows.append((row, cells))
    return methods, rows


def _problems(runs: list[Run], expected_seeds: list[int] | None) -> list[str]:
    out = [f"- {r.status}: {r.row}, {r.method}, seed {r.seed} ({r.path})" for r in runs if r.status != "finished"]
    if expected_seeds:
        for row in sorted({r.row for r in runs}):
            for m in _methods(runs):
                have = {r.seed for r in runs if r.row == row and r.method == m}
                out += [f"- missing: {row}, {m}, seed {s}" for s in expected_seeds if s not in have]
    return out


def _curves(runs: list[Run], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = sorted({r.row for r in runs})
    fig, axes = plt.subplots(1, len(rows), figsize=(5 * len(rows), 3.5), squeeze=False)
    for ax, row in zip(axes[0], rows):
        for m in _methods(runs):
            curves = [r.curve for r in runs if r.row == row and r.method == m and r.status == "finished" and r.curve]
            if not curves:
                continue
            frames = sorted({f for c in curves for f, _ in c})
            at = [[dict(c).get(f) for c in curves] for f in frames]
            pts = [(f, [v for v in vs if v is not None]) for f, vs in zip(frames, at)]
            xs = [f for f, vs in pts if vs]
            mean = [statistics.mean(vs) for _, vs in pts if vs]
            ax.plot(xs, mean, label=f"{TITLES.get(m, m)} ({len(curves)})")
            ax.fill_between(xs, [min(vs) for _, vs in pts if vs], [max(vs) for _, vs in pts if vs], alpha=0.2)
        ax.set_title(row)
        ax.set_xlabel("frames")
        ax.set_ylabel("eval return")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def write(runs: list[Run], out: Path, expected_seeds: list[int] | None = None, command: str = "") -> list[str]:
    """Writes ``out.md``, ``out.csv`` and ``out_curves.png``; returns the problems it names."""
    if not runs:
        raise ValueError("no run directory (with .hydra/config.yaml) below the given directories")
    methods, rows = table(runs)
    problems = _problems(runs, expected_seeds)
    out.parent.mkdir(parents=True, exist_ok=True)
    header = ["row", *[TITLES.get(m, m) for m in methods]]
    md = ["# Final evaluation return ×100, mean ± std over finished seeds (n)", "",
          f"Command: `{command}`" if command else "", "",
          "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    md += [f"| {row} | " + " | ".join(cells) + " |" for row, cells in rows]
    if problems:
        md += ["", "Not in the table:", *problems]
    (out.parent / f"{out.name}.md").write_text("\n".join(md) + "\n")
    with open(out.parent / f"{out.name}.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for row, cells in rows:
            w.writerow([row, *[c.replace("**", "") for c in cells]])
    _curves(runs, out.parent / f"{out.name}_curves.png")
    return problems


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="vacerl-aggregate", description=__doc__.splitlines()[0])
    p.add_argument("dirs", nargs="+", type=Path, help="multirun (or run) directories")
    p.add_argument("--out", type=Path, default=Path("aggregate"), help="output path without extension")
    p.add_argument("--expected-seeds", type=int, nargs="*", default=None, help="name the seeds that are missing")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    runs = collect(args.dirs)
    problems = write(runs, args.out, args.expected_seeds, "vacerl-aggregate " + " ".join(map(str, args.dirs)))
    for line in problems:
        log.warning("%s", line)
    log.info("%d runs (%d finished): %s.md, .csv, _curves.png", len(runs),
             sum(r.status == "finished" for r in runs), args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
