"""Fixtures for tests and experiments, not used by training: scripted solvers of the tasks and
episodes of known causal structures.

* :mod:`vacerl_rl.testing.scripted`: known-good action sequences (FrozenLake, MiniGrid layouts)
  played through :func:`~vacerl_rl.envs.make_env`, and random-policy episodes beside them;
* :mod:`vacerl_rl.testing.synthetic`: episodes generated from a hand-built causal structure, the
  benchmark the discovery stage is measured on.
"""

from vacerl_rl.testing.synthetic import synthetic_episodes

__all__ = ["synthetic_episodes"]
