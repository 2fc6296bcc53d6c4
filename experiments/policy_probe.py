"""What a run's policy does on evaluation episodes, greedy and sampled: where each episode ends and
whether a greedy episode that runs to the time limit is stuck in a loop.

    python experiments/policy_probe.py outputs/<run>/checkpoint.pt
    python experiments/policy_probe.py <run_a>/checkpoint.pt <run_b>/checkpoint.pt --episodes 50 \\
        --out experiments/results/mg2_policy_probe

Rebuilds each PPO run from its checkpoint in a temporary directory (nothing of the run changes) and plays
``--episodes`` episodes with its policy on a new batch of evaluation envs seeded as the run's evaluation
(``seed + EVAL_SEED_OFFSET``: the episodes of the run's first evaluation), once taking the policy's mode
(greedy, the paper's scale) and once sampling from it, each as
:func:`vacerl_rl.evaluation.evaluate_policy` plays them. Per episode it records success, length, the
mean probability the policy gives the action it took, and, over the last ``--window`` steps of an
episode cut at the time limit, the smallest period with which the (observation, action) pairs repeat
(a loop: the same views met with the same actions, over and over) and the actions of that cycle.
Prints one line per run and mode; with ``--out`` writes ``<out>.md`` (the table and each run's loops)
and ``<out>.csv`` (one row per episode).
"""

from __future__ import annotations

import argparse
import collections
import csv
import dataclasses
import hashlib
import logging
import sys
from pathlib import Path

import torch
from torchrl.envs import ExplorationType, set_exploration_type

from vacerl_rl.agents import EVAL_SEED_OFFSET

from table1 import head_commit  # experiments/ is on sys.path when this runs as a script  # isort: skip
from update_probe import _restored  # isort: skip

log = logging.getLogger("policy_probe")

#: the longest cycle of (observation, action) pairs counted as a loop
MAX_PERIOD = 16


@dataclasses.dataclass
class EpisodeTrace:
    """One played episode: how it ended and, cut at the time limit, the cycle it ended in."""

    env: int
    success: bool
    length: int
    cut: bool  # ran to the time limit
    chosen_prob: float  # mean probability of the action taken
    period: int | None  # the smallest period of the last window's (observation, action) pairs; None: no loop
    cycle: tuple[int, ...]  # the actions of one period of that loop


def loop_period(pairs: list[tuple[bytes, int]], window: int, max_period: int = MAX_PERIOD) -> int | None:
    """The smallest ``p <= max_period`` with which the last ``window`` items of ``pairs`` repeat
    (item ``i`` equal to item ``i - p`` throughout); ``None`` when there is none or fewer items.

    Examples:
        >>> loop_period([("a", 0), ("b", 1)] * 10, window=12)
        2
        >>> loop_period([("a", 0)] * 3 + [("b", 1), ("c", 2)], window=4) is None
        True
    """
    if len(pairs) < window or window < 2:
        return None
    tail = pairs[-window:]
    for p in range(1, min(max_period, window // 2) + 1):
        if all(tail[i] == tail[i - p] for i in range(p, window)):
            return p
    return None


def _obs_key(obs: torch.Tensor) -> bytes:
    return hashlib.blake2b(obs.contiguous().numpy().tobytes(), digest_size=8).digest()


@torch.no_grad()
def play(agent, episodes: int, deterministic: bool, num_envs: int, window: int) -> list[EpisodeTrace]:
    """``episodes`` episodes of ``agent``'s policy on ``num_envs`` new evaluation envs, each env playing a
    fixed quota as :func:`~vacerl_rl.evaluation.evaluate_policy` splits them."""
    n = min(num_envs, episodes)
    env = agent._make_env(agent.conf.seed + EVAL_SEED_OFFSET, n)
    quota = [episodes // n + (i < episodes % n) for i in range(n)]
    ended = [0] * n
    pairs: list[list[tuple[bytes, int]]] = [[] for _ in range(n)]
    probs: list[list[float]] = [[] for _ in range(n)]
    traces = []
    etype = ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM
    try:
        with torch.random.fork_rng(), set_exploration_type(etype):
            td = env.reset()
            for _ in range(agent.max_steps * max(quota)):
                if all(e >= q for e, q in zip(ended, quota)):
                    break
                obs = td["observation"]
                td, root = env.step_and_maybe_reset(agent.actor(td))
                action = td["action"]
                action = action.argmax(-1) if action.dim() > 1 else action.reshape(n)
                # the logits the actor wrote for this step
                chosen = torch.softmax(td["logits"].reshape(n, -1), -1).gather(-1, action.reshape(n, 1)).reshape(n)
                nxt = td["next"]
                done, success = nxt["done"].reshape(n), nxt["success"].reshape(n)
                for i in range(n):
                    if ended[i] >= quota[i]:
                        continue
                    pairs[i].append((_obs_key(obs[i]), int(action[i])))
                    probs[i].append(float(chosen[i]))
                    length = len(pairs[i])
                    if bool(done[i]) or length >= agent.max_steps:
                        cut = not bool(success[i]) and length >= agent.max_steps
                        period = loop_period(pairs[i], min(window, length)) if cut else None
                        cycle = tuple(a for _, a in pairs[i][-period:]) if period else ()
                        traces.append(EpisodeTrace(i, bool(success[i]), length, cut,
                                                   sum(probs[i]) / length, period, cycle))
                        pairs[i], probs[i] = [], []
                        ended[i] += 1
                td = root
    finally:
        env.close()
    return traces


def probe(checkpoint: Path, episodes: int = 50, num_envs: int = 10, window: int = 100) -> dict:
    """The run at ``checkpoint`` played both ways: ``{"run": ..., "greedy": [traces], "sampled": [traces]}``."""
    with _restored(checkpoint, None) as (loop, agent):
        names = list(agent.run_context().causal.action_names)
        conf = agent.conf
        out = {"run": checkpoint.parent.name, "task": conf.task.id, "exploration": conf.exploration.name,
               "seed": conf.seed, "frames": loop.frames, "actions": names}
        for mode, det in (("greedy", True), ("sampled", False)):
            out[mode] = play(agent, episodes, det, num_envs, window)
    return out


def _cycle_text(cycle: tuple[int, ...], names: list[str]) -> str:
    """One period's actions, from the rotation that reads first (``left right`` and ``right left`` are one loop),
    repeats run-length coded.

    Examples:
        >>> _cycle_text((2, 0, 0), ["left", "down", "right"])
        'left×2 right'
    """
    labels = [names[a] if a < len(names) else str(a) for a in cycle]
    labels = min(labels[i:] + labels[:i] for i in range(len(labels)))
    runs: list[list] = []
    for label in labels:
        if runs and runs[-1][0] == label:
            runs[-1][1] += 1
        else:
            runs.append([label, 1])
    return " ".join(f"{label}×{k}" if k > 1 else label for label, k in runs)


def _summary(traces: list[EpisodeTrace]) -> dict:
    n = len(traces)
    cut = [t for t in traces if t.cut]
    return {"success": sum(t.success for t in traces) / n, "cut": len(cut), "loops": sum(t.period is not None for t in cut),
            "length": sum(t.length for t in traces) / n, "chosen_prob": sum(t.chosen_prob for t in traces) / n, "n": n}


def line(result: dict, mode: str) -> str:
    s = _summary(result[mode])
    return (f"{result['task']} {result['exploration']} seed {result['seed']} at {result['frames']:,} frames, {mode}: "
            f"success {s['success']:.2f} over {s['n']} episodes, {s['cut']} cut at the time limit ({s['loops']} in a "
            f"loop), mean length {s['length']:.0f}, mean probability of the action taken {s['chosen_prob']:.2f}")


def write(results: list[dict], out: Path, argv: list[str], episodes: int, window: int) -> None:
    """``<out>.md`` and ``<out>.csv`` of ``results``."""
    out.parent.mkdir(parents=True, exist_ok=True)
    rows = ["| run | task | method | seed | frames | mode | success | cut at the limit | of those in a loop "
            "| mean length | P(action taken) |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    loops = []
    for r in results:
        for mode in ("greedy", "sampled"):
            s = _summary(r[mode])
            rows.append(f"| `{r['run']}` | {r['task']} | {r['exploration']} | {r['seed']} | {r['frames']:,} | {mode} "
                        f"| {s['success']:.2f} | {s['cut']}/{s['n']} | {s['loops']} | {s['length']:.0f} "
                        f"| {s['chosen_prob']:.2f} |")
            cycles = collections.Counter(_cycle_text(t.cycle, r["actions"]) for t in r[mode] if t.period)
            if cycles:
                loops.append(f"- `{r['run']}` {mode}: " + "; ".join(f"{c} ({k} episode{'s' * (k > 1)})" for c, k in cycles.most_common()))
    overall = []
    for mode in ("greedy", "sampled"):
        traces = [t for r in results for t in r[mode]]
        failed = [t for t in traces if not t.success]
        overall.append(f"- {mode}: {len(failed)} of {len(traces)} episodes fail, {sum(t.cut for t in failed)} of them cut "
                       f"at the limit, {sum(t.period is not None for t in failed)} of them in a loop")
    command = "python experiments/policy_probe.py " + " ".join(argv)
    text = [f"# Policy probe: {episodes} evaluation episodes per run, greedy and sampled", "",
            f"Command: `{command}`", f"Commit: {head_commit()} (the probe); each run's own code made its checkpoint", "",
            "Each run rebuilt from its final checkpoint, its policy played on new evaluation envs seeded as the run's "
            f"(the episodes of its first evaluation). \"Cut at the limit\": episodes that ran to the task's time limit "
            f"without success; \"in a loop\": of those, the ones whose last {window} (observation, action) pairs repeat "
            f"with a period of at most {MAX_PERIOD}. \"P(action taken)\": the policy's mean probability of the action "
            "it took, over the episode's steps.", "", *rows, "", "Over all runs:", "", *overall, "", "Loops (one period's actions):", "",
            *(loops or ["- none"]), ""]
    out.with_suffix(".md").write_text("\n".join(text))
    with out.with_suffix(".csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["run", "task", "exploration", "seed", "frames", "mode", "env", "success", "length", "cut",
                    "chosen_prob", "period", "cycle"])
        for r in results:
            for mode in ("greedy", "sampled"):
                for t in r[mode]:
                    w.writerow([r["run"], r["task"], r["exploration"], r["seed"], r["frames"], mode, t.env, int(t.success),
                                t.length, int(t.cut), f"{t.chosen_prob:.4f}", t.period or "",
                                " ".join(r["actions"][a] for a in t.cycle)])


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("checkpoints", type=Path, nargs="+", help="run directories' checkpoint.pt files")
    p.add_argument("--episodes", type=int, default=50, help="episodes per run and mode")
    p.add_argument("--envs", type=int, default=10, help="evaluation envs stepped as one batch")
    p.add_argument("--window", type=int, default=100, help="last steps of a cut episode searched for a loop")
    p.add_argument("--out", type=Path, help="write <out>.md and <out>.csv")
    args = p.parse_args(argv)
    for name in ("episodes", "envs"):
        if getattr(args, name) < 1:
            p.error(f"--{name} must be >= 1, got {getattr(args, name)}")
    if args.window < 2:
        p.error(f"--window must be >= 2, got {args.window}")
    missing = [str(c) for c in args.checkpoints if not c.is_file()]
    if missing:
        p.error(f"no such checkpoint file: {', '.join(missing)} (a run directory's checkpoint.pt)")
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    torch.set_num_threads(1)
    results = []
    for ckpt in args.checkpoints:
        r = probe(ckpt, args.episodes, args.envs, args.window)
        for mode in ("greedy", "sampled"):
            log.info("%s", line(r, mode))
        results.append(r)
    if args.out:
        write(results, args.out, argv, args.episodes, args.window)
        log.info("wrote %s.md and %s.csv", args.out, args.out)


if __name__ == "__main__":
    main()
