"""Exploration reward transforms: VACERL's causal reward and the baselines (DESIGN section 6).

RND is torchrl's own ``RNDTransform`` + ``RNDLoss``; :class:`AddIntrinsicReward` adds its bonus
to the reward.
"""

from vacerl_rl.transforms._base import AddIntrinsicReward, IntrinsicRewardTransform, occurrence_rank
from vacerl_rl.transforms.attention_reward import AttentionRewardTransform
from vacerl_rl.transforms.cai import CAIRewardTransform, goal_reached_later
from vacerl_rl.transforms.causal_reward import CausalRewardTransform
from vacerl_rl.transforms.count import SimHashCountTransform

__all__ = [
    "AddIntrinsicReward",
    "AttentionRewardTransform",
    "CAIRewardTransform",
    "CausalRewardTransform",
    "IntrinsicRewardTransform",
    "SimHashCountTransform",
    "goal_reached_later",
    "occurrence_rank",
]
