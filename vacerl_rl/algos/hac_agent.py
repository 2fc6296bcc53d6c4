"""The HAC agent (Levy et al. 2019): levels of goal-conditioned DDPG, each trained with :class:`HACLoss`.

The lowest level acts in the env; every level above proposes a subgoal in goal space (the
achieved-goal coordinates) for the level below, which gets ``H`` attempts to reach it. One
:meth:`HACAgent.run_episode` builds, per level, the transitions of HAC's reference code
(docs/design.md, "HAC"):

* **hindsight action**: a missed subgoal is replaced by the state the level below actually reached;
  reward 0 and ``terminated`` when the level's goal is reached, else -1;
* **hindsight goal**: per attempt sequence, the last achieved goal and ``her_goals - 1`` more drawn
  from the sequence each relabel the transitions up to it;
* **subgoal testing** (rate ``test_rate``): the levels below act without noise; a tested subgoal
  still missed after the level below used all its ``H`` attempts gives reward ``-H`` and
  ``terminated``.

Exploration: a random action or subgoal with probability ``random_prob`` (the subgoal from a
:class:`~vacerl_rl.transforms.CausalSubgoalSampler` when one is given: VACERL-HAC), otherwise the
policy plus Gaussian noise.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.data.replay_buffers.samplers import RandomSampler
from torchrl.envs import EnvBase
from torchrl.envs.utils import step_mdp

from vacerl_rl._checks import check
from vacerl_rl._torchrl_private import buffer_state_holds_data
from vacerl_rl.algos.goal_models import ActorCriticOptimizer, RunningNorm, make_goal_actor, make_goal_critic
from vacerl_rl.algos.hac import HACLoss
from vacerl_rl.envs.goal_space import GoalSpace
from vacerl_rl.evaluation import evaluate_episodes
from vacerl_rl.transforms.causal_subgoal import CausalSubgoalSampler

__all__ = ["HACConfig", "HACLevel", "HACAgent"]

log = logging.getLogger(__name__)


@dataclass
class HACConfig:
    """HAC's settings (the ``algo=hac`` schema); sources in brackets.

    The networks and the learning settings are the DDPG+HER baseline's (:class:`~vacerl_rl.algos.ddpg_her.DDPGHERConfig`,
    rl-baselines3-zoo's FetchReach entry), as the paper sets them for every level; the hierarchy's
    own settings are those of HAC's reference code.

    Attributes:
        name: the algorithm (``hac``).
        levels: levels of the hierarchy [the paper: three].
        horizon: ``H``, attempts per level [5: ``H^levels = 125`` covers the paper's 100-step Fetch
            episode; the reference uses 10 with episodes of ``H^(levels-1)`` times a small factor].
        hidden: width of the actor and critic layers [DDPG+HER: 64; reference: 64].
        layers: hidden layers [DDPG+HER: 2; reference: 3].
        lr: Adam learning rate of actors and critics [DDPG+HER and reference: 1e-3].
        gamma: discount [DDPG+HER: 0.95; reference: 0.98].
        batch_size: transitions per update [DDPG+HER: 256; reference: 1024].
        updates: gradient steps per level after each episode [reference: 40].
        buffer_size: transitions kept per level [reference: a few hundred episodes' worth].
        random_prob: probability of a uniform random action or subgoal [reference: 0.2].
        action_noise: Gaussian noise of the lowest level, times the action's half range [reference: 0.1].
        subgoal_noise: Gaussian noise of the upper levels, times the goal box's half range [reference: 0.03].
        test_rate: probability of testing a proposed subgoal [reference: 0.3].
        her_goals: hindsight goals per attempt sequence, the last achieved one included [reference: 3].
    """

    name: str = "hac"
    levels: int = 3
    horizon: int = 5
    hidden: int = 64
    layers: int = 2
    lr: float = 1e-3
    gamma: float = 0.95
    batch_size: int = 256
    updates: int = 40
    buffer_size: int = 200_000
    random_prob: float = 0.2
    action_noise: float = 0.1
    subgoal_noise: float = 0.03
    test_rate: float = 0.3
    her_goals: int = 3

    def __post_init__(self) -> None:
        for k in ("levels", "horizon", "hidden", "layers", "batch_size", "buffer_size", "her_goals"):
            check(f"algo.{k}", getattr(self, k), int(getattr(self, k)) >= 1, "an integer >= 1")
        check("algo.updates", self.updates, int(self.updates) >= 0, "an integer >= 0")
        check("algo.lr", self.lr, self.lr > 0, "a number > 0")
        check("algo.gamma", self.gamma, 0 < self.gamma <= 1, "a number in (0, 1]")
        for k in ("random_prob", "test_rate"):
            check(f"algo.{k}", getattr(self, k), 0 <= getattr(self, k) <= 1, "a number in [0, 1]")
        for k in ("action_noise", "subgoal_noise"):
            check(f"algo.{k}", getattr(self, k), getattr(self, k) >= 0, "a number >= 0")


class HACLevel:
    """One level: its actor and bounded critic, :class:`HACLoss`, two Adam optimisers and a replay
    buffer of transitions (``observation``, ``desired_goal``, ``action`` and ``next``). ``subgoals``:
    the level's actions are subgoals (an upper level)."""

    def __init__(self, obs_dim: int, goal_dim: int, low: torch.Tensor, high: torch.Tensor, cfg: HACConfig,
                 subgoals: bool = False) -> None:
        self.low, self.high = low.float(), high.float()
        self.half_range = (self.high - self.low) / 2
        #: running statistics of the observations and goals this level stores (shared by actor and critic)
        self.norms = [RunningNorm(obs_dim), RunningNorm(goal_dim)]
        self.actor = make_goal_actor(obs_dim, goal_dim, self.low, self.high, cfg.hidden, cfg.layers, norms=self.norms)
        # an upper level's action is a subgoal: its critic whitens it with the goals' statistics
        critic_norms = self.norms + [self.norms[1]] if subgoals else self.norms
        self.critic = make_goal_critic(obs_dim, goal_dim, int(low.numel()), cfg.hidden, cfg.layers,
                                       horizon=cfg.horizon, norms=critic_norms)
        self.loss = HACLoss(self.actor, self.critic, horizon=cfg.horizon, gamma=cfg.gamma)
        self.optim = ActorCriticOptimizer(self.loss, cfg.lr)
        # no batch_size here: update() asks for min(batch_size, stored), which torchrl warns about when it
        # differs from a constructor's batch_size
        self.buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(cfg.buffer_size), sampler=RandomSampler())

    def store(self, transitions: TensorDictBase) -> None:
        """Adds transitions to the buffer and their observations and goals to the statistics."""
        self.buffer.extend(transitions)
        self.norms[0].update(transitions["observation"])
        self.norms[1].update(transitions["desired_goal"])

    def act(self, obs: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            td = self.actor(TensorDict({"observation": obs, "desired_goal": goal}, []))
        return td["action"]

    def update(self, steps: int, batch_size: int) -> dict[str, float]:
        """``steps`` gradient steps on batches of ``min(batch_size, stored)`` transitions."""
        n = len(self.buffer)
        if n == 0 or steps == 0:
            return {}
        la = lv = 0.0
        for _ in range(steps):
            a, v = self.optim.step(self.buffer.sample(min(batch_size, n)))
            la, lv = la + a, lv + v
        return {"loss_actor": la / steps, "loss_value": lv / steps}

    def state_dict(self) -> dict:
        return {"loss": self.loss.state_dict(), "optim": self.optim.state_dict(), "buffer": self.buffer.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.loss.load_state_dict(state["loss"])
        self.optim.load_state_dict(state["optim"])
        if buffer_state_holds_data(state["buffer"]):
            self.buffer.load_state_dict(state["buffer"])


def _transition(obs, goal, action, next_obs, reward: float, terminated: bool) -> dict:
    return {"observation": obs, "desired_goal": goal, "action": action,
            "next": {"observation": next_obs, "desired_goal": goal, "reward": torch.tensor([float(reward)]),
                     "done": torch.tensor([bool(terminated)]), "terminated": torch.tensor([bool(terminated)])}}


class HACAgent:
    """A HAC hierarchy acting in a Fetch env built by :func:`~vacerl_rl.envs.make_env`.

    Args:
        env: the env (unbatched; ``observation``, ``achieved_goal``, ``desired_goal``).
        cfg: the settings.
        goal_space: the subgoal box and the reached test (:func:`~vacerl_rl.envs.goal_space.fetch_goal_space`).
        subgoal_sampler: with it, the upper levels' random subgoals come from the causal tree with
            its ``fraction`` (VACERL-HAC); ``None``: uniform in the box (HAC).
        generator: the agent's exploration draws.

    Examples:
        >>> from vacerl_rl.envs import make_env
        >>> from vacerl_rl.envs.goal_space import fetch_goal_space
        >>> env = make_env("FetchReach", seed=0)
        >>> agent = HACAgent(env, HACConfig(levels=2, horizon=3, updates=1, batch_size=8), fetch_goal_space(env))
        >>> episode = agent.run_episode(train=True)
        >>> episode.batch_size[0] <= 9, [len(level.buffer) > 0 for level in agent.levels]
        (True, [True, True])
    """

    def __init__(self, env: EnvBase, cfg: HACConfig, goal_space: GoalSpace,
                 subgoal_sampler: CausalSubgoalSampler | None = None, generator: torch.Generator | None = None) -> None:
        self.env, self.cfg, self.goal_space = env, cfg, goal_space
        self.subgoal_sampler = subgoal_sampler
        self.generator = generator if generator is not None else torch.Generator().manual_seed(0)
        obs_dim = int(env.observation_spec["observation"].shape[-1])
        goal_dim = int(env.observation_spec["desired_goal"].shape[-1])
        spec = env.action_spec
        bounds = [(spec.space.low.float(), spec.space.high.float())]
        bounds += [(goal_space.low, goal_space.high)] * (cfg.levels - 1)
        self.levels = [HACLevel(obs_dim, goal_dim, lo, hi, cfg, subgoals=i > 0) for i, (lo, hi) in enumerate(bounds)]
        self.frames = 0
        self.top_subgoals: list[torch.Tensor] = []

    # ------------------------------------------------------------------ acting
    def _rand(self) -> float:
        return float(torch.rand((), generator=self.generator))

    def _choose(self, i: int, obs: torch.Tensor, goal: torch.Tensor, deterministic: bool) -> torch.Tensor:
        a = self._draw(i, obs, goal, deterministic)
        if i == len(self.levels) - 1 and i > 0:
            self.top_subgoals.append(a.clone())
        return a

    def _draw(self, i: int, obs: torch.Tensor, goal: torch.Tensor, deterministic: bool) -> torch.Tensor:
        level = self.levels[i]
        if deterministic:
            return level.act(obs, goal)
        if self._rand() < self.cfg.random_prob:
            if i > 0 and self.subgoal_sampler is not None:
                return self.subgoal_sampler.random_subgoal(1)[0]
            u = torch.rand(level.low.shape, generator=self.generator)
            return level.low + u * (level.high - level.low)
        noise = self.cfg.action_noise if i == 0 else self.cfg.subgoal_noise
        a = level.act(obs, goal) + noise * level.half_range * torch.randn(level.low.shape, generator=self.generator)
        return torch.maximum(torch.minimum(a, level.high), level.low)

    def collect(self) -> TensorDictBase:
        """One training episode (:meth:`run_episode`)."""
        return self.run_episode(train=True)

    def evaluate(self, env: EnvBase, episodes: int) -> dict[str, float]:
        """Deterministic episodes on ``env`` (every level without noise, nothing stored),
        scored by :func:`~vacerl_rl.evaluation.evaluate_episodes`."""
        return evaluate_episodes(lambda: self.run_episode(train=False, env=env), episodes)

    def shutdown(self) -> None:
        """Nothing to release (the loop's interface)."""

    def run_episode(self, train: bool = True, env: EnvBase | None = None) -> TensorDictBase:
        """One episode from a fresh reset (the top level's goal is the env's ``desired_goal``).

        With ``train`` the levels explore and store their transitions; without, every level acts
        deterministically and nothing is stored. ``env`` defaults to the agent's own. Returns the env steps as a ``[T]`` TensorDict
        (``observation``, ``action``, ``next``) whose last step carries ``("next", "done")``; its
        ``("next", "success")`` says whether the top goal was reached.
        """
        self._steps: list[TensorDictBase] = []
        #: the subgoals the top level proposed in this episode (the paper's appendix figure)
        self.top_subgoals: list[torch.Tensor] = []
        self._store: list[list[dict]] = [[] for _ in self.levels]
        self._env = env if env is not None else self.env
        self._td = self._env.reset()
        self._env_done = False
        top = len(self.levels) - 1
        self._run_level(top, self._td["desired_goal"].clone(), [], testing=not train, train=train)
        episode = torch.stack(self._steps)
        episode["next", "done"][-1] = True
        episode["collector", "traj_ids"] = torch.zeros(episode.shape[0], dtype=torch.long)
        if train:
            self.frames += episode.shape[0]
            for level, items in zip(self.levels, self._store):
                if items:
                    level.store(torch.stack([TensorDict(t, []) for t in items]))
        return episode

    def _achieved(self) -> torch.Tensor:
        return self._td["achieved_goal"]

    def _run_level(self, i: int, goal: torch.Tensor, upper_goals: list, testing: bool, train: bool) -> bool:
        """Level ``i`` pursues ``goal`` for up to ``H`` attempts; returns whether it used them all
        (the attempts ran out with no goal of this level or above reached and the episode going on)."""
        H, gs = self.cfg.horizon, self.goal_space
        sequence: list[dict] = []  # this attempt sequence, for the hindsight goal transitions
        exhausted = False
        for attempt in range(H):
            obs = self._td["observation"].clone()
            action = self._choose(i, obs, goal, deterministic=testing)
            if i == 0:
                step = self._td.clone()
                step["action"] = action
                step = self._env.step(step)
                self._steps.append(step.select("observation", "achieved_goal", "desired_goal", "action",
                                               ("next", "done"), ("next", "success"), ("next", "reward"),
                                               ("next", "achieved_goal"), ("next", "observation")))
                self._env_done = bool(step["next", "done"])
                self._td = step_mdp(step)
                hindsight_action = action
            else:
                test_sub = testing or (train and self._rand() < self.cfg.test_rate)
                lower_exhausted = self._run_level(i - 1, action, [goal, *upper_goals], testing=test_sub, train=train)
                reached_sub = bool(gs.reached(self._achieved(), action))
                hindsight_action = action if reached_sub else self._achieved().clone()
                if train and test_sub and not reached_sub and lower_exhausted:
                    self._store[i].append(_transition(obs, goal, action, self._td["observation"].clone(),
                                                      -float(H), True))
            achieved = self._achieved().clone()
            reached = bool(gs.reached(achieved, goal))
            if train:
                self._store[i].append(_transition(obs, goal, hindsight_action, self._td["observation"].clone(),
                                                  0.0 if reached else -1.0, reached))
                sequence.append({"obs": obs, "action": hindsight_action, "next_obs": self._td["observation"].clone(),
                                 "achieved": achieved})
            upper_reached = any(bool(gs.reached(achieved, g)) for g in upper_goals)
            if reached or upper_reached or self._env_done:
                break
        else:
            exhausted = True
        if train and sequence:
            self._hindsight_goals(i, sequence)
        return exhausted

    def _hindsight_goals(self, i: int, sequence: list[dict]) -> None:
        """Relabels the attempt sequence with ``her_goals`` of its achieved goals (the last one
        included): each relabels the transitions up to the one that achieved it."""
        n = len(sequence)
        k = min(self.cfg.her_goals, n)
        picks = torch.randint(n, (k - 1,), generator=self.generator).tolist() + [n - 1]
        achieved = torch.stack([s["achieved"] for s in sequence])
        for idx in sorted(picks):
            new_goal = achieved[idx]
            reached = self.goal_space.reached(achieved[: idx + 1], new_goal)
            for t in range(idx + 1):
                s = sequence[t]
                self._store[i].append(_transition(s["obs"], new_goal.clone(), s["action"], s["next_obs"],
                                                  0.0 if bool(reached[t]) else -1.0, bool(reached[t])))

    # ------------------------------------------------------------------ learning
    def update(self, frames: int = 0) -> dict[str, float]:
        """``updates`` gradient steps per level after an episode (of ``frames`` frames, not used:
        HAC counts updates per episode); the mean losses per level and the mean subgoal the top
        level proposed in the episode."""
        stats: dict[str, float] = {}
        if self.top_subgoals:
            for axis, v in zip("xyz", torch.stack(self.top_subgoals).mean(0).tolist()):
                stats[f"top_subgoal_{axis}"] = v
        for i, level in enumerate(self.levels):
            for k, v in level.update(self.cfg.updates, self.cfg.batch_size).items():
                stats[f"level{i}/{k}"] = v
        return stats

    def state_dict(self) -> dict:
        return {"levels": [lv.state_dict() for lv in self.levels], "frames": self.frames,
                "generator": self.generator.get_state()}

    def load_state_dict(self, state: dict) -> None:
        for lv, s in zip(self.levels, state["levels"]):
            lv.load_state_dict(s)
        self.frames = int(state["frames"])
        self.generator.set_state(state["generator"])
