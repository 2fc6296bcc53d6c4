"""Phase 3: the causal tree rooted at the goal step (docs/design.md, "Phase 3")."""

from __future__ import annotations

import torch

__all__ = ["causal_tree", "reduce_edges"]


def reduce_edges(adjacency: torch.Tensor) -> torch.Tensor:
    """Drops every edge whose cause still reaches its effect without it (shortcut edges).

    Edges are visited in a fixed order (effect, then cause) and one is removed when its effect
    stays reachable from its cause over the edges left, so reachability never changes. On a DAG
    this is the transitive reduction: ``A → B → goal`` with the shortcut ``A → goal`` keeps
    ``A`` at depth 2.

    Args:
        adjacency: ``[K, K]`` bool, ``adjacency[i, j]``: j causes i.

    Returns:
        The reduced ``[K, K]`` adjacency.

    Examples:
        >>> A = torch.zeros(3, 3, dtype=torch.bool); A[0, 1] = A[1, 2] = A[0, 2] = True
        >>> reduce_edges(A).nonzero().tolist()
        [[0, 1], [1, 2]]
    """
    A = adjacency.clone().bool()
    A.fill_diagonal_(False)
    for i, j in A.nonzero().tolist():
        A[i, j] = False
        # is i reachable from j (j → ... → i) over the remaining edges?
        seen = torch.zeros(A.shape[0], dtype=torch.bool)
        seen[j] = True
        frontier = seen.clone()
        while frontier.any() and not seen[i]:
            nxt = A[:, frontier].any(1) & ~seen
            seen |= nxt
            frontier = nxt
        if not seen[i]:
            A[i, j] = True
    return A


def causal_tree(adjacency: torch.Tensor, scores: torch.Tensor, root: int = 0,
                attention_order: bool = True, reduce: bool = False,
                allowed: torch.Tensor | None = None) -> torch.Tensor:
    """Depth of every node in the tree grown breadth-first from ``root`` over parents.

    Args:
        adjacency: ``[K, K]`` bool, ``adjacency[i, j]``: j causes i.
        scores: ``[K]`` attention scores (the root's is ignored).
        root: index of the goal node.
        attention_order: keep an edge cause → effect only if ``score(cause) >= score(effect)``
            (edges into the root are always kept).
        reduce: drop shortcut edges first (:func:`reduce_edges`), so a node's depth is its
            place in the longest chain of causes rather than its shortest route to the goal.
        allowed: ``[K, K]`` bool, the edges the tree may use besides those rules (``None``: all).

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
    if allowed is not None:
        A &= allowed.bool()
    if reduce:
        A = reduce_edges(A)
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
