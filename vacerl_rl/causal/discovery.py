"""CausalDiscovery: Phases 1-3 as one TensorDictModule stage (episodes in, graph out)."""

from __future__ import annotations

import logging
import time
import warnings
from dataclasses import asdict, dataclass, field, replace
from typing import List, Optional

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from vacerl_rl._checks import check, check_choice
from vacerl_rl.causal.attention import StepTransformer, attention_scores, train_step_transformer
from vacerl_rl.causal.graph import CausalGraph
from vacerl_rl.causal.scm import EMPTY_PARENTS, SCMLearner, build_samples, edges_from_eta
from vacerl_rl.causal.steps import SIM_MODES, STEP_INPUTS, StepEncoder, greedy_group, match, similarity_matrix

#: how much more often a substitute parent of the root is in the successes lacking a parent than
#: in those holding it (``causal.explain_away``)
SUBSTITUTE_MARGIN = 0.5

__all__ = ["CausalDiscoveryConfig", "CausalDiscovery", "SCORES", "STEP_INPUTS", "phase_seed"]

#: the Phase 1 scores that rank the candidate steps (docs/design.md, "Phase 1")
SCORES = ("attention", "support", "contrast", "support_contrast", "contrast_attention")

log = logging.getLogger(__name__)


def phase_seed(seed: int, round_: int, phase: int) -> int:
    """The seed of one phase of one round: distinct for every ``(seed, round, phase)``, so a run's
    rounds, two runs' seeds and a round's two phases draw from unrelated streams (a change in how
    much Phase 1 draws does not move Phase 2's numbers).

    Args:
        seed: the stage's seed (the run's).
        round_: the round, from 0.
        phase: 1 or 2.

    Examples:
        >>> phase_seed(0, 1, 2) == phase_seed(1, 0, 2)
        False
    """
    return int(np.random.SeedSequence([int(seed), int(round_), int(phase)]).generate_state(1)[0])


@dataclass
class CausalDiscoveryConfig:
    """Hyperparameters of one discovery round (paper Table A.1 defaults); the ``causal`` config group.

    Every field can be set from the command line (``causal.<field>=...``); out-of-range values
    fail when the dataclass is built.

    Attributes:
        M: the most nodes, the root included.
        phi_sim: cosine threshold of ``is_sim``.
        phi_causal: edge threshold of Eq. 4.
        mode: ``"exact" | "obs_cos" | "step_cos"`` (see :mod:`vacerl_rl.causal.steps`); ``None``:
            the task's default when ``vacerl-train`` builds the stage (``exact`` for FrozenLake,
            ``obs_cos`` for the other discrete tasks), ``exact`` for a stage built directly.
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
        tf_attn_dropout: dropout on the StepTransformer's attention weights (``None``: its
            dropout, 0.1, as ``nn.Transformer`` applies it; ``0.0``: training runs the fused
            attention kernel, docs/design.md, "Speed").
        tf_bf16: the StepTransformer's training forward passes run under bfloat16 autocast
            (weights, optimiser, loss and the attention scores stay float32; docs/design.md,
            "Speed").
        attention_source: ``"decoder"`` (cross-attention from the query; the default, see
            docs/design.md) or
            ``"encoder"`` (last encoder layer, from the last real position).
        lr_delta: Adam learning rate of the functional model.
        lr_eta: β of the structural update.
        T: alternations; F_s / Q_s: functional / structural steps per alternation.
        H: graphs per structural step.
        sparsity: λ of the sparsity term.
        scm_hidden: width of the functional MLP.
        scm_batch: samples per functional step.
        scm_struct_batch: samples per structural step (each evaluated under H graphs).
        attention_order: Phase 3 keeps edges cause → effect with ``a_s(cause) >= a_s(effect)``.
        early_stop_tol: end the schedule when an alternation moves no σ(η) by more (0: never).
        warm_start: keep the StepTransformer's weights between rounds (default: re-train, as the
            paper does).
        min_support: a crucial step (with its similar steps) must occur in at least this many
            episodes (capped by the buffer size); steps seen once, like Noisy-TV noise, never
            become nodes.
        encode_above: observations with more values than this (MiniHack pixels) are encoded by a
            fixed random projection to ``encode_dim`` values (docs/design.md, "Steps"); the graph
            carries the encoding so the transforms match raw observations.
        encode_dim: size of that encoding.
        whiten: standardise every dimension of the step vectors by the round's mean and std over
            the real steps before ``is_sim`` (docs/design.md, "Steps"); ``None``: on for
            ``step_cos``, off otherwise. Raw Fetch steps share a large offset (positions near 1 m
            that differ by centimetres), so their raw cosines all exceed 0.9 and every step falls
            into the goal step's group. The graph carries the statistics; its ``obs`` and
            ``actions`` stay raw.
        action_names: labels of the discrete actions, for the graph drawings.
        score: what ranks the candidate steps: ``"attention"`` (the paper's ``D``),
            ``"support"`` (the share of successful episodes holding a similar step),
            ``"contrast"`` (that share minus the share among failed episodes),
            ``"support_contrast"`` (support plus ``contrast_weight`` times contrast: among steps
            that every successful episode holds, those rarer in failures rank first; a step as
            common among failures as among successes keeps only its support)
            or ``"contrast_attention"`` (contrast plus ``attention_weight`` times the attention
            score over its maximum). Ties keep the attention order. The contrast scores need
            failed episodes (``"success"`` False in the input); without them the stage uses
            ``support`` and logs it.
        attention_weight: the attention term's weight in ``contrast_attention``.
        contrast_weight: the contrast term's weight in ``support_contrast``.
        scm_failures: Phase 2 also learns from the failed episodes: each adds one sample whose
            target is the root and whose target vector is zero ("no goal step"), with the
            latest earlier step of every node in its slots (docs/design.md, "Phase 2"). A step as
            common before a failure's end as it is before a goal step then predicts neither, and its
            edge to the goal loses the structural update. The failures' samples weigh as much
            in all as the successes' goal samples. Without failed episodes the flag does nothing.
        reduce_shortcuts: Phase 3 drops an edge when its cause still reaches its effect through
            other edges (:func:`~vacerl_rl.causal.tree.reduce_edges`) before growing the tree, so
            a node's depth follows its longest chain of causes, not a shortcut edge to the goal.
        min_contrast: a node is a direct cause of the goal only if its contrast (the share of
            successful episodes holding a similar step minus the share of failed ones) exceeds
            this; its edge into the root is dropped otherwise (from the graph's adjacency too),
            and it may still reach the root through other nodes (``None``: no such rule; without failed episodes the rule does
            nothing). A step that failures hold as often as successes is no evidence of a cause of
            the goal. Logged per round as ``low_contrast_root_edges``.
        min_contrast_z: the same rule on the contrast over its standard error (two binomial
            shares): an edge into the root needs a contrast above ``min_contrast_z`` standard
            errors (``None``: no such rule); both rules apply when both are set.
        support_order_tol: Phase 3 keeps an edge cause → effect only if the cause's support (the
            share of successful episodes holding a similar step) is at least the effect's minus
            this (edges into the root are always kept); ``None``: no such rule. A rare step cannot
            be the cause of a step every success holds. Support, not contrast: a chain's early
            steps are common in failures that got part of the way, so their contrast is lower
            than their effects'.
        min_precedence: Phase 3 keeps an edge cause → effect only if, among the successful
            episodes holding both, the cause first occurs before the effect first does in at least
            this share of them (edges into the root are always kept); ``None``: no such rule. A
            cause precedes its effect; two steps in either order (siblings of a fork, a step at a
            random place) are not cause and effect.
        explain_away: where one of the root's parents is in at least ``1 - explain_away`` of the
            successful episodes (a necessary cause), an edge into the root from a parent below
            that share is dropped (from the graph's adjacency too) unless another parent of the
            root substitutes for it: it is in the successes lacking the parent more often than in
            those holding it, by at least :data:`SUBSTITUTE_MARGIN` (alternative routes). The
            successes that lack such a parent reached the goal through the same causes as those
            that hold it, so it explains nothing of the goal (docs/design.md, "Phase 3"); it may
            still reach the root through other nodes. ``None``: no such rule. Logged per round
            as ``explained_root_edges``.
        rules_in_phase2: Phase 2 samples only the edges that ``support_order_tol`` and
            ``min_precedence`` allow, so the functional model never learns from a pair that Phase
            3 would reject (two siblings seen in either order) and must explain each node by the
            causes it may keep (docs/design.md, "Phase 2").
        empty_parents: Phase 2's prediction for a sample none of whose sampled parents is
            visible: ``"marginal"`` (the mean target vector of all samples) or ``"learned"``
            (the functional model's output for an empty input, which then identifies the nodes
            that most often have none and starves their true causes of likelihood; see
            :class:`~vacerl_rl.causal.scm.SCMLearner` and docs/design.md, "Phase 2").
        step_input: the observation part of a step ``(o_t, a_t)``: ``"observation"`` (``o_t``, the
            paper's) or ``"delta"`` (``o_{t+1} - o_t``, what the action changed; the episodes then
            need ``("next", "observation")``). The same act seen from different places (a key
            picked up in any cell of an egocentric view) has one delta but many views
            (docs/design.md, "Steps"). The graph records the choice, so the transforms build the
            same vectors; its ``obs`` holds the view ``o_t`` of each node's first occurrence.
    """

    M: int = 8
    phi_sim: float = 0.9
    phi_causal: float = 0.7
    mode: Optional[str] = None
    lr_tf: float = 1e-3
    tf_epochs: int = 20
    tf_batch: int = 32
    tf_length_buckets: bool = True
    tf_max_episodes: Optional[int] = None
    tf_stop_tol: Optional[float] = 0.1
    tf_attn_dropout: Optional[float] = None
    tf_bf16: bool = False
    attention_source: str = "decoder"
    lr_delta: float = 5e-3
    lr_eta: float = 5e-3
    T: int = 10
    F_s: int = 600
    Q_s: int = 600
    H: int = 20
    sparsity: float = 0.05
    scm_hidden: int = 128
    scm_batch: int = 256
    scm_struct_batch: int = 64
    attention_order: bool = False
    early_stop_tol: float = 0.0
    warm_start: bool = False
    min_support: int = 2
    encode_above: int = 1024
    encode_dim: int = 128
    whiten: Optional[bool] = None
    action_names: List[str] = field(default_factory=list)
    score: str = "support_contrast"
    attention_weight: float = 0.5
    contrast_weight: float = 0.5
    scm_failures: bool = False
    reduce_shortcuts: bool = True
    min_contrast: Optional[float] = 0.0
    min_contrast_z: Optional[float] = None
    support_order_tol: Optional[float] = 0.1
    min_precedence: Optional[float] = 0.9
    explain_away: Optional[float] = 0.0
    rules_in_phase2: bool = False
    empty_parents: str = "marginal"
    step_input: str = "observation"

    @property
    def uses_failures(self) -> bool:
        """Whether any rule reads failed episodes (the contrast scores, ``scm_failures``,
        ``min_contrast``, ``min_contrast_z``)."""
        return ("contrast" in self.score or self.scm_failures or self.min_contrast is not None
                or self.min_contrast_z is not None)

    def __post_init__(self) -> None:
        check_choice("causal.score", self.score, SCORES)
        check_choice("causal.step_input", self.step_input, STEP_INPUTS)
        check_choice("causal.empty_parents", self.empty_parents, EMPTY_PARENTS)
        check("causal.M", self.M, self.M >= 2, "an integer >= 2 (the root and at least one crucial step)")
        check("causal.phi_sim", self.phi_sim, 0.0 < self.phi_sim < 1.0, "a number in (0, 1)")
        check("causal.phi_causal", self.phi_causal, 0.0 < self.phi_causal <= 1.0,
              "a number in (0, 1] (1: no edge passes)")
        if self.mode is not None:
            check_choice("causal.mode", self.mode, SIM_MODES)
        check_choice("causal.attention_source", self.attention_source, ("decoder", "encoder"))
        for name in ("T", "H", "tf_epochs", "tf_batch", "scm_hidden", "scm_batch", "scm_struct_batch",
                     "min_support", "encode_above", "encode_dim"):
            v = getattr(self, name)
            check(f"causal.{name}", v, int(v) >= 1, "an integer >= 1")
        if self.tf_stop_tol is not None:
            check("causal.tf_stop_tol", self.tf_stop_tol, 0.0 <= self.tf_stop_tol < 1.0,
                  "a number in [0, 1), or null (every one of tf_epochs)")
        if self.tf_attn_dropout is not None:
            check("causal.tf_attn_dropout", self.tf_attn_dropout, 0.0 <= self.tf_attn_dropout < 1.0,
                  "a number in [0, 1), or null (the StepTransformer's dropout)")
        if self.tf_max_episodes is not None:
            check("causal.tf_max_episodes", self.tf_max_episodes, int(self.tf_max_episodes) >= 1,
                  "an integer >= 1, or null (every episode)")
        for name in ("F_s", "Q_s"):
            v = getattr(self, name)
            check(f"causal.{name}", v, int(v) >= 0, "an integer >= 0")
        for name in ("lr_tf", "lr_delta", "lr_eta"):
            v = getattr(self, name)
            check(f"causal.{name}", v, v > 0, "a number > 0")
        check("causal.sparsity", self.sparsity, self.sparsity >= 0, "a number >= 0")
        if self.min_contrast is not None:
            check("causal.min_contrast", self.min_contrast, -1.0 <= self.min_contrast < 1.0,
                  "a number in [-1, 1) or null (no rule)")
        for name in ("min_contrast_z", "support_order_tol"):
            v = getattr(self, name)
            if v is not None:
                check(f"causal.{name}", v, v >= 0, "a number >= 0 or null (no rule)")
        if self.explain_away is not None:
            check("causal.explain_away", self.explain_away, 0.0 <= self.explain_away < 1.0,
                  "a number in [0, 1) or null (no rule)")
        if self.min_precedence is not None:
            check("causal.min_precedence", self.min_precedence, 0.0 <= self.min_precedence <= 1.0,
                  "a number in [0, 1] or null (no rule)")
        check("causal.early_stop_tol", self.early_stop_tol, self.early_stop_tol >= 0, "a number >= 0")


class CausalDiscovery(TensorDictModuleBase):
    """Crucial-step detection, SCM structure learning and the causal tree, on a batch of episodes.

    Input: a TensorDict ``[E, L]`` of padded episodes with ``"observation"``, ``"action"`` and
    ``"mask"`` (True on real steps; the last real step of each episode is its goal step), and
    ``("next", "observation")`` with ``causal.step_input="delta"``. Output:
    the same TensorDict with ``("causal", "score")`` (attention score per step),
    ``("causal", "node")`` (node index of each step in B*, -1 otherwise), and two non-tensor
    entries: ``("causal", "graph")``, the round's :class:`CausalGraph` (which carries the attention
    dictionary and the observation encoding, everything the transforms need), and
    ``("causal", "info")``, the round's sizes and timings. ``.graph`` is the latest graph too.

    Args:
        cfg: the hyperparameters.
        n_actions: number of discrete actions (``None`` for continuous actions).
        seed: base seed; round r uses ``seed + r``.

    Examples:
        >>> from tensordict import TensorDict
        >>> obs = torch.eye(4)[torch.tensor([[0, 1, 2, 3]] * 6)]
        >>> eps = TensorDict({"observation": obs, "action": torch.zeros(6, 4, dtype=torch.long),
        ...     "mask": torch.ones(6, 4, dtype=torch.bool)}, batch_size=[6, 4])
        >>> cd = CausalDiscovery(CausalDiscoveryConfig(M=4, T=1, F_s=5, Q_s=5, tf_epochs=1), n_actions=2)
        >>> out = cd(eps)
        >>> out.get_non_tensor(("causal", "graph")).num_nodes, cd.graph.num_nodes
        (4, 4)
        >>> out["causal", "node"][0].tolist()  # node of each step; the last (the goal step) is the root
        [2, 3, 1, 0]
    """

    in_keys = ["observation", "action", "mask"]
    out_keys = [("causal", "score"), ("causal", "node"), ("causal", "graph"), ("causal", "info")]

    def __init__(self, cfg: CausalDiscoveryConfig, n_actions: int | None, seed: int = 0) -> None:
        super().__init__()
        cfg.__post_init__()  # the checks again, for a config changed after it was built
        if cfg.mode is None:
            cfg = replace(cfg, mode="exact")
        self.cfg = cfg
        self.n_actions = n_actions
        self.seed = int(seed)
        self.round = 0
        self.graph: CausalGraph | None = None
        self.last_info: dict = {}
        self._tf: StepTransformer | None = None
        #: how the last round made its step vectors (the graph carries it too)
        self.encoder = StepEncoder(n_actions)

    # ------------------------------------------------------------------ helpers
    def _step_vectors(self, episodes: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        for key in ("observation", "action", "mask"):
            if key not in episodes.keys():
                raise KeyError(f"episodes need the key {key!r}; got {sorted(map(str, episodes.keys()))}")
        if episodes.batch_dims != 2:
            raise ValueError(f"episodes must be a [E, L] TensorDict, got batch_size {list(episodes.batch_size)}")
        mask = episodes["mask"].bool()
        next_obs = None
        if self.cfg.step_input == "delta":
            if ("next", "observation") not in episodes.keys(True):
                raise KeyError("causal.step_input='delta' needs ('next', 'observation') in the episodes (a "
                               "SuccessBuffer built with keys=('observation', 'action', ('next', 'observation')));"
                               f" got {sorted(map(str, episodes.keys(True, True)))}")
            next_obs = episodes["next", "observation"]
        cfg = self.cfg
        self.encoder, steps = StepEncoder.fit(
            episodes["observation"], episodes["action"], mask, self.n_actions, cfg.step_input, next_obs,
            encode_above=cfg.encode_above, encode_dim=cfg.encode_dim,
            whiten=bool(cfg.whiten or (cfg.whiten is None and cfg.mode == "step_cos")))
        return steps, mask

    def _support(self, cand: torch.Tensor, steps: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """``[U]``: the share of the episodes (``steps [E, L, D]``, ``mask``) that hold a step
        similar to each candidate; one similarity matrix against their distinct steps."""
        E = steps.shape[0]
        if E == 0 or cand.shape[0] == 0:
            return torch.zeros(cand.shape[0])
        uniq, inv = torch.unique(steps[mask], dim=0, return_inverse=True)
        ep = torch.arange(E)[:, None].expand(mask.shape)[mask]
        held = torch.zeros(uniq.shape[0], E)
        held[inv, ep] = 1.0
        out = torch.empty(cand.shape[0])
        for s in range(0, cand.shape[0], 2048):  # bounded memory: [2048, distinct steps] at a time
            sim = similarity_matrix(cand[s:s + 2048], uniq, self.cfg.mode, self.cfg.phi_sim, self.n_actions)
            out[s:s + 2048] = ((sim.float() @ held) > 0).float().mean(-1)
        return out

    def _rank(self, uniq, D, steps, mask, fail_steps, fail_mask, info) -> torch.Tensor:
        """The order in which greedy grouping walks the candidates ``uniq`` (attention ``D``)."""
        order = torch.argsort(D, descending=True, stable=True)
        score = self.cfg.score
        if fail_steps.shape[0] == 0 and "contrast" in score:
            log.info("causal.score=%s needs failed episodes and got none: ranking by support", score)
            score = "support"
        info["score"] = score
        if score == "attention":
            return order
        value = self._support(uniq, steps, mask)
        if "contrast" in score:
            contrast = value - self._support(uniq, fail_steps, fail_mask)
            value = value + self.cfg.contrast_weight * contrast if score == "support_contrast" else contrast
        if score == "contrast_attention":
            value = value + self.cfg.attention_weight * D.clamp_min(0) / D.max().clamp_min(1e-12)
        return order[torch.argsort(value[order], descending=True, stable=True)]

    def _nodes(self, steps, lengths, scores, fail_steps, fail_mask, info):
        cfg = self.cfg
        E, L, _ = steps.shape
        pos = torch.arange(L)[None]
        last = lengths - 1
        cand_mask = pos < last[:, None]
        goal_steps = steps[torch.arange(E), last]
        uniq, inv = torch.unique(steps[cand_mask], dim=0, return_inverse=True)
        D = torch.full((uniq.shape[0],), -1.0).scatter_reduce(0, inv, scores[cand_mask], "amax")
        order = self._rank(uniq, D, steps, pos < lengths[:, None], fail_steps, fail_mask, info)
        ep = torch.arange(E)[:, None].expand(E, L)[cand_mask]
        pairs = torch.unique(inv * E + ep)  # distinct (step, episode) pairs
        support = torch.bincount(pairs // E, minlength=uniq.shape[0])
        kept = greedy_group(uniq[order], cfg.M - 1, cfg.mode, cfg.phi_sim, self.n_actions,
                            exclude=torch.unique(goal_steps, dim=0), support=support[order],
                            min_support=min(cfg.min_support, E))
        if kept.numel() < cfg.M - 1:
            warnings.warn(f"Only {kept.numel()} distinct crucial steps (M={cfg.M}): the graph has "
                          f"{kept.numel() + 1} nodes", stacklevel=3)
        g_uniq, g_inv, g_cnt = torch.unique(goal_steps, dim=0, return_inverse=True, return_counts=True)
        root = g_uniq[int(torch.argmax(g_cnt))]
        node_steps = torch.cat([root[None], uniq[order][kept]], dim=0)
        node_scores = torch.cat([torch.tensor([float("inf")]), D[order][kept]])
        dict_order = torch.argsort(D, descending=True, stable=True)
        return node_steps, node_scores, (uniq[dict_order], D[dict_order])

    # ------------------------------------------------------------------ the stage
    def forward(self, episodes: TensorDictBase) -> TensorDictBase:
        if episodes.numel() == 0 or episodes.batch_size[0] == 0:
            raise ValueError("CausalDiscovery needs at least one successful episode; the buffer is empty")
        all_steps, all_mask = self._step_vectors(episodes)
        if (all_mask.sum(-1) == 0).any():
            raise ValueError(f"episode {int((all_mask.sum(-1) == 0).nonzero()[0])} has no real step (mask all False)")
        succ = episodes.get("success")[:, 0].bool() if "success" in episodes.keys() else torch.ones(
            episodes.batch_size[0], dtype=torch.bool)
        if not succ.any():
            raise ValueError("CausalDiscovery needs at least one successful episode; every episode has success=False")
        steps, mask = all_steps[succ], all_mask[succ]
        lengths = mask.sum(-1)
        steps, mask = steps[:, : int(lengths.max())], mask[:, : int(lengths.max())]  # the successes' own width
        failures = (all_steps[~succ], all_mask[~succ])
        info = {"round": self.round, "episodes": int(steps.shape[0]), "failures": int((~succ).sum())}
        # Adam's second moments and the MLP's weights drift into denormal floats over thousands of
        # small steps, which slows every later step on x86 (bench_discovery case a: 47.7 s -> 28.5 s);
        # flushing them is exact enough (they are below 1e-38) and keeps every step at full speed.
        flushed = torch.set_flush_denormal(True)
        try:
            # delta steps: the successes' rows, whose views o_t the graph keeps for its nodes
            view_rows = succ.nonzero().squeeze(-1) if self.cfg.step_input == "delta" else None
            self._discover(episodes, steps, mask, lengths, failures, info, view_rows)
        finally:
            if flushed:
                torch.set_flush_denormal(False)
        s_scores, s_node = info.pop("_scores"), info.pop("_node")
        E, L = all_mask.shape
        scores = torch.zeros(E, L)
        node = torch.full((E, L), -1, dtype=torch.long)
        scores[succ, : s_scores.shape[1]] = s_scores
        node[succ, : s_node.shape[1]] = s_node
        if (~succ).any():  # a failed episode's steps map to nodes by I; none is a goal step
            fs, fm = failures
            fnode = torch.full(fm.shape, -1, dtype=torch.long)
            fnode[fm] = self.graph.match(fs[fm])
            node[~succ] = fnode
        info.update(nodes=self.graph.num_nodes, edges=self.graph.num_edges, height=self.graph.height,
                    tree_nodes=int((self.graph.depth >= 0).sum()))
        self.last_info = info
        log.info("causal discovery round %d: %s", self.round, info)
        self.round += 1
        episodes.set(("causal", "score"), scores)
        episodes.set(("causal", "node"), node)
        episodes.set_non_tensor(("causal", "graph"), self.graph)
        episodes.set_non_tensor(("causal", "info"), dict(info))
        return episodes

    @staticmethod
    def _precedence(node: torch.Tensor, K: int) -> torch.Tensor:
        """``[K, K]``: entry ``[i, j]`` is the share of the episodes holding nodes i and j in which
        j first occurs before i first does (0 where they never occur together)."""
        E, L = node.shape
        pos = torch.arange(L).expand(E, L)
        first = torch.full((E, K), L, dtype=torch.long)
        mapped = node >= 0
        first.scatter_reduce_(1, node.clamp_min(0), torch.where(mapped, pos, L), "amin")
        held = first < L
        pair = held[:, :, None] & held[:, None, :]  # [E, i, j]: the episode holds both
        both = pair.sum(0)
        before = ((first[:, None, :] < first[:, :, None]) & pair).sum(0)
        return torch.where(both > 0, before.float() / both.clamp_min(1), torch.zeros(K, K))

    def _with_failures(self, steps, node, fs, fm, node_steps):
        """Successes and failures as one padded set for :func:`build_samples`: each failed
        episode gets, after its last step, a zero step vector mapped to the root, the only
        target a failure contributes (its other steps fill the slots)."""
        F, Lf = fm.shape
        f_len = fm.sum(-1)
        f_node = torch.full((F, Lf + 1), -1, dtype=torch.long)
        f_node[:, :Lf][fm] = match(fs[fm], node_steps, self.cfg.mode, self.cfg.phi_sim, self.n_actions)
        f_node[torch.arange(F), f_len] = 0
        f_steps = torch.cat([fs * fm[..., None], fs.new_zeros(F, 1, fs.shape[-1])], dim=1)
        E, L, D = steps.shape
        W = max(L, Lf + 1)
        all_steps = steps.new_zeros(E + F, W, D)
        all_node = torch.full((E + F, W), -1, dtype=torch.long)
        all_steps[:E, :L], all_node[:E, :L] = steps, node
        all_steps[E:, : Lf + 1], all_node[E:, : Lf + 1] = f_steps, f_node
        targets = torch.zeros(E + F, W, dtype=torch.bool)
        targets[:E] = True
        targets[E + torch.arange(F), f_len] = True
        return all_steps, all_node, targets

    def _order_rules(self, node_steps, steps, mask, node, K) -> tuple[torch.Tensor, torch.Tensor]:
        """``allowed [K, K]`` (``[i, j]``: j may cause i) by ``support_order_tol`` and
        ``min_precedence`` (edges into the root always), and each node's support ``[K]`` (``None``
        when no rule reads it)."""
        cfg = self.cfg
        allowed = torch.ones(K, K, dtype=torch.bool)
        p_s = None
        if cfg.support_order_tol is not None or cfg.min_contrast is not None or cfg.min_contrast_z is not None:
            p_s = self._support(node_steps, steps, mask)
        if cfg.support_order_tol is not None:
            allowed &= p_s[None, :] >= p_s[:, None] - cfg.support_order_tol
        if cfg.min_precedence is not None:
            allowed &= self._precedence(node, K) >= cfg.min_precedence
        allowed[0] = True
        return allowed, p_s

    @staticmethod
    def _explained_away(adjacency: torch.Tensor, node: torch.Tensor, tol: float) -> torch.Tensor:
        """``[K]`` bool: the parents of the root whose edge ``causal.explain_away`` drops, from
        ``node`` ``[E, L]`` (each successful episode's node per step)."""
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

    @staticmethod
    def _failure_weight(n_success: int, n_failure: int):
        """Per-episode weights: the failures weigh as much in all as the successes."""
        w = torch.ones(n_success + n_failure)
        w[n_success:] = n_success / n_failure
        return w

    @staticmethod
    def _first_views(obs: torch.Tensor, rows: torch.Tensor, node: torch.Tensor, K: int) -> torch.Tensor:
        """``[K, O]``: the observation of each node's first occurrence in ``node [E, L]``, episode
        ``e`` being row ``rows[e]`` of ``obs [E_all, L_all, ...]``; zeros for a node that never occurs.
        Only the K chosen observations are copied."""
        E, L = node.shape
        flat = node.reshape(-1)
        n = flat.shape[0]
        first = torch.full((K,), n, dtype=torch.long).scatter_reduce(
            0, flat.clamp_min(0), torch.where(flat >= 0, torch.arange(n), n), "amin")
        out = torch.zeros(K, int(obs[0, 0].numel()))
        seen = first < n
        out[seen] = obs[rows[first[seen] // L], first[seen] % L].reshape(int(seen.sum()), -1).float()
        return out

    def _seed_phase(self, phase: int) -> torch.Generator:
        """Seeds torch's global RNG (initial weights, dropout) for one phase of this round and
        returns a generator on the same seed (batches, graph samples)."""
        seed = phase_seed(self.seed, self.round, phase)
        torch.manual_seed(seed)
        return torch.Generator().manual_seed(seed)

    def _discover(self, episodes, steps, mask, lengths, failures, info, view_rows=None) -> None:
        cfg = self.cfg
        E, L, Dm = steps.shape
        with torch.random.fork_rng():
            gen = self._seed_phase(1)
            # Phase 1
            t0 = time.perf_counter()
            if self._tf is None or not cfg.warm_start or self._tf.embed.in_features != Dm or self._tf.max_len < L:
                self._tf = StepTransformer(Dm, max_len=max(L, 1), attn_dropout=cfg.tf_attn_dropout)
            losses = train_step_transformer(self._tf, steps, lengths, cfg.tf_epochs, cfg.tf_batch, cfg.lr_tf, gen,
                                            cfg.tf_length_buckets, cfg.tf_max_episodes, cfg.tf_stop_tol,
                                            bf16=cfg.tf_bf16)
            scores = attention_scores(self._tf, steps, lengths, source=cfg.attention_source,
                                      length_buckets=cfg.tf_length_buckets)
            node_steps, node_scores, dictionary = self._nodes(steps, lengths, scores, *failures, info)
            K = node_steps.shape[0]
            node = torch.full((E, L), -1, dtype=torch.long)
            node[mask] = match(steps[mask], node_steps, cfg.mode, cfg.phi_sim, self.n_actions)
            node[torch.arange(E), lengths - 1] = 0
            info["phase1_s"] = time.perf_counter() - t0
            info["tf_loss"] = losses[-1] if losses else float("nan")
            info["tf_epochs_run"] = len(losses)
            # Phase 2
            t0 = time.perf_counter()
            gen = self._seed_phase(2)
            fs, fm = failures
            if cfg.scm_failures and fs.shape[0] > 0:
                all_steps, all_node, targets = self._with_failures(steps, node, fs, fm, node_steps)
                samples = build_samples(all_steps, all_node, K, weight=self._failure_weight(E, fs.shape[0]),
                                        targets=targets)
            else:
                samples = build_samples(steps, node, K)
            allowed, p_s = self._order_rules(node_steps, steps, mask, node, K) if cfg.rules_in_phase2 else (None, None)
            learner = SCMLearner(K, Dm, cfg.lr_delta, cfg.lr_eta, cfg.H, cfg.sparsity, cfg.scm_hidden,
                                 cfg.scm_batch, cfg.scm_struct_batch, generator=gen, allowed=allowed,
                                 empty_parents=cfg.empty_parents)
            fit = learner.fit(samples, cfg.T, cfg.F_s, cfg.Q_s, cfg.early_stop_tol)
            adjacency = edges_from_eta(learner.eta, cfg.phi_causal)
            info["phase2_s"] = time.perf_counter() - t0
            info.update(scm_samples=len(samples), scm_raw_samples=int(samples.count.sum()), **fit)
            # Phase 3
            t0 = time.perf_counter()
            if allowed is None:
                allowed, p_s = self._order_rules(node_steps, steps, mask, node, K)
            if (cfg.min_contrast is not None or cfg.min_contrast_z is not None) and fs.shape[0] > 0:
                p_f = self._support(node_steps, fs, fm)
                contrast = p_s - p_f
                low = torch.zeros(K, dtype=torch.bool)
                if cfg.min_contrast is not None:
                    low |= contrast <= cfg.min_contrast
                if cfg.min_contrast_z is not None:
                    se = (p_s * (1 - p_s) / E + p_f * (1 - p_f) / fs.shape[0]).sqrt()
                    low |= (contrast <= 0) | (contrast <= cfg.min_contrast_z * se)
                low[0] = False
                info["low_contrast_root_edges"] = int((adjacency[0] & low).sum())
                adjacency[0] &= ~low
            if cfg.explain_away is not None:
                explained = self._explained_away(adjacency, node, cfg.explain_away)
                info["explained_root_edges"] = int(explained.sum())
                adjacency[0] &= ~explained
            if self.n_actions is not None:
                n_obs = Dm - self.n_actions
                actions = node_steps[:, n_obs:].argmax(-1)
            else:
                n_obs = Dm - episodes["action"].shape[-1]
                actions = node_steps[:, n_obs:]
            raw = self.encoder.unwhiten(node_steps)
            if self.n_actions is None:
                actions = raw[:, n_obs:]
            node_obs = (raw[:, :n_obs] if view_rows is None
                        else self._first_views(episodes["observation"], view_rows, node, K))
            self.graph = CausalGraph.from_nodes(
                node_steps, node_obs, actions, node_scores, adjacency, cfg.mode, self.n_actions,
                cfg.phi_sim, eta=learner.eta.clone(), obs_shape=list(episodes["observation"].shape[2:]),
                action_names=cfg.action_names, attention_order=cfg.attention_order, proj=list(self.encoder.proj),
                dictionary=dictionary, whiten=self.encoder.whiten,
                reduce_shortcuts=cfg.reduce_shortcuts, allowed=allowed, step_input=cfg.step_input,
            )
            info["phase3_s"] = time.perf_counter() - t0
        info["_scores"], info["_node"] = scores, node

    def config_dict(self) -> dict:
        return asdict(self.cfg)
