"""Table 1 rows (FL-4x4, FL-8x8, MH-1, ...): every method × both PPO settings × seeds, then the table.

    python experiments/table1.py run --row fl4x4 --seeds 0 1 2 3 4 --jobs 2
    python experiments/table1.py run --row fl4x4 --methods vacerl --tag ep exploration.once_per_episode=true
    python experiments/table1.py table            # writes experiments/results/table1.md
    python experiments/table1.py runs --row mg2 --tags baselines defaults   # one line per run
    python experiments/table1.py cells --row mg2 --tags baselines defaults  # the table of those sweeps
    python experiments/table1.py current multirun/table1_fl4x4 multirun/table1_mh1   # table1_current.md

``run`` is one Hydra multirun (joblib launcher) per row into ``multirun/table1_<row>/``; ``table``
reads every ``summary.json`` there and prints mean ± std (×100) of the final evaluation return
over seeds, beside the paper's numbers; ``runs`` prints a markdown line per run directory of the
given sweeps (finished or not): its evaluations, training successes, largest batch-mean intrinsic
reward per step, the tree's nodes at each discovery round (``rounds.csv``; "–" for a method whose rounds
build no graph) and wall seconds; ``cells`` prints the table of the given sweeps' finished runs only
(nothing written), then each cell's value per seed; ``current`` writes ``table1_current.md`` and
``.csv`` from the given run directories with the rliable statistics of ``vacerl-aggregate``, both
evaluations, the paper's rows and SB3's PPO from ``sb3_anchor.csv``, and lists the runs not finished
(a long row in flight across stops) with the frames each reached and its last evaluation.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import re
import statistics
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

from omegaconf import OmegaConf

from vacerl_rl.aggregate import collect, method_label, tree_heights

log = logging.getLogger("table1")

REPO = Path(__file__).resolve().parent.parent
#: the table's columns, as the paper's: its VACERL column is Eq. 5-6 as written (``vacerl_paper``);
#: every other label (the default bounded ``vacerl``, variants) gets a column of its own
METHODS = ["none", "count", "rnd", "attention", "cai", "vacerl_paper"]
#: the values ``--methods`` takes (``exploration=`` names)
RUN_METHODS = ["none", "count", "rnd", "attention", "cai", "vacerl", "vacerl_paper"]
ALGOS = {"ppo": "PPO SB3 defaults (n_steps 2048)", "ppo_small": "PPO small-budget (n_steps 256)"}
PAPER = {  # Table 1 of the paper, ×100, mean ± std over 3 runs: PPO, Count, RND, ATTENTION, CAI, VACERL
    "FL-4x4": ["66 ± 47", "33 ± 57", "48 ± 50", "32 ± 56", "0 ± 0", "97 ± 4"],
    "FL-8x8": ["66 ± 58", "0 ± 0", "66 ± 57", "59 ± 53", "0 ± 0", "96 ± 4"],
    "MH-1": ["66 ± 57", "99 ± 0", "88 ± 20", "66 ± 57", "33 ± 57", "99 ± 0"],
    "MH-2": ["77 ± 7", "71 ± 11", "68 ± 3", "76 ± 15", "67 ± 13", "85 ± 8"],
    "MH-3": ["61 ± 8", "67 ± 3", "61 ± 8", "65 ± 3", "62 ± 7", "68 ± 10"],
    "MH-4": ["42 ± 3", "47 ± 7", "42 ± 6", "42 ± 3", "45 ± 4", "46 ± 3"],
    "MG-1": ["82 ± 2", "85 ± 12", "85 ± 12", "98 ± 2", "66 ± 57", "94 ± 1"],
    "MG-2": ["9 ± 13", "94 ± 4", "20 ± 16", "48 ± 43", "59 ± 51", "90 ± 14"],
    "MG-3": ["0 ± 0", "69 ± 25", "11 ± 6", "26 ± 46", "0 ± 0", "77 ± 3"],
    "MG-4": ["0 ± 0", "0 ± 0", "0 ± 0", "0 ± 0", "0 ± 0", "29 ± 50"],
}
#: header of a column beside the paper's (whose VACERL is Eq. 5-6 as written), where the label alone reads as it
COLUMN = {"vacerl": "VACERL (defaults)"}
ROWS = {"fl4x4": "FL-4x4", "fl8x8": "FL-8x8", "mh1": "MH-1", "mg1": "MG-1", "mg2": "MG-2"}


def head_commit() -> str:
    """The short hash of the checkout's HEAD (``unknown`` outside a git checkout)."""
    r = subprocess.run(["git", "rev-parse", "--short=7", "HEAD"], cwd=REPO, capture_output=True, text=True)
    return r.stdout.strip() or "unknown"


def run(args) -> None:
    cmd = [sys.executable, "-m", "vacerl_rl.train", "-m", f"experiment=table1/{args.row}",
           f"algo={','.join(args.algos)}", f"exploration={','.join(args.methods)}",
           f"seed={','.join(map(str, args.seeds))}", "hydra/launcher=joblib", f"hydra.launcher.n_jobs={args.jobs}",
           "logger.progress=false", f"hydra.sweep.dir={REPO / 'multirun' / ('table1_' + args.row + (f'_{args.tag}' if args.tag else ''))}",
           "hydra.sweep.subdir=${hydra.job.num}_${exploration.name}_n${algo.n_steps}_s${seed}", *args.extra]
    log.info("%s", " ".join(cmd))
    subprocess.run(cmd, check=True, cwd=REPO)


def _cells(summaries: list[Path]) -> dict[tuple[str, str, str], list[tuple[int, float]]]:
    """``(task, setting, method) -> [(seed, 100 × final eval return)]`` from finished runs'
    ``summary.json`` (an interrupted run's is skipped); a cell's seed run twice (a rerun in the same sweep dir): the newer counts."""
    latest: dict[tuple, tuple[int, float]] = {}
    for p in sorted(summaries, key=lambda q: q.stat().st_mtime):
        s = json.loads(p.read_text())
        if s.get("interrupted"):  # a stopped run's summary, not a final value (vacerl_rl.aggregate: unfinished)
            continue
        cfg = OmegaConf.load(p.parent / ".hydra" / "config.yaml")
        method = method_label(cfg, tree_heights(p.parent))
        setting = f"n_steps {s['n_steps']}" + (f" × {s['num_envs']} envs" if s.get("num_envs", 1) > 1 else "")
        task = s["task"] + (" Noisy-TV" if s.get("noisy_tv") else "")  # a row of its own (Fig. 2)
        latest[(task, setting, method, s["seed"])] = (s["seed"], 100 * s["eval_return"])
    runs: dict[tuple[str, str, str], list[tuple[int, float]]] = defaultdict(list)
    for (task, setting, method, _), value in latest.items():
        runs[(task, setting, method)].append(value)
    return runs


def _table_lines(runs: dict[tuple[str, str, str], list[tuple[int, float]]]) -> list[str]:
    """The markdown table of :func:`_cells`: one row per task and PPO setting, the paper's row above,
    each cell mean ± std over seeds (the number of seeds in brackets), "–" for a cell with no run."""
    methods = METHODS + sorted({k[2] for k in runs if k[2] not in METHODS})
    lines = ["| task | PPO setting | seeds | PPO | Count | RND | ATTENTION | CAI | VACERL |"
             + "".join(f" {COLUMN.get(m, m.upper())} |" for m in methods[len(METHODS):]),
             "|---|---|---|---|---|---|---|---|---|" + "---|" * (len(methods) - len(METHODS))]
    tasks = sorted({k[0] for k in runs}, key=lambda t: list(PAPER).index(t) if t in PAPER else 99)
    for task in tasks:
        if task in PAPER:
            lines.append(f"| {task} | paper (SB3 PPO) | 3 | " + " | ".join(PAPER[task]) + " |"
                         + " |" * (len(methods) - len(METHODS)))
        for setting in sorted({k[1] for k in runs if k[0] == task}, key=lambda x: int(x.split()[1]), reverse=True):
            cells, seeds = [], set()
            for m in methods:
                vals = [v for _, v in sorted(runs.get((task, setting, m), []))]
                seeds |= {s for s, _ in runs.get((task, setting, m), [])}
                if not vals:
                    cells.append("–")
                    continue
                sd = statistics.stdev(vals) if len(vals) > 1 else 0.0
                cells.append(f"{statistics.mean(vals):.0f} ± {sd:.0f} ({len(vals)})")
            lines.append(f"| {task} | ours, {setting} | {len(seeds)} | " + " | ".join(cells) + " |")
    return lines


def table(args) -> None:
    lines = ["# Table 1 rows: final evaluation return ×100 (50 episodes), mean ± std over seeds", "",
             "Command: `python experiments/table1.py run --row <row> --seeds 0 1 2 3 4` then "
             "`python experiments/table1.py table`.",
             f"Commit: {head_commit()} (the code of each cell: findings.md).", "",
             *_table_lines(_cells(list((REPO / "multirun").glob("table1_*/*/summary.json"))))]
    text = "\n".join(lines) + "\n"
    out = REPO / "experiments" / "results" / "table1.md"
    out.write_text(text)
    log.info("\n%s\nwritten to %s", text, out)


#: the columns of ``current``, in order (``exploration`` labels of ``vacerl_rl.aggregate``); other labels follow
CURRENT_COLUMNS = {"none": "PPO", "none +head": "PPO +head", "count": "Count", "rnd": "RND",
                   "attention": "ATTENTION", "cai": "CAI", "vacerl_paper": "VACERL as written", "vacerl": "VACERL",
                   "vacerl pre-none": "VACERL, pre_tree=none", "vacerl strat-structural": "VACERL, scm_stratify=structural",
                   "vacerl pre-none strat-structural": "VACERL, pre_tree=none, scm_stratify=structural"}
#: the paper's column of each of ``CURRENT_COLUMNS`` (its Table 1 has no PPO +head, and its VACERL is Eq. 5-6)
PAPER_COLUMN = {"none": 0, "count": 1, "rnd": 2, "attention": 3, "cai": 4, "vacerl_paper": 5}
#: sb3_anchor.csv's row names
ANCHOR_ROWS = {"fl4x4": "FL-4x4", "fl8x8": "FL-8x8", "mh1": "MH-1"}


def _task(row: str) -> str:
    """``FL-4x4`` of the row label ``FL-4x4, n_steps 2048`` (``MG-2 Noisy-TV`` keeps its suffix)."""
    return row.split(",")[0]


def _anchor_cells(path: Path, kind: str, reps: int) -> dict[str, object]:
    """``{task: Cell}`` of SB3's own PPO in ``sb3_anchor.csv`` (``kind``: greedy or stochastic)."""
    import numpy as np

    from vacerl_rl.aggregate import _cell

    by_task = defaultdict(list)
    for r in _rows(path):
        if r["library"] == "sb3":
            by_task[ANCHOR_ROWS[r["row"]]].append((int(r["seed"]), float(r[f"{kind}_success"])))
    return {t: _cell(np.array([v for _, v in sorted(vals)])[:, None], reps) for t, vals in by_task.items()}


def current(args) -> None:
    """Writes ``table1_current.md`` and ``.csv`` from run directories: every row and column they hold,
    both evaluations, the paper's row and SB3's PPO (``sb3_anchor.csv``) beside them."""
    from vacerl_rl.aggregate import EVAL_TITLES, EVALS, _poi_label, _tally, cells, collect, improvements, score_title
    from vacerl_rl.stats import MIN_SEEDS

    try:
        all_runs = collect(args.dirs, score=args.score)
    except ValueError as e:
        raise SystemExit(f"--score: {e}") from None
    runs = [r for r in all_runs if r.status == "finished"]
    if not runs:
        raise SystemExit(f"no finished run below {', '.join(map(str, args.dirs))}")
    labels = sorted({r.method for r in runs})
    methods = [m for m in CURRENT_COLUMNS if m in labels] + [m for m in labels if m not in CURRENT_COLUMNS]
    titles = [CURRENT_COLUMNS.get(m, m) for m in methods]
    order = list(PAPER)
    rows = sorted({r.row for r in runs}, key=lambda row: (order.index(_task(row).replace(" Noisy-TV", ""))
                                                         if _task(row).replace(" Noisy-TV", "") in order else 99,
                                                         "Noisy-TV" in row, -int(re.search(r"n_steps (\d+)", row).group(1)), row))
    given = {}
    for item in args.commit_of:
        d, sep, c = item.partition("=")
        if not sep or not c:
            raise SystemExit(f"--commit-of {item!r}: expected DIR=COMMIT")
        given[Path(d).resolve()] = c

    def commit(r) -> str:
        if r.summary.get("commit"):
            return r.summary["commit"]
        return next((c for d, c in given.items() if d == r.path.resolve() or d in r.path.resolve().parents),
                    "unrecorded")

    cmd = ("python experiments/table1.py current " + " ".join(map(str, args.dirs))
           + "".join(f" --commit-of {item}" for item in args.commit_of)
           + ("" if args.score == "final" else f" --score {args.score} --out {args.out}"))
    md = [f"# Table 1 at the current defaults: {score_title(args.score)} ×100, IQM [95% CI] · mean ± std (seeds)", "",
          f"Command: `{cmd}` (generated from the run directories; nothing gathered by hand)",
          f"Commit: {head_commit()} (the generator); the runs' code: {_tally(commit(r) for r in runs)}; their CPU "
          "capability (docs/design.md, \"The outer loop\"): "
          + _tally(r.summary.get("cpu_capability", "unrecorded") for r in runs), "",
          "Finished runs only, each row at its preset `experiment=table1/<row>` and the PPO setting the row names; "
          "50 evaluation episodes per run and evaluation. The interquartile mean with its stratified-bootstrap "
          f"interval ({args.reps} replications, rliable); the best IQM of a row in bold. \"VACERL\" is every default "
          "(docs/design.md), its other columns one setting changed (`pre_tree=none`: no bonus before the first "
          "paying tree, the paper's); \"VACERL as written\" is Eq. 5-6 with the paper's stage (`exploration=vacerl_paper "
          "causal=paper`); \"PPO +head\" is PPO after the same random head phase as the methods with rounds. The "
          "paper's rows are its Table 1 (SB3's PPO, 3 runs, mean ± std; its VACERL under \"VACERL as written\"); "
          "\"SB3's PPO\" is stable-baselines3 itself with the paper's settings, 10 seeds (`sb3_anchor.md`).", ""]
    csv_lines = []
    for kind in EVALS:
        if not any(kind in r.returns for r in runs):
            continue
        stats, pois = cells(runs, args.reps, kind), improvements(runs, args.reps, kind)
        anchor = _anchor_cells(args.sb3, kind, args.reps) if args.sb3.exists() else {}
        md += [f"## {EVAL_TITLES[kind].capitalize()}", "", "| row | " + " | ".join(titles) + " |",
               "|---|" + "---|" * len(titles)]
        shown_paper = set()
        for row in rows:
            task = _task(row)
            if task in PAPER and task not in shown_paper:
                shown_paper.add(task)
                md.append(f"| {task}, the paper | " + " | ".join(
                    PAPER[task][PAPER_COLUMN[m]] if m in PAPER_COLUMN else "" for m in methods) + " |")
                if task in anchor and "none" in methods:
                    md.append(f"| {task}, SB3's PPO (n_steps 2048) | " + " | ".join(
                        anchor[task].label() if m == "none" else "" for m in methods) + " |")
            present = [stats[(row, m)].iqm.point for m in methods if (row, m) in stats]
            best = max(present) if present else None
            out = []
            for m in methods:
                c = stats.get((row, m))
                out.append("–" if c is None else f"**{c.label()}**" if round(100 * c.iqm.point) == round(100 * best)
                           else c.label())
                if c is not None:
                    p = pois.get((row, m))
                    csv_lines.append([kind, row, m, c.n, c.mean, c.std, c.iqm.point, c.iqm.low, c.iqm.high,
                                      *((p.point, p.low, p.high, p.verdict) if p else ("", "", "", ""))])
            md.append(f"| {row} | " + " | ".join(out) + " |")
        others = [m for m in methods if m != "vacerl"]
        if pois:
            md += ["", "Probability of improvement of VACERL over each column [95% CI]: \"better\" where the interval "
                   f"lies above 0.5, \"worse\" below, \"not separated\" otherwise, \"too few seeds\" where a side has fewer "
                   f"than {MIN_SEEDS}.", "",
                   "| row | " + " | ".join(CURRENT_COLUMNS.get(m, m) for m in others) + " |",
                   "|---|" + "---|" * len(others)]
            for row in rows:
                if any((row, m) in pois for m in others):
                    md.append(f"| {row} | " + " | ".join(
                        _poi_label(pois[(row, m)]) if (row, m) in pois else "–" for m in others) + " |")
            md += ["", "Where the interval separates them:", ""]
            for row in rows:
                sides = {v: [CURRENT_COLUMNS.get(m, m) for m in others if (row, m) in pois and pois[(row, m)].verdict == v]
                         for v in ("better", "worse", "too few seeds")}
                if (row, "vacerl") in stats:
                    said = [f"{v} than {', '.join(ms)}" for v, ms in sides.items() if ms and v != "too few seeds"]
                    if sides["too few seeds"]:
                        said.append(f"too few seeds against {', '.join(sides['too few seeds'])}")
                    md.append(f"- {row}: VACERL " + "; ".join(said) if said
                              else f"- {row}: VACERL not separated from any column")
        md.append("")
    md += _unfinished_lines(all_runs, methods)
    missing = [t for t in PAPER if not any(_task(row).startswith(t) for row in rows)]
    if missing:
        md += [f"Rows of the paper's Table 1 with no run here: {', '.join(missing)}.", ""]
    out = args.out
    out.with_suffix(".md").write_text("\n".join(md))
    with out.with_suffix(".csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["eval", "row", "method", "n", "mean", "std", "iqm", "iqm_low", "iqm_high", "poi", "poi_low",
                    "poi_high", "verdict"])
        w.writerows(csv_lines)
    log.info("wrote %s and %s", out.with_suffix(".md"), out.with_suffix(".csv"))


def _unfinished_lines(runs: list, methods: list[str]) -> list[str]:
    """A section of the runs not finished (in flight or interrupted, resumable with ``resume=``): how far
    each got against its budget, its last evaluation both ways and its training successes."""
    todo = sorted((r for r in runs if r.status == "unfinished"),
                  key=lambda r: (r.row, methods.index(r.method) if r.method in methods else 99, r.seed))
    if not todo:
        return []
    lines = ["## Runs not finished (in no cell above)", "",
             "| row | method | seed | frames reached / budget | last evaluation, greedy · sampled (at frames) "
             "| training successes |", "|---|---|---|---|---|---|"]
    for r in todo:
        metrics = _rows(r.path / "metrics.csv")
        last = metrics[-1] if metrics else {}
        budget = r.config.get("frames")
        reached = f"{int(last['frames']):,}" if last else "0"
        evals = [row for row in metrics if row.get("eval_return") not in (None, "")]
        if evals:
            e = evals[-1]
            greedy, sampled = (e.get(f"eval_return_{k}") or e["eval_return"] for k in ("greedy", "stochastic"))
            ev = f"{100 * float(greedy):.0f} · {100 * float(sampled):.0f} ({int(e['frames']):,})"
        else:
            ev = "–"
        successes = last.get("train_success_episodes") or "0"
        lines.append(f"| {r.row} | {CURRENT_COLUMNS.get(r.method, r.method)} | {r.seed} | {reached} / "
                     f"{f'{int(budget):,}' if budget else '–'} | {ev} | {int(float(successes))} |")
    return [*lines, ""]


def cells_table(args) -> None:
    """Prints the table of the given sweeps only (finished runs), each cell with its seeds' values."""
    summaries = [p for sweep in _sweeps(args) for p in sweep.glob("*/summary.json")]
    runs = _cells(summaries)
    print("\n".join(_table_lines(runs)))
    print()
    for (task, setting, method), vals in sorted(runs.items()):
        print(f"- {task}, {setting}, {method}: " + ", ".join(f"seed {s} {v:.0f}" for s, v in sorted(vals)))


def _sweeps(args) -> list[Path]:
    """The sweep directories ``multirun/table1_<row>_<tag>`` of ``--row`` and ``--tags``; each must exist."""
    sweeps = [REPO / "multirun" / f"table1_{args.row}_{tag}" for tag in args.tags]
    for tag, sweep in zip(args.tags, sweeps):
        if not sweep.is_dir():
            raise SystemExit(f"no sweep directory {sweep}; run `table1.py run --row {args.row} --tag {tag}` first")
    return sweeps


def _rows(path: Path) -> list[dict]:
    """The rows of a CSV file with a header; empty when the file is missing."""
    if not path.exists():
        return []
    with path.open() as f:
        return list(csv.DictReader(f))


def _column(path: Path, name: str | None = None) -> list[float]:
    """A column of a run's CSV file: ``name`` of ``metrics.csv`` or ``rounds.csv``, or the value of a
    logger scalar file (``logs/scalars/<key>.csv``: ``step,value`` lines, no header); empty when the
    file is missing."""
    if name is not None:
        return [float(r[name]) for r in _rows(path) if r.get(name) not in (None, "")]
    if not path.exists():
        return []
    with path.open() as f:
        return [float(row[1]) for row in csv.reader(f) if len(row) == 2]


def runs_table(args) -> None:
    lines = ["| method | seed | finished | evaluations | training successes | max intrinsic reward per step "
             "| tree nodes per round | wall s |", "|---|---|---|---|---|---|---|---|"]
    for r in collect(_sweeps(args)):  # label, seed, status and evaluations, as vacerl-aggregate reads them
        finished = r.status == "finished"
        successes = _column(r.path / "metrics.csv", "train_success_episodes")
        bonus = _column(r.path / "logs" / "scalars" / "intrinsic_reward.csv")
        rounds = _rows(r.path / "rounds.csv")
        trees = ", ".join(row["tree_nodes"] for row in rounds if row.get("tree_nodes"))
        if not any(float(row.get("nodes") or 0) for row in rounds):  # a method whose rounds build no graph (CAI)
            trees = "–"
        wall = f"{r.summary['wall_s']:.0f}" if finished else "–"
        lines.append(f"| {r.method} | {r.seed} | {'yes' if finished else 'no'} | "
                     f"{', '.join(f'{v:.2f}' for _, v in r.curve)} | {int(successes[-1]) if successes else 0} | "
                     f"{f'{max(bonus):.2g}' if bonus else '–'} | {trees} | {wall} |")
    print("\n".join(lines))


def main() -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    p = argparse.ArgumentParser()
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("--row", choices=sorted(ROWS), required=True)
    r.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    # choices: a Hydra override written after these flags is read as one of their values, and fails here
    # with the valid names instead of as a malformed override inside the sweep
    r.add_argument("--methods", nargs="+", default=RUN_METHODS[:6], choices=RUN_METHODS)
    r.add_argument("--algos", nargs="+", default=list(ALGOS), choices=list(ALGOS))
    r.add_argument("--jobs", type=int, default=2)
    r.add_argument("--tag", default="", help="sweep into multirun/table1_<row>_<tag> (a variant of a row)")
    r.add_argument("extra", nargs="*", help="further Hydra overrides (before the flags: "
                   "run --row mg2 algo.num_envs=16 --seeds 0)")
    sub.add_parser("table")
    rs = sub.add_parser("runs")
    rs.add_argument("--row", choices=sorted(ROWS), required=True)
    rs.add_argument("--tags", nargs="+", required=True, help="the sweeps multirun/table1_<row>_<tag>")
    cs = sub.add_parser("cells")
    cs.add_argument("--row", choices=sorted(ROWS), required=True)
    cs.add_argument("--tags", nargs="+", required=True, help="the sweeps multirun/table1_<row>_<tag>")
    cu = sub.add_parser("current", help="table1_current.md from run directories (rliable statistics)")
    cu.add_argument("dirs", nargs="+", type=Path, help="sweep or run directories")
    cu.add_argument("--out", type=Path, default=REPO / "experiments" / "results" / "table1_current.md")
    cu.add_argument("--sb3", type=Path, default=REPO / "experiments" / "results" / "sb3_anchor.csv",
                    help="sb3_anchor.py's CSV (SB3's PPO rows)")
    cu.add_argument("--reps", type=int, default=2000, help="bootstrap replications of every interval")
    cu.add_argument("--score", default="final", help="a run's number: final, mean (of its evaluations) or lastN "
                    "(of its last N; vacerl-aggregate --score)")
    cu.add_argument("--commit-of", nargs="+", default=[], metavar="DIR=COMMIT",
                    help="the commit of the runs below DIR whose summary.json records none (made before it did)")
    args = p.parse_args()
    {"run": run, "table": table, "runs": runs_table, "cells": cells_table, "current": current}[args.cmd](args)


if __name__ == "__main__":
    main()
