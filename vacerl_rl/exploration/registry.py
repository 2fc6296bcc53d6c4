"""The exploration methods by name: ``exploration=<name>`` on the command line picks one."""

from __future__ import annotations

from typing import Any

from omegaconf import DictConfig, OmegaConf

from vacerl_rl.exploration.base import ExplorationMethod, RunContext

__all__ = ["EXPLORATIONS", "register", "make_exploration"]

#: name -> method class, filled by :func:`register`
EXPLORATIONS: dict[str, type[ExplorationMethod]] = {}


def register(cls: type[ExplorationMethod]) -> type[ExplorationMethod]:
    """Class decorator: makes ``cls`` selectable as ``exploration=<cls.name>`` (its schema is
    ``cls.config_class``)."""
    if not cls.name:
        raise ValueError(f"{cls.__name__} needs a name")
    EXPLORATIONS[cls.name] = cls
    return cls


def make_exploration(cfg: Any, ctx: RunContext) -> ExplorationMethod:
    """Builds the method ``cfg.name`` from its config (a dataclass or its Hydra node).

    Raises:
        ValueError: for an unknown name, listing the valid ones.
    """
    name = cfg.name
    if name not in EXPLORATIONS:
        raise ValueError(f"Unknown exploration {name!r}; valid: {', '.join(EXPLORATIONS)}")
    cls = EXPLORATIONS[name]
    if isinstance(cfg, DictConfig):
        cfg = OmegaConf.to_object(cfg) if OmegaConf.get_type(cfg) is cls.config_class else \
            cls.config_class(**OmegaConf.to_container(cfg, resolve=True))
    return cls(cfg, ctx)
