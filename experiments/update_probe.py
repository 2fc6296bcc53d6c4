"""What the next PPO updates of a run do to its policy: a run's checkpoint resumed, its next batches collected
and each update measured, with PPO settings or the intrinsic reward's weight changed.

    python experiments/update_probe.py outputs/<run>/checkpoint.pt --batches 3
    python experiments/update_probe.py <run>/checkpoint.pt --intrinsic-scale 0 0.5 1 2 --set target_kl=0.02
    python experiments/update_probe.py <run>/checkpoint.pt --orders 20 --intrinsic-scale 1 0

Rebuilds the run from its checkpoint in a temporary directory (removed afterwards; nothing of the run
changes), collects the batch the run would collect next and applies the update the run would apply,
once per variant (each from the checkpoint again): ``--intrinsic-scale K`` trains on the extrinsic
reward plus K times the method's intrinsic reward (1: as the run did, 0: the extrinsic reward alone),
``--set`` changes ``algo`` settings of the update (``target_kl=0.02``, ``normalize_advantage=false``,
``lr=1e-4``: a new updater of those settings on the run's networks and Adam state). Per batch it prints the
episodes and successes, the intrinsic reward, the advantages' std and the policy's entropy on the batch, the
KL divergence of the policy after the update from the one before on the batch's observations (mean and max)
and the mean probability of each action before and after, and the update's seconds: how far one update
moved the policy, and what moved it. With ``--orders K`` the next update is repeated K times on the next batch, each with another
minibatch order: how often such an update moves the policy far.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import dataclasses
import logging
import shutil
import tempfile
import time
from pathlib import Path

import torch
from omegaconf import OmegaConf

from vacerl_rl.algos.ppo import PPOConfig, PPOUpdater
from vacerl_rl.evaluation import episode_successes
from vacerl_rl.loop import CHECKPOINT, TrainLoop

from mg2_scripted_graph import dataclass_settings  # experiments/ is on sys.path when this runs as a script  # isort: skip

log = logging.getLogger("update_probe")


def algo_settings(items: list[str]) -> dict:
    """``FIELD=VALUE`` pairs (YAML values) of :class:`PPOConfig`'s update settings; anything else refused in one line."""
    fields = {f.name for f in dataclasses.fields(PPOConfig)} - {"name", "num_envs", "n_steps", "hidden", "compile"}
    return dataclass_settings(items, fields, f"a PPO setting of the update, one of {', '.join(sorted(fields))}")


@dataclasses.dataclass
class UpdateEffect:
    """One update's batch and what it did to the policy."""

    frames: int
    episodes: int
    successes: int
    intrinsic: float
    advantage_std: float
    entropy: float
    kl_mean: float
    kl_max: float
    before: list[float]
    after: list[float]
    minibatches: float | None
    seconds: float = dataclasses.field(compare=False)  # wall time, not part of what the update did

    def line(self, names: list[str]) -> str:
        probs = ", ".join(f"{n} {b:.3f}→{a:.3f}" for n, b, a in zip(names, self.before, self.after))
        steps = ("" if self.minibatches is None else f"; {self.minibatches:.0f} minibatches") + f", {self.seconds:.2f} s"
        return (f"batch to {self.frames:,} frames: {self.episodes} episodes ended, {self.successes} successes, "
                f"intrinsic reward {self.intrinsic:.5f} a step; advantage std {self.advantage_std:.4f}, policy entropy "
                f"{self.entropy:.3f}; KL(before ‖ after) mean {self.kl_mean:.4f}, "
                f"max {self.kl_max:.3f}{steps}; mean action probabilities {probs}")


@contextlib.contextmanager
def _restored(checkpoint: Path, algo: dict | None):
    """The run at ``checkpoint`` rebuilt in a temporary directory: ``(loop, agent)``, the updater of
    ``algo``'s settings where given (a new one on the run's networks and Adam state)."""
    if not checkpoint.is_file():
        raise SystemExit(f"{checkpoint}: no such checkpoint file (a run directory's checkpoint.pt)")
    state = torch.load(checkpoint, weights_only=False, map_location="cpu")
    if state["cfg"]["algo"]["name"] != "ppo":
        raise SystemExit(f"{checkpoint}: a run of algo={state['cfg']['algo']['name']}; the probes rebuild PPO runs only")
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = Path(tmp) / "run"
        run_dir.mkdir()
        shutil.copy(checkpoint, run_dir / CHECKPOINT)
        loop = TrainLoop(OmegaConf.create(state["cfg"]), run_dir, algo_label=state.get("algo_label"))
        loop.load_checkpoint()
        agent = loop.agent
        if algo:
            old = agent.updater
            cfg = dataclasses.replace(old.cfg, **algo)
            agent.updater = PPOUpdater(agent.actor, agent.critic, cfg, generator=old.generator, compile=old.compiled)
            agent.updater.optimizer.load_state_dict(old.optimizer.state_dict())
            for group in agent.updater.optimizer.param_groups:
                group["lr"] = cfg.lr
        try:
            yield loop, agent
        finally:
            agent.shutdown()


def _reweighted(batch, intrinsic_scale: float):
    """``batch`` trained on the extrinsic reward plus ``intrinsic_scale`` times the intrinsic one; its
    intrinsic reward (``None`` for a method without one)."""
    key = ("next", "intrinsic_reward")
    intrinsic = batch.get(key) if key in batch.keys(True) else None
    if intrinsic is not None and intrinsic_scale != 1.0:
        batch["next", "reward"] = batch["next", "reward"] + (intrinsic_scale - 1.0) * intrinsic
    return batch, intrinsic


def _log_probs(net, obs: torch.Tensor) -> torch.Tensor:
    with torch.no_grad():
        return torch.log_softmax(net(obs), -1)


def _kl(log_p0: torch.Tensor, log_p1: torch.Tensor) -> torch.Tensor:
    """KL(p0 ‖ p1) per observation, from log-probabilities (no clamp where a probability is 0 in float)."""
    return (log_p0.exp() * (log_p0 - log_p1)).sum(-1)


def probe(checkpoint: Path, batches: int = 1, intrinsic_scale: float = 1.0,
          algo: dict | None = None) -> tuple[list[UpdateEffect], list[str]]:
    """The next ``batches`` updates of the run at ``checkpoint``: ``(effects, action names)``."""
    effects = []
    with _restored(checkpoint, algo) as (loop, agent):
        net = agent.actor.module[0].module
        names = list(agent.run_context().causal.action_names)
        for _ in range(batches):
            batch, intrinsic = _reweighted(agent.collect(), intrinsic_scale)
            obs = batch["observation"].reshape(-1, *agent.obs_shape)
            log_p0 = _log_probs(net, obs)
            with torch.no_grad():
                advantage = agent.updater.advantage(batch.clone())["advantage"]
            episodes, successes = int(batch["next", "done"].sum()), episode_successes(batch)
            t0 = time.perf_counter()
            stats = loop._step(batch)
            seconds = time.perf_counter() - t0
            log_p1 = _log_probs(net, obs)
            kl = _kl(log_p0, log_p1)
            p0, p1 = log_p0.exp(), log_p1.exp()
            effects.append(UpdateEffect(loop.frames, episodes, successes,
                                        float(intrinsic.mean()) if intrinsic is not None else 0.0,
                                        float(advantage.std()), float(-(p0 * log_p0).sum(-1).mean()),
                                        float(kl.mean()), float(kl.max()), p0.mean(0).tolist(), p1.mean(0).tolist(),
                                        stats.get("minibatches"), seconds))
    return effects, names


def shuffles(checkpoint: Path, orders: int, intrinsic_scales: list[float],
             algo: dict | None = None) -> dict[float, list[float]]:
    """The run's next update repeated on its next batch with ``orders`` other minibatch orders (the
    shuffle's generator seeded ``0 .. orders - 1``), each from the checkpoint's networks and Adam state,
    per intrinsic reward weight: ``{scale: [KL(before ‖ after) mean, one per order]}``. How likely an
    update of that batch is to move the policy far, rather than what one draw of it did."""
    out = {}
    with _restored(checkpoint, algo) as (_, agent):
        net = agent.actor.module[0].module
        batch = agent.collect()
        obs = batch["observation"].reshape(-1, *agent.obs_shape)
        nets = copy.deepcopy((agent.actor.state_dict(), agent.critic.state_dict()))
        adam = copy.deepcopy(agent.updater.optimizer.state_dict())
        log_p0 = _log_probs(net, obs)
        for scale in intrinsic_scales:
            out[scale] = []
            for order in range(orders):
                agent.actor.load_state_dict(nets[0])
                agent.critic.load_state_dict(nets[1])
                agent.updater.optimizer.load_state_dict(adam)
                agent.updater.generator = torch.Generator().manual_seed(order)
                agent.updater.update(_reweighted(batch.clone(), scale)[0])
                out[scale].append(float(_kl(log_p0, _log_probs(net, obs)).mean()))
    return out


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("checkpoint", type=Path)
    p.add_argument("--batches", type=int, default=1, help="updates to measure after the checkpoint")
    p.add_argument("--intrinsic-scale", type=float, nargs="+", default=[1.0],
                   help="the intrinsic reward's weight in the update, one variant each (1: as the run trained)")
    p.add_argument("--set", nargs="+", default=[], metavar="FIELD=VALUE",
                   help="PPO settings of the update (YAML values: --set target_kl=0.02)")
    p.add_argument("--orders", type=int, default=0,
                   help="repeat the next update with this many other minibatch orders and print each one's KL")
    args = p.parse_args(argv)
    if args.batches < 1:
        p.error(f"--batches must be >= 1, got {args.batches}")
    if args.orders < 0:
        p.error(f"--orders must be >= 0, got {args.orders}")
    algo = algo_settings(args.set)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    torch.set_num_threads(1)
    if args.orders:
        for scale, kls in shuffles(args.checkpoint, args.orders, args.intrinsic_scale, algo).items():
            kls = sorted(kls)
            log.info("intrinsic scale %g, settings %s, %d minibatch orders: KL mean per order %s; median %.3f, "
                     "above 0.5 in %d", scale, algo or "as the run's", len(kls), " ".join(f"{k:.3f}" for k in kls),
                     kls[len(kls) // 2], sum(k > 0.5 for k in kls))
        return
    for scale in args.intrinsic_scale:
        effects, names = probe(args.checkpoint, args.batches, scale, algo)
        log.info("intrinsic scale %g, settings %s:", scale, algo or "as the run's")
        for e in effects:
            log.info("  %s", e.line(names))


if __name__ == "__main__":
    main()
