"""``exploration=cai``: causal action influence on reaching the goal (Seitzer et al. 2021), fit every round."""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs.transforms import Compose

from vacerl_rl._checks import check
from vacerl_rl.exploration.base import ExplorationConfig, ExplorationMethod, Round, RunContext
from vacerl_rl.exploration.registry import register
from vacerl_rl.transforms import AddIntrinsicReward, CAIRewardTransform, goal_reached_later

__all__ = ["CAIConfig", "CAIExploration"]

log = logging.getLogger(__name__)


@dataclass
class CAIConfig(ExplorationConfig):
    """Attributes:
        alpha: bonus scale.
        hidden: width of the MLP.
        epochs: training passes per round.
        window: the most recent steps it is trained on.
    """

    name: str = "cai"
    alpha: float = 0.001
    hidden: int = 64
    epochs: int = 20
    window: int = 20000

    def __post_init__(self) -> None:
        check("exploration.alpha", self.alpha, self.alpha >= 0, "a number >= 0")
        for k in ("hidden", "epochs", "window"):
            check(f"exploration.{k}", getattr(self, k), int(getattr(self, k)) >= 1, "an integer >= 1")


@register
class CAIExploration(ExplorationMethod):
    """Keeps a window of recent steps labelled "the goal was reached later in the episode" and fits
    :class:`~vacerl_rl.transforms.CAIRewardTransform` on it every round (rounds as VACERL's)."""

    name = "cai"
    provides = frozenset({"reward"})
    config_class = CAIConfig
    uses_rounds = True

    def __init__(self, cfg: CAIConfig, ctx: RunContext) -> None:
        super().__init__(cfg, ctx)
        obs_dim = int(torch.Size(ctx.obs_shape).numel())
        self.bonus = CAIRewardTransform(obs_dim, ctx.n_actions, alpha=cfg.alpha, hidden=cfg.hidden)
        self.transform = Compose(self.bonus, AddIntrinsicReward())
        self.window = TensorDictReplayBuffer(storage=LazyTensorStorage(int(cfg.window)))

    def observe(self, batch: TensorDictBase) -> None:
        flat = batch.reshape(-1)
        self.window.extend(TensorDict({"observation": flat["observation"], "action": flat["action"],
                                       "label": goal_reached_later(batch).reshape(-1)}, batch_size=flat.batch_size))

    def round(self, index: int, frames: int) -> Round:
        t0 = time.perf_counter()
        data = self.window[:] if len(self.window) else None
        positives = int(data["label"].sum()) if data is not None else 0
        if positives == 0:
            log.warning("CAI round %d at %d frames: no step reached the goal yet; no bonus", index, frames)
        else:
            self.bonus.fit(data["observation"], data["action"], data["label"], epochs=self.cfg.epochs,
                           generator=self.ctx.generator)
        return Round({"round": index, "frames": frames, "episodes": positives, "nodes": 0, "edges": 0,
                      "height": 0, "tree_nodes": 0, "discovery_s": time.perf_counter() - t0})

    def state_dict(self) -> dict:
        return {**super().state_dict(), "window": self.window[:] if len(self.window) else None}

    def load_state_dict(self, state: dict) -> None:
        super().load_state_dict(state)
        if state["window"] is not None:
            self.window.extend(state["window"])
