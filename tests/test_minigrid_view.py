"""egocentric_image gives MiniGrid's own view array, cell for cell, in every state a rollout reaches."""

from __future__ import annotations

import numpy as np
import pytest
from minigrid.minigrid_env import MiniGridEnv

from vacerl_rl.envs import make_gym_env
from vacerl_rl.envs.minigrid_layouts import BlockedRoomsEnv, KeyCorridorUnitRewardEnv
from vacerl_rl.envs.minigrid_view import egocentric_image

ENVS = {
    "MG-1": lambda: KeyCorridorUnitRewardEnv(num_rows=1, room_size=3, max_steps=270),
    "MG-2": lambda: BlockedRoomsEnv(num_rooms=2, interior=2, max_steps=500),
    "MG-3": lambda: BlockedRoomsEnv(num_rooms=2, interior=3, distractors=True, max_steps=1000),
    "MG-4": lambda: BlockedRoomsEnv(num_rooms=3, interior=2, max_steps=5000),
}


def _rollouts(env, episodes: int, steps: int, seed: int, reset: bool = True):
    """Yields the env after every reset and step of random-action episodes (all six actions)."""
    rng = np.random.default_rng(seed)
    for ep in range(episodes):
        if reset:
            env.reset(seed=seed * 1000 + ep)
        yield env
        for _ in range(steps):
            _, _, terminated, truncated, _ = env.step(int(rng.integers(0, 6)))
            yield env
            if terminated or truncated:
                break


@pytest.mark.parametrize("task", sorted(ENVS))
def test_view_equals_minigrid_gen_obs(task):
    env = ENVS[task]()
    n = carrying = 0
    for e in _rollouts(env, episodes=12, steps=250, seed=1):
        expected = MiniGridEnv.gen_obs(e)["image"]
        got = e.gen_obs()["image"]
        assert got.dtype == expected.dtype == np.uint8 and got.shape == expected.shape
        np.testing.assert_array_equal(got, expected, err_msg=f"{task}: pos {e.agent_pos} dir {e.agent_dir}")
        n += 1
        carrying += e.carrying is not None
    assert n > 1000 and carrying > 0  # the carried object is drawn at the agent's cell


def test_view_with_an_open_door_and_walls_seen_through():
    env = BlockedRoomsEnv(num_rooms=2, interior=2, max_steps=100)
    env.reset(seed=0)
    for door in env.doors:
        door.is_locked, door.is_open = False, True  # an open door lets the view through
    seen = 0
    for e in _rollouts(env, episodes=1, steps=300, seed=2, reset=False):
        image = MiniGridEnv.gen_obs(e)["image"]
        np.testing.assert_array_equal(egocentric_image(e), image)
        seen += bool(((image[..., 0] == 4) & (image[..., 2] == 0)).any())
    assert seen > 0  # steps with an open door in view
    env.see_through_walls = True
    for e in _rollouts(env, episodes=2, steps=100, seed=3):
        np.testing.assert_array_equal(egocentric_image(e), MiniGridEnv.gen_obs(e)["image"])


def test_task_envs_use_the_fast_view():
    env = make_gym_env("MG-2")
    assert type(env.unwrapped).gen_obs is not MiniGridEnv.gen_obs
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs, MiniGridEnv.gen_obs(env.unwrapped)["image"].astype(np.float32))
