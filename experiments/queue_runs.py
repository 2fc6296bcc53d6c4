"""Long runs in the background, a few at a time: each line of a spec file is one ``vacerl-train`` run,
started in order while fewer than ``--jobs`` of the queue's runs train, continued from its checkpoint
when its directory holds one, and kept (``keep_runs.py``) once it has finished.

    python experiments/queue_runs.py runs.spec --root /tmp/long --jobs 2 --keep
    # runs.spec: one run a line, "name | Hydra overrides [| checkout]", '#' starts a comment
    mg2_vacerl_s1 | experiment=table1/mg2 algo.num_envs=16 algo.n_steps=128 exploration=vacerl seed=1
    mg2_none_s1   | experiment=table1/mg2 algo.num_envs=16 algo.n_steps=128 exploration=none seed=1
    mg1_count_s0  | experiment=table1/mg1 exploration=count seed=0 | /tmp/wt_2715c2b

A run trains in ``<root>/<name>`` (``hydra.run.dir``), its output in ``<root>/<name>.log``; the optional
third field runs it from another checkout of this repository (code of another commit, with this
checkout's environment). Starting the queue again after an interruption continues every run where its
checkpoint left it (``resume=<run dir>``), skips the finished ones, and counts and awaits those another
process trains (its pid in ``<run dir>/queue.pid``); a run that fails is reported and not retried in the same queue. SIGINT or
SIGTERM to the queue reaches its runs, which checkpoint after the batch in flight before they stop.
"""

from __future__ import annotations

import argparse
import logging
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import keep_runs  # noqa: E402

log = logging.getLogger("queue_runs")

REPO = Path(__file__).resolve().parent.parent


@dataclass(frozen=True)
class Line:
    """One run of a spec file."""

    name: str
    overrides: tuple[str, ...]
    checkout: Path


def parse_spec(text: str, default_checkout: Path = REPO) -> list[Line]:
    """The runs of a spec file's text, in order.

    Raises:
        ValueError: a line without a name or overrides, a name that is not a plain directory name, a
            name twice, or a checkout that is not a directory; the message names the line.

    Examples:
        >>> [(r.name, r.overrides) for r in parse_spec("a | seed=0 frames=512  # comment\\n\\n# b | seed=1\\n")]
        [('a', ('seed=0', 'frames=512'))]
    """
    lines, seen = [], set()
    for number, raw in enumerate(text.splitlines(), 1):
        body = raw.split("#", 1)[0].strip()
        if not body:
            continue
        fields = [f.strip() for f in body.split("|")]
        if len(fields) not in (2, 3) or not fields[0] or not fields[1]:
            raise ValueError(f"spec line {number} {raw.strip()!r}: expected 'name | overrides [| checkout]'")
        name = fields[0]
        if "/" in name or name.startswith(".") or " " in name:
            raise ValueError(f"spec line {number}: name {name!r} is not a plain directory name")
        if name in seen:
            raise ValueError(f"spec line {number}: name {name!r} appears twice")
        seen.add(name)
        checkout = Path(fields[2]) if len(fields) == 3 and fields[2] else default_checkout
        if not (checkout / "vacerl_rl").is_dir():
            raise ValueError(f"spec line {number}: checkout {str(checkout)!r} holds no vacerl_rl/ package")
        lines.append(Line(name, tuple(fields[1].split()), checkout))
    return lines


def state(run_dir: Path) -> str:
    """``finished`` (a summary, not an interrupted one), ``running`` (a live ``queue.pid``),
    ``resumable`` (a checkpoint) or ``new``."""
    if keep_runs.finished(run_dir):
        return "finished"
    pid_file = run_dir / "queue.pid"
    if pid_file.exists():
        try:
            os.kill(int(pid_file.read_text()), 0)
            return "running"
        except (ValueError, ProcessLookupError, PermissionError):
            pass
    return "resumable" if (run_dir / "checkpoint.pt").exists() else "new"


def command(line: Line, run_dir: Path, python: str) -> list[str]:
    """The ``vacerl_rl.train`` command of a line: a resume where the run has a checkpoint."""
    if state(run_dir) == "resumable":
        return [python, "-m", "vacerl_rl.train", f"resume={run_dir}"]
    return [python, "-m", "vacerl_rl.train", *line.overrides, f"hydra.run.dir={run_dir}", "logger.progress=false"]


def run_queue(lines: list[Line], root: Path, jobs: int, python: str = sys.executable, keep: Path | None = None,
              poll_s: float = 5.0) -> dict[str, str]:
    """Runs the lines, at most ``jobs`` at once (those another process trains, by its ``queue.pid``,
    counted and awaited); returns each name's outcome (``finished``, ``failed`` or ``stopped``)."""
    root.mkdir(parents=True, exist_ok=True)
    children: dict[str, subprocess.Popen] = {}
    outcome: dict[str, str] = {}
    stopping, announced = [], set()

    def forward(signum, frame):
        log.warning("signal %d: stopping the queue's %d runs (each checkpoints first)", signum, len(children))
        stopping.append(signum)
        for p in children.values():
            p.send_signal(signal.SIGTERM)

    old = {s: signal.signal(s, forward) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        while True:
            for name, p in list(children.items()):
                if p.poll() is None:
                    continue
                del children[name]
                (root / name / "queue.pid").unlink(missing_ok=True)
                s = state(root / name)
                done = s == "finished"
                # stopped: by the queue's signal, or by the run's own stop_after_frames (a clean exit, a checkpoint)
                outcome[name] = ("finished" if done else "stopped" if stopping or (p.returncode == 0 and s == "resumable")
                                 else "failed")
                log.log(logging.ERROR if outcome[name] == "failed" else logging.INFO, "%s: %s (exit %d; %s.log)",
                        name, outcome[name], p.returncode, root / name)
                if done and keep is not None:
                    _keep(root / name, keep)
            if stopping:
                if not children:
                    return outcome
                time.sleep(poll_s)
                continue
            pending, elsewhere = [], []
            for line in lines:
                if line.name in outcome or line.name in children:
                    continue
                s = state(root / line.name)
                if s == "finished":
                    outcome[line.name] = "finished"
                    if keep is not None and line.name in announced:  # finished under another process
                        _keep(root / line.name, keep)
                elif s == "running":  # another process trains it: it counts against --jobs, and is awaited
                    if line.name not in announced:
                        announced.add(line.name)
                        log.info("%s: trained by another process (%s)", line.name, root / line.name / "queue.pid")
                    elsewhere.append(line)
                else:
                    pending.append(line)
            for line in pending[: max(0, jobs - len(children) - len(elsewhere))]:
                run_dir = root / line.name
                cmd = command(line, run_dir, python)
                env = {**os.environ, "PYTHONPATH": os.pathsep.join(
                    [str(line.checkout), *filter(None, [os.environ.get("PYTHONPATH")])])}
                with open(root / f"{line.name}.log", "a") as out:
                    p = subprocess.Popen(cmd, cwd=line.checkout, env=env, stdout=out, stderr=subprocess.STDOUT)
                run_dir.mkdir(parents=True, exist_ok=True)
                (run_dir / "queue.pid").write_text(str(p.pid))
                children[line.name] = p
                log.info("%s: %s (%s)", line.name, "resumed" if cmd[-1].startswith("resume=") else "started",
                         " ".join(cmd[3:]))
            if not children and not elsewhere:
                return outcome
            time.sleep(poll_s)
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def _keep(run_dir: Path, to: Path) -> None:
    try:
        log.info("kept %s", keep_runs.keep(run_dir, to))
    except ValueError as e:
        log.error("not kept: %s", e)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("spec", type=Path, help="the spec file: 'name | overrides [| checkout]' a line")
    p.add_argument("--root", type=Path, required=True, help="where the run directories go")
    p.add_argument("--jobs", type=int, default=2, help="runs at once (default 2: one a core on two cores)")
    p.add_argument("--keep", nargs="?", type=Path, const=REPO / "experiments" / "results" / "records", default=None,
                   help="keep each finished run's record (default experiments/results/records/)")
    p.add_argument("--poll", type=float, default=30.0, help="seconds between looks at the runs")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S")
    if args.jobs < 1:
        print(f"queue_runs: --jobs {args.jobs}: expected an integer >= 1", file=sys.stderr)
        return 2
    try:
        lines = parse_spec(args.spec.read_text())
    except (OSError, ValueError) as e:
        print(f"queue_runs: {args.spec}: {e}", file=sys.stderr)
        return 2
    outcome = run_queue(lines, args.root, args.jobs, keep=args.keep, poll_s=args.poll)
    failed = sorted(n for n, o in outcome.items() if o == "failed")
    log.info("queue done: %s", ", ".join(f"{o} {sum(v == o for v in outcome.values())}"
                                         for o in ("finished", "failed", "stopped")))
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
