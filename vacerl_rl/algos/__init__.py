"""Algorithms: the PPO actor-critic and its update (torchrl's GAE and ClipPPOLoss), and HAC's loss."""

from vacerl_rl.algos.hac import BoundedQValue, HACLoss
from vacerl_rl.algos.ppo import ObsEncoder, PPOConfig, PPOUpdater, evaluate_policy, make_ppo_models

__all__ = ["PPOConfig", "ObsEncoder", "make_ppo_models", "PPOUpdater", "evaluate_policy", "HACLoss", "BoundedQValue"]
