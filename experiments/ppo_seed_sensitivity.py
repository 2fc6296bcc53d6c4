"""How much of a plain-PPO FL-8x8 outcome is the seed's random stream (the follow-up to sb3_parity.py).

Runs ``vacerl-train exploration=none`` (the :class:`~vacerl_rl.loop.TrainLoop` itself) seed by seed,
with one change to where its random numbers come from, and prints the training episodes that reached
the goal and the evaluation success per seed, then how many seeds reached the goal in training:

- ``base``: the run as ``vacerl-train`` makes it;
- ``burn``: one uniform drawn from the global torch generator before training, so every action
  sample shifts by one draw;
- ``reseed``: the same initial weights, but the global torch generator reseeded with ``seed + 1000``
  before training (a different action stream);
- ``sb3init``: the initial weights of stable-baselines3's ``PPO("MlpPolicy", seed=seed)`` copied in
  (SB3 reseeds torch with ``seed`` and draws its own weights, so the action stream moves too).

    python experiments/ppo_seed_sensitivity.py --variant base --seeds 0 1 2 3 4 5 6 7 8 9
    python experiments/ppo_seed_sensitivity.py --variant burn --seeds 0 1 2 3 4 5 6 7

``--chaos`` measures how far apart two runs drift that differ by float noise alone: SB3's PPO and a
copy of it with every weight moved by N(0, 1e-7²), both updated on the first one's rollouts with the
same minibatch orders; it prints their largest weight difference after each rollout.

    python experiments/ppo_seed_sensitivity.py --chaos --seeds 0 --frames 20480
"""

from __future__ import annotations

import argparse
import logging
import tempfile
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir

from vacerl_rl.loop import TrainLoop
from vacerl_rl.train import CONF_DIR

log = logging.getLogger("ppo_seed_sensitivity")

VARIANTS = ("base", "burn", "reseed", "sb3init")


def _linears(seq) -> list[torch.nn.Linear]:
    return [m for m in seq if isinstance(m, torch.nn.Linear)]


def _copy_sb3_init(runner: TrainLoop, task: str, seed: int) -> None:
    from stable_baselines3 import PPO

    from vacerl_rl.envs import make_gym_env

    p = PPO("MlpPolicy", make_gym_env(task), seed=seed, device="cpu").policy
    theirs = _linears(p.mlp_extractor.policy_net) + [p.action_net] + _linears(p.mlp_extractor.value_net) + [p.value_net]
    ours = _linears(runner.agent.actor.module[0].module[1]) + _linears(runner.agent.critic.module[1])
    with torch.no_grad():
        for a, b in zip(ours, theirs, strict=True):
            a.weight.copy_(b.weight)
            a.bias.copy_(b.bias)


def run_one(variant: str, task: str, frames: int, n_steps: int, seed: int, episodes: int) -> tuple[int, float]:
    """(training episodes that reached the goal, evaluation success) of one run of ``variant``."""
    if variant not in VARIANTS:
        raise ValueError(f"Unknown variant {variant!r}; valid: {', '.join(VARIANTS)}")
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose(config_name="config", overrides=[
            f"task={task}", f"frames={frames}", f"algo.n_steps={n_steps}", "exploration=none", f"seed={seed}",
            f"eval.episodes={episodes}", "logger.progress=false"])
    with tempfile.TemporaryDirectory() as d:
        runner = TrainLoop(cfg, Path(d))
        if variant == "burn":
            torch.rand(1)
        elif variant == "reseed":
            torch.manual_seed(seed + 1000)
        elif variant == "sb3init":
            _copy_sb3_init(runner, task, seed)
        summary = runner.train()
        return runner.train_success_episodes, float(summary["eval_success"])


def chaos(task: str, frames: int, n_steps: int, seed: int) -> list[float]:
    """Largest weight difference between SB3's PPO and its 1e-7-perturbed copy after each rollout."""
    import copy

    import numpy as np
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import Logger

    from vacerl_rl.envs import make_gym_env

    a = PPO("MlpPolicy", make_gym_env(task), n_steps=n_steps, ent_coef=0.001, seed=seed, device="cpu", verbose=0)
    b = PPO("MlpPolicy", make_gym_env(task), n_steps=n_steps, ent_coef=0.001, seed=seed, device="cpu", verbose=0)
    b.set_logger(Logger(folder=None, output_formats=[]))  # no folder in /tmp
    b.policy.load_state_dict(a.policy.state_dict())
    with torch.no_grad():
        for q in b.policy.parameters():
            q.add_(torch.randn_like(q) * 1e-7)
    train_a, diffs = a.train, []

    def train_both() -> None:
        b.rollout_buffer = copy.deepcopy(a.rollout_buffer)
        b._current_progress_remaining = a._current_progress_remaining
        state = np.random.get_state()  # the same minibatch orders for both
        b.train()
        np.random.set_state(state)
        train_a()
        with torch.no_grad():
            diffs.append(max(float((x - y).abs().max()) for x, y in zip(a.policy.parameters(), b.policy.parameters())))
        log.info("rollout %d  largest weight difference %.2e", len(diffs) - 1, diffs[-1])

    a.train = train_both
    a.learn(total_timesteps=frames)
    return diffs


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--variant", choices=VARIANTS, default="base")
    p.add_argument("--task", default="FL-8x8")
    p.add_argument("--frames", type=int, default=35000)
    p.add_argument("--n-steps", type=int, default=2048)
    p.add_argument("--seeds", type=int, nargs="+", default=list(range(10)))
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--chaos", action="store_true", help="SB3 against its 1e-7-perturbed copy instead")
    args = p.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    logging.getLogger("vacerl_rl").setLevel(logging.WARNING)
    torch.set_num_threads(1)
    if args.chaos:
        for seed in args.seeds:
            chaos(args.task, args.frames, args.n_steps, seed)
        return
    reached = 0
    for seed in args.seeds:
        successes, evaluation = run_one(args.variant, args.task, args.frames, args.n_steps, seed, args.episodes)
        reached += successes > 0
        log.info("%s seed %d  training successes %5d  eval success %.2f", args.variant, seed, successes, evaluation)
    log.info("%s %s %d frames n_steps %d: %d of %d seeds reached the goal in training", args.variant, args.task,
             args.frames, args.n_steps, reached, len(args.seeds))


if __name__ == "__main__":
    main()
