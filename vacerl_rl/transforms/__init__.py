"""Exploration bonus transforms: VACERL's causal reward and the baselines (docs/design.md, "Baselines").

Each bonus transform writes ``("next", "intrinsic_reward")``; :class:`AddIntrinsicReward` mixes a
bonus into the reward. RND is torchrl's own ``RNDTransform`` + ``RNDLoss``.
"""

from vacerl_rl.transforms._base import AddIntrinsicReward, IntrinsicRewardTransform, count_visits, occurrence_rank
from vacerl_rl.transforms.attention_reward import AttentionRewardTransform
from vacerl_rl.transforms.cai import CAIRewardTransform, goal_reached_later
from vacerl_rl.transforms.causal_reward import CausalRewardTransform
from vacerl_rl.transforms.causal_subgoal import CausalSubgoalSampler
from vacerl_rl.transforms.count import SimHashCountTransform

__all__ = [
    "AddIntrinsicReward",
    "AttentionRewardTransform",
    "CAIRewardTransform",
    "CausalRewardTransform",
    "CausalSubgoalSampler",
    "IntrinsicRewardTransform",
    "SimHashCountTransform",
    "count_visits",
    "goal_reached_later",
    "occurrence_rank",
]
