"""One causal discovery round on the successes (and failures) a run's checkpoint holds, with any causal setting changed.

    python experiments/round_from_checkpoint.py outputs/<run>/checkpoint.pt
    python experiments/round_from_checkpoint.py <run>/checkpoint.pt --set scm_stratify=structural phi_causal=0.6

Rebuilds the run from its saved config (its envs and agent, in a temporary directory that is removed
afterwards), restores the method's buffer, and runs the stage of the run's next round on it, its
settings replaced by ``--set``. Prints the round's nodes, edges and tree, and the strongest
``σ(η)`` into the goal step against ``causal.phi_causal``: why a round's tree is empty, and what a
setting would have made of the same episodes. Nothing of the run changes.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import tempfile
import time
from pathlib import Path

import torch
from omegaconf import OmegaConf

from vacerl_rl.causal import CausalDiscovery
from vacerl_rl.loop import TrainLoop

from mg2_scripted_graph import causal_settings  # experiments/ is on sys.path when this runs as a script  # isort: skip

log = logging.getLogger("round_from_checkpoint")


def rerun_round(checkpoint: Path, extra: dict) -> tuple:
    """The run's next round on its checkpointed buffer, the stage's settings replaced by ``extra``:
    ``(graph, info, frames, round index, successes, seconds, the stage's config)``."""
    if not checkpoint.is_file():
        raise SystemExit(f"{checkpoint}: no such checkpoint file (a run directory's checkpoint.pt)")
    state = torch.load(checkpoint, weights_only=False, map_location="cpu")
    rounds_state = state["components"]["exploration"].get("rounds")
    if rounds_state is None:
        raise SystemExit(f"{checkpoint}: a run of exploration={state['cfg']['exploration']['name']}, which runs no "
                         "discovery rounds (vacerl and attention do)")
    with tempfile.TemporaryDirectory() as tmp:
        loop = TrainLoop(OmegaConf.create(state["cfg"]), Path(tmp) / "run", algo_label=state.get("algo_label"))
        loop.exploration.load_state_dict(state["components"]["exploration"])
        rounds = loop.exploration.rounds
        saved = rounds.stage
        stage = CausalDiscovery(dataclasses.replace(saved.cfg, **extra), saved.n_actions, seed=saved.seed)
        stage.round = saved.round
        t0 = time.perf_counter()
        out = stage(rounds.buffer.episodes(with_failures=rounds.with_failures))
        seconds = time.perf_counter() - t0
    return (out.get_non_tensor(("causal", "graph")), out.get_non_tensor(("causal", "info")), state["loop"]["frames"],
            saved.round, len(rounds.buffer), seconds, stage.cfg)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("checkpoint", type=Path)
    p.add_argument("--set", nargs="+", default=[], metavar="FIELD=VALUE",
                   help="causal settings to change (YAML values: --set scm_stratify=both phi_causal=0.6)")
    args = p.parse_args(argv)
    extra = causal_settings(args.set)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    torch.set_num_threads(1)
    graph, info, frames, index, successes, seconds, cfg = rerun_round(args.checkpoint, extra)
    strongest = float(torch.sigmoid(graph.eta[0, 1:]).max()) if graph.num_nodes > 1 else float("nan")
    log.info("%s at %d frames, round %d, settings %s: %d successes, %d nodes, %d edges, tree of %d nodes, height %d; "
             "strongest sigma(eta) into the goal %.3f (phi_causal %g); %.0f s",
             args.checkpoint, frames, index, extra or "as the run's", successes, info["nodes"], info["edges"],
             info["tree_nodes"], info["height"], strongest, cfg.phi_causal, seconds)
    log.info("%s", graph.tree_text())


if __name__ == "__main__":
    main()
