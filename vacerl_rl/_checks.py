"""Range checks for the config dataclasses (private): one clear message per bad value."""

from __future__ import annotations

from typing import Any, Iterable

__all__ = ["check", "check_choice"]


def check(name: str, value: Any, ok: bool, valid: str) -> None:
    """Raises ``ValueError`` naming ``name``, its ``value`` and what would be ``valid`` unless ``ok``.

    Examples:
        >>> check("frames", -5, -5 > 0, "an integer > 0")
        Traceback (most recent call last):
        ...
        ValueError: frames=-5 is out of range; valid: an integer > 0
    """
    if not ok:
        raise ValueError(f"{name}={value!r} is out of range; valid: {valid}")


def check_choice(name: str, value: Any, choices: Iterable[Any]) -> None:
    """Raises ``ValueError`` unless ``value`` is one of ``choices``, listing them."""
    choices = list(choices)
    if value not in choices:
        raise ValueError(f"{name}={value!r} is not valid; valid: {', '.join(map(str, choices))}")
