"""The paper's MiniGrid layouts (MG-2, MG-3, MG-4).

MG-1 is MiniGrid's own ``KeyCorridorEnv(num_rows=1, room_size=3)``. MG-2..MG-4 are built by
:class:`BlockedRoomsEnv`: a row of rooms with small interiors connected by locked doors, each door
blocked by a ball on its left side, a key matching each door's colour in the room before it, and a
blue box in the rightmost room. Picking up the box is the goal (+1 reward, episode ends). Both env
classes build MiniGrid's view with :class:`~vacerl_rl.envs.minigrid_view.FastViewMixin`.
"""

from __future__ import annotations

from minigrid.core.constants import COLOR_NAMES
from minigrid.core.mission import MissionSpace
from minigrid.core.roomgrid import RoomGrid
from minigrid.core.world_object import Ball, Key
from minigrid.envs.keycorridor import KeyCorridorEnv

from vacerl_rl.envs.minigrid_view import FastViewMixin

__all__ = ["BlockedRoomsEnv", "KeyCorridorUnitRewardEnv"]


class KeyCorridorUnitRewardEnv(FastViewMixin, KeyCorridorEnv):
    """MiniGrid Key Corridor with the paper's reward: +1 on success, 0 otherwise (MG-1); MiniGrid's view,
    built by :func:`~vacerl_rl.envs.minigrid_view.egocentric_image`."""

    def _reward(self) -> float:
        return 1.0


def _mission() -> str:  # a module-level function, so the env pickles (checkpoints)
    return "pick up the blue box"


class BlockedRoomsEnv(FastViewMixin, RoomGrid):
    """Rooms in a row, locked doors blocked by balls, keys of the doors' colours, a blue box.

    The observation is MiniGrid's egocentric view, built by
    :func:`~vacerl_rl.envs.minigrid_view.egocentric_image` (the same array, faster).

    Args:
        num_rooms: number of rooms in the row (2 for MG-2/MG-3, 3 for MG-4).
        interior: interior side of each room in cells (2 for MG-2/MG-4, 3 for MG-3).
        distractors: add one distractor per room (an extra ball in the first room, an extra key
            whose colour matches no door elsewhere), as in MG-3.
        max_steps: episode length limit.

    Examples:
        >>> env = BlockedRoomsEnv(num_rooms=2, interior=2, max_steps=500)
        >>> obs, _ = env.reset(seed=0)
        >>> obs["image"].shape
        (7, 7, 3)
    """

    def __init__(
        self,
        num_rooms: int = 2,
        interior: int = 2,
        distractors: bool = False,
        max_steps: int = 500,
        **kwargs,
    ) -> None:
        if num_rooms < 2:
            raise ValueError(f"num_rooms must be >= 2, got {num_rooms}")
        self.num_rooms = num_rooms
        self.distractors = distractors
        self.doors: list = []
        self.blockers: list = []
        self.keys: list = []
        self.distractor_objs: list = []
        super().__init__(
            mission_space=MissionSpace(mission_func=_mission),
            num_rows=1,
            num_cols=num_rooms,
            room_size=interior + 2,
            max_steps=max_steps,
            **kwargs,
        )

    def _reward(self) -> float:
        return 1.0

    def _gen_grid(self, width: int, height: int) -> None:
        super()._gen_grid(width, height)
        self.doors, self.blockers, self.keys, self.distractor_objs = [], [], [], []
        last = self.num_rooms - 1
        self.obj, _ = self.add_object(last, 0, kind="box", color="blue")
        door_colors = self._rand_subset(COLOR_NAMES, self.num_rooms - 1)
        for i in range(self.num_rooms - 1):
            door, pos = self.add_door(i, 0, 0, color=door_colors[i], locked=True)
            ball = Ball(self._rand_color())
            self.grid.set(pos[0] - 1, pos[1], ball)
            ball.init_pos = ball.cur_pos = (pos[0] - 1, pos[1])
            self.get_room(i, 0).objs.append(ball)
            self.doors.append(door)
            self.blockers.append(ball)
        for i in range(self.num_rooms - 1):
            key, _ = self.add_object(i, 0, "key", self.doors[i].color)
            self.keys.append(key)
        if self.distractors:
            used = {b.color for b in self.blockers}
            ball_color = self._rand_elem([c for c in COLOR_NAMES if c not in used])
            d0, _ = self.place_in_room(0, 0, Ball(ball_color))
            key_color = self._rand_elem([c for c in COLOR_NAMES if c not in door_colors])
            d1, _ = self.place_in_room(last, 0, Key(key_color))
            self.distractor_objs = [d0, d1]
        self.place_agent(0, 0)
        self.mission = "pick up the blue box"

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        if action == self.actions.pickup and self.carrying is not None and self.carrying is self.obj:
            reward = self._reward()
            terminated = True
        return obs, reward, terminated, truncated, info
