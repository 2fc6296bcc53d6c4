"""Phase 1 epoch by epoch on a late buffer: the StepTransformer's loss after each epoch, and how many
of the nodes Phase 1 picks after that epoch are the nodes it picks after the last one.

Under the default score (``support_contrast``) the attention only orders candidates of equal value,
so this shows how many epochs the node set needs (docs/design.md, "Phase 1", ``causal.tf_stop_tol``).
The late buffers are ``bench_discovery.py``'s (``--case mg1 | mg2``, cached with ``--buffer-cache``).
The Transformer is seeded with ``torch.manual_seed(0)`` and its batches drawn from a generator seeded 0.

    python experiments/phase1_epochs.py --case mg1 --buffer-cache /tmp/mg1_late.pt
"""

from __future__ import annotations

import argparse
import logging
import time
from pathlib import Path

import torch
from bench_discovery import LATE, late_buffer  # experiments/ is on sys.path when this runs as a script

from vacerl_rl.causal import CausalDiscovery, CausalDiscoveryConfig
from vacerl_rl.causal.attention import StepTransformer, attention_scores, train_step_transformer

log = logging.getLogger("phase1_epochs")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--case", choices=list(LATE), default="mg1")
    p.add_argument("--buffer-cache", type=Path, default=None,
                   help="load the late buffer from this file, or build it and save it there")
    p.add_argument("--epochs", type=int, default=20)
    args = p.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    torch.set_num_threads(1)
    eps, M = late_buffer(args.case, args.buffer_cache)
    cd = CausalDiscovery(CausalDiscoveryConfig(M=M, mode="obs_cos"), 6, seed=0)
    cfg = cd.cfg
    all_steps, all_mask = cd.step_vectors(eps)
    succ = eps["success"][:, 0].bool()
    steps, mask = all_steps[succ], all_mask[succ]
    lengths = mask.sum(-1)
    L = int(lengths.max())
    steps = steps[:, :L]
    failures = (all_steps[~succ], all_mask[~succ])
    torch.manual_seed(0)
    gen = torch.Generator().manual_seed(0)
    tf = StepTransformer(steps.shape[-1], max_len=L)
    node_sets: list[list[tuple]] = []
    t0 = [time.perf_counter()]

    def nodes_after(epoch: int, loss: float) -> None:
        scores = attention_scores(tf, steps, lengths, source=cfg.attention_source, length_buckets=True)
        node_steps, _, _ = cd.phase1.select_nodes(steps, lengths, scores, *failures, {})
        node_sets.append([tuple(r.tolist()) for r in node_steps])
        log.info("epoch %d loss %.5f %.1fs", epoch, loss, time.perf_counter() - t0[0])
        t0[0] = time.perf_counter()

    train_step_transformer(tf, steps, lengths, args.epochs, cfg.tf_batch, cfg.lr_tf, gen, cfg.tf_length_buckets,
                           on_epoch=nodes_after)
    last = node_sets[-1]
    for epoch, nodes in enumerate(node_sets, 1):
        log.info("epoch %d: nodes shared with epoch %d: %d/%d, same order %s", epoch, len(node_sets),
                 len(set(nodes) & set(last)), len(last), nodes == last)


if __name__ == "__main__":
    main()
