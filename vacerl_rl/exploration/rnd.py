"""``exploration=rnd``: torchrl's ``RNDTransform`` and ``RNDLoss``, the bonus scaled by ``alpha``."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from torch import nn
from torchrl.envs.transforms import Compose, RNDTransform
from torchrl.objectives import RNDLoss

from vacerl_rl._checks import check
from vacerl_rl.algos.ppo import ObsEncoder
from vacerl_rl.exploration.base import ExplorationConfig, ExplorationMethod, RunContext
from vacerl_rl.exploration.registry import register
from vacerl_rl.transforms import AddIntrinsicReward

__all__ = ["RNDConfig", "RNDExploration"]


@dataclass
class RNDConfig(ExplorationConfig):
    """Attributes:
        alpha: bonus scale (the prediction error is normalised by torchrl's running statistics).
        lr: the predictor's Adam learning rate.
        epochs: passes of the predictor over each batch.
    """

    name: str = "rnd"
    alpha: float = 0.001
    lr: float = 1e-4
    epochs: int = 4

    def __post_init__(self) -> None:
        check("exploration.alpha", self.alpha, self.alpha >= 0, "a number >= 0")
        check("exploration.lr", self.lr, self.lr > 0, "a number > 0")
        check("exploration.epochs", self.epochs, int(self.epochs) >= 1, "an integer >= 1")


@register
class RNDExploration(ExplorationMethod):
    """Random network distillation: the bonus of the next observation, the predictor trained after
    every PPO update on the same batch."""

    name = "rnd"
    provides = frozenset({"reward"})
    config_class = RNDConfig

    def __init__(self, cfg: RNDConfig, ctx: RunContext) -> None:
        super().__init__(cfg, ctx)
        target, predictor = self._net(), self._net()
        self.optimizer = torch.optim.Adam(predictor.parameters(), lr=cfg.lr)
        self.rnd = RNDTransform(target, predictor)
        self.loss: RNDLoss | None = None  # built after the first batch, sharing the transform's obs statistics
        self.transform = Compose(self.rnd, AddIntrinsicReward(scale=cfg.alpha))

    def _net(self) -> nn.Module:
        enc = ObsEncoder(self.ctx.obs_kind, self.ctx.obs_shape)
        return nn.Sequential(enc, nn.Linear(enc.out_dim, 128), nn.ReLU(), nn.Linear(128, 64))

    def after_update(self, batch: TensorDictBase) -> dict[str, float]:
        if self.loss is None:
            self.loss = RNDLoss(self.rnd.predictor_network, self.rnd.target_network, obs_rms=self.rnd.obs_rms)
        data = batch.reshape(-1)
        n, bs = data.shape[0], max(int(self.ctx.minibatch), 256)
        loss = torch.zeros(())
        for _ in range(int(self.cfg.epochs)):
            perm = torch.randperm(n, generator=self.ctx.generator)
            for s in range(0, n, bs):
                loss = self.loss(data[perm[s:s + bs]])["loss_predictor"]
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                self.optimizer.step()
        return {"loss_rnd": float(loss.detach())}

    def state_dict(self) -> dict:
        return {**super().state_dict(), "optimizer": self.optimizer.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        super().load_state_dict(state)
        self.optimizer.load_state_dict(state["optimizer"])
