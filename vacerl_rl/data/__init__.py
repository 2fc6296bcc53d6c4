"""Data: the success buffer of whole episodes, and hindsight relabelling for goal-conditioned levels."""

from vacerl_rl.data.her import SuccessTerminates, compute_reward_fn, make_her_buffer
from vacerl_rl.data.success_buffer import SuccessBuffer

__all__ = ["SuccessBuffer", "SuccessTerminates", "compute_reward_fn", "make_her_buffer"]
