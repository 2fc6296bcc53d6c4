"""Plain PPO here against stable-baselines3's PPO (the paper's backbone) on the same task and budget.

``tests/test_ppo_parity.py`` shows that one update gives SB3's weights on the same rollout; this
script compares whole runs seed by seed: training episodes that reached the goal and the final
evaluation success (50 stochastic episodes on the evaluation seeds), for ``vacerl-train
exploration=none`` and for SB3's ``PPO("MlpPolicy", ...)`` with the same hyperparameters (SB3
defaults, entropy 0.001) on the same gymnasium env (:func:`vacerl_rl.envs.make_gym_env`). The
two draw their random numbers from different streams, so only the seed statistics compare.

    python experiments/sb3_parity.py --task FL-8x8 --frames 35000 --n-steps 2048 --seeds 0 1 2 3 4 5 6 7 8 9
    python experiments/sb3_parity.py --only sb3 --seeds 100 101 102   # one side only
"""

from __future__ import annotations

import argparse
import csv
import logging
import statistics
import tempfile
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir

from vacerl_rl.agents import EVAL_SEED_OFFSET
from vacerl_rl.envs import make_gym_env
from vacerl_rl.train import CONF_DIR, run

log = logging.getLogger("sb3_parity")


def ours(task: str, frames: int, n_steps: int, seed: int, episodes: int) -> tuple[int, float]:
    """(training episodes that reached the goal, evaluation success) of ``vacerl-train exploration=none``."""
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose(config_name="config", overrides=[
            f"task={task}", f"frames={frames}", f"algo.n_steps={n_steps}", "exploration=none", f"seed={seed}",
            f"eval.episodes={episodes}", "logger.progress=false"])
    with tempfile.TemporaryDirectory() as d:
        summary = run(cfg, d)
        with open(Path(d) / "metrics.csv") as f:
            successes = int(float(list(csv.DictReader(f))[-1]["train_success_episodes"]))
    return successes, float(summary["eval_success"])


def sb3(task: str, frames: int, n_steps: int, seed: int, episodes: int) -> tuple[int, float]:
    """The same for stable-baselines3's PPO (one env, entropy 0.001, every other setting its default)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.logger import Logger

    class CountSuccesses(BaseCallback):
        successes = 0

        def _on_step(self) -> bool:
            self.successes += int(bool(self.locals["infos"][0].get("success", False)))
            return True

    model = PPO("MlpPolicy", make_gym_env(task), n_steps=n_steps, ent_coef=0.001, seed=seed, device="cpu", verbose=0)
    model.set_logger(Logger(folder=None, output_formats=[]))  # SB3's default logger makes a folder in /tmp
    counter = CountSuccesses()
    model.learn(total_timesteps=frames, callback=counter)
    env = make_gym_env(task)
    env.reset(seed=EVAL_SEED_OFFSET + seed)
    success = 0
    for _ in range(episodes):
        obs, _ = env.reset()
        done, reached = False, False
        while not done:
            action, _ = model.predict(obs, deterministic=False)
            obs, _, terminated, truncated, info = env.step(int(action))
            reached |= bool(info.get("success", False))
            done = terminated or truncated
        success += reached
    return counter.successes, success / episodes


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="FL-8x8")
    p.add_argument("--frames", type=int, default=35000)
    p.add_argument("--n-steps", type=int, default=2048)
    p.add_argument("--seeds", type=int, nargs="+", default=list(range(10)))
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--only", choices=("ours", "sb3"), help="run one side only")
    args = p.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    logging.getLogger("vacerl_rl").setLevel(logging.WARNING)
    torch.set_num_threads(1)
    sides = [(name, fn) for name, fn in (("ours", ours), ("sb3", sb3)) if args.only in (None, name)]
    results: dict[str, list[tuple[int, float]]] = {name: [] for name, _ in sides}
    for seed in args.seeds:
        for name, fn in sides:
            results[name].append(fn(args.task, args.frames, args.n_steps, seed, args.episodes))
            log.info("seed %d  %-4s  training successes %5d  eval success %.2f", seed, name, *results[name][-1])
    for name, rs in results.items():
        evals = [e for _, e in rs]
        solved = sum(s > 0 for s, _ in rs)
        log.info("%s %s %d frames n_steps %d: eval %.2f ± %.2f over %d seeds; %d of %d seeds reached the goal "
                 "in training", name, args.task, args.frames, args.n_steps, statistics.mean(evals),
                 statistics.stdev(evals) if len(evals) > 1 else 0.0, len(rs), solved, len(rs))


if __name__ == "__main__":
    main()
