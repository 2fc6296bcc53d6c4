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

    Returns:
        A ``[n_episodes, L]`` TensorDict with ``"observation"`` (float), ``"action"`` (long) and
        ``"mask"``.
    """
    g = torch.Generator().manual_seed(seed)
    causal = {s for stage in structure for s in stage}
    reserved = causal | {goal} | ({distractor} if distractor else set())
    pool = [(o, a) for o in range(obs_dim) for a in range(n_actions - (1 if noisy_tv else 0))
            if (o, a) not in reserved]
    perm = torch.randperm(len(pool), generator=g)[:n_noise_kinds]
    noise_kinds = [pool[i] for i in perm]
    episodes = []
    for _ in range(n_episodes):
        seq: list = []
        for stage in structure:
            order = torch.randperm(len(stage), generator=g).tolist()
            seq += [stage[i] for i in order]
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
        seq.append(goal)
        episodes.append(seq)
    L = max(len(s) for s in episodes)
    obs = torch.zeros(n_episodes, L, obs_dim)
    act = torch.zeros(n_episodes, L, dtype=torch.long)
    mask = torch.zeros(n_episodes, L, dtype=torch.bool)
    for e, seq in enumerate(episodes):
        for t, s in enumerate(seq):
            if s == "tv":
                obs[e, t] = torch.randn(obs_dim, generator=g)
                act[e, t] = n_actions - 1
            else:
                obs[e, t, s[0]] = 1.0
                act[e, t] = s[1]
            mask[e, t] = True
    return TensorDict({"observation": obs, "action": act, "mask": mask}, batch_size=[n_episodes, L])
