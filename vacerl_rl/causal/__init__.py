"""Causal discovery: crucial steps (Phase 1), SCM structure (Phase 2), causal tree (Phase 3)."""

from vacerl_rl.causal.attention import StepTransformer
from vacerl_rl.causal.discovery import SCORES, CausalDiscovery, CausalDiscoveryConfig
from vacerl_rl.causal.graph import CausalGraph
from vacerl_rl.causal.scm import SCMLearner, SlotMLP, build_samples, edges_from_eta
from vacerl_rl.causal.steps import NodeIndex, StepEncoder, greedy_group, match, obs_projection, step_vectors
from vacerl_rl.causal.tree import causal_tree, reduce_edges

__all__ = [
    "CausalDiscovery",
    "CausalDiscoveryConfig",
    "CausalGraph",
    "NodeIndex",
    "SCORES",
    "SCMLearner",
    "SlotMLP",
    "StepEncoder",
    "StepTransformer",
    "build_samples",
    "causal_tree",
    "edges_from_eta",
    "greedy_group",
    "match",
    "obs_projection",
    "reduce_edges",
    "step_vectors",
]
