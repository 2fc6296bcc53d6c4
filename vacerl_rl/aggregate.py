"""``vacerl-aggregate``: the paper-format table and learning curves from run directories.

    vacerl-aggregate multirun/table1_mg2 multirun/table1_mg2_noisytv --out experiments/results/mg2
    vacerl-aggregate multirun/2026-12-15/10-00-00 --expected-seeds 0 1 2

Every directory below the given ones that holds ``.hydra/config.yaml`` is a run. A run is
*finished* when it has ``summary.json`` without ``"interrupted"``, *unfinished* when it has a
checkpoint or metrics but no final summary, and *failed* otherwise. Only finished runs enter the
tables, one per evaluation (greedy, the policy's mode and the scale of the paper's Table 1, then
sampled; a run from before both were logged counts under the one it was configured with): final
evaluation return ×100 per row and method as the interquartile mean with its 95%
stratified-bootstrap interval, ``IQM [low, high]``, beside ``mean ± std (n seeds)``, the best IQM of a
row in bold; then the probability that VACERL improves on each other method, with its interval and
"better", "worse" or "not separated" (:mod:`vacerl_rl.stats`, rliable), per row and over the rows
that every method ran (each row cut to the fewest seeds any method has there). Unfinished and failed
runs are named, and with ``--expected-seeds`` so are the missing ones.

``--score`` picks a run's number: ``final`` (default, the last evaluation, as Table 1 reports),
``mean`` (the mean of every evaluation the run logged: the normalised area under its learning curve)
or ``lastN`` (the mean of its last N evaluations: the final performance with less of one
evaluation's swing, e.g. ``last3``).

Writes ``<out>.md``; ``<out>.csv`` (one line per evaluation, row and method: ``n``, ``mean``, ``std``, ``iqm``,
``iqm_low``, ``iqm_high`` and VACERL's ``poi``, ``poi_low``, ``poi_high`` over that method, as numbers
in [0, 1]); ``<out>_curves.png`` (eval return against frames, mean and min-max band over finished
seeds, one panel per row, each unfinished run dashed up to the frames it reached; a run evaluated
only at its end is a marker) and ``<out>_profiles.png``
(performance profiles over the rows every method ran). ``<out>`` defaults to ``<first dir>_aggregate``
beside the first directory. ``--per-run`` adds a line per run: its final evaluation both ways, the
frames it reached, training successes, discovery rounds, wall minutes and commit.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import re
import statistics
import sys
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf

from vacerl_rl.envs import TASKS
from vacerl_rl.stats import DEFAULT_REPS, MIN_SEEDS, Estimate, improvement, iqm_interval, performance_profiles

__all__ = ["Run", "Cell", "collect", "parse_score", "score_title", "method_label", "idle_switch_fires",
           "tree_heights", "row_label", "cells",
           "improvements", "overall", "table", "write", "main"]

log = logging.getLogger(__name__)

#: the columns of the paper's Table 1, in its order; other labels (VACERL variants) follow
METHOD_ORDER = ["none", "count", "rnd", "attention", "cai", "vacerl"]
#: the method whose probability of improvement over every other column is reported
REFERENCE = "vacerl"
#: the row label of the statistics over rows
ALL_ROWS = "all rows"
#: the evaluations, each a table of its own: the policy's mode (the scale of the paper's Table 1) and sampled
EVALS = ("greedy", "stochastic")
EVAL_TITLES = {"greedy": "greedy evaluation (the policy's mode; the paper's scale)",
               "stochastic": "sampled evaluation (actions drawn from the policy)"}
#: agents that always evaluate without noise
GREEDY_ALGOS = ("hac", "ddpg_her")
#: how each ``--score`` but ``lastN`` reads in a title
SCORE_TITLES = {"final": "final evaluation return", "mean": "mean evaluation return over each run's evaluations"}
TITLES = {"none": "PPO", "count": "Count", "rnd": "RND", "attention": "ATTENTION", "cai": "CAI", "vacerl": "VACERL"}


def method_label(cfg: DictConfig, heights: Sequence[int] | None = None) -> str:
    """The column of a run: its exploration name, with VACERL's reward variant when it is not the
    default bounded one (``vacerl_paper``: Eq. 5-6 as written; ``vacerl×s``, ``1/ep``, ``capc`` otherwise),
    `` pre-none`` / `` pre-count`` / `` pre-count_idle`` where ``exploration.pre_tree`` is not the variant's
    default (``count_idle``; ``none`` for ``vacerl_paper``, and for a run made before the key existed): given
    the run's tree ``heights`` (one a round, :func:`tree_heights`), ``count`` and ``count_idle`` are one
    column where they make the same run (no tree pays nothing after an earlier one paid,
    :func:`idle_switch_fires`; no suffix with ``algo=hac``, which takes no intrinsic reward),
    `` strat-structural`` / `` strat-both`` with
    ``causal.scm_stratify`` set for a method with rounds, `` views`` / `` delta`` where its steps are
    not the task's default (:func:`_steps_label`), and `` +head`` / `` -head`` when
    ``schedule.random_head`` was set (``none +head``: PPO alone with the
    random head phase of the methods with rounds); ``attention no count`` for ATTENTION without its
    count term (the paper's Phase 2 ablation).

    Runs made before the reward keys moved to the exploration group read them from the causal group.
    """
    head = cfg.get("schedule", {}).get("random_head", None)
    reward = _reward_label(cfg)
    pre = (cfg.exploration.get("pre_tree", "none")  # HAC takes no intrinsic reward: pre_tree does not apply
           if str(cfg.exploration.name) == "vacerl" and cfg.get("algo", {}).get("name") != "hac" else None)
    pre_default = "none" if reward == "vacerl_paper" else "count_idle"
    if {pre, pre_default} <= {"count", "count_idle"} and heights is not None and not idle_switch_fires(heights):
        pre = pre_default
    staged = str(cfg.exploration.name) in ("vacerl", "attention")
    strat = cfg.get("causal", {}).get("scm_stratify", "none") if staged else "none"
    steps = _steps_label(cfg) if staged else ""
    return (reward + ("" if pre in (None, pre_default) else f" pre-{pre}") + ("" if strat == "none" else f" strat-{strat}")
            + steps + ("" if head is None else " +head" if head else " -head"))


def _steps_label(cfg: DictConfig) -> str:
    """`` views`` / `` delta`` where a run's steps are not its task's default
    (:attr:`~vacerl_rl.envs.TaskSpec.step_input`; a run that left ``causal.step_input`` unset took it).

    Examples:
        >>> _steps_label(OmegaConf.create({"task": {"id": "MG-2"}, "causal": {"step_input": "observation"}}))
        ' views'
        >>> _steps_label(OmegaConf.create({"task": {"id": "MG-2"}, "causal": {"step_input": None}}))
        ''
    """
    task = TASKS.get(str(cfg.get("task", {}).get("id", "")))
    steps = cfg.get("causal", {}).get("step_input", None)
    if task is None or steps in (None, task.step_input):
        return ""
    return " views" if steps == "observation" else f" {steps}"


def idle_switch_fires(heights: Sequence[int]) -> bool:
    """Whether ``exploration.pre_tree=count`` and ``count_idle`` part in a run whose discovery rounds
    gave trees of these heights: only where a tree pays nothing (height 0) after an earlier one paid.

    Examples:
        >>> idle_switch_fires([0, 2, 3]), idle_switch_fires([1, 0, 2]), idle_switch_fires([])
        (False, True, False)
    """
    paid = False
    for h in heights:
        if h > 0:
            paid = True
        elif paid:
            return True
    return False


def tree_heights(run: Path) -> list[int] | None:
    """The tree height of each discovery round of a run directory (its ``rounds.csv``); None without one."""
    path = Path(run) / "rounds.csv"
    if not path.exists():
        return None
    with open(path) as f:
        return [int(float(r["height"])) for r in csv.DictReader(f) if r.get("height") not in (None, "")]


def _reward_label(cfg: DictConfig) -> str:
    name = str(cfg.exploration.name)
    if name == "attention" and not cfg.exploration.get("count_term", True):
        return "attention no count"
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
    """The row of a run: its task (with Noisy-TV) and its PPO setting, with ``algo.target_kl`` and
    ``algo.normalize_advantage=false`` where set (SB3's defaults otherwise).

    Examples:
        >>> row_label(OmegaConf.create({"task": {"id": "MG-1"}, "algo": {"n_steps": 128, "num_envs": 16,
        ...                                                               "target_kl": 0.05}}))
        'MG-1, n_steps 128 × 16 envs, target_kl 0.05'
    """
    algo = cfg.algo
    setting = f"n_steps {int(algo.n_steps)}" + (f" × {int(algo.num_envs)} envs" if int(algo.num_envs) > 1 else "")
    if algo.get("target_kl") is not None:
        setting += f", target_kl {float(algo.target_kl):g}"
    if algo.get("normalize_advantage", True) is False:
        setting += ", advantages unnormalised"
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
    #: final eval return by evaluation (``greedy``, ``stochastic``), those the run has
    returns: dict[str, float] = field(default_factory=dict)
    #: its ``.hydra/config.yaml``
    config: DictConfig | None = None


def parse_score(score: str) -> int | None:
    """How many final evaluations a ``--score`` averages: ``final`` 1, ``lastN`` N, ``mean`` ``None``
    (all of them); anything else is refused with one line naming the valid values.

    Examples:
        >>> parse_score("final"), parse_score("last3"), parse_score("mean")
        (1, 3, None)
    """
    if score == "final":
        return 1
    if score == "mean":
        return None
    m = re.fullmatch(r"last([1-9][0-9]*)", score)
    if m is None:
        raise ValueError(f"score {score!r}: expected final, mean or lastN with N >= 1 (e.g. last3)")
    return int(m.group(1))


def score_title(score: str) -> str:
    """The score's name in a table's title (``final evaluation return``, ...)."""
    n = parse_score(score)
    return SCORE_TITLES.get(score) or f"mean evaluation return over each run's last {n} evaluations"


def _evaluations(rows: list[dict], greedy_cfg: bool) -> dict[str, list[float]]:
    """Every evaluation a run logged, by kind (a run from before both were logged: the configured one)."""
    out: dict[str, list[float]] = {}
    for r in rows:
        if r.get("eval_return") in (None, ""):
            continue
        both = {k: r.get(f"eval_return_{k}") for k in EVALS}
        if any(v not in (None, "") for v in both.values()):
            for k, v in both.items():
                if v not in (None, ""):
                    out.setdefault(k, []).append(float(v))
        else:
            out.setdefault("greedy" if greedy_cfg else "stochastic", []).append(float(r["eval_return"]))
    return out


def _read_run(path: Path, score: str = "final") -> Run:
    cfg = OmegaConf.load(path / ".hydra" / "config.yaml")
    metrics = path / "metrics.csv"
    rows = []
    if metrics.exists():
        with open(metrics) as f:
            rows = list(csv.DictReader(f))
    curve = [(int(r["frames"]), float(r["eval_return"])) for r in rows if r.get("eval_return") not in (None, "")]
    summary = path / "summary.json"
    s = json.loads(summary.read_text()) if summary.exists() else {}
    if s and not s.get("interrupted"):
        status, value = "finished", float(s["eval_return"])
    elif s or curve or (path / "checkpoint.pt").exists():
        status, value = "unfinished", None
    else:
        status, value = "failed", None
    returns = {}
    greedy = bool(cfg.get("eval", {}).get("deterministic", False)) or cfg.get("algo", {}).get("name") in GREEDY_ALGOS
    if status == "finished":
        returns = {k: float(s[f"eval_return_{k}"]) for k in EVALS if f"eval_return_{k}" in s}
        if not returns:  # a run from before both were logged: the configured one
            returns = {"greedy" if greedy else "stochastic": value}
        last = parse_score(score)
        if last != 1:  # the summary's final evaluation is also the last line of metrics.csv
            evals = _evaluations(rows, greedy)
            returns = {k: float(np.mean(evals[k][-last:] if last else evals[k])) if evals.get(k) else v
                       for k, v in returns.items()}
    return Run(path, row_label(cfg), method_label(cfg, tree_heights(path)), int(cfg.seed), status, value, curve, s, returns, cfg)


_ABSENT = object()


def collect(dirs: list[Path], split: tuple[str, ...] = (), score: str = "final") -> list[Run]:
    """Every run below ``dirs`` (a directory with ``.hydra/config.yaml``, resumes' records excluded).

    ``split``: config keys (``causal.M``) whose values name the column too (``vacerl M=70``), for a sweep
    over a setting the method label does not show. ``score``: each finished run's number
    (:func:`parse_score`: ``final``, ``mean`` or ``lastN``).
    """
    parse_score(score)
    runs, seen = [], {}
    for d in dirs:
        if not Path(d).is_dir():
            raise FileNotFoundError(f"{d}: no such directory")
        for cfg in sorted(Path(d).rglob(".hydra/config.yaml")):
            if cfg.parent.parent.name == ".hydra":  # .hydra/resume/config.yaml of a resumed run
                continue
            run = _read_run(cfg.parent.parent, score)
            if split:
                values = {key: OmegaConf.select(run.config, key, default=_ABSENT) for key in split}
                for key, v in values.items():
                    seen.setdefault(key, False)
                    seen[key] |= v is not _ABSENT
                run.method += "".join(f" {key.rsplit('.', 1)[-1]}={v}" for key, v in values.items()
                                      if v is not _ABSENT)
            runs.append(run)
    missing = [key for key, found in seen.items() if not found]
    if runs and missing:
        raise ValueError(f"split key {missing[0]!r}: no run's .hydra/config.yaml has it; give a dotted key "
                         "of the config, e.g. causal.M")
    return runs


def _methods(runs: list[Run]) -> list[str]:
    seen = {r.method for r in runs}
    return [m for m in METHOD_ORDER if m in seen] + sorted(seen - set(METHOD_ORDER), key=_natural)


def _natural(label: str) -> list:
    """Sort key that orders the numbers in a label by value (``M=20`` before ``M=100``)."""
    return [(0, float(t), "") if t.replace(".", "", 1).isdigit() else (1, 0.0, t)
            for t in re.split(r"(\d+(?:\.\d+)?)", label) if t]


def _scores(runs: list[Run], row: str, method: str, kind: str) -> list[float]:
    """Final ``kind`` eval returns of the finished seeds of one cell, in seed order."""
    done = sorted((r.seed, r.returns[kind]) for r in runs if r.row == row and r.method == method and kind in r.returns)
    return [v for _, v in done]


@dataclass(frozen=True)
class Cell:
    """The statistics of one row and method over its finished seeds (returns in [0, 1])."""

    n: int
    mean: float
    std: float
    iqm: Estimate

    def label(self) -> str:
        """``IQM [low, high] · mean ± std (n)``, ×100."""
        i = self.iqm
        return f"{100 * i.point:.0f} [{100 * i.low:.0f}, {100 * i.high:.0f}] · {100 * self.mean:.0f} ± {100 * self.std:.0f} ({self.n})"


def _cell(values: np.ndarray, reps: int) -> Cell:
    flat = values.reshape(-1)
    return Cell(int(values.shape[0]), float(flat.mean()), float(flat.std(ddof=1)) if flat.size > 1 else 0.0,
                iqm_interval(values, reps=reps))


def cells(runs: list[Run], reps: int = DEFAULT_REPS, kind: str = "greedy") -> dict[tuple[str, str], Cell]:
    """``{(row, method): Cell}`` of the ``kind`` evaluation for every cell with a finished seed."""
    out = {}
    for row in sorted({r.row for r in runs}):
        for m in _methods(runs):
            vals = _scores(runs, row, m, kind)
            if vals:
                out[(row, m)] = _cell(np.array(vals)[:, None], reps)
    return out


def improvements(runs: list[Run], reps: int = DEFAULT_REPS, kind: str = "greedy") -> dict[tuple[str, str], Estimate]:
    """``{(row, method): P(VACERL > method)}`` of the ``kind`` evaluation on every row where both
    have finished seeds."""
    out = {}
    for row in sorted({r.row for r in runs}):
        ref = _scores(runs, row, REFERENCE, kind)
        for m in _methods(runs):
            other = _scores(runs, row, m, kind)
            if m != REFERENCE and ref and other:
                out[(row, m)] = improvement(np.array(ref)[:, None], np.array(other)[:, None], reps=reps)
    return out


def overall(runs: list[Run], kind: str = "greedy") -> tuple[list[str], dict[str, np.ndarray]]:
    """``(rows, {method: [seeds, rows] scores})`` over the rows where every method has a finished
    seed, each row cut to its fewest seeds (the first by seed number), so that the arrays are the
    rectangles rliable's stratified bootstrap needs; ``([], {})`` when no row has every method."""
    methods = _methods(runs)
    rows = [row for row in sorted({r.row for r in runs}) if all(_scores(runs, row, m, kind) for m in methods)]
    if not rows:
        return [], {}
    k = min(len(_scores(runs, row, m, kind)) for m in methods for row in rows)
    return rows, {m: np.array([_scores(runs, row, m, kind)[:k] for row in rows]).T for m in methods}


def table(runs: list[Run], reps: int = DEFAULT_REPS, kind: str = "greedy") -> tuple[list[str], list[tuple[str, list[str]]]]:
    """``(columns, rows)`` of the ``kind`` evaluation: each row's cells as :meth:`Cell.label`, the
    best IQM in bold; ``–`` where no seed finished."""
    return _table(runs, cells(runs, reps, kind))


def _table(runs: list[Run], stats: dict[tuple[str, str], Cell]) -> tuple[list[str], list[tuple[str, list[str]]]]:
    """:func:`table` from the cells already computed."""
    methods = _methods(runs)
    rows = []
    for row in sorted({r.row for r in runs}):
        best = max((c.iqm.point for (r, _), c in stats.items() if r == row), default=None)
        out = []
        for m in methods:
            c = stats.get((row, m))
            if c is None:
                out.append("–")
            else:
                out.append(f"**{c.label()}**" if round(100 * c.iqm.point) == round(100 * best) else c.label())
        rows.append((row, out))
    return methods, rows


def _poi_label(e: Estimate) -> str:
    return f"{e.point:.2f} [{e.low:.2f}, {e.high:.2f}] {e.verdict}"


def _problems(runs: list[Run], expected_seeds: list[int] | None) -> list[str]:
    out = [f"- {r.status}: {r.row}, {r.method}, seed {r.seed} ({r.path})" for r in runs if r.status != "finished"]
    if expected_seeds:
        for row in sorted({r.row for r in runs}):
            for m in _methods(runs):
                have = {r.seed for r in runs if r.row == row and r.method == m}
                out += [f"- missing: {row}, {m}, seed {s}" for s in expected_seeds if s not in have]
    return out


def _curve(r: Run) -> list[tuple[int, float]]:
    """A run's evaluations; a run evaluated only at its end (``eval.every=0``) is its summary's point."""
    if r.curve:
        return r.curve
    return [(int(r.summary.get("frames", 0)), float(r.eval_return))] if r.status == "finished" else []


def _curves(runs: list[Run], path: Path) -> None:
    import matplotlib.pyplot as plt

    fig = _curves_figure(runs)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _curves_figure(runs: list[Run]):
    """The curves figure: a panel per row, a mean and min-max band per method, dashed unfinished runs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = sorted({r.row for r in runs})
    fig, axes = plt.subplots(1, len(rows), figsize=(5 * len(rows), 3.5), squeeze=False)
    for ax, row in zip(axes[0], rows):
        for m in _methods(runs):
            curves = [_curve(r) for r in runs if r.row == row and r.method == m and r.status == "finished"]
            curves = [c for c in curves if c]
            color = None
            if curves:
                frames = sorted({f for c in curves for f, _ in c})
                at = [[dict(c).get(f) for c in curves] for f in frames]
                pts = [(f, [v for v in vs if v is not None]) for f, vs in zip(frames, at)]
                xs = [f for f, vs in pts if vs]
                mean = [statistics.mean(vs) for _, vs in pts if vs]
                (line,) = ax.plot(xs, mean, marker="o" if len(xs) == 1 else None,
                                  label=f"{TITLES.get(m, m)} ({len(curves)})")
                ax.fill_between(xs, [min(vs) for _, vs in pts if vs], [max(vs) for _, vs in pts if vs], alpha=0.2)
                color = line.get_color()
            # runs still going (a long row across stops): each its own dashed curve, up to the frames it reached
            going = [r.curve for r in runs if r.row == row and r.method == m and r.status == "unfinished" and r.curve]
            for i, c in enumerate(going):
                (line,) = ax.plot([f for f, _ in c], [v for _, v in c], ls="--", lw=1, color=color,
                                  marker="o" if len(c) == 1 else None,
                                  label=f"{TITLES.get(m, m)}, not finished ({len(going)})" if i == 0 else None)
                color = line.get_color()
        ax.set_title(row)
        ax.set_xlabel("frames")
        ax.set_ylabel("eval return")
        ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def _section(runs: list[Run], kind: str, reps: int,
             score: str = "final") -> tuple[list[str], list[list], dict[str, np.ndarray], list[str]]:
    """The Markdown of one evaluation's tables, its CSV lines and its scores over rows."""
    stats, pois = cells(runs, reps, kind), improvements(runs, reps, kind)
    methods, rows = _table(runs, stats)
    over_rows, over = overall(runs, kind)
    if len(over_rows) > 1:
        for m, a in over.items():
            stats[(ALL_ROWS, m)] = _cell(a, reps)
            if m != REFERENCE and REFERENCE in over:
                pois[(ALL_ROWS, m)] = improvement(over[REFERENCE], a, reps=reps)
    header = ["row", *[TITLES.get(m, m) for m in methods]]
    md = [f"## {score_title(score).capitalize()} ×100, {EVAL_TITLES[kind]}", "",
          "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    md += [f"| {row} | " + " | ".join(cells_) + " |" for row, cells_ in rows]
    if len(over_rows) > 1:
        k = next(iter(over.values())).shape[0]
        md += [f"| {ALL_ROWS} ({len(over_rows)} rows × {k} seeds) | "
               + " | ".join(stats[(ALL_ROWS, m)].label() for m in methods) + " |"]
    others = [m for m in methods if m != REFERENCE]
    if pois:
        md += ["", f"Probability of improvement of {TITLES[REFERENCE]} over each method [95% CI]:", "",
               "| row | " + " | ".join(TITLES.get(m, m) for m in others) + " |", "|" + "---|" * (len(others) + 1)]
        for row in sorted({r for r, _ in pois}, key=lambda r: (r == ALL_ROWS, r)):
            md += [f"| {row} | " + " | ".join(_poi_label(pois[(row, m)]) if (row, m) in pois else "–"
                                             for m in others) + " |"]
    lines = []
    for (row, m), c in stats.items():
        p = pois.get((row, m))
        lines.append([kind, row, m, c.n, c.mean, c.std, c.iqm.point, c.iqm.low, c.iqm.high,
                      *((p.point, p.low, p.high) if p else ("", "", ""))])
    return md + [""], lines, over, over_rows


def _tally(values) -> str:
    """``"a (3 runs), b (1 runs)"``: each distinct value with how many runs gave it, sorted."""
    return ", ".join(f"{k} ({n} runs)" for k, n in sorted(Counter(map(str, values)).items()))


def _code_line(runs: list[Run]) -> str:
    """The commits and CPU capabilities the finished runs name in ``summary.json`` (with their counts)."""
    done = [r for r in runs if r.status == "finished"]
    if not done:
        return ""
    commits = _tally(r.summary.get("commit", "unrecorded") for r in done)
    cpus = _tally(r.summary.get("cpu_capability", "unrecorded") for r in done)
    return f"Commit: the runs' code {commits}; their CPU capability {cpus}"


def _run_lines(runs: list[Run]) -> list[str]:
    """A section with a line per run: its final evaluation both ways, frames, training successes, discovery
    rounds, wall minutes and commit (an unfinished run: its last logged values)."""
    lines = ["## Each run", "", "| row | method | seed | status | frames | final greedy · sampled ×100 "
             "| training successes | rounds | wall min | commit |", "|---|---|---|---|---|---|---|---|---|---|"]
    order = _methods(runs)
    for r in sorted(runs, key=lambda r: (r.row, order.index(r.method), r.seed)):
        last = {}
        if (r.path / "metrics.csv").exists():
            with open(r.path / "metrics.csv") as f:
                rows = list(csv.DictReader(f))
            last = rows[-1] if rows else {}
        s = r.summary if r.status == "finished" else {}
        frames = s.get("frames") or last.get("frames")
        # the final evaluation whatever --score averages: the summary's (a run from before both were logged:
        # its configured one), an unfinished run's last logged one
        final = ({k: s[f"eval_return_{k}"] for k in EVALS if f"eval_return_{k}" in s} or
                 dict(r.returns) if s else
                 {k: float(last[f"eval_return_{k}"]) for k in EVALS if last.get(f"eval_return_{k}") not in (None, "")})
        ev = " · ".join(f"{100 * float(final[k]):.0f}" if k in final else "–" for k in EVALS)
        successes = last.get("train_success_episodes")
        wall = s.get("wall_s")
        lines.append(f"| {r.row} | {TITLES.get(r.method, r.method)} | {r.seed} | {r.status} | "
                     f"{f'{int(float(frames)):,}' if frames else '–'} | {ev} | "
                     f"{int(float(successes)) if successes not in (None, '') else '–'} | {s.get('rounds', '–')} | "
                     f"{f'{wall / 60:.0f}' if wall else '–'} | {s.get('commit', '–')} |")
    return [*lines, ""]


def write(runs: list[Run], out: Path, expected_seeds: list[int] | None = None, command: str = "",
          reps: int = DEFAULT_REPS, score: str = "final", per_run: bool = False) -> list[str]:
    """Writes ``out.md``, ``out.csv``, ``out_curves.png`` and ``out_profiles.png``; returns the
    problems it names. ``score``: the one :func:`collect` read the runs with (it names the tables);
    ``per_run``: a section with a line per run as well."""
    if not runs:
        raise ValueError("no run directory (with .hydra/config.yaml) below the given directories")
    problems = _problems(runs, expected_seeds)
    out.parent.mkdir(parents=True, exist_ok=True)
    md = [f"# {score_title(score).capitalize()} ×100: IQM [95% CI] · mean ± std (n seeds)", "",
          f"Command: `{command}`" if command else "", _code_line(runs), "",
          f"Finished seeds only; the interquartile mean with its stratified-bootstrap interval ({reps} replications, "
          "rliable), the best IQM of a row in bold. A probability of improvement is \"better\" where its "
          "interval lies above 0.5, \"worse\" where below, \"not separated\" otherwise, \"too few seeds\" where a side has "
          f"fewer than {MIN_SEEDS}. Over rows: the rows "
          "every method ran, each cut to the fewest seeds there.", ""]
    lines, profiles = [], None
    for kind in EVALS:
        if any(kind in r.returns for r in runs):
            sec, sec_lines, over, over_rows = _section(runs, kind, reps, score)
            md += sec
            lines += sec_lines
            if over and profiles is None:
                profiles = (kind, over, over_rows)
    if per_run:
        md += _run_lines(runs)
    if problems:
        md += ["Not in the table:", *problems]
    (out.parent / f"{out.name}.md").write_text("\n".join(md) + "\n")
    with open(out.parent / f"{out.name}.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["eval", "row", "method", "n", "mean", "std", "iqm", "iqm_low", "iqm_high", "poi", "poi_low",
                    "poi_high"])
        w.writerows(lines)
    _curves(runs, out.parent / f"{out.name}_curves.png")
    if profiles is not None:
        kind, over, over_rows = profiles
        title = (", ".join(over_rows) if len(over_rows) <= 3 else f"{len(over_rows)} rows") + f" ({kind})"
        performance_profiles({TITLES.get(m, m): a for m, a in over.items()}, out.parent / f"{out.name}_profiles.png",
                             title=title, reps=reps)
    return problems


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="vacerl-aggregate", description=__doc__.splitlines()[0])
    p.add_argument("dirs", nargs="+", type=Path, help="multirun (or run) directories")
    p.add_argument("--out", type=Path, default=None,
                   help="output path without extension (default: <first dir>_aggregate beside it)")
    p.add_argument("--expected-seeds", type=int, nargs="*", default=None, help="name the seeds that are missing")
    p.add_argument("--reps", type=int, default=DEFAULT_REPS, help="bootstrap replications of every interval")
    p.add_argument("--split", nargs="+", default=[], metavar="KEY",
                   help="config keys whose values name the column too (causal.M: a column per M of a sweep)")
    p.add_argument("--score", default="final",
                   help="a run's number: final (its last evaluation), mean (of all its evaluations) or lastN "
                        "(of its last N, e.g. last3)")
    p.add_argument("--per-run", action="store_true",
                   help="a section with a line per run (final evaluation both ways, frames, training successes, "
                        "rounds, wall minutes, commit)")
    args = p.parse_args(argv)
    if args.reps < 1:
        p.error(f"--reps must be >= 1, got {args.reps}")
    try:
        parse_score(args.score)
    except ValueError as e:
        p.error(str(e))
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    out = args.out if args.out is not None else args.dirs[0].parent / f"{args.dirs[0].resolve().name}_aggregate"
    try:
        runs = collect(args.dirs, tuple(args.split), args.score)
    except ValueError as e:
        p.error(str(e))
    command = ("vacerl-aggregate " + " ".join(map(str, args.dirs)) + "".join(f" --split {k}" for k in args.split)
               + ("" if args.score == "final" else f" --score {args.score}") + (" --per-run" if args.per_run else ""))
    problems = write(runs, out, args.expected_seeds, command, args.reps, args.score, args.per_run)
    for line in problems:
        log.warning("%s", line)
    for d in args.dirs:
        here = Path(d).resolve()  # a sweep directory, or a run directory itself
        below = [r for r in runs if here == r.path.resolve() or here in r.path.resolve().parents]
        log.info("%s: %d runs (%d finished)", d, len(below), sum(r.status == "finished" for r in below))
    log.info("wrote %s.md, .csv, _curves.png, _profiles.png", out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
