"""The training loop behind ``vacerl-train`` (DESIGN section 4, "the outer loop").

Top to bottom, for one run:

1. the training env (``make_env`` × ``algo.num_envs``) with the exploration transform appended,
   and an evaluation env on disjoint seeds without it;
2. the PPO actor-critic and its :class:`~vacerl_rl.algos.ppo.PPOUpdater`;
3. a torchrl ``Collector``. Causal methods (``vacerl``, ``attention``, ``cai``) first collect
   ``causal.head_frames`` frames with a random policy (counted in the budget, no update) and then
   run a discovery round every ``causal.rebuild_every`` frames; the transform gets the new graph;
4. after every batch: successes into the :class:`~vacerl_rl.data.SuccessBuffer`, the PPO update on
   ``r_env + r+`` (and RND's predictor update); evaluations and checkpoints on schedule;
5. at the end: ``summary.json``.

A checkpoint (every ``checkpoint.every`` frames, and on SIGINT/SIGTERM) holds everything the next
frame depends on: the models and optimizers, the buffer, the graph, the transform's counts, the
collector's state and carried tensordict, the gym envs themselves (pickled) and the RNG states, so
``resume=<run dir>`` ends with the numbers an uninterrupted run gives.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import logging
import os
import pickle
import random
import signal
import threading
import time
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDict
from torch import nn
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import EnvBase, TransformedEnv
from torchrl.envs.transforms import Compose, RNDTransform
from torchrl.objectives import RNDLoss
from torchrl.record.loggers.csv import CSVLogger

from vacerl_rl.algos.ppo import ObsEncoder, PPOConfig, PPOUpdater, evaluate_policy, make_ppo_models
from vacerl_rl.causal import CausalDiscovery, CausalDiscoveryConfig
from vacerl_rl.data import SuccessBuffer
from vacerl_rl.envs import TASKS, make_env
from vacerl_rl.transforms import (
    AddIntrinsicReward,
    AttentionRewardTransform,
    CAIRewardTransform,
    CausalRewardTransform,
    SimHashCountTransform,
    goal_reached_later,
)

__all__ = ["Runner", "CHECKPOINT", "EVAL_SEED_OFFSET", "METHODS", "CAUSAL_METHODS", "ACTION_NAMES"]

log = logging.getLogger(__name__)

#: evaluation envs are seeded at ``seed + EVAL_SEED_OFFSET``, training envs at ``seed + i``
EVAL_SEED_OFFSET = 1_000_003
#: the values of ``exploration.name``
METHODS = ("none", "count", "rnd", "attention", "cai", "vacerl")
#: methods with the head phase and discovery rounds (the paper counts H_s + a·T_s for them)
CAUSAL_METHODS = ("attention", "cai", "vacerl")
#: labels of the discrete actions, for the graph drawings
ACTION_NAMES = {
    "frozenlake": ["left", "down", "right", "up"],
    "minigrid": ["left", "right", "forward", "pickup", "drop", "toggle", "watch TV"],
    "minihack": [f"a{i}" for i in range(16)],
}

_METRIC_FIELDS = ["frames", "eval_return", "eval_success", "fps", "train_success_episodes"]
_ROUND_FIELDS = ["round", "frames", "episodes", "nodes", "edges", "height", "tree_nodes", "discovery_s",
                 "phase1_s", "phase2_s", "phase3_s"]
CHECKPOINT = "checkpoint.pt"


def _seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def _pickle_env(env: TransformedEnv) -> bytes | None:
    """The gym env behind ``make_env``'s GymWrapper (one env or a ``SyncVectorEnv``), pickled."""
    try:
        return pickle.dumps(env.base_env._env)
    except Exception as err:  # NLE (MiniHack) holds C state and file handles
        log.warning("the gym env cannot be pickled (%s): a resumed run starts fresh episodes", err)
        return None


def _unpickle_env(env: TransformedEnv, blob: bytes | None) -> None:
    if blob is not None:
        env.base_env._env = pickle.loads(blob)


class _Interrupted(Exception):
    pass


class Runner:
    """Builds the components of one run from its config and drives the loop.

    Args:
        cfg: the resolved :class:`~vacerl_rl.config.TrainConfig`.
        run_dir: where ``metrics.csv``, ``summary.json``, graphs, logs and checkpoints go.

    Examples:
        >>> from hydra import compose, initialize_config_dir
        >>> from vacerl_rl.train import CONF_DIR
        >>> with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        ...     cfg = compose("config", overrides=["exploration=count", "algo=ppo_small", "frames=512"])
        >>> summary = Runner(cfg, "/tmp/vacerl_example").train()  # doctest: +SKIP
        >>> sorted(summary)[:3]  # doctest: +SKIP
        ['eval_return', 'eval_success', 'exploration']
    """

    def __init__(self, cfg: DictConfig, run_dir: Path) -> None:
        self.cfg = cfg
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        if cfg.task.id not in TASKS:
            raise ValueError(f"Unknown task id {cfg.task.id!r}. Valid ids: {', '.join(TASKS)}")
        if not TASKS[cfg.task.id].discrete:
            raise ValueError(f"algo=ppo needs a discrete task; {cfg.task.id!r} is a Fetch task")
        self.method = cfg.exploration.name
        if self.method not in METHODS:
            raise ValueError(f"Unknown exploration {self.method!r}; valid: {', '.join(METHODS)}")
        _seed_everything(int(cfg.seed))
        self.spec = TASKS[cfg.task.id]
        self.max_steps = int(cfg.task.max_steps or self.spec.max_steps)
        self.ppo_cfg = PPOConfig(**{k: v for k, v in OmegaConf.to_container(cfg.algo).items() if k != "name"})
        self.env = self._make_train_env()
        self.eval_env = self._make_env(int(cfg.seed) + EVAL_SEED_OFFSET)
        self.n_actions = int(self.env.action_spec.space.n)
        self.obs_shape = tuple(self.env.observation_spec["observation"].shape[len(self.env.batch_size):])
        self.actor, self.critic = make_ppo_models(self.env, self.spec.obs_kind, self.ppo_cfg.hidden)
        self.generator = torch.Generator().manual_seed(int(cfg.seed))
        self.updater = PPOUpdater(self.actor, self.critic, self.ppo_cfg, generator=self.generator)
        self.transform = self._make_exploration()
        if self.transform is not None:
            self.env.append_transform(self.transform)
        self.causal = self.method in CAUSAL_METHODS
        self.buffer = self.discovery = None
        if self.method in ("vacerl", "attention"):
            self.buffer = SuccessBuffer(int(cfg.causal.buffer_capacity), self.max_steps)
            self.discovery = CausalDiscovery(self._discovery_cfg(), self.n_actions, seed=int(cfg.seed))
        self.cai_window = None
        if self.method == "cai":
            self.cai_window = TensorDictReplayBuffer(storage=LazyTensorStorage(int(cfg.exploration.cai_window)))
        self.csv_logger = CSVLogger(exp_name="logs", log_dir=str(self.run_dir))
        self.extra_loggers = self._make_extra_loggers()
        self.metrics: list[dict] = []
        self.rounds: list[dict] = []
        self.frames = 0
        self.train_success_episodes = 0
        self.next_round = int(cfg.causal.head_frames) if self.causal else None
        self.next_eval = int(cfg.eval.every) if int(cfg.eval.every) > 0 else None
        self.next_checkpoint = int(cfg.checkpoint.every) if int(cfg.checkpoint.every) > 0 else None
        self.wall_before = 0.0  # wall seconds of the run before a resume
        self._signal = None

    # ------------------------------------------------------------------ building blocks
    def _make_env(self, seed: int, num_envs: int = 1) -> EnvBase:
        t = self.cfg.task
        return make_env(t.id, seed=seed, noisy_tv=t.noisy_tv, minihack_obs_key=t.minihack_obs_key,
                        downsample=t.downsample, max_steps=t.max_steps, device=self.cfg.device,
                        num_envs=num_envs)

    def _make_train_env(self) -> EnvBase:
        # algo.num_envs > 1: one vectorised gym env behind one GymWrapper (env i seeded seed + i)
        return self._make_env(int(self.cfg.seed), int(self.ppo_cfg.num_envs))

    @property
    def sim_mode(self) -> str:
        """``causal.mode``, or the DESIGN default: ``exact`` for FrozenLake, ``obs_cos`` otherwise."""
        return self.cfg.causal.mode or ("exact" if self.spec.family == "frozenlake" else "obs_cos")

    def _discovery_cfg(self) -> CausalDiscoveryConfig:
        """The ``causal`` group's keys that the stage's own config has, plus the task-derived ones."""
        c = OmegaConf.to_container(self.cfg.causal)
        keys = {f.name for f in dataclasses.fields(CausalDiscoveryConfig)}
        return CausalDiscoveryConfig(**{k: v for k, v in c.items() if k in keys and k != "mode"},
                                     mode=self.sim_mode,
                                     action_names=ACTION_NAMES.get(self.spec.family, [])[: self.n_actions])

    def _make_exploration(self):
        e, c = self.cfg.exploration, self.cfg.causal
        if self.method == "none":
            return None
        if self.method == "vacerl":
            return CausalRewardTransform(r_goal=c.r_goal, alpha=c.alpha, scale=c.bonus_scale,
                                         once_per_episode=c.once_per_episode)
        if self.method == "count":
            return SimHashCountTransform(k=e.simhash_k, alpha=e.alpha, n_actions=self.n_actions, seed=int(self.cfg.seed))
        if self.method == "attention":
            return AttentionRewardTransform(alpha=e.alpha, mode=self.sim_mode, phi_sim=c.phi_sim, n_actions=self.n_actions)
        if self.method == "cai":
            obs_dim = int(torch.Size(self.obs_shape).numel())
            return CAIRewardTransform(obs_dim, self.n_actions, alpha=e.alpha, hidden=e.cai_hidden)
        # rnd: torchrl's RNDTransform (next observation) + RNDLoss, its bonus added by alpha
        target, predictor = self._rnd_net(), self._rnd_net()
        self.rnd_opt = torch.optim.Adam(predictor.parameters(), lr=e.rnd_lr)
        self.rnd_loss = None  # built after the first batch, sharing the transform's obs statistics
        self.rnd = RNDTransform(target, predictor)
        return Compose(self.rnd, AddIntrinsicReward(scale=e.alpha))

    def _rnd_net(self) -> nn.Module:
        enc = ObsEncoder(self.spec.obs_kind, self.obs_shape)
        return nn.Sequential(enc, nn.Linear(enc.out_dim, 128), nn.ReLU(), nn.Linear(128, 64))

    def _make_extra_loggers(self) -> list:
        loggers = []
        if self.cfg.logger.tensorboard:
            from torchrl.record.loggers.tensorboard import TensorboardLogger

            loggers.append(TensorboardLogger(exp_name="tb", log_dir=str(self.run_dir)))
        if self.cfg.logger.wandb:
            from torchrl.record.loggers.wandb import WandbLogger

            loggers.append(WandbLogger(exp_name=self.run_dir.name, project=self.cfg.logger.wandb_project,
                                       save_dir=str(self.run_dir)))
        return loggers

    def _log_scalars(self, values: dict, step: int) -> None:
        for logger in [self.csv_logger, *self.extra_loggers]:
            for k, v in values.items():
                logger.log_scalar(k, float(v), step=step)

    @staticmethod
    def _write_csv(path: Path, fields: list[str], rows: list[dict]) -> None:
        with open(path, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
            w.writeheader()
            w.writerows(rows)

    # ------------------------------------------------------------------ evaluation
    def evaluate(self) -> dict:
        return evaluate_policy(self.eval_env, self.actor, int(self.cfg.eval.episodes), self.max_steps,
                               deterministic=bool(self.cfg.eval.deterministic))

    def _record_eval(self, fps: float) -> dict:
        ev = self.evaluate()
        row = {"frames": self.frames, **ev, "fps": fps, "train_success_episodes": self.train_success_episodes}
        self.metrics.append(row)
        self._write_csv(self.run_dir / "metrics.csv", _METRIC_FIELDS, self.metrics)
        self._log_scalars({"eval_return": ev["eval_return"], "eval_success": ev["eval_success"]}, self.frames)
        return row

    # ------------------------------------------------------------------ the causal rounds
    def discovery_round(self) -> dict | None:
        """One outer-loop round: causal discovery on the buffer (vacerl, attention) or CAI's fit."""
        r = len(self.rounds)
        if self.method == "cai":
            return self._cai_round(r)
        if len(self.buffer) == 0:
            log.warning("round %d at %d frames: no successful episode yet (%d episodes seen); collecting on "
                        "without a causal bonus", r, self.frames, self.buffer.episodes_seen)
            info = {"round": r, "frames": self.frames, "episodes": 0, "nodes": 0, "edges": 0, "height": 0,
                    "tree_nodes": 0, "discovery_s": 0.0}
            self.rounds.append(info)
            self._write_csv(self.run_dir / "rounds.csv", _ROUND_FIELDS, self.rounds)
            return info
        t0 = time.perf_counter()
        self.discovery(self.buffer.episodes())
        graph = self.discovery.graph
        if self.method == "vacerl":
            self.transform.update_graph(graph)
        else:
            self.transform.update_table(*self.discovery.dictionary, proj=self.discovery.proj)
        info = {**self.discovery.last_info, "round": r, "frames": self.frames,
                "discovery_s": time.perf_counter() - t0}
        self.rounds.append(info)
        gdir = self.run_dir / "graphs"
        gdir.mkdir(exist_ok=True)
        graph.save(gdir / f"round_{r}.json")
        (gdir / f"round_{r}.dot").write_text(graph.to_dot())
        try:
            graph.draw(gdir / f"round_{r}.png")
        except Exception as err:  # a drawing must never stop training
            log.warning("could not draw graph round %d: %s", r, err)
        self._write_csv(self.run_dir / "rounds.csv", _ROUND_FIELDS, self.rounds)
        self._log_scalars({k: info[k] for k in ("nodes", "edges", "height", "discovery_s")}, self.frames)
        log.info("round %d at %d frames: %d episodes, %d nodes, %d edges, tree height %d, %.1f s", r,
                 self.frames, info["episodes"], info["nodes"], info["edges"], info["height"], info["discovery_s"])
        if self.method == "vacerl" and graph.num_nodes > 1 and graph.height == 0:
            strongest = float(torch.sigmoid(graph.eta[0, 1:]).max())
            log.warning("round %d: no node is a parent of the goal step (the strongest has sigma(eta) = %.2f, "
                        "causal.phi_causal = %g), so the causal tree is empty and VACERL pays no bonus until a "
                        "later round finds one", r, strongest, float(self.cfg.causal.phi_causal))
        return info

    def _cai_round(self, r: int) -> dict:
        t0 = time.perf_counter()
        data = self.cai_window[:] if len(self.cai_window) else None
        positives = int(data["label"].sum()) if data is not None else 0
        if positives == 0:
            log.warning("CAI round %d at %d frames: no step reached the goal yet; no bonus", r, self.frames)
        else:
            e = self.cfg.exploration
            self.transform.fit(data["observation"], data["action"], data["label"], epochs=e.cai_epochs,
                               generator=self.generator)
        info = {"round": r, "frames": self.frames, "episodes": positives, "nodes": 0, "edges": 0, "height": 0,
                "tree_nodes": 0, "discovery_s": time.perf_counter() - t0}
        self.rounds.append(info)
        self._write_csv(self.run_dir / "rounds.csv", _ROUND_FIELDS, self.rounds)
        return info

    # ------------------------------------------------------------------ per batch
    def _observe(self, batch) -> None:
        """What every batch feeds besides PPO: the success buffer, CAI's window."""
        self.train_success_episodes += int(batch["next", "success"].sum())
        if self.buffer is not None:
            self.buffer.extend_from_batch(batch)
        if self.cai_window is not None:
            flat = batch.reshape(-1)
            self.cai_window.extend(TensorDict({"observation": flat["observation"], "action": flat["action"],
                                               "label": goal_reached_later(batch).reshape(-1)},
                                              batch_size=flat.batch_size))

    def _update_rnd(self, batch) -> float:
        if self.rnd_loss is None:
            self.rnd_loss = RNDLoss(self.rnd.predictor_network, self.rnd.target_network, obs_rms=self.rnd.obs_rms)
        data = batch.reshape(-1)
        n, bs = data.shape[0], max(int(self.ppo_cfg.batch_size), 256)
        loss = torch.zeros(())
        for _ in range(int(self.cfg.exploration.rnd_epochs)):
            perm = torch.randperm(n, generator=self.generator)
            for s in range(0, n, bs):
                loss = self.rnd_loss(data[perm[s:s + bs]])["loss_predictor"]
                self.rnd_opt.zero_grad(set_to_none=True)
                loss.backward()
                self.rnd_opt.step()
        return float(loss.detach())

    # ------------------------------------------------------------------ checkpoints
    def _rng_state(self) -> dict:
        return {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "random": random.getstate(),
                "generator": self.generator.get_state()}

    def save_checkpoint(self, collector: Collector) -> Path:
        """Writes ``checkpoint.pt`` atomically (a crash while saving keeps the previous one)."""
        state = {
            "cfg": OmegaConf.to_container(self.cfg, resolve=True),
            "frames": self.frames, "metrics": self.metrics, "rounds": self.rounds,
            "train_success_episodes": self.train_success_episodes, "next_round": self.next_round,
            "next_eval": self.next_eval, "next_checkpoint": self.next_checkpoint,
            "wall_s": self.wall_before + (time.perf_counter() - self._t0),
            "actor": self.actor.state_dict(), "critic": self.critic.state_dict(), "ppo": self.updater.state_dict(),
            "transform": self.transform.state_dict() if self.transform is not None else None,
            "rnd_opt": self.rnd_opt.state_dict() if self.method == "rnd" else None,
            "buffer": self.buffer.checkpoint_state() if self.buffer is not None else None,
            "discovery_round": self.discovery.round if self.discovery is not None else 0,
            "cai_window": self.cai_window[:] if self.cai_window is not None and len(self.cai_window) else None,
            "collector": collector.state_dict(), "carrier": collector._carrier.clone(),
            "train_env": _pickle_env(self.env), "eval_env": _pickle_env(self.eval_env),
            "rng": self._rng_state(),
        }
        path = self.run_dir / CHECKPOINT
        tmp = path.with_suffix(".tmp")
        torch.save(state, tmp)
        os.replace(tmp, path)
        log.info("checkpoint at %d frames: %s", self.frames, path)
        return path

    def load_checkpoint(self, collector: Collector) -> None:
        state = torch.load(self.run_dir / CHECKPOINT, weights_only=False)
        self.frames, self.metrics, self.rounds = state["frames"], state["metrics"], state["rounds"]
        self.train_success_episodes = state["train_success_episodes"]
        self.next_round, self.next_eval = state["next_round"], state["next_eval"]
        self.next_checkpoint, self.wall_before = state["next_checkpoint"], state["wall_s"]
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.updater.load_state_dict(state["ppo"])
        if self.transform is not None:
            self.transform.load_state_dict(state["transform"])
        if state["rnd_opt"] is not None:
            self.rnd_opt.load_state_dict(state["rnd_opt"])
        if self.buffer is not None:
            self.buffer.load_checkpoint_state(state["buffer"])
            self.discovery.round = state["discovery_round"]
            if self.method == "vacerl" and self.transform.graph is not None:
                self.discovery.graph = self.transform.graph  # for the tree printed at the end
        if state["cai_window"] is not None:
            self.cai_window.extend(state["cai_window"])
        _unpickle_env(self.env, state["train_env"])
        _unpickle_env(self.eval_env, state["eval_env"])
        collector.load_state_dict(state["collector"])
        if state["train_env"] is not None:
            collector._carrier = state["carrier"]
        rng = state["rng"]
        torch.set_rng_state(rng["torch"])
        np.random.set_state(rng["numpy"])
        random.setstate(rng["random"])
        self.generator.set_state(rng["generator"])
        log.info("resumed %s at %d frames", self.run_dir, self.frames)

    def _on_signal(self, signum, frame) -> None:
        log.warning("signal %d: finishing the batch, saving a checkpoint and stopping", signum)
        self._signal = signum

    def graph_text(self) -> str:
        """The last causal tree as indented text (empty when there is none)."""
        g = self.discovery.graph if self.discovery is not None else None
        if g is None:
            return ""
        children: dict[int, list[int]] = {}
        for child, parent in g.tree_edges():
            children.setdefault(parent, []).append(child)
        lines: list[str] = []

        def walk(i: int, indent: int) -> None:
            lines.append("  " * indent + g.node_label(i))
            for c in children.get(i, []):
                walk(c, indent + 1)

        walk(0, 0)
        return "\n".join(lines)

    # ------------------------------------------------------------------ loop
    def train(self, resume: bool = False) -> dict:
        cfg = self.cfg
        total = int(cfg.frames)
        fpb = int(self.ppo_cfg.n_steps * self.ppo_cfg.num_envs)
        head = int(cfg.causal.head_frames) if self.causal else 0
        collector = Collector(self.env, self.actor, frames_per_batch=fpb, total_frames=total,
                              init_random_frames=head or None)
        collector.set_seed(int(cfg.seed))
        self._t0 = time.perf_counter()
        if resume:
            self.load_checkpoint(collector)
        bar = None
        if cfg.logger.progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=total, initial=self.frames, desc=f"{cfg.task.id}/{self.method}", unit="f", leave=False)
        old_handlers = {}
        if threading.current_thread() is threading.main_thread():  # signals reach the main thread only
            old_handlers = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        stop_after = cfg.stop_after_frames
        last = self.metrics[-1] if self.metrics else {}
        interrupted = False
        try:
            for batch in collector:
                n = batch.numel()
                random_batch = self.frames < head
                self.frames += n
                self._observe(batch)
                if not random_batch:
                    stats = self.updater.update(batch)
                    if self.method == "rnd":
                        stats["loss_rnd"] = self._update_rnd(batch)
                    if self.transform is not None:
                        stats["intrinsic_reward"] = float(batch["next", "intrinsic_reward"].mean())
                    self._log_scalars(stats, self.frames)
                if self.next_round is not None and self.frames >= self.next_round and self.frames < total:
                    self.discovery_round()
                    self.next_round = self.frames + int(cfg.causal.rebuild_every)
                fps = self.frames / (self.wall_before + time.perf_counter() - self._t0)
                self._log_scalars({"fps": fps}, self.frames)
                if self.next_eval is not None and self.frames >= self.next_eval and self.frames < total:
                    last = self._record_eval(fps)
                    self.next_eval += int(cfg.eval.every)
                if bar is not None:
                    bar.update(n)
                    bar.set_postfix(fps=f"{fps:.0f}", eval=f"{last.get('eval_return', float('nan')):.2f}")
                stop = self._signal is not None or (stop_after is not None and self.frames >= stop_after)
                if self.next_checkpoint is not None and self.frames >= self.next_checkpoint:
                    self.next_checkpoint += int(cfg.checkpoint.every)
                    if not stop:
                        self.save_checkpoint(collector)
                if stop and self.frames < total:
                    self.save_checkpoint(collector)
                    raise _Interrupted
        except _Interrupted:
            interrupted = True
        finally:
            for s, h in old_handlers.items():
                signal.signal(s, h)
            collector.shutdown()
            if bar is not None:
                bar.close()
        wall = self.wall_before + time.perf_counter() - self._t0
        fps = self.frames / max(wall, 1e-9)
        if interrupted:
            log.warning("stopped at %d of %d frames; continue with resume=%s", self.frames, total, self.run_dir)
            return {"interrupted": True, "frames": self.frames, "run_dir": str(self.run_dir)}
        last = self._record_eval(fps)
        summary = {
            "eval_return": last["eval_return"], "eval_success": last["eval_success"],
            "frames": self.frames, "wall_s": wall, "fps": fps, "seed": int(cfg.seed),
            "task": cfg.task.id, "exploration": self.method, "rounds": len(self.rounds),
            "n_steps": int(self.ppo_cfg.n_steps), "num_envs": int(self.ppo_cfg.num_envs),
            "noisy_tv": bool(cfg.task.noisy_tv),
        }
        if self.rounds:
            summary["last_round"] = {k: self.rounds[-1].get(k) for k in ("nodes", "edges", "height")}
        (self.run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
        return summary
