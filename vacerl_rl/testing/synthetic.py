"""Synthetic successful episodes from a known causal structure (tests and benchmarks)."""

from __future__ import annotations

import torch
from tensordict import TensorDict

__all__ = ["synthetic_episodes"]


def synthetic_episodes(
    structure: list[list[tuple[int, int]]],
    goal: tuple[int, int],
    n_episodes: int,
    obs_dim: int = 16,
    n_actions: int = 4,
    n_noise_kinds: int = 30,
    noise_per_episode: tuple[int, int] = (3, 8),
    distractor: tuple[int, int] | None = None,
    distractor_prob: float = 0.0,
    noisy_tv: bool = False,
    seed: int = 0,
    routes: list[list[list[tuple[int, int]]]] | None = None,
    n_failures: int = 0,
    jitter: float = 0.0,
) -> TensorDict:
    """Episodes whose causal steps occur in a required order, padded with irrelevant steps.

    A step is ``(observation index, action)``: the observation is one-hot of length ``obs_dim``.

    Args:
        structure: ordered stages; every step of a stage must occur (in random order within the
            stage) before any step of the next stage. ``[[A], [B], [C]]`` is the chain A → B → C →
            goal; ``[[A, B], [C]]`` the fork A → C ← B.
        goal: the goal step, always last.
        n_episodes: number of episodes.
        n_noise_kinds: how many distinct irrelevant steps exist (drawn from the steps that are
            neither causal, goal nor distractor).
        noise_per_episode: inclusive range of irrelevant steps inserted at random positions.
        distractor: a frequent irrelevant step, inserted at a random position with
            ``distractor_prob``.
        noisy_tv: also insert a "watch TV" step (action ``n_actions - 1``) whose observation is
            fresh standard-normal noise, once or twice per episode.
        seed: RNG seed.
        routes: alternative structures (``structure`` is then ignored): each episode follows one,
            drawn uniformly; either suffices for the goal.
        n_failures: failed episodes after the successful ones: the same kind of episode with one
            causal step dropped or the causal steps shuffled out of order, and no goal step.
        jitter: standard deviation of Gaussian noise added to every one-hot observation
            (near-duplicate continuous steps).

    Returns:
        A ``[n_episodes + n_failures, L]`` TensorDict with ``"observation"`` (float), ``"action"``
        (long) and ``"mask"``; with failures also ``"success"`` (``[E, L]``, per episode).

    Examples:
        >>> eps = synthetic_episodes([[(1, 0)], [(2, 1)]], (3, 2), 4, n_failures=2, seed=0)
        >>> eps.batch_size[0], eps["success"][:, 0].tolist()
        (6, [True, True, True, True, False, False])
    """
    g = torch.Generator().manual_seed(seed)
    structures = routes if routes is not None else [structure]
    causal = {s for st in structures for stage in st for s in stage}
    reserved = causal | {goal} | ({distractor} if distractor else set())
    pool = [(o, a) for o in range(obs_dim) for a in range(n_actions - (1 if noisy_tv else 0))
            if (o, a) not in reserved]
    perm = torch.randperm(len(pool), generator=g)[:n_noise_kinds]
    noise_kinds = [pool[i] for i in perm]
    episodes = []
    for ep in range(n_episodes + n_failures):
        fail = ep >= n_episodes
        route = structures[int(torch.randint(len(structures), (1,), generator=g))] if routes is not None else structure
        seq: list = []
        for stage in route:
            order = torch.randperm(len(stage), generator=g).tolist()
            seq += [stage[i] for i in order]
        if fail:
            if len(seq) > 1 and float(torch.rand(1, generator=g)) < 0.5:  # the causal steps out of order
                seq = [seq[i] for i in torch.randperm(len(seq), generator=g).tolist()]
                if len(seq) > 1 and seq == [s_ for stage in route for s_ in stage]:
                    seq = seq[::-1]
            else:  # one causal step missing
                seq.pop(int(torch.randint(len(seq), (1,), generator=g)))
        lo, hi = noise_per_episode
        n_noise = int(torch.randint(lo, hi + 1, (1,), generator=g))
        extras = [noise_kinds[int(torch.randint(len(noise_kinds), (1,), generator=g))] for _ in range(n_noise)]
        if distractor is not None and float(torch.rand(1, generator=g)) < distractor_prob:
            extras.append(distractor)
        if noisy_tv:
            extras += ["tv"] * int(torch.randint(1, 3, (1,), generator=g))
        for x in extras:
            pos = int(torch.randint(len(seq) + 1, (1,), generator=g))
            seq.insert(pos, x)
        if not fail:
            seq.append(goal)
        episodes.append(seq)
    L = max(len(s) for s in episodes)
    E = n_episodes + n_failures
    obs = torch.zeros(E, L, obs_dim)
    act = torch.zeros(E, L, dtype=torch.long)
    mask = torch.zeros(E, L, dtype=torch.bool)
    for e, seq in enumerate(episodes):
        for t, s in enumerate(seq):
            if s == "tv":
                obs[e, t] = torch.randn(obs_dim, generator=g)
                act[e, t] = n_actions - 1
            else:
                obs[e, t, s[0]] = 1.0
                act[e, t] = s[1]
            mask[e, t] = True
    if jitter > 0:
        obs = torch.where(mask[..., None], obs + jitter * torch.randn(obs.shape, generator=g), obs)
    out = TensorDict({"observation": obs, "action": act, "mask": mask}, batch_size=[E, L])
    if n_failures:
        out["success"] = (torch.arange(E) < n_episodes)[:, None].expand(E, L).clone()
    return out
