"""vacerl_rl: Variable-Agnostic Causal Exploration for RL, TorchRL-native."""

__version__ = "0.1.0"
__all__ = ["__version__"]
