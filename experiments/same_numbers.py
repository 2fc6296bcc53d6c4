"""Short runs of every exploration method and every agent, recorded so two commits can be compared
number for number (a refactor must not move them).

    python experiments/same_numbers.py capture OUT_DIR [CASE ...]     # runs the cases, writes OUT_DIR/numbers.json
    python experiments/same_numbers.py compare A.json B.json          # SAME, or what differs, per case

``capture`` records, per case, ``summary.json`` (without wall time and fps), ``metrics.csv`` and
``rounds.csv`` (without timings) and every scalar the loggers wrote (losses, intrinsic rewards, round
sizes; without fps). Run it in a checkout of each commit (``PYTHONPATH=<checkout>``) and compare.
Columns and scalars that only the newer commit writes are reported, not counted as differences.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
from pathlib import Path

from hydra import compose, initialize_config_dir

from vacerl_rl.train import CONF_DIR, run

log = logging.getLogger("same_numbers")

_TINY = ["causal.T=2", "causal.F_s=40", "causal.Q_s=40", "causal.tf_epochs=3"]
_PPO = ["task=FL-4x4", "algo=ppo_small", "algo.n_epochs=2", "frames=2048", "schedule.head_frames=512",
        "schedule.rebuild_every=512", "eval.episodes=10", "eval.every=512", "logger.progress=false", *_TINY]
_HAC = ["task=FetchReach", "algo=hac", "algo.updates=2", "algo.batch_size=64", "frames=600", "eval.episodes=2",
        "eval.every=300", "logger.progress=false"]
#: case -> overrides: every method on FL-4x4, a vectorised env, MG-1, MG-2, HAC, VACERL-HAC and DDPG+HER
CASES = {
    **{f"ppo_{m}": [*_PPO, f"exploration={m}"] for m in ("none", "count", "rnd", "attention", "cai", "vacerl",
                                                         "vacerl_paper")},
    "ppo_vec_count": [*_PPO, "exploration=count", "algo.num_envs=4", "algo.n_steps=64"],
    "ppo_mg1_vacerl": ["task=MG-1", "exploration=vacerl", "algo.n_steps=128", "algo.n_epochs=1", "frames=1024",
                       "schedule.head_frames=512", "schedule.rebuild_every=256", "eval.episodes=2",
                       "logger.progress=false", *_TINY],
    "ppo_mg2_count": ["task=MG-2", "exploration=count", "algo.num_envs=16", "algo.n_steps=128", "algo.n_epochs=2",
                      "frames=10240", "eval.every=8192", "eval.episodes=4", "logger.progress=false"],
    "ppo_count_long": ["task=FL-4x4", "algo=ppo_small", "exploration=count", "frames=8192", "eval.every=2048",
                       "eval.episodes=20", "logger.progress=false"],
    "main_job_short": ["frames=4096", "schedule.head_frames=1024", "schedule.rebuild_every=2048", "eval.every=2048",
                       "eval.episodes=20", "logger.progress=false"],
    "hac": [*_HAC, "exploration=none"],
    "vacerl_hac": [*_HAC, "exploration=vacerl", "schedule.unit=episodes", "schedule.head_frames=3",
                   "schedule.rebuild_every=4", "causal.T=1", "causal.F_s=20", "causal.Q_s=20", "causal.tf_epochs=2",
                   "causal.H=4", "causal.M=6"],
    "ddpg_her": ["task=FetchReach", "algo=ddpg_her", "exploration=none", "algo.learning_starts=100",
                 "algo.batch_size=32", "algo.updates_per_frame=0.2", "frames=500", "eval.episodes=2", "eval.every=300",
                 "logger.progress=false"],
}
_TIMINGS = {"fps", "wall_s", "discovery_s", "phase1_s", "phase2_s", "phase3_s"}


def _rows(path: Path) -> list[dict] | None:
    if not path.exists():
        return None
    with open(path) as f:
        return [{k: v for k, v in r.items() if k not in _TIMINGS} for r in csv.DictReader(f)]


def capture(out: Path, names: list[str]) -> dict:
    numbers = {}
    for name in names:
        with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
            cfg = compose("config", overrides=CASES[name])
        d = out / name
        summary = run(cfg, d)
        numbers[name] = {
            "summary": {k: v for k, v in summary.items() if k not in _TIMINGS},
            "metrics": _rows(d / "metrics.csv"), "rounds": _rows(d / "rounds.csv"),
            "scalars": {p.stem: p.read_text() for p in sorted((d / "logs" / "scalars").glob("*.csv"))
                        if p.stem not in _TIMINGS}}
        log.info("%s: %s", name, numbers[name]["summary"])
    (out / "numbers.json").write_text(json.dumps(numbers, indent=1))
    return numbers


def compare(a: dict, b: dict) -> dict[str, list[str]]:
    """Per case of ``a``, what ``b`` gives otherwise (keys only ``b`` has are listed as new)."""
    out = {}
    for name, x in a.items():
        y = b.get(name)
        if y is None:
            out[name] = ["missing"]
            continue
        diffs = [f"summary.{k}" for k in x["summary"] if x["summary"][k] != y["summary"].get(k)]
        for part in ("metrics", "rounds"):
            xs, ys = x[part] or [], y[part] or []
            if len(xs) != len(ys) or any(r[k] != s.get(k) for r, s in zip(xs, ys) for k in r):
                diffs.append(part)
        diffs += [f"scalar {k}" for k in x["scalars"] if x["scalars"][k] != y["scalars"].get(k)]
        new = sorted((set(y["summary"]) - set(x["summary"])) | (set(y["scalars"]) - set(x["scalars"])))
        out[name] = diffs or [f"SAME (new: {', '.join(new)})" if new else "SAME"]
    return out


def main() -> None:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("capture")
    c.add_argument("out", type=Path)
    c.add_argument("cases", nargs="*", help=f"cases to run (default: all): {', '.join(CASES)}")
    k = sub.add_parser("compare")
    k.add_argument("a", type=Path)
    k.add_argument("b", type=Path)
    args = p.parse_args()
    if args.cmd == "capture":
        unknown = [c for c in args.cases if c not in CASES]
        if unknown:
            p.error(f"unknown case {unknown[0]!r}; valid: {', '.join(CASES)}")
        capture(args.out, args.cases or list(CASES))
    else:
        for name, result in compare(json.loads(args.a.read_text()), json.loads(args.b.read_text())).items():
            print(f"{name}: {'; '.join(result)}")


if __name__ == "__main__":
    main()
