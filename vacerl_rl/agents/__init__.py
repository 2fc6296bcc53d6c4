"""Agents as components of the training loop: one module and one schema per algorithm.

``algo=<name>`` selects one of :data:`AGENTS`; a new algorithm is a module with an :class:`Agent`
subclass decorated with :func:`register_agent` (imported here) and its config dataclass, which
becomes the ``algo/<name>`` schema.
"""

from vacerl_rl.agents.base import Agent
from vacerl_rl.agents.registry import AGENTS, register_agent

# the agents register themselves on import
from vacerl_rl.agents.ppo import EVAL_SEED_OFFSET, PPOAgent  # noqa: E402  isort: skip
from vacerl_rl.agents.fetch import DDPGHERFetchAgent, FetchAgent, HACFetchAgent  # noqa: E402  isort: skip

__all__ = ["AGENTS", "Agent", "DDPGHERFetchAgent", "EVAL_SEED_OFFSET", "FetchAgent", "HACFetchAgent", "PPOAgent",
           "register_agent"]
