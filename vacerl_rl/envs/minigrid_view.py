"""MiniGrid's egocentric view without building grids: the same ``image`` array, a few times faster.

``MiniGridEnv.gen_obs`` slices the world into a new ``Grid``, rotates it ``agent_dir + 1`` times
(a new ``Grid`` each time, every cell through ``Grid.set``/``Grid.get``) and encodes it: most of an
MG-2 env step's time. :func:`egocentric_image` reads each view cell
straight from the world's cell list through a per-direction offset table, runs the same occlusion
pass (``Grid.process_vis``) on that view and encodes it, so the array is equal to
``gen_obs()["image"]`` cell for cell (``tests/test_minigrid_view.py`` checks it over random
rollouts of every MiniGrid task); :class:`FastViewMixin` puts it in an env's ``gen_obs``.
"""

from __future__ import annotations

from functools import lru_cache
from itertools import chain

import numpy as np
from minigrid.core.constants import DIR_TO_VEC, OBJECT_TO_IDX
from minigrid.core.world_object import Wall

__all__ = ["egocentric_image", "FastViewMixin"]

_EMPTY = (OBJECT_TO_IDX["empty"], 0, 0)
_UNSEEN = (0, 0, 0)
_OUTSIDE = Wall()  # what Grid.slice puts outside the world: a grey wall


@lru_cache(maxsize=None)
def _offsets(agent_dir: int, size: int) -> tuple[tuple[int, int], ...]:
    """World offsets from the agent of the view cells, in the view's ``(i, j)`` order (``i`` major).

    The view's agent sits at ``(size // 2, size - 1)`` facing up: view cell ``(i, j)`` lies
    ``size - 1 - j`` cells ahead and ``i - size // 2`` cells to the right.
    """
    fx, fy = (int(v) for v in DIR_TO_VEC[agent_dir])
    rx, ry = -fy, fx
    half = size // 2
    return tuple((fx * (size - 1 - j) + rx * (i - half), fy * (size - 1 - j) + ry * (i - half))
                 for i in range(size) for j in range(size))


def _visibility(opaque: list[bool], size: int) -> list[bool]:
    """``Grid.process_vis`` on a ``size``² view (flat, index ``i * size + j``), agent at the bottom middle."""
    mask = [False] * (size * size)
    mask[(size // 2) * size + size - 1] = True
    for j in reversed(range(size)):
        for i in range(size - 1):
            k = i * size + j
            if not mask[k] or opaque[k]:
                continue
            mask[k + size] = True
            if j > 0:
                mask[k + size - 1] = True
                mask[k - 1] = True
        for i in reversed(range(1, size)):
            k = i * size + j
            if not mask[k] or opaque[k]:
                continue
            mask[k - size] = True
            if j > 0:
                mask[k - size - 1] = True
                mask[k - 1] = True
    return mask


def egocentric_image(env) -> np.ndarray:
    """The ``(size, size, 3)`` uint8 view of a ``MiniGridEnv`` (``env.unwrapped``), equal to
    ``MiniGridEnv.gen_obs(env)["image"]``.

    Examples:
        >>> from minigrid.minigrid_env import MiniGridEnv
        >>> from vacerl_rl.envs.minigrid_layouts import BlockedRoomsEnv
        >>> env = BlockedRoomsEnv(num_rooms=2, interior=2, max_steps=50)
        >>> _ = env.reset(seed=3)
        >>> bool((egocentric_image(env) == MiniGridEnv.gen_obs(env)["image"]).all())
        True
    """
    size = env.agent_view_size
    grid = env.grid
    width, height, world = grid.width, grid.height, grid.grid
    ax, ay = env.agent_pos
    view = []
    for ox, oy in _offsets(int(env.agent_dir), size):
        x, y = ax + ox, ay + oy
        view.append(world[y * width + x] if 0 <= x < width and 0 <= y < height else _OUTSIDE)
    if env.see_through_walls:
        mask = [True] * len(view)
    else:
        mask = _visibility([c is not None and not c.see_behind() for c in view], size)
    view[(size // 2) * size + size - 1] = env.carrying  # the agent sees what it carries
    codes = [(_UNSEEN if not seen else _EMPTY if c is None else c.encode()) for c, seen in zip(view, mask)]
    return np.frombuffer(bytearray(chain.from_iterable(codes)), dtype=np.uint8).reshape(size, size, 3)


class FastViewMixin:
    """Gives a ``MiniGridEnv`` subclass the :func:`egocentric_image` ``gen_obs`` (same observation).

    Put it first among the bases: ``class MyEnv(FastViewMixin, RoomGrid)``.

    Examples:
        >>> from minigrid.envs.keycorridor import KeyCorridorEnv
        >>> class FastKeyCorridor(FastViewMixin, KeyCorridorEnv):
        ...     pass
        >>> obs, _ = FastKeyCorridor(num_rows=1, room_size=3).reset(seed=0)
        >>> obs["image"].shape
        (7, 7, 3)
    """

    def gen_obs(self) -> dict:
        return {"image": egocentric_image(self), "direction": self.agent_dir, "mission": self.mission}
