"""A peer's PPO as the anchor of Table 1's PPO column: stable-baselines3's own PPO against this
project's, greedy and sampled.

SB3's PPO with the paper's settings (SB3's defaults, ``MlpPolicy``, entropy 0.001, one env, n_steps
2,048) on FL-4x4 (5k frames), FL-8x8 (35k) and MH-1 (5k), on this project's gymnasium envs
(``make_gym_env``), each seed evaluated with SB3's ``evaluate_policy`` on ``--episodes`` episodes
both ways (``deterministic=True``: greedy; ``False``: sampled) on an env seeded apart from training.
Beside it, this project's PPO at the same rows (``vacerl-train experiment=table1/<row>
exploration=none seed=<s>``), which logs both evaluations too. Per row and evaluation it prints the
IQM [95% CI] of each (``vacerl_rl.stats``, rliable) and the probability that this project's PPO
improves on SB3's; "not separated" is what a faithful port gives. Writes ``--out`` (Markdown, with
the command and commit) and a CSV of every seed beside it.

    python experiments/sb3_anchor.py --seeds 0 1 2 3 4 5 6 7 8 9 --out experiments/results/sb3_anchor.md
    python experiments/sb3_anchor.py --rows fl4x4 --seeds 0 1 --episodes 10 --out /tmp/anchor.md   # a quick look

MH-1's pixels reach SB3's ``MlpPolicy`` flattened (its default for a float image that is not uint8),
while this project's PPO reads them with its CNN, so that row compares the two libraries' defaults,
not one network.
"""

from __future__ import annotations

import argparse
import csv
import logging
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import torch
from hydra import compose, initialize_config_dir

from vacerl_rl.agents import EVAL_SEED_OFFSET
from vacerl_rl.envs import make_gym_env
from vacerl_rl.stats import improvement, iqm_interval
from vacerl_rl.train import CONF_DIR, run

log = logging.getLogger("sb3_anchor")

REPO = Path(__file__).resolve().parent.parent
#: row -> (task, frames), the paper's budgets (conf/experiment/table1/<row>.yaml)
ROWS = {"fl4x4": ("FL-4x4", 5000), "fl8x8": ("FL-8x8", 35000), "mh1": ("MH-1", 5000)}
#: the paper's PPO cells (Table 1), ×100
PAPER_PPO = {"fl4x4": "66 ± 47", "fl8x8": "66 ± 47", "mh1": "66 ± 47"}
EVALS = ("greedy", "stochastic")


def sb3_scores(row: str, seed: int, episodes: int) -> dict[str, float]:
    """One SB3 run: success rate over ``episodes`` evaluation episodes, greedy and sampled."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.logger import Logger

    task, frames = ROWS[row]
    model = PPO("MlpPolicy", make_gym_env(task), ent_coef=0.001, seed=seed, device="cpu", verbose=0)
    model.set_logger(Logger(folder=None, output_formats=[]))
    model.learn(total_timesteps=frames)
    out = {}
    for kind in EVALS:
        env = make_gym_env(task)
        env.reset(seed=seed + EVAL_SEED_OFFSET)
        # the tasks pay 1 on success only, so the mean return is the success rate
        mean, _ = evaluate_policy(model, env, n_eval_episodes=episodes, deterministic=kind == "greedy")
        out[kind] = float(mean)
    return out


def ours_scores(row: str, seed: int, episodes: int) -> dict[str, float]:
    """One run of this project's PPO at the row's preset (``exploration=none``)."""
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose(config_name="config", overrides=[f"experiment=table1/{row}", "exploration=none",
                                                        f"seed={seed}", f"eval.episodes={episodes}",
                                                        "logger.progress=false"])
    with tempfile.TemporaryDirectory() as d:
        s = run(cfg, d)
    return {kind: float(s[f"eval_return_{kind}"]) for kind in EVALS}


def _fmt(e) -> str:
    return f"{100 * e.point:.0f} [{100 * e.low:.0f}, {100 * e.high:.0f}]"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rows", nargs="+", choices=list(ROWS), default=list(ROWS))
    p.add_argument("--seeds", type=int, nargs="+", default=list(range(10)))
    p.add_argument("--episodes", type=int, default=50, help="evaluation episodes per seed and evaluation")
    p.add_argument("--out", type=Path, required=True, help="the Markdown file (its CSV goes beside it)")
    args = p.parse_args()
    if args.episodes < 1:
        p.error(f"--episodes must be >= 1, got {args.episodes}")
    torch.set_num_threads(1)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True,
                            text=True).stdout.strip()
    per_seed = []  # (row, library, seed, greedy, stochastic)
    for row in args.rows:
        for seed in args.seeds:
            for lib, fn in (("sb3", sb3_scores), ("ours", ours_scores)):
                s = fn(row, seed, args.episodes)
                per_seed.append((row, lib, seed, s["greedy"], s["stochastic"]))
                log.info("%s %s seed %d: greedy %.2f, sampled %.2f", row, lib, seed, s["greedy"], s["stochastic"])
    md = ["# Table 1's PPO column: stable-baselines3's PPO against this project's", "",
          f"Command: `python experiments/sb3_anchor.py {' '.join(sys.argv[1:])}`", "",
          f"Commit: {commit}. Seeds {', '.join(map(str, args.seeds))}; {args.episodes} evaluation episodes per seed "
          "and evaluation. Success ×100: IQM [95% CI] (rliable) and mean ± std; P(ours > SB3) with its interval.",
          "", "| row | evaluation | paper's PPO | SB3 | ours | P(ours > SB3) |", "|---|---|---|---|---|---|"]
    for row in args.rows:
        for i, kind in enumerate(EVALS):
            a = {lib: np.array([[r[3 + i]] for r in per_seed if r[0] == row and r[1] == lib]) for lib in ("sb3", "ours")}
            cells = {lib: f"{_fmt(iqm_interval(v))} · {100 * v.mean():.0f} ± {100 * v.std(ddof=1) if len(v) > 1 else 0:.0f}"
                     for lib, v in a.items()}
            poi = improvement(a["ours"], a["sb3"])
            md.append(f"| {ROWS[row][0]} ({ROWS[row][1]:,} frames) | {kind} | {PAPER_PPO[row]} | {cells['sb3']} | "
                      f"{cells['ours']} | {poi.point:.2f} [{poi.low:.2f}, {poi.high:.2f}] {poi.verdict} |")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(md) + "\n")
    with open(args.out.with_suffix(".csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["row", "library", "seed", "greedy_success", "stochastic_success"])
        w.writerows(per_seed)
    log.info("\n".join(md))


if __name__ == "__main__":
    main()
