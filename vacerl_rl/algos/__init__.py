"""Algorithms: PPO (torchrl's GAE and ClipPPOLoss) for the discrete tasks; HAC (HACLoss per level)
and DDPG+HER (torchrl's DDPGLoss and HERReplayBuffer) for the Fetch tasks."""

from vacerl_rl.algos.ddpg_her import DDPGHERAgent, DDPGHERConfig
from vacerl_rl.algos.goal_models import (
           ActorCriticOptimizer,
           BoxTanh,
           ConcatMLP,
           RunningNorm,
           make_goal_actor,
           make_goal_critic,
)
from vacerl_rl.algos.hac import BoundedQValue, HACLoss
from vacerl_rl.algos.hac_agent import HACAgent, HACConfig, HACLevel
from vacerl_rl.algos.ppo import ObsEncoder, PPOConfig, PPOUpdater, make_ppo_models

__all__ = ["PPOConfig", "ObsEncoder", "make_ppo_models", "PPOUpdater", "HACLoss", "BoundedQValue",
           "HACAgent", "HACConfig", "HACLevel", "DDPGHERAgent", "DDPGHERConfig", "RunningNorm", "BoxTanh",
           "ConcatMLP", "make_goal_actor", "make_goal_critic", "ActorCriticOptimizer"]
