"""The private gymnasium attribute the project relies on, in one place (private).

Exact resume of a Fetch run restores the step counter of every ``TimeLimit`` wrapper (gymnasium
keeps it in ``_elapsed_steps``; a gymnasium-robotics env pickles by rebuilding itself and loses
it). ``tests/test_torchrl_private.py`` fails loudly when an upgrade renames it.
"""

from __future__ import annotations

import gymnasium as gym

__all__ = ["time_limits", "elapsed_steps", "set_elapsed_steps"]


def time_limits(env: gym.Env) -> list[gym.Env]:
    """The wrappers of ``env`` (outermost first) that count steps toward a time limit."""
    out, g = [], env
    while g is not None:
        if hasattr(g, "_elapsed_steps"):
            out.append(g)
        g = getattr(g, "env", None)
    return out


def elapsed_steps(wrapper: gym.Env) -> int | None:
    """The steps a ``TimeLimit`` wrapper has counted in the current episode (``None`` before a reset)."""
    return wrapper._elapsed_steps


def set_elapsed_steps(wrapper: gym.Env, n: int | None) -> None:
    wrapper._elapsed_steps = n
