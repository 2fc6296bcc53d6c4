"""Gymnasium-level wrappers shared by the task registry.

They run inside the gymnasium env, before torchrl's ``GymWrapper``, so that every worker process of
a collector builds the identical pipeline from ``make_env``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

__all__ = [
    "OneHotObservation",
    "FloatObservation",
    "DownsampleImage",
    "SymbolCodes",
    "RestrictActions",
    "NoisyTVWrapper",
    "SuccessInfo",
]


class OneHotObservation(gym.ObservationWrapper):
    """Turns a ``Discrete(n)`` observation into a float32 one-hot vector of length ``n``."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        if not isinstance(env.observation_space, gym.spaces.Discrete):
            raise TypeError(f"OneHotObservation needs a Discrete observation space, got {env.observation_space}")
        self.n = int(env.observation_space.n)
        self.observation_space = gym.spaces.Box(0.0, 1.0, shape=(self.n,), dtype=np.float32)

    def observation(self, observation: int) -> np.ndarray:
        out = np.zeros(self.n, dtype=np.float32)
        out[int(observation)] = 1.0
        return out


class FloatObservation(gym.ObservationWrapper):
    """Casts (and optionally flattens / scales) a Box observation to float32."""

    def __init__(self, env: gym.Env, flatten: bool = False, scale: float = 1.0) -> None:
        super().__init__(env)
        space = env.observation_space
        shape = (int(np.prod(space.shape)),) if flatten else space.shape
        self.flatten = flatten
        self.scale = scale
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=shape, dtype=np.float32)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        out = np.asarray(observation, dtype=np.float32) * self.scale
        return out.reshape(-1) if self.flatten else out


class DownsampleImage(gym.ObservationWrapper):
    """Strided downsampling of an ``H×W×C`` image observation (MiniHack pixel_crop)."""

    def __init__(self, env: gym.Env, factor: int = 4) -> None:
        super().__init__(env)
        h, w, c = env.observation_space.shape
        self.factor = factor
        self.observation_space = gym.spaces.Box(0, 255, shape=(h // factor, w // factor, c), dtype=np.uint8)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        f = self.factor
        return np.ascontiguousarray(observation[::f, ::f])


class SymbolCodes(gym.ObservationWrapper):
    """Replaces each id of an ``H×W`` symbolic observation (MiniHack's glyphs, chars, colours) by a
    fixed random unit vector of ``dim`` values: an ``H×W×dim`` float32 view.

    One-hot over NLE's 5,977 glyph ids would be too wide and raw ids have no geometry (two views
    that share the floor's id have a cosine near 1 whatever else differs, so SimHash and
    ``is_sim`` lump them together). With unit codes drawn once (the same for every env and run),
    the cosine of two views is the share of cells that hold the same id, off by at most the share of
    differing cells times the largest ``|<code_a, code_b>|`` of two ids in them: exact for equal
    views and close near ``causal.phi_sim`` (a few differing cells). The policy reads the view as
    MiniGrid's CNN reads a grid. A 9×9×16 view has 1,296 values, above ``causal.encode_above``: the
    discovery stage compares 128-value projections of the views, as it does MiniHack's pixels (8
    unprojected values made Phase 2 slower: ``experiments/results/minihack_obs.md``).

    Args:
        env: an env whose observation is an integer ``Box`` of shape ``H×W``.
        dim: values per code.
        seed: seed of the code table.

    Examples:
        >>> from vacerl_rl.envs import make_gym_env
        >>> env = make_gym_env("MH-1", minihack_obs_key="glyphs_crop")
        >>> env.observation_space.shape
        (9, 9, 16)
    """

    def __init__(self, env: gym.Env, dim: int = 16, seed: int = 0) -> None:
        super().__init__(env)
        space = env.observation_space
        if not (isinstance(space, gym.spaces.Box) and len(space.shape) == 2 and np.issubdtype(space.dtype, np.integer)):
            raise TypeError(f"SymbolCodes needs an integer H×W observation, got {space}")
        codes = np.random.default_rng(seed).standard_normal((int(space.high.max()) + 1, dim))
        self.codes = (codes / np.linalg.norm(codes, axis=1, keepdims=True)).astype(np.float32)
        self.observation_space = gym.spaces.Box(-1.0, 1.0, shape=(*space.shape, dim), dtype=np.float32)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return self.codes[observation]


class RestrictActions(gym.ActionWrapper):
    """Keeps the first ``n`` actions of a Discrete action space (MiniGrid: drop the unused "done")."""

    def __init__(self, env: gym.Env, n: int) -> None:
        super().__init__(env)
        self.action_space = gym.spaces.Discrete(n)

    def action(self, action: int) -> int:
        return int(action)


class NoisyTVWrapper(gym.Wrapper):
    """Adds one "watch TV" action (the last index): white-noise observation, state unchanged.

    The returned observation is drawn from a standard normal of the observation's shape; the inner
    env is not stepped, so nothing in the world changes. Place a ``TimeLimit`` outside this wrapper
    so that TV steps count towards the episode length.

    Examples:
        >>> import gymnasium as gym
        >>> from vacerl_rl.envs.wrappers import NoisyTVWrapper, OneHotObservation
        >>> env = NoisyTVWrapper(OneHotObservation(gym.make("FrozenLake-v1", is_slippery=False)))
        >>> env.action_space
        Discrete(5)
    """

    #: the label of the added action, for the graph drawings
    ACTION_NAME = "watch TV"

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        if not isinstance(env.action_space, gym.spaces.Discrete):
            raise TypeError("Noisy-TV is defined for discrete action spaces only")
        if not np.issubdtype(env.observation_space.dtype, np.floating):
            raise TypeError("Noisy-TV needs a float observation (apply FloatObservation first)")
        self.tv_action = int(env.action_space.n)
        self.action_space = gym.spaces.Discrete(self.tv_action + 1)
        shape = env.observation_space.shape
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=shape, dtype=np.float32)
        self._rng = np.random.default_rng()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed + 7919)
        return self.env.reset(seed=seed, options=options)

    def step(self, action: Any):
        if int(action) == self.tv_action:
            shape = self.observation_space.shape
            noise = self._rng.standard_normal(shape).astype(np.float32)
            return noise, 0.0, False, False, {}
        return self.env.step(action)


class SuccessInfo(gym.Wrapper):
    """Writes ``info["success"]``: True exactly on the step that reaches the goal.

    Discrete tasks succeed when the episode terminates with a positive reward; goal-conditioned
    (Fetch) tasks use the env's ``info["is_success"]``.
    """

    def __init__(self, env: gym.Env, goal_conditioned: bool = False) -> None:
        super().__init__(env)
        self.goal_conditioned = goal_conditioned

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        info = dict(info)
        info["success"] = np.array(False)
        return obs, info

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info = dict(info)
        if self.goal_conditioned:
            info["success"] = np.array(info.get("is_success", 0.0) > 0.5)
        else:
            info["success"] = np.array(bool(terminated and reward > 0))
        return obs, reward, terminated, truncated, info
