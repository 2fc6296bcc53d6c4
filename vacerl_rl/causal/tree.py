"""Phase 3: the causal tree rooted at the goal step (docs/design.md, "Phase 3").

The tree grows breadth-first from the root over the edges Phase 2 learned (:func:`causal_tree`).
Before it grows, rules select the edges it may use, each a function of the round's evidence
(:class:`TreeEvidence`): :func:`allowed_edges` (``support_order_tol`` with
``support_alternatives``, ``min_precedence``, ``min_precedence_z``: which node may cause which)
and the rules on the root's parents in :data:`ROOT_EDGE_RULES` (``min_contrast`` /
``min_contrast_z``, ``explain_away``), applied in order, each dropping edges into the root and
counting them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import torch

from vacerl_rl._checks import check

__all__ = ["Phase3Config", "TreeEvidence", "ROOT_EDGE_RULES", "SUBSTITUTE_MARGIN", "causal_tree", "reduce_edges",
           "precedence_counts", "precedence", "precedence_z", "first_occurrence", "follow_excess", "alternative_causes", "allowed_edges", "low_contrast_parents", "explained_away", "prune_root_edges"]

#: how much more often a substitute parent of the root is in the successes lacking a parent than
#: in those holding it (``causal.explain_away``)
SUBSTITUTE_MARGIN = 0.5


@dataclass
class Phase3Config:
    """Phase 3's settings: the rules that select the edges the causal tree grows on (part of the
    ``causal`` schema).

    Attributes:
        attention_order: keep edges cause → effect with ``a_s(cause) >= a_s(effect)`` (the
            paper's order; edges into the root always).
        reduce_shortcuts: drop an edge when its cause still reaches its effect through other
            edges (:func:`reduce_edges`) before growing the tree, so a node's depth follows its
            longest chain of causes, not a shortcut edge to the goal.
        min_contrast: a node is a direct cause of the goal only if its contrast (the share of
            successful episodes holding a similar step minus the share of failed ones) exceeds
            this; its edge into the root is dropped otherwise (from the graph's adjacency too),
            and it may still reach the root through other nodes (``None``: no such rule; without
            failed episodes the rule does nothing). A step that failures hold as often as successes
            is no evidence of a cause of the goal. Logged per round as ``low_contrast_root_edges``.
        min_contrast_z: the same rule on the contrast over its standard error (two binomial
            shares): an edge into the root needs a contrast above ``min_contrast_z`` standard
            errors (``None``: no such rule); both rules apply when both are set.
        contrast_context: the contrast rules judge a node in context: by its own contrast, or
            by that of "it follows a cause" for each cause Phase 2 learned for it, whichever
            passes; the node fails only if every context does. The context's value per episode
            holding the cause is whether the node occurs after the cause's first occurrence,
            minus the chance that a step placed at random in the episode would
            (:func:`follow_excess`); its contrast is the successes' mean minus the failures', over
            its two-sample standard error for ``min_contrast_z``. A failure that holds a chain's
            steps out of order, or one of them without its cause, takes a true cause's own
            contrast but not its chain's; a step that successes and failures hold alike at random
            places has none in any context (``structures_contrast_context.md``).
        support_order_tol: keep an edge cause → effect only if the cause's support (the share of
            successful episodes holding a similar step) is at least the effect's minus this (edges
            into the root are always kept); ``None``: no such rule. A rare step cannot be the cause
            of a step every success holds. Support, not contrast: a chain's early steps are common
            in failures that got part of the way, so their contrast is lower than their effects'.
        support_alternatives: ``support_order_tol`` admits a rarer cause when it is one of a family
            of causes of the effect that no success holds together and that together are as common
            (:func:`alternative_causes`): one act in several forms, as the pickup of a key of
            each colour, each form a node of its own, of which every success holds one.
        min_precedence: keep an edge cause → effect only if, among the successful episodes holding
            both, the cause first occurs before the effect first does in at least this share of
            them (edges into the root are always kept); ``None``: no such rule. A cause precedes
            its effect; two steps in either order (siblings of a fork, a step at a random place)
            are not cause and effect.
        min_precedence_z: keep an edge cause → effect only if the successes holding both show the
            order with evidence: the number in which the cause first occurs first, minus half the
            episodes holding both, reaches this many binomial standard errors (``sqrt(n) / 2`` for
            ``n`` such episodes), or ``sqrt(m)`` where the effect is in only ``m < z²`` successes (as
            much as they can show: the cause before it in every one); edges into the root are
            always kept; ``None``: no such rule. Two steps that meet in two of many successes
            precede one another in both by chance one time in four; at 1.5 an edge into a step of 3
            or more successes needs at least 3 in that order, while a round with one success keeps
            that episode's order (``structures_alternative_causes.md``).
        explain_away: where one of the root's parents is in at least ``1 - explain_away`` of the
            successful episodes (a necessary cause), an edge into the root from a parent below
            that share is dropped (from the graph's adjacency too) unless another parent of the
            root substitutes for it: it is in the successes lacking the parent more often than in
            those holding it, by at least :data:`SUBSTITUTE_MARGIN` (alternative routes). The
            successes that lack such a parent reached the goal through the same causes as those
            that hold it, so it explains nothing of the goal (docs/design.md, "Phase 3"); it may
            still reach the root through other nodes. ``None``: no such rule. Logged per round
            as ``explained_root_edges``.
    """

    attention_order: bool = False
    reduce_shortcuts: bool = True
    min_contrast: Optional[float] = 0.0
    min_contrast_z: Optional[float] = 2.0
    contrast_context: bool = True
    support_order_tol: Optional[float] = 0.1
    support_alternatives: bool = True
    min_precedence: Optional[float] = 0.9
    min_precedence_z: Optional[float] = 1.5
    explain_away: Optional[float] = 0.0

    def __post_init__(self) -> None:
        self.check_phase3()

    def check_phase3(self) -> None:
        """Raises a ``ValueError`` naming the first out-of-range field."""
        if self.min_contrast is not None:
            check("causal.min_contrast", self.min_contrast, -1.0 <= self.min_contrast < 1.0,
                  "a number in [-1, 1) or null (no rule)")
        for name in ("min_contrast_z", "support_order_tol", "min_precedence_z"):
            v = getattr(self, name)
            if v is not None:
                check(f"causal.{name}", v, v >= 0, "a number >= 0 or null (no rule)")
        if self.explain_away is not None:
            check("causal.explain_away", self.explain_away, 0.0 <= self.explain_away < 1.0,
                  "a number in [0, 1) or null (no rule)")
        if self.min_precedence is not None:
            check("causal.min_precedence", self.min_precedence, 0.0 <= self.min_precedence <= 1.0,
                  "a number in [0, 1] or null (no rule)")

    @property
    def reads_contrast(self) -> bool:
        """Whether a rule reads the nodes' contrast against failed episodes (``min_contrast``,
        ``min_contrast_z``)."""
        return self.min_contrast is not None or self.min_contrast_z is not None

    @property
    def reads_support(self) -> bool:
        """Whether a rule reads the nodes' support among the successes."""
        return self.support_order_tol is not None or self.reads_contrast


@dataclass
class TreeEvidence:
    """What the rules read of a round.

    Attributes:
        node: ``[E, L]`` each successful episode's node per step (-1: none).
        support: ``[K]`` each node's support among the successes (``None`` when no rule reads it).
        failure_support: ``[K]`` its support among the failures (``None``: no failed episodes or no
            rule reads it).
        n_success: the successful episodes behind ``support``.
        n_failure: the failed episodes behind ``failure_support``.
        failure_node: ``[F, L]`` each failed episode's node per step (``None`` unless
            ``contrast_context`` reads it).
        length: ``[E]`` the successful episodes' real steps (with ``failure_node``).
        failure_length: ``[F]`` the failed episodes' real steps (with ``failure_node``).
    """

    node: torch.Tensor
    support: Optional[torch.Tensor] = None
    failure_support: Optional[torch.Tensor] = None
    n_success: int = 0
    n_failure: int = 0
    failure_node: Optional[torch.Tensor] = None
    length: Optional[torch.Tensor] = None
    failure_length: Optional[torch.Tensor] = None


def first_occurrence(node: torch.Tensor, K: int) -> torch.Tensor:
    """``[E, K]``: the step at which each node first occurs in each episode of ``node [E, L]``
    (``L`` where it never does).

    Examples:
        >>> first_occurrence(torch.tensor([[2, -1, 2, 0]]), 3).tolist()
        [[3, 4, 0]]
    """
    E, L = node.shape
    first = torch.full((E, K), L, dtype=torch.long)
    mapped = node >= 0
    first.scatter_reduce_(1, node.clamp_min(0), torch.where(mapped, torch.arange(L).expand(E, L), L), "amin")
    return first


def follow_excess(node: torch.Tensor, length: torch.Tensor, K: int) -> torch.Tensor:
    """``[E, K, K]``: per episode of ``node [E, L]``, entry ``[e, i, j]`` is whether node i occurs
    after node j first does, minus the chance that a step at a random place among the episode's
    first ``length[e]`` steps (a success's without its goal step) would, where i is held: the share
    of the other steps that come after j's first occurrence. 0 on average for a step whose place is
    random, positive for one that follows j; ``NaN`` where j is not held.

    Examples:
        >>> x = follow_excess(torch.tensor([[3, 1, 2, 2, 0]]), torch.tensor([4]), 4)
        >>> round(x[0, 2, 1].item(), 3), round(x[0, 3, 1].item(), 3)  # 2 follows 1; 3 precedes it
        (0.333, -0.667)
    """
    E, L = node.shape
    first = first_occurrence(node, K)
    held = first < L
    # the last occurrence of i after j's first one: i occurs after j iff last_i > first_j
    last = torch.full((E, K), -1, dtype=torch.long)
    last.scatter_reduce_(1, node.clamp_min(0), torch.where(node >= 0, torch.arange(L).expand(E, L), -1), "amax")
    after = last[:, :, None] > first[:, None, :]  # [E, i, j]
    # a step at a uniform place among the episode's others is after j with (steps after j) / (steps - 1)
    share = (length[:, None] - 1 - first).clamp_min(0).float() / (length[:, None] - 1).clamp_min(1)  # [E, j]
    excess = after.float() - held[:, :, None].float() * share[:, None, :]
    return torch.where(held[:, None, :], excess, torch.full_like(excess, float("nan")))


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


def precedence_counts(node: torch.Tensor, K: int) -> tuple[torch.Tensor, torch.Tensor]:
    """``([K, K], [K, K])``: per pair ``[i, j]``, the episodes of ``node [E, L]`` in which j first
    occurs before i first does, and the episodes holding both.

    Examples:
        >>> before, both = precedence_counts(torch.tensor([[1, 2, 0], [1, 2, 0], [2, 1, 0]]), 3)
        >>> before[2, 1].item(), both[2, 1].item()
        (2, 3)
    """
    L = node.shape[1]
    first = first_occurrence(node, K)
    held = first < L
    pair = held[:, :, None] & held[:, None, :]  # [E, i, j]: the episode holds both
    return ((first[:, None, :] < first[:, :, None]) & pair).sum(0), pair.sum(0)


def precedence(node: torch.Tensor, K: int) -> torch.Tensor:
    """``[K, K]``: entry ``[i, j]`` is the share of the episodes holding nodes i and j in which j
    first occurs before i first does (0 where they never occur together), from ``node [E, L]``.

    Examples:
        >>> precedence(torch.tensor([[1, 2, 0], [1, 2, 0], [2, 1, 0]]), 3)[2, 1].item()
        0.6666666865348816
    """
    return _share(*precedence_counts(node, K))


def _share(before: torch.Tensor, both: torch.Tensor) -> torch.Tensor:
    return torch.where(both > 0, before.float() / both.clamp_min(1), torch.zeros_like(before, dtype=torch.float))


def _z(before: torch.Tensor, both: torch.Tensor) -> torch.Tensor:
    z = (before.float() - both / 2) / (both.float().sqrt() / 2).clamp_min(1e-12)
    return torch.where(both > 0, z, torch.full_like(z, float("-inf")))


def precedence_z(node: torch.Tensor, K: int) -> torch.Tensor:
    """``[K, K]``: entry ``[i, j]`` is how many binomial standard errors the episodes in which j
    first occurs before i exceed half of those holding both (``-inf`` where none holds both).

    Examples:
        >>> z = precedence_z(torch.tensor([[1, 2, 0], [1, 2, 0], [1, 2, 0], [1, 2, 0]]), 3)
        >>> z[2, 1].item(), z[1, 2].item()  # 2 follows 1 in 4 of 4 episodes
        (2.0, -2.0)
    """
    return _z(*precedence_counts(node, K))


def alternative_causes(node: torch.Tensor, support: torch.Tensor, candidates: torch.Tensor,
                       tol: float) -> torch.Tensor:
    """``[K, K]`` bool: where a cause j of effect i, rarer than ``support[i] - tol``, is one of a
    family of such candidate causes of i that no successful episode holds two of, whose supports
    sum to at least ``support[i] - tol``. The family of j is grown greedily, j first, then the other
    rare candidates by falling support, each joining if it meets none already in the family.

    Args:
        node: ``[E, L]`` each successful episode's node per step (-1: none).
        support: ``[K]`` each node's share of the successes holding it.
        candidates: ``[K, K]`` bool, ``[i, j]``: j may cause i by the other rules.
        tol: ``support_order_tol``.

    Examples:
        >>> # nodes 1 and 2 (the key of two colours), each in half the successes, both before 3
        >>> node = torch.tensor([[1, 3, 0], [1, 3, 0], [2, 3, 0], [2, 3, 0]])
        >>> support = torch.tensor([1.0, 0.5, 0.5, 1.0])
        >>> alternative_causes(node, support, torch.ones(4, 4, dtype=torch.bool), 0.1)[3].tolist()
        [False, True, True, False]
    """
    K = support.shape[0]
    held = (first_occurrence(node, K) < node.shape[1]).float()
    meet = ((held.T @ held) > 0).tolist()  # [j][k]: some success holds both
    p = support.tolist()
    cand = candidates.tolist()
    out = torch.zeros(K, K, dtype=torch.bool)
    for i in range(K):
        need = p[i] - tol
        rare = sorted((k for k in range(K) if k != i and cand[i][k] and p[k] < need), key=lambda k: (-p[k], k))
        for j in rare:
            family, total = [j], p[j]
            for k in rare:
                if k != j and not any(meet[k][f] for f in family):
                    family.append(k)
                    total += p[k]
            out[i, j] = total >= need - 1e-6
    return out


def allowed_edges(cfg: Phase3Config, evidence: TreeEvidence, K: int) -> torch.Tensor:
    """``[K, K]`` bool (``[i, j]``: j may cause i) by ``min_precedence``, ``min_precedence_z`` and
    ``support_order_tol`` (with ``support_alternatives``); edges into the root always."""
    allowed = torch.ones(K, K, dtype=torch.bool)
    if cfg.min_precedence is not None or cfg.min_precedence_z is not None:
        before, both = precedence_counts(evidence.node, K)  # once for both rules
        if cfg.min_precedence is not None:
            allowed &= _share(before, both) >= cfg.min_precedence
        if cfg.min_precedence_z is not None:
            held = both.diagonal().float()  # [K]: the successes holding each node
            need = held.sqrt().clamp_max(cfg.min_precedence_z)[:, None]  # per effect
            allowed &= _z(before, both) >= need - 1e-6
    if cfg.support_order_tol is not None:
        p_s = evidence.support
        order = p_s[None, :] >= p_s[:, None] - cfg.support_order_tol
        if cfg.support_alternatives:
            order |= alternative_causes(evidence.node, p_s, allowed & ~order, cfg.support_order_tol)
        allowed &= order
    allowed[0] = True
    return allowed


def low_contrast_parents(cfg: Phase3Config, adjacency: torch.Tensor | None,
                         evidence: TreeEvidence) -> torch.Tensor | None:
    """``[K]`` bool: the nodes whose contrast ``min_contrast`` / ``min_contrast_z`` rejects as
    direct causes of the goal (``None``: neither rule set, or no failed episodes)."""
    if not cfg.reads_contrast or evidence.failure_support is None:
        return None
    low = _rejects(cfg, evidence.support, evidence.failure_support, evidence.n_success, evidence.n_failure)
    if cfg.contrast_context and evidence.failure_node is not None and adjacency is not None:
        K = low.shape[0]
        causes = adjacency.bool().clone()
        causes.fill_diagonal_(False)
        causes[:, 0] = False
        low &= ~(_context_passes(cfg, evidence, K) & causes).any(1)
    low[0] = False
    return low


def _context_passes(cfg: Phase3Config, evidence: TreeEvidence, K: int) -> torch.Tensor:
    """``[K, K]`` bool: where the context "i follows j" passes ``min_contrast`` / ``min_contrast_z``:
    the mean :func:`follow_excess` among the successes holding j minus that among the failures
    holding j, over its two-sample standard error."""
    def moments(node, length):
        x = follow_excess(node, length, K)
        n = (~x[:, 0, :].isnan()).sum(0)  # [j]
        mean = x.nan_to_num(0.0).sum(0) / n.clamp_min(1)
        var = ((x - mean).nan_to_num(0.0) ** 2).sum(0) / (n - 1).clamp_min(1)
        return mean, var, n

    m_s, v_s, n_s = moments(evidence.node, evidence.length)
    m_f, v_f, n_f = moments(evidence.failure_node, evidence.failure_length)
    se = (v_s / n_s.clamp_min(1) + v_f / n_f.clamp_min(1)).sqrt()
    return ((n_s > 1) & (n_f > 1))[None, :] & ~_fails(cfg, m_s - m_f, se)


def _rejects(cfg: Phase3Config, p_s: torch.Tensor, p_f: torch.Tensor, n_s, n_f) -> torch.Tensor:
    """Where the shares ``p_s`` of ``n_s`` successes and ``p_f`` of ``n_f`` failures fail
    ``min_contrast`` / ``min_contrast_z``."""
    return _fails(cfg, p_s - p_f, (p_s * (1 - p_s) / n_s + p_f * (1 - p_f) / n_f).sqrt())


def _fails(cfg: Phase3Config, contrast: torch.Tensor, se: torch.Tensor) -> torch.Tensor:
    """Where a contrast with standard error ``se`` fails ``min_contrast`` / ``min_contrast_z``."""
    low = torch.zeros_like(contrast, dtype=torch.bool)
    if cfg.min_contrast is not None:
        low |= contrast <= cfg.min_contrast
    if cfg.min_contrast_z is not None:
        low |= (contrast <= 0) | (contrast <= cfg.min_contrast_z * se)
    return low


def explained_away(adjacency: torch.Tensor, node: torch.Tensor, tol: float) -> torch.Tensor:
    """``[K]`` bool: the parents of the root whose edge ``causal.explain_away`` drops, from
    ``node`` ``[E, L]`` (each successful episode's node per step).

    Examples:
        >>> adjacency = torch.zeros(3, 3, dtype=torch.bool); adjacency[0, 1:] = True
        >>> explained_away(adjacency, torch.tensor([[1, 2, 0], [1, -1, 0]]), 0.0).tolist()  # node 2: not needed
        [False, False, True]
    """
    K = adjacency.shape[0]
    held = torch.zeros(node.shape[0], K + 1)
    held.scatter_(1, torch.where(node >= 0, node, K), 1.0)
    held = held[:, :K]  # [E, K]: episode e holds node k
    n_have = held.sum(0)
    necessary = held.mean(0) >= 1.0 - tol
    parent = adjacency[0].clone()
    parent[0] = False
    if not (parent & necessary).any():
        return torch.zeros(K, dtype=torch.bool)
    # [x, z]: share of the successes lacking x that hold z, minus that of those holding x
    rate_lack = (1.0 - held).T @ held / (held.shape[0] - n_have).clamp_min(1)[:, None]
    rate_have = held.T @ held / n_have.clamp_min(1)[:, None]
    substitute = (rate_lack - rate_have >= SUBSTITUTE_MARGIN) & parent[None, :]
    substitute.fill_diagonal_(False)
    return parent & ~necessary & ~substitute.any(1)


def _explain_away_rule(cfg: Phase3Config, adjacency: torch.Tensor, evidence: TreeEvidence) -> torch.Tensor | None:
    return None if cfg.explain_away is None else explained_away(adjacency, evidence.node, cfg.explain_away)


#: the rules on the root's parents, in the order they apply: (the ``info`` key that counts the
#: edges into the root it drops, ``rule(cfg, adjacency, evidence)``: a ``[K]`` bool of the nodes
#: whose edge into the root goes, or ``None`` where the rule does not apply)
ROOT_EDGE_RULES: list[tuple[str, Callable[[Phase3Config, torch.Tensor, TreeEvidence], Optional[torch.Tensor]]]] = [
    ("low_contrast_root_edges", low_contrast_parents),
    ("explained_root_edges", _explain_away_rule),
]


def prune_root_edges(cfg: Phase3Config, adjacency: torch.Tensor, evidence: TreeEvidence, info: dict) -> torch.Tensor:
    """Applies :data:`ROOT_EDGE_RULES` in order to ``adjacency`` (in place, and returned), counting
    in ``info`` the edges into the root each rule drops."""
    for key, rule in ROOT_EDGE_RULES:
        drop = rule(cfg, adjacency, evidence)
        if drop is not None:
            info[key] = int((adjacency[0] & drop).sum())
            adjacency[0] &= ~drop
    return adjacency
