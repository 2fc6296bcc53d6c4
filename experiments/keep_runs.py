"""Keeps the record of finished runs under ``experiments/results/records/``: what a table needs, without
the checkpoints, logs and graphs.

    python experiments/keep_runs.py /tmp/long/mg2_vacerl_s1 /tmp/long/mg2_none_s1
    vacerl-aggregate experiments/results/records/mg2_*           # a table from the kept records
    python experiments/table1.py current experiments/results/records

A run directory is scratch (``outputs/``, ``multirun/`` or a folder outside the checkout) and may not
outlive the machine; a table regenerated later reads these records instead. Each record is the run's
``.hydra/config.yaml`` and ``overrides.yaml``, ``summary.json`` (its commit and CPU capability),
``metrics.csv`` (every evaluation both ways, training successes, frames/s) and ``rounds.csv`` (the
discovery rounds, where the method has them): a few kilobytes a run, read by ``vacerl-aggregate`` as
a run directory. An unfinished run is refused unless ``--unfinished`` keeps its progress too (a
record it replaces once it has finished); a name already kept is replaced only by the same run's
newer state (``--force`` for another run under that name).
"""

from __future__ import annotations

import argparse
import json
import logging
import shutil
import sys
from pathlib import Path

log = logging.getLogger("keep_runs")

REPO = Path(__file__).resolve().parent.parent
KEPT = REPO / "experiments" / "results" / "records"
#: the files of a record, relative to the run directory (the first two are required)
FILES = [".hydra/config.yaml", "metrics.csv", "summary.json", ".hydra/overrides.yaml", "rounds.csv"]


def finished(run: Path) -> bool:
    """Whether ``run`` has a summary that is not an interrupted run's."""
    s = run / "summary.json"
    return s.exists() and not json.loads(s.read_text()).get("interrupted")


def _same_run(a: Path, b: Path) -> bool:
    """Whether two records hold the same run: the same composed config (seed, task, method and all)."""
    return (a / ".hydra" / "config.yaml").read_text() == (b / ".hydra" / "config.yaml").read_text()


def check(run: Path, unfinished: bool = False) -> None:
    """Raises ``ValueError`` (one line) unless ``run`` is a run directory, finished unless ``unfinished``."""
    if not (run / ".hydra" / "config.yaml").is_file() or not (run / "metrics.csv").is_file():
        raise ValueError(f"{run}: not a run directory (expected .hydra/config.yaml and metrics.csv)")
    if not unfinished and not finished(run):
        raise ValueError(f"{run}: not finished (no summary.json, or an interrupted one); "
                         "--unfinished keeps its progress")


def keep(run: Path, to: Path = KEPT, unfinished: bool = False, force: bool = False) -> Path:
    """Copies ``run``'s record into ``to/<run's name>/`` and returns that directory.

    Raises:
        ValueError: ``run`` is not a run directory, is unfinished without ``unfinished``, or its name
            is kept for another run without ``force``; nothing is written then.
    """
    check(run, unfinished)
    dest = to / run.name
    if dest.exists() and not force and not _same_run(run, dest):
        raise ValueError(f"{dest}: kept for another run (a different config); --force replaces it")
    tmp = to / f".{run.name}.part"
    shutil.rmtree(tmp, ignore_errors=True)
    for name in FILES:
        if (run / name).is_file():
            (tmp / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(run / name, tmp / name)
    shutil.rmtree(dest, ignore_errors=True)
    tmp.rename(dest)
    return dest


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", type=Path, help="run directories")
    p.add_argument("--to", type=Path, default=KEPT, help=f"where the records go (default {KEPT.relative_to(REPO)})")
    p.add_argument("--unfinished", action="store_true", help="keep a run in flight or interrupted too")
    p.add_argument("--force", action="store_true", help="replace a record of another run under the same name")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    try:  # every run checked before any is written
        for run in args.runs:
            check(run, args.unfinished)
        args.to.mkdir(parents=True, exist_ok=True)
        for run in args.runs:
            log.info("kept %s", keep(run, args.to, args.unfinished, args.force))
    except ValueError as e:
        print(f"keep_runs: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
