"""Data: the success buffer of whole successful episodes."""

from vacerl_rl.data.success_buffer import SuccessBuffer

__all__ = ["SuccessBuffer"]
