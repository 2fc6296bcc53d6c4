"""Pictures of steps: MiniGrid's egocentric view drawn with MiniGrid's own tiles."""

from __future__ import annotations

import numpy as np

__all__ = ["render_minigrid_view"]

#: where MiniGrid puts the agent in its egocentric ``agent_view_size`` × ``agent_view_size`` view
#: (bottom row, middle column, facing up)
_VIEW_AGENT_DIR = 3


def render_minigrid_view(view, tile_size: int = 16) -> np.ndarray:
    """Decodes a MiniGrid observation (``[7, 7, 3]``: object, colour, state per cell) and
    renders its tiles with the agent at the bottom centre, facing up, as MiniGrid draws it.

    Args:
        view: the ``[S, S, 3]`` image observation (any numeric array; values are rounded).
        tile_size: pixels per cell.

    Returns:
        ``[S * tile_size, S * tile_size, 3]`` uint8 RGB; cells the agent cannot see are dark.

    Examples:
        >>> import numpy as np
        >>> view = np.zeros((7, 7, 3)); view[..., 0] = 1  # every cell empty
        >>> view[3, 5] = (5, 4, 0)  # a yellow key right in front of the agent
        >>> render_minigrid_view(view, tile_size=8).shape
        (56, 56, 3)
    """
    from minigrid.core.grid import Grid

    arr = np.rint(np.asarray(view, dtype=np.float64)).astype(np.uint8)
    grid, vis = Grid.decode(arr)
    side = arr.shape[0]
    return grid.render(tile_size, agent_pos=(side // 2, side - 1), agent_dir=_VIEW_AGENT_DIR, highlight_mask=vis)
