"""Causal discovery: crucial steps (Phase 1), SCM structure (Phase 2), causal tree (Phase 3).

:class:`CausalDiscovery` is the stage; each phase is a module of its own with its settings
(:mod:`~vacerl_rl.causal.phase1`, :mod:`~vacerl_rl.causal.scm`, :mod:`~vacerl_rl.causal.tree`),
on steps made by one :class:`StepEncoder`.
"""

from vacerl_rl.causal.attention import StepTransformer
from vacerl_rl.causal.discovery import SCORES, CausalDiscovery, CausalDiscoveryConfig
from vacerl_rl.causal.graph import CausalGraph
from vacerl_rl.causal.phase1 import CrucialStepFinder, CrucialSteps, Phase1Config, register_score, step_support
from vacerl_rl.causal.scm import Phase2Config, SCMLearner, SlotMLP, build_samples, edges_from_eta, learn_structure
from vacerl_rl.causal.steps import (
    NodeIndex,
    StepEncoder,
    StepsConfig,
    greedy_group,
    match,
    obs_projection,
    step_vectors,
)
from vacerl_rl.causal.tree import Phase3Config, TreeEvidence, allowed_edges, causal_tree, prune_root_edges, reduce_edges

__all__ = [
    "CausalDiscovery",
    "CausalDiscoveryConfig",
    "CausalGraph",
    "CrucialStepFinder",
    "CrucialSteps",
    "NodeIndex",
    "Phase1Config",
    "Phase2Config",
    "Phase3Config",
    "SCORES",
    "SCMLearner",
    "SlotMLP",
    "StepEncoder",
    "StepTransformer",
    "StepsConfig",
    "TreeEvidence",
    "allowed_edges",
    "build_samples",
    "causal_tree",
    "edges_from_eta",
    "greedy_group",
    "learn_structure",
    "match",
    "obs_projection",
    "prune_root_edges",
    "reduce_edges",
    "register_score",
    "step_support",
    "step_vectors",
]
