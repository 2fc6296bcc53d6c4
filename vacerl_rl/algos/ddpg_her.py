"""DDPG+HER through torchrl: ``DDPGLoss``, ``SoftUpdate``, a ``Collector`` and the ``HERReplayBuffer``
of :func:`~vacerl_rl.data.her.make_her_buffer` (future strategy, offsets 1..T)."""

from __future__ import annotations

import logging
from dataclasses import dataclass

from tensordict import TensorDictBase
from tensordict.nn import TensorDictSequential
from torchrl.collectors import Collector
from torchrl.envs import EnvBase
from torchrl.modules import AdditiveGaussianModule, EGreedyModule
from torchrl.objectives import DDPGLoss, SoftUpdate

from vacerl_rl._checks import check
from vacerl_rl._torchrl_private import buffer_state_holds_data, collector_carrier, set_collector_carrier
from vacerl_rl.algos.goal_models import ActorCriticOptimizer, make_goal_actor, make_goal_critic
from vacerl_rl.data.her import make_her_buffer
from vacerl_rl.evaluation import evaluate_policy

__all__ = ["DDPGHERConfig", "DDPGHERAgent"]

log = logging.getLogger(__name__)


@dataclass
class DDPGHERConfig:
    """DDPG+HER settings (the ``algo=ddpg_her`` schema); sources in brackets.

    The defaults are rl-baselines3-zoo's FetchReach entry; ``experiment=fetch/pick_and_place_ddpg_her``
    sets its Push / PickAndPlace entry (3 x 512, batch 2048).

    Attributes:
        name: the algorithm (``ddpg_her``).
        hidden: width of the actor and critic layers [rl-zoo FetchReach: 64].
        layers: hidden layers [rl-zoo FetchReach: 2].
        lr: Adam learning rate of actor and critic [rl-zoo: 1e-3].
        gamma: discount [rl-zoo: 0.95].
        tau: soft target update rate [rl-zoo: 0.05].
        batch_size: transitions per update [rl-zoo FetchReach: 256].
        buffer_size: transitions kept [rl-zoo: 1e6].
        her_ratio: relabelled share of a sample [HER future, k = 4: 0.8].
        learning_starts: frames collected before the first update [rl-zoo: 1000].
        updates_per_frame: gradient steps per collected frame [SB3 train_freq 1, gradient_steps 1].
        noise: Gaussian action noise, times the action's half range [Plappert et al. 2018: 0.2].
        random_prob: probability of a uniform random action [Plappert et al. 2018: 0.3].
    """

    name: str = "ddpg_her"
    hidden: int = 64
    layers: int = 2
    lr: float = 1e-3
    gamma: float = 0.95
    tau: float = 0.05
    batch_size: int = 256
    buffer_size: int = 1_000_000
    her_ratio: float = 0.8
    learning_starts: int = 1000
    updates_per_frame: float = 1.0
    noise: float = 0.2
    random_prob: float = 0.3

    def __post_init__(self) -> None:
        for k in ("hidden", "layers", "batch_size", "buffer_size"):
            check(f"algo.{k}", getattr(self, k), int(getattr(self, k)) >= 1, "an integer >= 1")
        check("algo.learning_starts", self.learning_starts, int(self.learning_starts) >= 0, "an integer >= 0")
        check("algo.lr", self.lr, self.lr > 0, "a number > 0")
        check("algo.gamma", self.gamma, 0 < self.gamma <= 1, "a number in (0, 1]")
        check("algo.tau", self.tau, 0 < self.tau <= 1, "a number in (0, 1]")
        for k in ("her_ratio", "random_prob"):
            check(f"algo.{k}", getattr(self, k), 0 <= getattr(self, k) <= 1, "a number in [0, 1]")
        for k in ("updates_per_frame", "noise"):
            check(f"algo.{k}", getattr(self, k), getattr(self, k) >= 0, "a number >= 0")


class DDPGHERAgent:
    """The DDPG actor and critic, their losses and optimisers, the HER buffer and the exploration policy.

    Args:
        env: the training env (Fetch, from :func:`~vacerl_rl.envs.make_env`).
        cfg: the settings.
        reward_fn: the relabelled transitions' reward (:func:`~vacerl_rl.data.her.compute_reward_fn`).
        episode_steps: the env's episode length: the collector's batches are whole episodes (the
            Fetch tasks end only at their time limit), uniformly random for the first
            ``learning_starts`` frames.

    Examples:
        >>> from vacerl_rl._torchrl_private import gym_env
        >>> from vacerl_rl.data.her import compute_reward_fn
        >>> from vacerl_rl.envs import make_env
        >>> env = make_env("FetchReach", seed=0)
        >>> agent = DDPGHERAgent(env, DDPGHERConfig(batch_size=16, learning_starts=0),
        ...                      compute_reward_fn(gym_env(env).unwrapped.compute_reward), episode_steps=100)
        >>> episode = agent.collect()
        >>> episode.shape, bool(episode["next", "done"][-1]), sorted(agent.update(100))
        (torch.Size([100]), True, ['loss_actor', 'loss_value'])
        >>> agent.shutdown()
    """

    def __init__(self, env: EnvBase, cfg: DDPGHERConfig, reward_fn, episode_steps: int) -> None:
        self.cfg = cfg
        obs_dim = int(env.observation_spec["observation"].shape[-1])
        goal_dim = int(env.observation_spec["desired_goal"].shape[-1])
        spec = env.action_spec
        low, high = spec.space.low.float(), spec.space.high.float()
        self.actor = make_goal_actor(obs_dim, goal_dim, low, high, cfg.hidden, cfg.layers)
        self.critic = make_goal_critic(obs_dim, goal_dim, int(low.numel()), cfg.hidden, cfg.layers)
        noise = AdditiveGaussianModule(spec=spec, sigma_init=1.0, sigma_end=1.0, annealing_num_steps=1,
                                       std=cfg.noise * float((high - low).max() / 2))
        #: the collector's policy: the actor, Gaussian noise, then a uniform action with ``random_prob``
        self.policy = TensorDictSequential(self.actor, noise, EGreedyModule(spec, eps_init=cfg.random_prob,
                                                                            eps_end=cfg.random_prob))
        self.loss = DDPGLoss(self.actor, self.critic, delay_actor=True, delay_value=True)
        self.loss.make_value_estimator(gamma=cfg.gamma)
        self.target_updater = SoftUpdate(self.loss, tau=cfg.tau)
        self.optim = ActorCriticOptimizer(self.loss, cfg.lr)
        self.buffer = make_her_buffer(reward_fn, cfg.buffer_size, cfg.batch_size, her_ratio=cfg.her_ratio)
        self.frames = 0
        self._owed = 0.0  # fractional gradient steps carried to the next batch
        self.episode_steps = int(episode_steps)
        self.collector = Collector(env, self.policy, frames_per_batch=self.episode_steps, total_frames=-1,
                                   init_random_frames=cfg.learning_starts or None, auto_register_policy_transforms=False)
        self._batches = iter(self.collector)

    def collect(self) -> TensorDictBase:
        """The next episode from the collector, stored in the HER buffer; ``[T]``."""
        batch = next(self._batches).reshape(-1)
        self.buffer.extend(batch.exclude("collector"))
        self.frames += batch.numel()
        return batch

    def update(self, frames: int) -> dict[str, float]:
        """``updates_per_frame * frames`` gradient steps (none before ``learning_starts``)."""
        if self.frames < self.cfg.learning_starts:
            return {}
        self._owed += self.cfg.updates_per_frame * frames
        steps = int(self._owed)
        self._owed -= steps
        la = lv = 0.0
        for _ in range(steps):
            a, v = self.optim.step(self.buffer.sample())
            self.target_updater.step()
            la, lv = la + a, lv + v
        return {"loss_actor": la / steps, "loss_value": lv / steps} if steps else {}

    def evaluate(self, env: EnvBase, episodes: int) -> dict[str, float]:
        """The actor without noise on ``env`` (:func:`~vacerl_rl.evaluation.evaluate_policy`)."""
        return evaluate_policy(env, self.actor, episodes, self.episode_steps, deterministic=True)

    def shutdown(self) -> None:
        self.collector.shutdown()

    def state_dict(self) -> dict:
        return {"loss": self.loss.state_dict(), "optim": self.optim.state_dict(), "buffer": self.buffer.state_dict(),
                "frames": self.frames, "owed": self._owed, "collector": self.collector.state_dict(),
                "carrier": collector_carrier(self.collector).clone()}

    def load_state_dict(self, state: dict) -> None:
        self.loss.load_state_dict(state["loss"])
        self.optim.load_state_dict(state["optim"])
        if buffer_state_holds_data(state["buffer"]):
            self.buffer.load_state_dict(state["buffer"])
        self.frames, self._owed = int(state["frames"]), float(state["owed"])
        self.collector.load_state_dict(state["collector"])
        set_collector_carrier(self.collector, state["carrier"])
