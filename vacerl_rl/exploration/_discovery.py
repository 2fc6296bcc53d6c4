"""The discovery rounds shared by VACERL and ATTENTION (private): successes in, a graph out."""

from __future__ import annotations

import logging
import time

from tensordict import TensorDictBase

from vacerl_rl.causal import CausalDiscovery, CausalGraph
from vacerl_rl.data import SuccessBuffer
from vacerl_rl.exploration.base import ExplorationMethod, Round, RunContext

__all__ = ["DiscoveryRounds", "DiscoveryMethod"]

log = logging.getLogger(__name__)


class DiscoveryRounds:
    """A :class:`~vacerl_rl.data.SuccessBuffer` fed from every batch and a
    :class:`~vacerl_rl.causal.CausalDiscovery` stage run on it once per round.

    Args:
        ctx: the run (buffer capacity, episode cap, the stage's config, the seed).
    """

    def __init__(self, ctx: RunContext) -> None:
        #: the stage sees the failed episodes only when one of its rules reads them
        self.with_failures = ctx.causal.uses_failures and ctx.schedule.failure_capacity > 0
        keys = ("observation", "action") + ((("next", "observation"),) if ctx.causal.step_input == "delta" else ())
        self.buffer = SuccessBuffer(int(ctx.schedule.buffer_capacity), ctx.max_steps, keys=keys,
                                    failure_capacity=int(ctx.schedule.failure_capacity) if self.with_failures else 0,
                                    failures_per_success=ctx.schedule.failures_per_success)
        self.stage = CausalDiscovery(ctx.causal, ctx.n_actions, seed=ctx.seed)
        self.graph: CausalGraph | None = None

    def observe(self, batch: TensorDictBase) -> None:
        self.buffer.extend_from_batch(batch)

    def run(self, index: int, frames: int) -> Round:
        """Discovery on the buffer; with no successful episode yet, an empty row and no graph."""
        if len(self.buffer) == 0:
            log.warning("round %d at %d frames: no successful episode yet (%d episodes seen); collecting on "
                        "without a causal bonus", index, frames, self.buffer.episodes_seen)
            return Round({"round": index, "frames": frames, "episodes": 0, "nodes": 0, "edges": 0, "height": 0,
                          "tree_nodes": 0, "discovery_s": 0.0})
        t0 = time.perf_counter()
        out = self.stage(self.buffer.episodes(with_failures=self.with_failures))
        self.graph = out.get_non_tensor(("causal", "graph"))
        row = {**out.get_non_tensor(("causal", "info")), "round": index, "frames": frames,
               "discovery_s": time.perf_counter() - t0}
        return Round(row, self.graph)

    def state_dict(self) -> dict:
        return {"buffer": self.buffer.checkpoint_state(), "stage_round": self.stage.round,
                "graph": self.graph.to_dict() if self.graph is not None else None}

    def load_state_dict(self, state: dict) -> None:
        self.buffer.load_checkpoint_state(state["buffer"])
        self.stage.round = state["stage_round"]
        self.graph = CausalGraph.from_dict(state["graph"]) if state["graph"] is not None else None


class DiscoveryMethod(ExplorationMethod):
    """Base of the methods whose rounds run the discovery stage (VACERL, ATTENTION): the buffer is
    fed from every batch, the latest graph is :attr:`graph`, and both travel in the state."""

    uses_rounds = True

    def __init__(self, cfg, ctx: RunContext) -> None:
        super().__init__(cfg, ctx)
        self.rounds = DiscoveryRounds(ctx)

    @property
    def graph(self) -> CausalGraph | None:
        return self.rounds.graph

    def observe(self, batch: TensorDictBase) -> None:
        self.rounds.observe(batch)

    def state_dict(self) -> dict:
        return {**super().state_dict(), "rounds": self.rounds.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        super().load_state_dict(state)
        self.rounds.load_state_dict(state["rounds"])
