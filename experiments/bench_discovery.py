"""One causal discovery round at the paper's schedule (T 10, F_s 600, Q_s 600), seconds per phase.

(a) a FrozenLake-sized buffer: 50 episodes of about 10 steps, 20-dim steps, M 8;
(b) a MiniGrid-sized buffer: 40 episodes of up to 500 steps, 154-dim steps, M 70.

    python experiments/bench_discovery.py --case a
    python experiments/bench_discovery.py --case b --T 1      # one alternation, to extrapolate

``--phase1-buckets`` times Phase 1 alone (StepTransformer training and attention scores) with
length-bucketed mini-batches against uniformly shuffled ones, interleaved in one process, on (c) a
buffer shaped like a late MG-2 round: 500 successful episodes of 24 to 498 steps, log-uniform
(median about 110; the buffer of an MG-2 Noisy-TV run near 1.0M frames had median 103, 10% above 306):

    python experiments/bench_discovery.py --phase1-buckets --epochs 2 --reps 2

``--case mg1`` / ``--case mg2``: late buffers of the real tasks, 500 successful episodes of the
scripted solver after a random walk of up to 250 (MG-1) or 470 (MG-2) turns and forward moves
(lengths up to about 270 and 500 steps), and the 100 failed episodes of a random policy that the
failure store holds, at the task's M (20, 70); the round's graph is printed as a digest, so a
faster path can be checked to leave it unchanged:

    python experiments/bench_discovery.py --case mg1
    python experiments/bench_discovery.py --case mg1 --tf-max-episodes 64 --scm-hidden 128   # the speed options
    python experiments/bench_discovery.py --scm-steps 512 256 128 64     # Phase 2's step time per MLP width
"""

from __future__ import annotations

import argparse
import logging
import math
import resource
import statistics
import time
from pathlib import Path

import torch

from vacerl_rl.causal import CausalDiscovery, CausalDiscoveryConfig
from vacerl_rl.causal.attention import StepTransformer, attention_scores, train_step_transformer
from vacerl_rl.testing import synthetic_episodes

log = logging.getLogger("bench_discovery")


def buffer(case: str):
    if case == "a":  # 16 obs + 4 actions = 20-dim steps
        eps = synthetic_episodes([[(1, 0)], [(5, 1)], [(9, 2)]], (15, 3), 50, obs_dim=16, n_actions=4,
                                 noise_per_episode=(4, 9), seed=0)
        return eps, 4, "exact", 8
    # 147-dim observation + 7 actions = 154-dim steps; long episodes whose views recur, as
    # MiniGrid's do: each step is one of 60 views (random 7x7x3 codes) with one of 7 actions, so
    # the top-M nodes match thousands of steps and Phase 2 gets a realistic sample count
    g = torch.Generator().manual_seed(0)
    E, L = 40, 500
    vocab = torch.randint(0, 11, (60, 147), generator=g).float()
    obs = vocab[torch.randint(0, 60, (E, L), generator=g)]
    act = torch.randint(0, 7, (E, L), generator=g)
    lengths = torch.randint(100, L + 1, (E,), generator=g)
    mask = torch.arange(L)[None] < lengths[:, None]
    from tensordict import TensorDict

    return TensorDict({"observation": obs, "action": act, "mask": mask}, batch_size=[E, L]), 7, "obs_cos", 70


#: case: (task, M, detour, successes, failures)
LATE = {"mg1": ("MG-1", 20, 250, 500, 100), "mg2": ("MG-2", 70, 470, 500, 100)}


def late_buffer(case: str, cache: Path | None = None):
    """A late buffer of MG-1 or MG-2 (see the module docstring) as one padded TensorDict, and its M;
    loaded from ``cache`` when that file exists, else built (and saved there when given)."""
    from vacerl_rl.testing.scripted import random_episodes, scripted_episodes, with_failures

    if cache is not None and cache.exists():
        return torch.load(cache, weights_only=False)
    task, M, detour, n_succ, n_fail = LATE[case]
    succ = scripted_episodes(task, list(range(n_succ)), detour=detour)
    fail = random_episodes(task, list(range(10_000, 10_000 + n_fail)))
    out = with_failures(succ, fail), M
    if cache is not None:
        torch.save(out, cache)
    return out


def graph_digest(graph) -> str:
    """A short hash of the graph's nodes, edges and tree."""
    import hashlib

    h = hashlib.sha1()
    for t in (graph.steps, graph.adjacency, graph.depth):
        h.update(t.contiguous().numpy().tobytes())
    return h.hexdigest()[:12]


def late_mg2_buffer(E: int = 500, L: int = 498):
    """(c): ``E`` episodes of MiniGrid-like steps, lengths log-uniform in [24, L]."""
    g = torch.Generator().manual_seed(0)
    vocab = torch.randint(0, 11, (60, 147), generator=g).float()
    obs = vocab[torch.randint(0, 60, (E, L), generator=g)]
    act = torch.nn.functional.one_hot(torch.randint(0, 7, (E, L), generator=g), 7).float()
    u = torch.rand(E, generator=g)
    lengths = torch.exp(math.log(24) + u * (math.log(L) - math.log(24))).long().clamp(24, L)
    return torch.cat([obs, act], -1), lengths


def phase1_buckets(epochs: int, reps: int) -> None:
    steps, lengths = late_mg2_buffer()
    times: dict[bool, list[float]] = {True: [], False: []}
    for rep in range(reps):
        for buckets in (False, True):
            torch.manual_seed(rep)
            tf = StepTransformer(steps.shape[-1], max_len=steps.shape[1])
            t0 = time.perf_counter()
            losses = train_step_transformer(tf, steps, lengths, epochs, 32, 1e-3,
                                            torch.Generator().manual_seed(rep), buckets)
            attention_scores(tf, steps, lengths, source="decoder", length_buckets=buckets)
            times[buckets].append(time.perf_counter() - t0)
            log.info("rep %d  buckets=%s  %.1fs  last loss %.4f", rep, buckets, times[buckets][-1], losses[-1])
    plain, bucketed = statistics.median(times[False]), statistics.median(times[True])
    log.info("case c (500 episodes, 24-498 steps): phase 1 at %d epochs, medians of %d: uniform batches %.1fs  "
             "length buckets %.1fs  ratio %.2f (%.1fx faster)", epochs, reps, plain, bucketed, bucketed / plain,
             plain / bucketed)


def scm_steps(hiddens: list[int], steps: int = 200, M: int = 20, S: int = 7620) -> None:
    """Seconds per Phase 2 functional and structural step at each ``scm_hidden``, in this process,
    on merged samples shaped like a late buffer's (by default the MG-1 one's: M 20, 153-dim steps,
    7,620 samples; the MG-2 one's: M 70, 60,415 samples; half the slots filled), with the ratio to
    the first width."""
    from vacerl_rl.causal.scm import SCMLearner, SCMSamples

    g = torch.Generator().manual_seed(0)
    D, U = 153, 3000
    filled = torch.rand(S, M, generator=g) < 0.5
    s = SCMSamples(vectors=torch.randn(U, D, generator=g), target_node=torch.randint(0, M, (S,), generator=g),
                   target_id=torch.randint(0, U, (S,), generator=g),
                   slot_id=torch.where(filled, torch.randint(0, U, (S, M), generator=g), torch.full((S, M), -1)),
                   count=torch.randint(1, 5, (S,), generator=g).float())
    base = None
    for hidden in hiddens:
        learner = SCMLearner(M, D, hidden=hidden, generator=torch.Generator().manual_seed(0))
        t0 = time.perf_counter()
        for _ in range(steps):
            learner.functional_step(s)
        t1 = time.perf_counter()
        for _ in range(steps):
            learner.structural_step(s)
        f, q = (t1 - t0) / steps, (time.perf_counter() - t1) / steps
        base = base or f + q
        log.info("scm_hidden %d: functional %.2f ms, structural %.2f ms a step; one alternation at F_s = Q_s = 600 "
                 "%.1f s; %.2fx the first width's time", hidden, f * 1e3, q * 1e3, 600 * (f + q), (f + q) / base)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--case", choices=["a", "b", *LATE], default="a")
    p.add_argument("--T", type=int, default=10)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--phase1-buckets", action="store_true", help="Phase 1 alone on case (c), buckets against none")
    p.add_argument("--epochs", type=int, default=2, help="StepTransformer epochs for --phase1-buckets")
    p.add_argument("--reps", type=int, default=2, help="interleaved pairs for --phase1-buckets")
    p.add_argument("--tf-max-episodes", type=int, default=None, help="causal.tf_max_episodes (default: every episode)")
    p.add_argument("--scm-hidden", type=int, default=None, help="causal.scm_hidden (default: the config's)")
    p.add_argument("--tf-epochs", type=int, default=None, help="causal.tf_epochs (default: the config's)")
    p.add_argument("--tf-stop-tol", default=None,
                   help="causal.tf_stop_tol, or none (every epoch); default: the config's")
    p.add_argument("--tf-attn-dropout", default=None,
                   help="causal.tf_attn_dropout, or none (the Transformer's 0.1); default: the config's, 0")
    p.add_argument("--tf-bf16", choices=("true", "false"), default=None,
                   help="causal.tf_bf16 (default: the config's, false)")
    p.add_argument("--buffer-cache", type=Path, default=None,
                   help="--case mg1 | mg2: load the late buffer from this file, or build it and save it there")
    p.add_argument("--scm-steps", type=int, nargs="+", default=None, metavar="HIDDEN",
                   help="time Phase 2's steps at these scm_hidden widths instead of a round")
    p.add_argument("--scm-shape", type=int, nargs=2, default=(20, 7620), metavar=("M", "SAMPLES"),
                   help="--scm-steps: nodes and merged samples (default: the late MG-1 buffer's; MG-2: 70 60415)")
    args = p.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    torch.set_num_threads(args.threads)
    if args.scm_steps:
        scm_steps(args.scm_steps, M=args.scm_shape[0], S=args.scm_shape[1])
        return
    if args.phase1_buckets:
        phase1_buckets(args.epochs, args.reps)
        return
    if args.case in LATE:
        t0 = time.perf_counter()
        eps, M = late_buffer(args.case, args.buffer_cache)
        n_actions, mode = 6, "obs_cos"
        lengths = eps["mask"].sum(-1).float()
        log.info("case %s: %d episodes (%d failed), %.0f-%.0f steps (median %.0f), made in %.0fs", args.case,
                 eps.batch_size[0], int((~eps["success"][:, 0]).sum()), lengths.min(), lengths.max(),
                 lengths.median(), time.perf_counter() - t0)
    else:
        eps, n_actions, mode, M = buffer(args.case)
    options = {k: v for k, v in (("scm_hidden", args.scm_hidden), ("tf_epochs", args.tf_epochs)) if v is not None}
    if args.tf_attn_dropout is not None:
        options["tf_attn_dropout"] = None if args.tf_attn_dropout == "none" else float(args.tf_attn_dropout)
    if args.tf_bf16 is not None:
        options["tf_bf16"] = args.tf_bf16 == "true"
    if args.tf_stop_tol is not None:  # unset: the config's
        options["tf_stop_tol"] = None if args.tf_stop_tol.lower() == "none" else float(args.tf_stop_tol)
    cd = CausalDiscovery(CausalDiscoveryConfig(M=M, mode=mode, T=args.T, F_s=600, Q_s=600,
                                               tf_max_episodes=args.tf_max_episodes, **options),
                         n_actions, seed=0)
    t0 = time.perf_counter()
    cd(eps)
    wall = time.perf_counter() - t0
    info = cd.last_info
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    log.info("case %s: T=%d  phase1 %.1fs (%d Transformer epochs)  phase2 %.1fs  phase3 %.2fs  total %.1fs  "
             "samples %d (raw %d)  peak RSS %.0f MiB  nodes %d edges %d height %d", args.case, args.T,
             info["phase1_s"], info["tf_epochs_run"], info["phase2_s"], info["phase3_s"], wall, info["scm_samples"], info["scm_raw_samples"], peak,
             info["nodes"], info["edges"], info["height"])
    log.info("graph digest %s", graph_digest(cd.graph))


if __name__ == "__main__":
    main()
