"""Algorithms: the PPO actor-critic and its update (torchrl's GAE and ClipPPOLoss)."""

from vacerl_rl.algos.ppo import ObsEncoder, PPOConfig, PPOUpdater, evaluate_policy, make_ppo_models

__all__ = ["PPOConfig", "ObsEncoder", "make_ppo_models", "PPOUpdater", "evaluate_policy"]
