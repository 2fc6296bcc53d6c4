"""Frames per second: (a) raw env with random actions, (b) this project's PPO loop, (c) SB3 PPO.

Same hyperparameters for (b) and (c) (SB3 defaults, entropy 0.001; batch of 2048 frames, 10 epochs
of minibatches of 64) and the same networks: SB3 gets this project's observation encoder as its
features extractor (the MiniGrid CNN on MG-2; a flatten on FL-4x4, as its MlpPolicy), with separate
actor and critic encoders and two tanh layers of 64. One torch thread. For each ``num_envs`` N,
(b) steps N envs in one vectorised env with ``n_steps = 2048 / N``, and (c) is timed both at its
default (one env, n_steps 2048, the paper's backbone) and with N envs in a ``DummyVecEnv`` at the
same n_steps. (b) and (c) are timed after one warm-up batch of 2,048 frames each, so (b) shows a
long run's speed: its update compiled where ``algo.compile=null`` compiles it in a run of 100k frames
or more (``--compile long``, the default; ``true``/``false`` force it). Every configuration runs
``--reps`` times, interleaved; the medians are printed with (b)/(a) and (b)/(c).

``--transform`` instead measures the cost of VACERL's reward between discovery rounds: the PPO
loop with a :class:`CausalRewardTransform` of ``M`` nodes (real steps of the task, a random tree)
against the same loop without it, in the same process, and prints the ratio (target ≥ 0.9). The
transform writes its bonus under ``("next", "intrinsic_reward")`` but does not add it to the
reward, so both runs take the same steps and make the same updates (checked: the same final
policy weights); otherwise the bonus would change the episodes, and with them the number of resets,
which costs more than the transform itself.

    python experiments/bench_throughput.py --frames 8192 --tasks FL-4x4 MG-2
    python experiments/bench_throughput.py --transform --frames 8192 --tasks FL-4x4 MG-2
    python experiments/bench_throughput.py --transform --once-per-episode --frames 8192 --tasks FL-4x4 MG-2
    python experiments/bench_throughput.py --step-cost --tasks FL-4x4 MG-2
    python experiments/bench_throughput.py --count-table
    python experiments/bench_throughput.py --update --tasks FL-4x4 MG-2 MH-2
    python experiments/bench_throughput.py --tasks MH-2 --minihack-obs-key pixel_crop

``--update`` times ``PPOUpdater.update`` alone (2 epochs over 16 x 128 frames) eager against
``compile=True``, interleaved, and prints the ratio and the first (compiling) call's time.

``--count-table`` times :class:`SimHashCountTransform` on 8,192 batches of 16 MG-2-sized steps, all
new codes as under the Noisy-TV (so its side table is merged into the main one 3 times), with 10^5
and 10^6 codes already counted, against the same with an empty table, and prints the ratios (1.0:
the cost does not grow with the table).

``--view`` measures MiniGrid's view built by ``vacerl_rl.envs.minigrid_view`` against MiniGrid's own
``gen_obs`` (the same arrays, ``tests/test_minigrid_view.py``): the raw env with random actions and
the training loop's agent at ``--num-envs``, each configuration interleaved ``--reps`` times in one
process; it prints the medians and the ratios fast/MiniGrid.

    python experiments/bench_throughput.py --view --tasks MG-1 MG-2 MG-3 --num-envs 16
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import tempfile
import time

import numpy as np
import torch
from hydra import compose, initialize_config_dir

from vacerl_rl.algos.ppo import ObsEncoder, PPOConfig, PPOUpdater, make_ppo_models, resolve_compile
from vacerl_rl.causal import CausalGraph, step_vectors
from vacerl_rl.envs import TASKS, make_env, make_gym_env
from vacerl_rl.loop import TrainLoop
from vacerl_rl.train import CONF_DIR
from vacerl_rl.transforms import CausalRewardTransform, SimHashCountTransform

log = logging.getLogger("bench_throughput")


def raw_env_fps(task: str, frames: int, obs_key: str = "glyphs_crop") -> float:
    env = make_gym_env(task, minihack_obs_key=obs_key)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    n = env.action_space.n
    t0 = time.perf_counter()
    for _ in range(frames):
        _, _, term, trunc, _ = env.step(int(rng.integers(n)))
        if term or trunc:
            env.reset()
    return frames / (time.perf_counter() - t0)


def ours_fps(task: str, frames: int, num_envs: int, compile: str = "long", obs_key: str = "glyphs_crop") -> float:
    """The training loop's agent (``exploration=none``) over ``frames`` after one warm-up batch of
    2,048 frames (which compiles the update where ``algo.compile`` is on): a long run's speed."""
    n_steps = 2048 // num_envs
    if compile == "long":  # what a long run resolves algo.compile=null to
        compile = str(resolve_compile(PPOConfig(), TASKS[task].obs_kind_for(obs_key), 10 ** 9)).lower()
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose(config_name="config", overrides=[
            f"task={task}", f"frames={frames + 2048}", "eval.episodes=1", "logger.progress=false", "exploration=none",
            f"algo.num_envs={num_envs}", f"algo.n_steps={n_steps}", f"algo.compile={compile}",
            f"task.minihack_obs_key={obs_key}"])
    with tempfile.TemporaryDirectory() as d:
        agent = TrainLoop(cfg, d).agent
        agent.start()
        agent.update(agent.collect())
        done, t0 = 0, time.perf_counter()
        while done < frames:
            batch = agent.collect()
            agent.update(batch)
            done += batch.numel()
        fps = done / (time.perf_counter() - t0)
        agent.shutdown()
    return fps


@contextlib.contextmanager
def minigrid_view():
    """Within it the task envs build their view with MiniGrid's own ``gen_obs`` (the baseline of ``--view``)."""
    from minigrid.minigrid_env import MiniGridEnv

    from vacerl_rl.envs.minigrid_layouts import BlockedRoomsEnv, KeyCorridorUnitRewardEnv

    classes = (BlockedRoomsEnv, KeyCorridorUnitRewardEnv)
    for c in classes:
        c.gen_obs = MiniGridEnv.gen_obs
    try:
        yield
    finally:
        for c in classes:
            del c.gen_obs  # back to FastViewMixin's


def update_seconds(task: str, compile: bool, epochs: int = 2, reps: int = 3) -> tuple[float, float]:
    """(first, median of the next ``reps``) seconds of ``PPOUpdater.update`` on one batch of 16 x 128
    frames (seed 0), ``epochs`` passes of 32 minibatches; the first call compiles with ``compile``."""
    torch.manual_seed(0)
    env = make_env(task, seed=0, num_envs=16, episode_stats=False)
    actor, critic = make_ppo_models(env, TASKS[task].obs_kind)
    up = PPOUpdater(actor, critic, PPOConfig(num_envs=16, n_steps=128, n_epochs=epochs), compile=compile)
    with torch.no_grad():
        batch = env.rollout(128, actor, break_when_any_done=False)
    times = []
    for _ in range(reps + 1):
        t0 = time.perf_counter()
        up.update(batch)
        times.append(time.perf_counter() - t0)
    return times[0], float(np.median(times[1:]))


def bench_graph(task: str, M: int, seed: int = 0) -> CausalGraph:
    """M distinct real steps of the task (a random rollout) as nodes, each node's parent drawn
    among the nodes before it: a random tree rooted at node 0."""
    env = make_env(task, seed=seed)
    torch.manual_seed(seed)
    td = env.rollout(5000, break_when_any_done=False)
    n_actions = int(env.action_spec.space.n)
    steps = step_vectors(td["observation"], td["action"], n_actions)
    uniq = torch.unique(steps, dim=0)
    nodes = uniq[torch.randperm(uniq.shape[0])[:M]]
    K = nodes.shape[0]
    adj = torch.zeros(K, K, dtype=torch.bool)
    for i in range(1, K):
        adj[int(torch.randint(0, i, ())), i] = True  # node i causes an earlier node
    scores = torch.cat([torch.tensor([float("inf")]), torch.linspace(1.0, 0.1, K - 1)])
    mode = "exact" if task.startswith("FL") else "obs_cos"
    obs_dim = steps.shape[-1] - n_actions
    return CausalGraph.from_nodes(nodes, nodes[:, :obs_dim], nodes[:, obs_dim:].argmax(-1), scores, adj, mode,
                                  n_actions, attention_order=False)


def transform_ratio(task: str, frames: int, M: int, once_per_episode: bool = False,
                    reps: int = 2) -> tuple[float, float, int]:
    """(plain PPO f/s, PPO + CausalRewardTransform f/s, tree nodes): medians of ``reps`` interleaved
    pairs in one process, same config."""
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose(config_name="config", overrides=[
            f"task={task}", f"frames={frames}", "eval.episodes=1", "logger.progress=false", "exploration=none"])
    graph = bench_graph(task, M)
    out, weights = [], []
    for with_transform in (False, True) * reps:  # interleaved, to even out machine noise
        with tempfile.TemporaryDirectory() as d:
            runner = TrainLoop(cfg, d)
            if with_transform:
                # the bonus is computed and written but not mixed into the reward: both runs then take
                # the same steps (same resets, same updates), so the ratio is the transform's cost alone
                runner.agent.env.append_transform(CausalRewardTransform(graph, once_per_episode=once_per_episode))
            out.append(runner.train()["fps"])
            weights.append(torch.cat([q.detach().reshape(-1) for q in runner.agent.actor.parameters()]))
    if not all(torch.equal(w, weights[0]) for w in weights):
        raise RuntimeError("the runs with and without the transform diverged (their final policies differ)")
    return float(np.median(out[0::2])), float(np.median(out[1::2])), int((graph.depth >= 1).sum())


def step_cost_us(task: str, M: int, once_per_episode: bool = False, steps: int = 200, reps: int = 5) -> float:
    """Microseconds per ``CausalRewardTransform._step`` alone, on the steps of one random rollout (seed 0)."""
    t = CausalRewardTransform(bench_graph(task, M), once_per_episode=once_per_episode)
    torch.manual_seed(0)
    td = make_env(task, seed=0).rollout(steps, break_when_any_done=False)
    pairs = [(td[i], td[i]["next"].select("reward")) for i in range(steps)]
    t0 = time.perf_counter()
    for _ in range(reps):
        for cur, nxt in pairs:
            t._step(cur, nxt.clone())
    return (time.perf_counter() - t0) / (reps * steps) * 1e6


def sb3_model(task: str, num_envs: int = 1, obs_key: str = "glyphs_crop"):
    """SB3's PPO with this project's networks on ``num_envs`` envs (n_steps ``2048 / num_envs``)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
    from stable_baselines3.common.vec_env import DummyVecEnv

    class Encoder(BaseFeaturesExtractor):
        def __init__(self, observation_space, kind: str) -> None:
            enc = ObsEncoder(kind, observation_space.shape)
            super().__init__(observation_space, enc.out_dim)
            self.enc = enc

        def forward(self, obs: torch.Tensor) -> torch.Tensor:
            return self.enc(obs)

    env = DummyVecEnv([lambda: make_gym_env(task, minihack_obs_key=obs_key)] * num_envs)
    policy_kwargs = dict(features_extractor_class=Encoder, features_extractor_kwargs=dict(kind=TASKS[task].obs_kind_for(obs_key)),
                         share_features_extractor=False, net_arch=dict(pi=[64, 64], vf=[64, 64]))
    model = PPO("MlpPolicy", env, n_steps=2048 // num_envs, ent_coef=0.001, seed=0, device="cpu", verbose=0,
                policy_kwargs=policy_kwargs)
    model.set_logger(Logger(folder=None, output_formats=[]))  # SB3's default logger makes a folder in /tmp
    return model


def sb3_fps(task: str, frames: int, num_envs: int = 1, obs_key: str = "glyphs_crop") -> float:
    """SB3's ``learn`` over ``frames`` after one warm-up rollout and update of 2,048 frames."""
    model = sb3_model(task, num_envs, obs_key)
    model.learn(total_timesteps=2048)
    t0 = time.perf_counter()
    model.learn(total_timesteps=frames, reset_num_timesteps=False)
    return frames / (time.perf_counter() - t0)


def count_step_us(table_size: int, steps: int = 8192, batch: int = 16, dim: int = 147, seed: int = 0) -> float:
    """Microseconds per ``SimHashCountTransform`` call on ``batch`` fresh steps, ``table_size`` codes counted."""
    g = torch.Generator().manual_seed(seed)
    t = SimHashCountTransform(k=256, n_actions=7, seed=seed)
    if table_size:
        t.keys = torch.sort(torch.randint(0, 2 ** 55, (table_size,), generator=g)).values
        t.key_counts = torch.ones(table_size, dtype=torch.long)
    obs, act = torch.randn(steps, batch, dim, generator=g), torch.randint(0, 7, (steps, batch), generator=g)
    t0 = time.perf_counter()
    for i in range(steps):
        t._bonus(obs[i], act[i])
    return (time.perf_counter() - t0) / steps * 1e6


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--frames", type=int, default=8192)
    p.add_argument("--tasks", nargs="+", default=["FL-4x4", "MG-2"])
    p.add_argument("--num-envs", type=int, nargs="+", default=[1, 16])
    p.add_argument("--reps", type=int, default=3, help="interleaved repetitions (medians are printed)")
    p.add_argument("--compile", choices=["long", "true", "false"], default="long",
                   help="algo.compile of ours (long: what a run of 100k frames or more resolves null to)")
    p.add_argument("--minihack-obs-key", default="glyphs_crop", help="task.minihack_obs_key of the MiniHack tasks")
    p.add_argument("--transform", action="store_true", help="measure CausalRewardTransform's cost")
    p.add_argument("--M", type=int, nargs="+", default=None, help="nodes per task (default FL 8, MG 70)")
    p.add_argument("--once-per-episode", action="store_true", help="with --transform: a node pays once per episode")
    p.add_argument("--step-cost", action="store_true", help="time CausalRewardTransform._step alone (µs per step)")
    p.add_argument("--update", action="store_true", help="PPOUpdater.update eager against compiled")
    p.add_argument("--view", action="store_true", help="MiniGrid: the fast view against MiniGrid's gen_obs")
    p.add_argument("--count-table", action="store_true", help="SimHashCountTransform's step cost against its table size")
    args = p.parse_args()
    torch.set_num_threads(1)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    def nodes(i: int, task: str) -> int:
        return args.M[i] if args.M else (8 if task.startswith("FL") else 70)

    if args.update:
        for task in args.tasks:
            runs = {False: [], True: []}
            for _ in range(args.reps):  # interleaved
                for c in (False, True):
                    runs[c].append(update_seconds(task, c))
            (f0, e), (f1, c) = [(float(np.median([r[0] for r in runs[k]])), float(np.median([r[1] for r in runs[k]])))
                                for k in (False, True)]
            log.info("%-8s PPOUpdater.update (2 epochs, 2048 frames): eager %.3f s, compiled %.3f s (first call %.1f s), "
                     "compiled/eager %.2f", task, e, c, f1, c / e)
        return
    if args.view:
        for task in args.tasks:
            runs = {}
            for _ in range(args.reps):  # interleaved
                for base in (True, False):
                    with minigrid_view() if base else contextlib.nullcontext():
                        runs.setdefault((base, "raw"), []).append(raw_env_fps(task, 20000))
                        for n in args.num_envs:
                            runs.setdefault((base, n), []).append(ours_fps(task, args.frames, n, args.compile))
            med = {k: float(np.median(v)) for k, v in runs.items()}
            for what in ("raw", *args.num_envs):
                label = "raw env" if what == "raw" else f"ours num_envs={what}"
                log.info("%-6s %-18s MiniGrid gen_obs %7.0f f/s  fast view %7.0f f/s  ratio %.2f", task, label,
                         med[(True, what)], med[(False, what)], med[(False, what)] / med[(True, what)])
        return
    if args.count_table:
        base = count_step_us(0)
        for size in (10 ** 5, 10 ** 6):
            us = count_step_us(size)
            log.info("SimHashCountTransform, 16 new steps: %.0f us with %d codes counted, %.0f us with none, "
                     "ratio %.2f", us, size, base, us / base)
        return
    if args.step_cost:
        for i, task in enumerate(args.tasks):
            M = nodes(i, task)
            log.info("%-8s M=%d  CausalRewardTransform._step: %.0f us as written, %.0f us once per episode", task, M,
                     step_cost_us(task, M), step_cost_us(task, M, once_per_episode=True))
        return
    if args.transform:
        for i, task in enumerate(args.tasks):
            M = nodes(i, task)
            plain, with_t, in_tree = transform_ratio(task, args.frames, M, args.once_per_episode, args.reps)
            log.info("%-8s M=%d (%d in the tree)%s  PPO %6.0f f/s  PPO+CausalRewardTransform %6.0f f/s  ratio %.3f",
                     task, M, in_tree, " once per episode" if args.once_per_episode else "", plain, with_t,
                     with_t / plain)
        return
    for task in args.tasks:
        key = args.minihack_obs_key
        a = raw_env_fps(task, 20000, key)
        runs: dict[tuple[str, int], list[float]] = {}
        for _ in range(args.reps):  # interleaved, so machine noise hits every configuration alike
            for n in args.num_envs:
                runs.setdefault(("ours", n), []).append(ours_fps(task, args.frames, n, args.compile, key))
                runs.setdefault(("sb3", n), []).append(sb3_fps(task, args.frames, n, key))
        med = {k: float(np.median(v)) for k, v in runs.items()}
        c1 = med[("sb3", 1)] if ("sb3", 1) in med else sb3_fps(task, args.frames, 1, key)
        for n in args.num_envs:
            b, cn = med[("ours", n)], med[("sb3", n)]
            log.info("%-8s num_envs=%-2d raw %7.0f f/s  ours %5.0f f/s  sb3(1 env) %5.0f f/s  sb3(%d envs) %5.0f f/s  "
                     "ours/raw %.3f  ours/sb3(1 env) %.2f  ours/sb3(%d envs) %.2f",
                     task, n, a, b, c1, n, cn, b / a, b / c1, n, b / cn)


if __name__ == "__main__":
    main()
