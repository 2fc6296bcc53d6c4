"""Phase 1: the crucial steps of the successful episodes (docs/design.md, "Phase 1").

A :class:`~vacerl_rl.causal.attention.StepTransformer` learns to predict each episode's goal step
from the steps before it; its attention gives every step a score. The distinct candidate steps
(every real step but the goal step) are ranked by a score of :data:`SCORES` and walked in that
order: a step joins the nodes unless it is similar to one already there (``is_sim``), up to
``M - 1`` of them beside the goal step, the root. The map I then sends every step to the node it is
similar to.

The ranking scores are a registry of functions (:func:`register_score`); a new one is a function
of :class:`ScoreInputs` decorated with it.
"""

from __future__ import annotations

import logging
import warnings
from dataclasses import dataclass
from typing import Callable, Optional

import torch

from vacerl_rl._checks import check, check_choice
from vacerl_rl.causal.attention import StepTransformer, attention_scores, train_step_transformer
from vacerl_rl.causal.steps import greedy_group, match, similarity_matrix

__all__ = ["Phase1Config", "ScoreInputs", "SCORES", "register_score", "step_support", "rank_candidates",
           "CrucialSteps", "CrucialStepFinder"]

log = logging.getLogger(__name__)


@dataclass
class Phase1Config:
    """Phase 1's settings (part of the ``causal`` schema).

    Attributes:
        M: nodes of the graph, the root included (the paper's size of S_COAS plus the goal step).
        lr_tf: StepTransformer learning rate.
        tf_epochs: passes of the StepTransformer over the buffer.
        tf_batch: episodes per StepTransformer mini-batch.
        tf_length_buckets: mini-batches of episodes of similar length, so a batch pads to its own
            length (False: uniformly shuffled batches; same epochs either way).
        tf_max_episodes: with more successful episodes than this, each epoch trains on a uniform
            draw of this many, so Phase 1's cost stops growing with the buffer (``None``: every
            episode; docs/design.md, "Speed").
        tf_stop_tol: training stops after the first epoch whose mean loss is less than this
            fraction below the previous epoch's, at most ``tf_epochs`` (``None``: every one of
            ``tf_epochs``, the paper's; docs/design.md, "Speed").
        tf_attn_dropout: dropout on the StepTransformer's attention weights (``0.0``, the default:
            none, so training runs the fused attention kernel; ``None``: the Transformer's dropout,
            0.1, as ``nn.Transformer`` applies it and the paper trains; docs/design.md, "Speed").
        tf_bf16: the StepTransformer's training forward passes run under bfloat16 autocast (weights,
            optimiser, loss and the attention scores stay float32). Off by default: it pays only on
            CPUs with bfloat16 matrix instructions and is emulated, and slower, elsewhere
            (docs/design.md, "Speed").
        attention_source: ``"decoder"`` (cross-attention from the query; the default, see
            docs/design.md) or ``"encoder"`` (last encoder layer, from the last real position).
        warm_start: keep the StepTransformer's weights between rounds (default: re-train, as the
            paper does).
        min_support: a crucial step (with its similar steps) must occur in at least this many
            episodes (capped by the buffer size); steps seen once, like Noisy-TV noise, never
            become nodes.
        score: what ranks the candidate steps, one of :data:`SCORES`: ``"attention"`` (the
            paper's ``D``), ``"support"`` (the share of successful episodes holding a similar
            step), ``"contrast"`` (that share minus the share among failed episodes),
            ``"support_contrast"`` (support plus ``contrast_weight`` times contrast: among steps
            that every successful episode holds, those rarer in failures rank first; a step as
            common among failures as among successes keeps only its support) or
            ``"contrast_attention"`` (contrast plus ``attention_weight`` times the attention
            score over its maximum). Ties keep the attention order. The contrast scores need
            failed episodes (``"success"`` False in the input); without them the stage uses
            ``support`` and logs it.
        attention_weight: the attention term's weight in ``contrast_attention``.
        contrast_weight: the contrast term's weight in ``support_contrast``.
    """

    M: int = 8
    lr_tf: float = 1e-3
    tf_epochs: int = 20
    tf_batch: int = 32
    tf_length_buckets: bool = True
    tf_max_episodes: Optional[int] = None
    tf_stop_tol: Optional[float] = 0.1
    tf_attn_dropout: Optional[float] = 0.0
    tf_bf16: bool = False
    attention_source: str = "decoder"
    warm_start: bool = False
    min_support: int = 2
    score: str = "support_contrast"
    attention_weight: float = 0.5
    contrast_weight: float = 0.5

    def __post_init__(self) -> None:
        self.check_phase1()

    def check_phase1(self) -> None:
        """Raises a ``ValueError`` naming the first out-of-range field."""
        check_choice("causal.score", self.score, SCORES)
        check("causal.M", self.M, self.M >= 2, "an integer >= 2 (the root and at least one crucial step)")
        check_choice("causal.attention_source", self.attention_source, ("decoder", "encoder"))
        for name in ("tf_epochs", "tf_batch", "min_support"):
            v = getattr(self, name)
            check(f"causal.{name}", v, int(v) >= 1, "an integer >= 1")
        check("causal.lr_tf", self.lr_tf, self.lr_tf > 0, "a number > 0")
        if self.tf_stop_tol is not None:
            check("causal.tf_stop_tol", self.tf_stop_tol, 0.0 <= self.tf_stop_tol < 1.0,
                  "a number in [0, 1), or null (every one of tf_epochs)")
        if self.tf_attn_dropout is not None:
            check("causal.tf_attn_dropout", self.tf_attn_dropout, 0.0 <= self.tf_attn_dropout < 1.0,
                  "a number in [0, 1), or null (the StepTransformer's dropout)")
        if self.tf_max_episodes is not None:
            check("causal.tf_max_episodes", self.tf_max_episodes, int(self.tf_max_episodes) >= 1,
                  "an integer >= 1, or null (every episode)")


# ---------------------------------------------------------------------- support and the scores
def step_support(cand: torch.Tensor, steps: torch.Tensor, mask: torch.Tensor, mode: str, phi_sim: float,
                 n_actions: int | None) -> torch.Tensor:
    """``[U]``: the share of the episodes (``steps [E, L, D]``, ``mask``) that hold a step similar
    to each candidate (``cand [U, D]``); one similarity matrix against their distinct steps.

    Examples:
        >>> steps = torch.eye(3)[torch.tensor([[0, 1], [0, 2]])]
        >>> step_support(torch.eye(3), steps, torch.ones(2, 2, dtype=torch.bool), "exact", 0.9, None).tolist()
        [1.0, 0.5, 0.5]
    """
    E = steps.shape[0]
    if E == 0 or cand.shape[0] == 0:
        return torch.zeros(cand.shape[0])
    uniq, inv = torch.unique(steps[mask], dim=0, return_inverse=True)
    ep = torch.arange(E)[:, None].expand(mask.shape)[mask]
    held = torch.zeros(uniq.shape[0], E)
    held[inv, ep] = 1.0
    out = torch.empty(cand.shape[0])
    for s in range(0, cand.shape[0], 2048):  # bounded memory: [2048, distinct steps] at a time
        sim = similarity_matrix(cand[s:s + 2048], uniq, mode, phi_sim, n_actions)
        out[s:s + 2048] = ((sim.float() @ held) > 0).float().mean(-1)
    return out


@dataclass
class ScoreInputs:
    """What a ranking score reads: the distinct candidates, their attention, and their support
    among the successes (``support``) and the failures (``failure_support``), computed on demand."""

    candidates: torch.Tensor
    attention: torch.Tensor
    support: Callable[[], torch.Tensor]
    failure_support: Callable[[], torch.Tensor]
    cfg: Phase1Config


#: ``causal.score`` -> (a function of :class:`ScoreInputs` giving a value per candidate, higher
#: first, or ``None`` for the attention order itself; whether it reads failed episodes)
SCORES: dict[str, tuple[Callable[[ScoreInputs], Optional[torch.Tensor]], bool]] = {}


def register_score(name: str, needs_failures: bool = False):
    """Function decorator: makes ``fn(inputs: ScoreInputs)`` selectable as ``causal.score=<name>``."""
    def add(fn):
        SCORES[name] = (fn, needs_failures)
        return fn
    return add


@register_score("attention")
def _attention(x: ScoreInputs) -> None:
    return None


@register_score("support")
def _support(x: ScoreInputs) -> torch.Tensor:
    return x.support()


@register_score("contrast", needs_failures=True)
def _contrast(x: ScoreInputs) -> torch.Tensor:
    return x.support() - x.failure_support()


@register_score("support_contrast", needs_failures=True)
def _support_contrast(x: ScoreInputs) -> torch.Tensor:
    value = x.support()
    return value + x.cfg.contrast_weight * (value - x.failure_support())


@register_score("contrast_attention", needs_failures=True)
def _contrast_attention(x: ScoreInputs) -> torch.Tensor:
    contrast = x.support() - x.failure_support()
    return contrast + x.cfg.attention_weight * x.attention.clamp_min(0) / x.attention.max().clamp_min(1e-12)


def rank_candidates(cfg: Phase1Config, inputs: ScoreInputs, has_failures: bool, info: dict) -> torch.Tensor:
    """The order in which the grouping walks the candidates: by ``cfg.score``, ties (and
    ``attention``) in the attention order. A score that reads failures falls back to ``support``
    without them (logged, and ``info["score"]`` says which ran)."""
    order = torch.argsort(inputs.attention, descending=True, stable=True)
    score = cfg.score
    if not has_failures and SCORES[score][1]:
        log.info("causal.score=%s needs failed episodes and got none: ranking by support", score)
        score = "support"
    info["score"] = score
    value = SCORES[score][0](inputs)
    if value is None:
        return order
    return order[torch.argsort(value[order], descending=True, stable=True)]


# ---------------------------------------------------------------------- the phase
@dataclass
class CrucialSteps:
    """Phase 1's result.

    Attributes:
        node_steps: ``[K, D]`` the nodes' step vectors, the root (the most common goal step) first.
        node_scores: ``[K]`` their attention (``inf`` for the root).
        dictionary: ``(steps, scores)`` of every distinct candidate by attention (ATTENTION's table).
        scores: ``[E, L]`` the attention score of every step.
        node: ``[E, L]`` the node of every step (I), -1 for none; each goal step is the root.
        tf_losses: the StepTransformer's mean loss per epoch.
    """

    node_steps: torch.Tensor
    node_scores: torch.Tensor
    dictionary: tuple
    scores: torch.Tensor
    node: torch.Tensor
    tf_losses: list


class CrucialStepFinder:
    """Phase 1 on a round's successful episodes; keeps the StepTransformer between rounds
    (re-trained from scratch each round unless ``warm_start``).

    Args:
        cfg: the settings (:class:`Phase1Config`).
        mode, phi_sim, n_actions: how steps are compared (``is_sim``).
    """

    def __init__(self, cfg: Phase1Config, mode: str, phi_sim: float, n_actions: int | None) -> None:
        self.cfg, self.mode, self.phi_sim, self.n_actions = cfg, mode, float(phi_sim), n_actions
        self.model: StepTransformer | None = None

    def support(self, cand: torch.Tensor, steps: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """:func:`step_support` with the stage's ``is_sim``."""
        return step_support(cand, steps, mask, self.mode, self.phi_sim, self.n_actions)

    def select_nodes(self, steps: torch.Tensor, lengths: torch.Tensor, scores: torch.Tensor,
                     fail_steps: torch.Tensor, fail_mask: torch.Tensor, info: dict):
        """The nodes: the root, then up to ``M - 1`` distinct candidates in ranking order; returns
        ``(node_steps, node_scores, dictionary)``."""
        cfg = self.cfg
        E, L, _ = steps.shape
        pos = torch.arange(L)[None]
        last = lengths - 1
        cand_mask = pos < last[:, None]
        goal_steps = steps[torch.arange(E), last]
        uniq, inv = torch.unique(steps[cand_mask], dim=0, return_inverse=True)
        D = torch.full((uniq.shape[0],), -1.0).scatter_reduce(0, inv, scores[cand_mask], "amax")
        real = pos < lengths[:, None]
        inputs = ScoreInputs(uniq, D, lambda: self.support(uniq, steps, real),
                             lambda: self.support(uniq, fail_steps, fail_mask), cfg)
        order = rank_candidates(cfg, inputs, fail_steps.shape[0] > 0, info)
        ep = torch.arange(E)[:, None].expand(E, L)[cand_mask]
        pairs = torch.unique(inv * E + ep)  # distinct (step, episode) pairs
        support = torch.bincount(pairs // E, minlength=uniq.shape[0])
        kept = greedy_group(uniq[order], cfg.M - 1, self.mode, self.phi_sim, self.n_actions,
                            exclude=torch.unique(goal_steps, dim=0), support=support[order],
                            min_support=min(cfg.min_support, E))
        if kept.numel() < cfg.M - 1:
            warnings.warn(f"Only {kept.numel()} distinct crucial steps (M={cfg.M}): the graph has "
                          f"{kept.numel() + 1} nodes", stacklevel=4)
        g_uniq, g_inv, g_cnt = torch.unique(goal_steps, dim=0, return_inverse=True, return_counts=True)
        root = g_uniq[int(torch.argmax(g_cnt))]
        node_steps = torch.cat([root[None], uniq[order][kept]], dim=0)
        node_scores = torch.cat([torch.tensor([float("inf")]), D[order][kept]])
        dict_order = torch.argsort(D, descending=True, stable=True)
        return node_steps, node_scores, (uniq[dict_order], D[dict_order])

    def __call__(self, steps: torch.Tensor, mask: torch.Tensor, lengths: torch.Tensor, fail_steps: torch.Tensor,
                 fail_mask: torch.Tensor, generator: torch.Generator, info: dict) -> CrucialSteps:
        """Phase 1 on successful episodes ``steps [E, L, D]`` (``mask``, ``lengths``), with the
        failed ones ``fail_steps``/``fail_mask`` as the contrast; ``generator`` draws the batches."""
        cfg = self.cfg
        E, L, Dm = steps.shape
        m = self.model
        if m is None or not cfg.warm_start or m.embed.in_features != Dm or m.max_len < L:
            self.model = StepTransformer(Dm, max_len=max(L, 1), attn_dropout=cfg.tf_attn_dropout)
        losses = train_step_transformer(self.model, steps, lengths, cfg.tf_epochs, cfg.tf_batch, cfg.lr_tf, generator,
                                        cfg.tf_length_buckets, cfg.tf_max_episodes, cfg.tf_stop_tol, bf16=cfg.tf_bf16)
        scores = attention_scores(self.model, steps, lengths, source=cfg.attention_source,
                                  length_buckets=cfg.tf_length_buckets)
        node_steps, node_scores, dictionary = self.select_nodes(steps, lengths, scores, fail_steps, fail_mask, info)
        node = torch.full((E, L), -1, dtype=torch.long)
        node[mask] = match(steps[mask], node_steps, self.mode, self.phi_sim, self.n_actions)
        node[torch.arange(E), lengths - 1] = 0
        return CrucialSteps(node_steps, node_scores, dictionary, scores, node, losses)
