"""Phase 3: the causal tree rooted at the goal step (docs/design.md, "Phase 3")."""

from __future__ import annotations

import torch

__all__ = ["causal_tree"]


def causal_tree(adjacency: torch.Tensor, scores: torch.Tensor, root: int = 0,
                attention_order: bool = True) -> torch.Tensor:
    """Depth of every node in the tree grown breadth-first from ``root`` over parents.

    Args:
        adjacency: ``[K, K]`` bool, ``adjacency[i, j]``: j causes i.
        scores: ``[K]`` attention scores (the root's is ignored).
        root: index of the goal node.
        attention_order: keep an edge cause → effect only if ``score(cause) >= score(effect)``
            (edges into the root are always kept).

    Returns:
        ``[K]`` int64 depths: 0 for the root, -1 for nodes outside the tree. Each node is reached
        once, at its smallest depth, so the result is a tree whatever cycles the graph holds.

    Examples:
        >>> A = torch.zeros(3, 3, dtype=torch.bool); A[0, 1] = A[1, 2] = True
        >>> causal_tree(A, torch.tensor([0.0, 0.5, 0.9])).tolist()
        [0, 1, 2]
    """
    K = adjacency.shape[0]
    A = adjacency.clone().bool()
    A.fill_diagonal_(False)
    if attention_order:
        keep = scores[None, :] >= scores[:, None]
        keep[root] = True
        A &= keep
    depth = torch.full((K,), -1, dtype=torch.long)
    depth[root] = 0
    frontier = torch.zeros(K, dtype=torch.bool)
    frontier[root] = True
    d = 0
    while frontier.any():
        d += 1
        nxt = A[frontier].any(0) & (depth < 0)
        depth[nxt] = d
        frontier = nxt
    return depth
