"""PPO through TorchRL: actor-critic models and the GAE + ClipPPOLoss update.

The paper's backbone is stable-baselines3's PPO with entropy coefficient 0.001; the defaults of
:class:`PPOConfig` are SB3's. The agent that drives these pieces in the training loop is
:class:`~vacerl_rl.agents.PPOAgent`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Optional

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.envs import EnvBase
from torchrl.modules import ProbabilisticActor, ValueOperator
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from vacerl_rl._checks import check
from vacerl_rl._torchrl_private import have_cpp_compiler

__all__ = ["COMPILE_MIN_FRAMES", "PPOConfig", "ObsEncoder", "make_ppo_models", "PPOUpdater", "resolve_compile"]

log = logging.getLogger(__name__)

#: the run length from which ``algo.compile=null`` compiles the update (compiling takes 1-32 s once per process)
COMPILE_MIN_FRAMES = 100_000
#: the observation kinds whose update runs faster compiled
COMPILE_OBS_KINDS = ("vector", "grid")


def resolve_compile(cfg: "PPOConfig", obs_kind: str, frames: int) -> bool:
    """``cfg.compile``, or with ``None`` whether this run's update is compiled: vector and grid
    observations, at least :data:`COMPILE_MIN_FRAMES` frames.

    Examples:
        >>> resolve_compile(PPOConfig(), "grid", 2_000_000), resolve_compile(PPOConfig(), "pixels", 2_000_000)
        (True, False)
        >>> resolve_compile(PPOConfig(compile=True), "vector", 5000)
        True
    """
    if cfg.compile is False:
        return False
    if cfg.compile is None and not (obs_kind in COMPILE_OBS_KINDS and int(frames) >= COMPILE_MIN_FRAMES):
        return False
    if not have_cpp_compiler():
        if cfg.compile:
            raise ValueError("algo.compile=true needs the C++ compiler torch.compile builds with, and none was "
                             "found (install g++ or set CXX); valid without one: algo.compile=false")
        log.warning("no C++ compiler for torch.compile: the PPO update runs eager (algo.compile=null)")
        return False
    return True


@dataclass
class PPOConfig:
    """PPO hyperparameters (stable-baselines3 defaults, entropy 0.001 as in the paper); the
    ``algo`` config group's schema (``algo=ppo``).

    Attributes:
        name: the algorithm (``ppo``).
        num_envs: envs per collector (stepped as one batch).
        n_steps: frames per env per rollout (SB3 ``n_steps``); a batch is ``num_envs * n_steps``.
        batch_size: minibatch size.
        n_epochs: passes over each batch.
        lr: Adam learning rate.
        gamma: discount.
        gae_lambda: GAE lambda.
        clip_range: PPO clip epsilon.
        ent_coef: entropy bonus coefficient.
        vf_coef: value loss coefficient.
        max_grad_norm: gradient clipping norm.
        normalize_advantage: normalise advantages per minibatch.
        hidden: width of the MLP layers.
        target_kl: stop an update's epochs at the first minibatch whose approximate KL from the
            rollout's policy (torchrl's ``kl_approx``) exceeds ``1.5 * target_kl``, before its step
            (stable-baselines3's rule); ``None``: never (SB3's default, the paper's PPO).
        compile: ``torch.compile`` the loss and the clipped optimiser step (:class:`PPOUpdater`).
            ``None``: on for vector and grid observations in runs of at least
            :data:`COMPILE_MIN_FRAMES` frames, where it pays for its compile time; off for
            MiniHack's pixels (``task.minihack_obs_key=pixel_crop``), whose CNN update gains nothing
            from it (docs/design.md, "Speed").
    """

    name: str = "ppo"
    num_envs: int = 1
    n_steps: int = 2048
    batch_size: int = 64
    n_epochs: int = 10
    lr: float = 3e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.001
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    normalize_advantage: bool = True
    hidden: int = 64
    target_kl: Optional[float] = None
    compile: Optional[bool] = None

    def __post_init__(self) -> None:
        for k in ("num_envs", "n_steps", "batch_size", "n_epochs", "hidden"):
            check(f"algo.{k}", getattr(self, k), int(getattr(self, k)) >= 1, "an integer >= 1")
        check("algo.lr", self.lr, self.lr > 0, "a number > 0")
        check("algo.gamma", self.gamma, 0 < self.gamma <= 1, "a number in (0, 1]")
        check("algo.gae_lambda", self.gae_lambda, 0 <= self.gae_lambda <= 1, "a number in [0, 1]")
        check("algo.clip_range", self.clip_range, self.clip_range > 0, "a number > 0")
        for k in ("ent_coef", "vf_coef"):
            check(f"algo.{k}", getattr(self, k), getattr(self, k) >= 0, "a number >= 0")
        check("algo.max_grad_norm", self.max_grad_norm, self.max_grad_norm > 0, "a number > 0")
        check("algo.target_kl", self.target_kl, self.target_kl is None or self.target_kl > 0,
              "a number > 0, or null (no early stop)")


class ObsEncoder(nn.Module):
    """Feature extractor by observation kind.

    ``vector``: identity (flat float); ``grid``: a small CNN for the 7×7×3 MiniGrid view;
    ``pixels``: a CNN for downsampled MiniHack images (H×W×3 in [0, 1]).

    Examples:
        >>> enc = ObsEncoder("grid", (7, 7, 3))
        >>> enc(torch.zeros(5, 7, 7, 3)).shape
        torch.Size([5, 64])
    """

    def __init__(self, kind: str, obs_shape: tuple[int, ...]) -> None:
        super().__init__()
        self.kind = kind
        if kind == "vector":
            self.net = nn.Flatten(-len(obs_shape)) if len(obs_shape) > 1 else nn.Identity()
            self.out_dim = int(torch.Size(obs_shape).numel())
        elif kind == "grid":
            self.net = nn.Sequential(
                nn.Conv2d(obs_shape[-1], 16, 2), nn.ReLU(), nn.MaxPool2d(2),
                nn.Conv2d(16, 32, 2), nn.ReLU(), nn.Conv2d(32, 64, 2), nn.ReLU(), nn.Flatten(),
            )
        elif kind == "pixels":
            self.net = nn.Sequential(
                nn.Conv2d(obs_shape[-1], 16, 3, stride=2), nn.ReLU(),
                nn.Conv2d(16, 32, 3, stride=2), nn.ReLU(),
                nn.Conv2d(32, 32, 3, stride=1), nn.ReLU(), nn.Flatten(),
            )
        else:
            raise ValueError(f"Unknown observation kind {kind!r}; valid: vector, grid, pixels")
        if kind != "vector":
            with torch.no_grad():
                self.out_dim = int(self._conv(torch.zeros(1, *obs_shape)).shape[-1])

    def _conv(self, x: torch.Tensor) -> torch.Tensor:
        lead = x.shape[:-3]
        x = x.reshape(-1, *x.shape[-3:]).permute(0, 3, 1, 2)
        return self.net(x).reshape(*lead, -1)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        if self.kind == "vector":
            return self.net(obs)
        return self._conv(obs)


def _head(in_dim: int, hidden: int, out_dim: int, out_gain: float) -> nn.Sequential:
    net = nn.Sequential(nn.Linear(in_dim, hidden), nn.Tanh(), nn.Linear(hidden, hidden), nn.Tanh(),
                        nn.Linear(hidden, out_dim))
    for m in net:
        if isinstance(m, nn.Linear):
            nn.init.orthogonal_(m.weight, gain=2 ** 0.5)
            nn.init.zeros_(m.bias)
    nn.init.orthogonal_(net[-1].weight, gain=out_gain)
    return net


def make_ppo_models(
    env: EnvBase, obs_kind: str, hidden: int = 64, obs_key: str = "observation"
) -> tuple[ProbabilisticActor, ValueOperator]:
    """Builds a categorical actor and a value network for a discrete-action env.

    Actor and critic have separate encoders and two tanh layers of ``hidden`` units, initialised
    orthogonally as in stable-baselines3.

    Args:
        env: the env (reads its observation and action specs).
        obs_kind: ``"vector" | "grid" | "pixels"`` (see :class:`ObsEncoder`).
        hidden: MLP width.
        obs_key: observation key.

    Returns:
        ``(actor, critic)``: the actor writes ``"action"`` and ``"sample_log_prob"``; the critic
        writes ``"state_value"``.
    """
    obs_shape = tuple(env.observation_spec[obs_key].shape[len(env.batch_size):])
    n_actions = int(env.action_spec.space.n)
    enc_a, enc_c = ObsEncoder(obs_kind, obs_shape), ObsEncoder(obs_kind, obs_shape)
    actor_net = nn.Sequential(enc_a, _head(enc_a.out_dim, hidden, n_actions, 0.01))
    critic_net = nn.Sequential(enc_c, _head(enc_c.out_dim, hidden, 1, 1.0))
    actor = ProbabilisticActor(
        TensorDictModule(actor_net, in_keys=[obs_key], out_keys=["logits"]),
        in_keys=["logits"],
        spec=env.full_action_spec_unbatched["action"] if hasattr(env, "full_action_spec_unbatched") else None,
        distribution_class=torch.distributions.Categorical,
        return_log_prob=True,
    )
    critic = ValueOperator(critic_net, in_keys=[obs_key])
    return actor, critic


class PPOUpdater:
    """One PPO update on a collected batch: GAE, shuffled minibatches, ClipPPOLoss.

    Args:
        actor: the policy (from :func:`make_ppo_models`).
        critic: the value network.
        cfg: the hyperparameters.
        generator: the RNG of the minibatch shuffles.
        compile: run the loss and the clipped Adam step through ``torch.compile`` (the same
            update, other floating-point rounding; compiled once per process).

    Examples:
        >>> from vacerl_rl.envs import make_env
        >>> env = make_env("FL-4x4", seed=0)
        >>> actor, critic = make_ppo_models(env, "vector")
        >>> updater = PPOUpdater(actor, critic, PPOConfig(n_epochs=1))
        >>> with torch.no_grad():
        ...     batch = env.rollout(64, actor)
        >>> stats = updater.update(batch)
        >>> sorted(stats)[:2]
        ['loss_critic', 'loss_entropy']
    """

    def __init__(self, actor: ProbabilisticActor, critic: ValueOperator, cfg: PPOConfig,
                 generator: torch.Generator | None = None, compile: bool = False) -> None:
        self.cfg = cfg
        self.actor, self.critic = actor, critic
        self.advantage = GAE(gamma=cfg.gamma, lmbda=cfg.gae_lambda, value_network=critic,
                             average_gae=False)
        self.loss = ClipPPOLoss(
            actor, critic, clip_epsilon=cfg.clip_range, entropy_coeff=cfg.ent_coef,
            critic_coeff=cfg.vf_coef, loss_critic_type="l2",
            normalize_advantage=cfg.normalize_advantage,
            functional=False,  # the modules themselves, not a swapped-in copy of their parameters per call
        )
        self._params = list(self.loss.parameters())
        # foreach: one kernel per op over all parameters; the same numbers as the per-tensor loop
        self.optimizer = torch.optim.Adam(self._params, lr=cfg.lr, eps=1e-5, foreach=True)
        self.generator = generator
        #: whether the last :meth:`update` stopped at ``target_kl``
        self.last_stopped_early = False
        self.compiled = bool(compile)
        # dynamic=False: a new shape (a last, shorter minibatch; another task in the same process)
        # compiles its own static graph rather than one with symbolic shapes
        self._loss = torch.compile(self.loss, dynamic=False) if compile else self.loss
        self._clip_and_step = (torch.compile(self._clip_and_step_eager, dynamic=False) if compile
                               else self._clip_and_step_eager)

    def _clip_and_step_eager(self) -> None:
        nn.utils.clip_grad_norm_(self._params, self.cfg.max_grad_norm)
        self.optimizer.step()

    def update(self, batch: TensorDictBase) -> dict[str, float]:
        """GAE once, then ``n_epochs`` of shuffled minibatch updates (fewer where ``target_kl`` stops
        them); returns the mean losses (and ``minibatches``, the steps taken, with ``target_kl``)."""
        cfg = self.cfg
        with torch.no_grad():  # advantages once per rollout, as stable-baselines3 does
            data = self.advantage(batch).reshape(-1)
        n = data.shape[0]
        totals = torch.zeros(3)
        count = 0
        stop_kl = None if cfg.target_kl is None else 1.5 * cfg.target_kl
        self.last_stopped_early = False
        for _ in range(cfg.n_epochs):
            shuffled = data[torch.randperm(n, generator=self.generator)]
            for start in range(0, n, cfg.batch_size):
                out = self._loss(shuffled[start:start + cfg.batch_size])
                if stop_kl is not None and float(out["kl_approx"]) > stop_kl:
                    self.last_stopped_early = True
                    break
                loss = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                self._clip_and_step()
                totals += torch.stack([out["loss_objective"], out["loss_critic"], out["loss_entropy"]]).detach()
                count += 1
            if self.last_stopped_early:
                break
        totals = (totals / max(count, 1)).tolist()
        stats = dict(zip(("loss_objective", "loss_critic", "loss_entropy"), totals))
        if stop_kl is not None:  # how far the update went before the KL stopped it
            stats["minibatches"] = float(count)
        return stats

    def state_dict(self) -> dict:
        return {"loss": self.loss.state_dict(), "optimizer": self.optimizer.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.loss.load_state_dict(state["loss"])
        self.optimizer.load_state_dict(state["optimizer"])
