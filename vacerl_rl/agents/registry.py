"""The agents by name: ``algo=<name>`` on the command line picks one."""

from __future__ import annotations

from vacerl_rl.agents.base import Agent

__all__ = ["AGENTS", "register_agent"]

#: name -> agent class, filled by :func:`register_agent`
AGENTS: dict[str, type[Agent]] = {}


def register_agent(cls: type[Agent]) -> type[Agent]:
    """Class decorator: makes ``cls`` selectable as ``algo=<cls.name>`` (its schema is ``cls.config_class``)."""
    if not cls.name:
        raise ValueError(f"{cls.__name__} needs a name")
    AGENTS[cls.name] = cls
    return cls
