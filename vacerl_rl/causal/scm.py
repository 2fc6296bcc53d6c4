"""Phase 2: structure learning of the SCM over the crucial steps (docs/design.md, "Phase 2", after Ke et al.).

Samples come from the buffer B*: a sample is a position t of an episode whose step maps to node
``i = I(step_t)`` and that has an earlier mapped step. Its M slots hold, for each node j, the step
vector of the latest earlier step of node j in that episode and a presence bit; slot j is multiplied
by the sampled edge ``G[i, j]``.

Slot encoding. A dense input of M slots × (D + 1) values makes the first layer cost ``M·D·h`` (h the hidden width) per
sample. The first layer is linear, so it is factorised as ``W_in · Σ_j m_j v_j + Σ_j m_j E_j`` (a
shared projection of the summed visible step vectors plus a learned embedding of each visible
node), with ``m_j = G[i, j] · present_j``: the model still sees which nodes are visible and what
they contained, at ``D·h + M·h`` per sample. The sum itself is one ``embedding_bag`` over the
table of distinct step vectors, weighted by ``m``, so the ``[samples, M, D]`` slot tensor is never
built. Identical samples (same target, same slot contents: the rule for exact-match nodes) are
merged with a count that weights them.

The functional model is one MLP shared by all nodes (3 layers, hidden 128), not told the target's
node index; a sample with no visible parent is predicted by the samples' mean target vector
(``empty_parents="marginal"``), not by the model's output for an empty input. The structural update is the paper's with a normalised likelihood:
``η_ij ← η_ij − β Σ_h (σ(η_ij) − G^(h)_ij) w^(h)``, ``w^(h) = softmax_h(−L^(h))`` with ``L`` the
Gaussian negative log-likelihood (summed squared error over ``2·noise_var``), averaged over the samples whose
target is i and in which j occurs before the target, plus the gradient of ``λ Σ σ(η)``.

Batches are drawn by count over all samples, so a node learns at the rate its samples occur: the
goal step, one sample per success among the hundreds of a long random-walk success, is fitted
least and is in few structural batches while the sparsity term pulls its row down at every step.
``scm_stratify`` draws the same number of samples for every target node instead, in the structural
steps (every row of η updated at every step, as when a sample assigns every variable) or in both
kinds of step (docs/design.md, "Phase 2").
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from functools import cached_property

import torch
from torch import nn

from vacerl_rl._checks import check, check_choice
from vacerl_rl.causal.steps import match

__all__ = ["Phase2Config", "SCMSamples", "build_samples", "SlotMLP", "SCMLearner", "edges_from_eta", "EMPTY_PARENTS",
           "failure_samples", "failure_weight", "learn_structure", "STRATIFY"]

#: what f_δ predicts for a sample none of whose parents is visible (see :class:`SCMLearner`)
EMPTY_PARENTS = ("marginal", "learned")
#: which of Phase 2's steps draw their batch per target node (see :class:`SCMLearner`)
STRATIFY = ("none", "structural", "both")

log = logging.getLogger(__name__)


@dataclass
class Phase2Config:
    """Phase 2's settings (part of the ``causal`` schema; the paper's Table A.1 schedule).

    Attributes:
        phi_causal: edge threshold of Eq. 4.
        lr_delta: Adam learning rate of the functional model.
        lr_eta: β of the structural update.
        T: alternations of the two phases.
        F_s: functional steps per alternation.
        Q_s: structural steps per alternation.
        H: graphs per structural step.
        sparsity: λ of the sparsity term.
        scm_hidden: width of the functional MLP.
        scm_batch: samples per functional step.
        scm_struct_batch: samples per structural step (each evaluated under H graphs).
        early_stop_tol: end the schedule when an alternation moves no σ(η) by more (0: never).
        scm_failures: Phase 2 also learns from the failed episodes: each adds one sample whose
            target is the root and whose target vector is zero ("no goal step"), with the
            latest earlier step of every node in its slots (docs/design.md, "Phase 2"). A step as
            common before a failure's end as it is before a goal step then predicts neither, and its
            edge to the goal loses the structural update. The failures' samples weigh as much
            in all as the successes' goal samples. Without failed episodes the flag does nothing.
        rules_in_phase2: Phase 2 samples only the edges that ``support_order_tol`` and
            ``min_precedence`` allow, so the functional model never learns from a pair that Phase
            3 would reject (two siblings seen in either order) and must explain each node by the
            causes it may keep (docs/design.md, "Phase 2").
        scm_stratify: which steps draw their batch per target node (``size // K`` samples, at
            least one, of each of the K nodes that are some sample's target, by count within a
            node) instead of by count over all samples: ``"none"``, ``"structural"`` (every row of
            η is updated at every step) or ``"both"`` (f_δ also fits every node's conditional
            alike). A batch at least as large as the samples takes all of them; stratified, each
            node's samples weigh as much in all (see :class:`SCMLearner`).
        empty_parents: Phase 2's prediction for a sample none of whose sampled parents is
            visible: ``"marginal"`` (the mean target vector of all samples) or ``"learned"``
            (the functional model's output for an empty input, which then identifies the nodes
            that most often have none and starves their true causes of likelihood; see
            :class:`SCMLearner` and docs/design.md, "Phase 2").
    """

    phi_causal: float = 0.7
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
    early_stop_tol: float = 0.0
    scm_failures: bool = False
    rules_in_phase2: bool = False
    scm_stratify: str = "none"
    empty_parents: str = "marginal"

    def __post_init__(self) -> None:
        self.check_phase2()

    def check_phase2(self) -> None:
        """Raises a ``ValueError`` naming the first out-of-range field."""
        check_choice("causal.empty_parents", self.empty_parents, EMPTY_PARENTS)
        check_choice("causal.scm_stratify", self.scm_stratify, STRATIFY)
        check("causal.phi_causal", self.phi_causal, 0.0 < self.phi_causal <= 1.0,
              "a number in (0, 1] (1: no edge passes)")
        for name in ("T", "H", "scm_hidden", "scm_batch", "scm_struct_batch"):
            v = getattr(self, name)
            check(f"causal.{name}", v, int(v) >= 1, "an integer >= 1")
        for name in ("F_s", "Q_s"):
            v = getattr(self, name)
            check(f"causal.{name}", v, int(v) >= 0, "an integer >= 0")
        for name in ("lr_delta", "lr_eta"):
            v = getattr(self, name)
            check(f"causal.{name}", v, v > 0, "a number > 0")
        check("causal.sparsity", self.sparsity, self.sparsity >= 0, "a number >= 0")
        check("causal.early_stop_tol", self.early_stop_tol, self.early_stop_tol >= 0, "a number >= 0")


@dataclass
class SCMSamples:
    """Merged Phase-2 samples.

    Attributes:
        vectors: ``[U, D]`` table of distinct step vectors.
        target_node: ``[S]`` node index of each sample's target.
        target_id: ``[S]`` row of ``vectors`` holding the target step vector.
        slot_id: ``[S, M]`` row of ``vectors`` in each slot, -1 when node j has not occurred yet.
        count: ``[S]`` how many raw samples each merged sample stands for.
    """

    vectors: torch.Tensor
    target_node: torch.Tensor
    target_id: torch.Tensor
    slot_id: torch.Tensor
    count: torch.Tensor

    def __len__(self) -> int:
        return int(self.target_node.shape[0])

    @cached_property
    def strata(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """What a draw of samples per target node needs: ``(order, cum, base, total, bounds)``, the
        samples sorted by target node, their cumulative counts in that order (float64), and per
        target node the cumulative count before its first sample, its total count and its
        ``[first, last]`` positions in ``order``."""
        order = torch.argsort(self.target_node, stable=True)
        w = self.count[order].double()
        cum = torch.cumsum(w, 0)
        sizes = torch.unique_consecutive(self.target_node[order], return_counts=True)[1]
        last = torch.cumsum(sizes, 0) - 1
        first = last - sizes + 1
        base = cum[first] - w[first]
        return order, cum, base, cum[last] - base, torch.stack([first, last], 1)

    @cached_property
    def mean_target(self) -> torch.Tensor:
        """``[D]``: the mean target vector, each merged sample weighted by its count."""
        return (self.count / self.count.sum()) @ self.vectors[self.target_id]


def build_samples(steps: torch.Tensor, node_idx: torch.Tensor, num_nodes: int,
                  weight: torch.Tensor | None = None, targets: torch.Tensor | None = None) -> SCMSamples:
    """Builds merged samples from padded episodes.

    Args:
        steps: ``[E, L, D]`` step vectors.
        node_idx: ``[E, L]`` node of each step (-1: not a node, or padding).
        num_nodes: M.
        weight: ``[E]`` what one sample of each episode counts for (default 1).
        targets: ``[E, L]`` bool, the positions that may be a sample's target (default: every
            mapped step); the other mapped steps still fill the slots.
    """
    E, L, D = steps.shape
    mapped = node_idx >= 0
    flat = steps[mapped]
    vectors, inv = torch.unique(flat, dim=0, return_inverse=True)
    vid = torch.full((E, L), -1, dtype=torch.long)
    vid[mapped] = inv
    onehot = torch.zeros(E, L, num_nodes, dtype=torch.long)
    onehot[mapped] = nn.functional.one_hot(node_idx[mapped], num_nodes)
    pos1 = (torch.arange(L) + 1)[None, :, None] * onehot  # position + 1 where node j occurs
    last_incl = torch.cummax(pos1, dim=1).values  # latest occurrence up to and including t
    last_before = torch.zeros_like(last_incl)
    last_before[:, 1:] = last_incl[:, :-1]
    has_prev = (last_before > 0).any(-1)
    is_sample = mapped & has_prev if targets is None else mapped & has_prev & targets.bool()
    e_idx, t_idx = is_sample.nonzero(as_tuple=True)
    lb = last_before[e_idx, t_idx]  # [S, M]
    slot_id = torch.where(lb > 0, vid[e_idx[:, None], (lb - 1).clamp_min(0)], torch.full_like(lb, -1))
    target_node = node_idx[e_idx, t_idx]
    target_id = vid[e_idx, t_idx]
    key = torch.cat([target_node[:, None], target_id[:, None], slot_id], dim=1)
    if key.shape[0] == 0:
        uniq, counts = key, torch.zeros(0)
    else:
        uniq, inv = torch.unique(key, dim=0, return_inverse=True)
        w = torch.ones(e_idx.shape[0]) if weight is None else weight.float()[e_idx]
        counts = torch.zeros(uniq.shape[0]).index_add_(0, inv, w)
    return SCMSamples(vectors=vectors, target_node=uniq[:, 0], target_id=uniq[:, 1],
                      slot_id=uniq[:, 2:], count=counts)


class SlotMLP(nn.Module):
    """The shared functional model f_δ: masked slots → predicted step vector (3 layers).

    Examples:
        >>> f = SlotMLP(step_dim=20, num_nodes=8)
        >>> m = torch.ones(5, 8); slots = torch.zeros(5, 8, 20)
        >>> f(m, slots).shape
        torch.Size([5, 20])
    """

    def __init__(self, step_dim: int, num_nodes: int, hidden: int = 128) -> None:
        super().__init__()
        self.w_in = nn.Linear(step_dim, hidden)
        self.node_embed = nn.Parameter(torch.randn(num_nodes, hidden) * (1.0 / num_nodes ** 0.5))
        self.body = nn.Sequential(nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, step_dim))

    def forward(self, mask: torch.Tensor, slots: torch.Tensor) -> torch.Tensor:
        """``mask`` ``[..., M]`` (edge × presence), ``slots`` ``[..., M, D]`` → ``[..., D]``."""
        return self.from_sum(torch.einsum("...m,...md->...d", mask, slots), mask)

    def from_sum(self, agg: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """The same output from ``agg = Σ_j mask_j · slot_j`` (``[..., D]``), computed by the caller."""
        return self.body(self.w_in(agg) + mask @ self.node_embed)


def edges_from_eta(eta: torch.Tensor, phi_causal: float) -> torch.Tensor:
    """Eq. 4: ``e_ij = 1 iff η_ij > η_ji and σ(η_ij) > φ_causal`` (diagonal excluded)."""
    e = (eta > eta.T) & (torch.sigmoid(eta) > phi_causal)
    e.fill_diagonal_(False)
    return e


def _distinct_rows(group: torch.Tensor, bits: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Ids of distinct ``(group, bits-row)`` pairs, with 1-D ``unique`` calls only.

    (``torch.unique(dim=0)`` sorts rows and costs ~50x more on small inputs.) The 0/1 rows are
    packed into 62-bit words and the words folded in one at a time, so the ids are exact.

    Returns:
        ``(inverse, first)``: row r is pair ``inverse[r]``; ``first[u]`` is a row of pair u.
    """
    n, m = bits.shape
    words = (m + 61) // 62
    padded = torch.nn.functional.pad(bits.long(), (0, words * 62 - m)).reshape(n, words, 62)
    packed = (padded << torch.arange(62)).sum(-1)  # [n, words]
    ids = torch.unique(group, return_inverse=True)[1]
    for w in range(words):
        wid = torch.unique(packed[:, w], return_inverse=True)[1]
        ids = torch.unique(ids * (int(wid.max()) + 1) + wid, return_inverse=True)[1]
    first = torch.full((int(ids.max()) + 1 if n else 0,), n, dtype=torch.long)
    first.scatter_reduce_(0, ids, torch.arange(n), "amin")
    return ids, first


class SCMLearner:
    """Alternates functional (δ) and structural (η) phases over merged samples.

    Args:
        num_nodes: M.
        step_dim: D.
        lr_delta: Adam learning rate of δ.
        lr_eta: β, the structural update rate.
        H: graphs sampled per structural step.
        sparsity: λ of the sparsity term.
        hidden: width of f_δ.
        batch_size: samples per functional step (all when there are fewer).
        struct_batch_size: samples per structural step; each costs ``H`` evaluations of f_δ, so
            this bounds the cost of a step when the buffer yields many samples.
        stratify: ``"none"``: every step draws its batch by count over all samples (a batch
            covering every sample weighs them by count). ``"structural"``: a structural step draws
            ``struct_batch_size // K`` samples (at least one) of each of the K target nodes, by
            count among that node's samples, so every row of η is updated at every step and a rare
            target's row (the goal step's on long episodes) at the rate of the others; a batch
            covering every sample weighs each node's samples to one in all. ``"both"``: the
            functional steps draw so too (``batch_size // K`` per node), and f_δ fits every node's
            conditional alike.
        generator: torch RNG for graphs and mini-batches.
        noise_var: variance of the Gaussian likelihood behind ``w^(h)``; smaller is sharper.
        allowed: ``[M, M]`` bool, the pairs ``[i, j]`` (j causes i) that may be edges; the others
            are never sampled, so the functional model never sees them (default: every pair).
        empty_parents: the prediction for a sample none of whose sampled parents is visible.
            ``"marginal"``: the mean target vector of all samples (weighted by their counts), what
            is known of a step with no cause. ``"learned"``: f_δ's output for an empty input,
            which the shared model, not told its target, fits to the targets that most often have
            no visible parent; an empty parent set then identifies them, and their true causes
            lose the likelihood that should keep them (a chain's first edge: docs/design.md,
            "Phase 2").

    Examples:
        >>> steps = torch.eye(3)[torch.tensor([[2, 1, 0]] * 10)]  # A, B, then the goal
        >>> node = torch.tensor([[2, 1, 0]] * 10)
        >>> learner = SCMLearner(3, 3, generator=torch.Generator().manual_seed(0))
        >>> _ = learner.fit(build_samples(steps, node, 3), T=2, F_s=50, Q_s=50)
        >>> learner.eta.shape
        torch.Size([3, 3])
    """

    def __init__(self, num_nodes: int, step_dim: int, lr_delta: float = 5e-3, lr_eta: float = 5e-3,
                 H: int = 20, sparsity: float = 0.05, hidden: int = 128, batch_size: int = 256,
                 struct_batch_size: int = 64,
                 generator: torch.Generator | None = None, noise_var: float = 0.05,
                 allowed: torch.Tensor | None = None, empty_parents: str = "marginal",
                 stratify: str = "none") -> None:
        if empty_parents not in EMPTY_PARENTS:
            raise ValueError(f"Unknown empty_parents {empty_parents!r}; valid: {', '.join(EMPTY_PARENTS)}")
        if stratify not in STRATIFY:
            raise ValueError(f"Unknown stratify {stratify!r}; valid: {', '.join(STRATIFY)}")
        self.M, self.D = num_nodes, step_dim
        self.g = generator or torch.Generator().manual_seed(0)
        self.f = SlotMLP(step_dim, num_nodes, hidden)
        self.opt = torch.optim.Adam(self.f.parameters(), lr=lr_delta, fused=True)
        self.eta = torch.randn(num_nodes, num_nodes, generator=self.g) * 0.01
        self.eta.fill_diagonal_(-10.0)
        self.beta, self.H, self.sparsity, self.batch_size = lr_eta, H, sparsity, batch_size
        self.offdiag = ~torch.eye(num_nodes, dtype=torch.bool)
        if allowed is not None:  # pairs outside it are never sampled nor updated: no edge
            self.offdiag &= allowed.bool()
            self.eta.masked_fill_(~self.offdiag, -10.0)
        self.noise_var = noise_var
        self.struct_batch_size = struct_batch_size
        self.empty_parents = empty_parents
        self.stratify = stratify

    def _predict(self, s: SCMSamples, sid: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """f_δ on rows of slot ids and masks; with ``empty_parents="marginal"``, a row with no
        visible parent gets :attr:`SCMSamples.mean_target` instead (a constant: no gradient
        flows through it)."""
        pred = self.f.from_sum(self._slot_sum(s, sid, mask), mask)
        if self.empty_parents == "learned":
            return pred
        empty = (mask.sum(-1) == 0)[:, None]
        return torch.where(empty, s.mean_target.expand_as(pred), pred)

    def _batch(self, s: SCMSamples, size: int) -> torch.Tensor:
        n = len(s)
        if n <= size:
            return torch.arange(n)
        probs = s.count / s.count.sum()
        return torch.multinomial(probs, size, replacement=True, generator=self.g)

    def _draw(self, s: SCMSamples, size: int, stratify: bool) -> tuple[torch.Tensor, torch.Tensor]:
        """A step's samples and their weights: every sample when there are at most ``size``
        (weighted by count, each node's to one in all when stratified), else draws of unit weight
        (``size // K`` per target node when stratified, by count over all samples otherwise)."""
        if len(s) <= size:
            idx = torch.arange(len(s))
            if not stratify:
                return idx, s.count
            total = torch.zeros(self.M).index_add_(0, s.target_node, s.count)
            return idx, s.count / total[s.target_node]
        if not stratify:
            return self._batch(s, size), torch.ones(size)
        order, cum, base, total, bounds = s.strata
        per = max(1, size // base.shape[0])
        u = base[:, None] + torch.rand(base.shape[0], per, generator=self.g, dtype=torch.float64) * total[:, None]
        pos = torch.searchsorted(cum, u)
        pos = torch.minimum(torch.maximum(pos, bounds[:, :1]), bounds[:, 1:]).flatten()
        return order[pos], torch.ones(pos.shape[0])

    @staticmethod
    def _slot_sum(s: SCMSamples, sid: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """``Σ_j mask_j · vectors[sid_j]`` per row, straight from the table of distinct vectors
        (``embedding_bag``: the ``[rows, M, D]`` slot tensor is never built). ``mask`` is zero
        where a slot is empty, so those rows of the table add nothing."""
        return nn.functional.embedding_bag(sid.clamp_min(0), s.vectors, per_sample_weights=mask, mode="sum")

    def _sample_graphs(self, k: int) -> torch.Tensor:
        p = torch.sigmoid(self.eta) * self.offdiag
        return torch.bernoulli(p.expand(k, self.M, self.M), generator=self.g)

    def functional_step(self, s: SCMSamples) -> float:
        idx, w = self._draw(s, self.batch_size, self.stratify == "both")
        target = s.vectors[s.target_id[idx]]
        G = self._sample_graphs(1)[0]
        mask = G[s.target_node[idx]] * (s.slot_id[idx] >= 0)
        pred = self._predict(s, s.slot_id[idx], mask)
        err = ((pred - target) ** 2).mean(-1)
        loss = (err * w).sum() / w.sum()
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        self.opt.step()
        return float(loss.detach())

    @torch.no_grad()
    def structural_step(self, s: SCMSamples) -> None:
        idx, w_s = self._draw(s, self.struct_batch_size, self.stratify in ("both", "structural"))
        target = s.vectors[s.target_id[idx]]
        G = self._sample_graphs(self.H)  # [H, M, M]
        tn = s.target_node[idx]
        rows = G[:, tn].transpose(0, 1)  # [B, H, M]
        present = (s.slot_id[idx] >= 0).float()  # the batch's rows only: [S, M] would cost more than the step
        mask = rows * present[:, None]  # [B, H, M]
        # Many of the H draws give a sample the same visible parents (always once σ(η) saturates):
        # evaluate f_δ once per distinct (sample, mask) and scatter the likelihoods back.
        B = mask.shape[0]
        flat = mask.reshape(B * self.H, self.M)
        inv, first = _distinct_rows(torch.arange(B).repeat_interleave(self.H), flat)
        ub = first // self.H
        pred = self._predict(s, s.slot_id[idx][ub], flat[first])
        nll = (((pred - target[ub]) ** 2).sum(-1) / (2 * self.noise_var))[inv].reshape(B, self.H)
        w = torch.softmax(-nll, dim=1)
        sig_rows = torch.sigmoid(self.eta)[tn]  # [B, M]
        grad = ((sig_rows[:, None] - rows) * w[..., None]).sum(1)  # [B, M]
        cw = w_s[:, None] * present
        num = torch.zeros(self.M, self.M).index_add_(0, tn, grad * cw)
        den = torch.zeros(self.M, self.M).index_add_(0, tn, cw)
        g = torch.where(den > 0, num / den.clamp_min(1e-12), torch.zeros_like(num))
        sig = torch.sigmoid(self.eta)
        g = g + self.sparsity * sig * (1 - sig)
        self.eta -= self.beta * g * self.offdiag

    def fit(self, s: SCMSamples, T: int, F_s: int, Q_s: int, early_stop_tol: float = 0.0) -> dict:
        """Runs T alternations of F_s functional and Q_s structural steps.

        Stops early when ``early_stop_tol > 0`` and an alternation moved no σ(η) by more than it.

        Returns:
            ``{"alternations": ..., "functional_loss": ..., "stopped_early": ...}``.
        """
        info = {"alternations": 0, "functional_loss": float("nan"), "stopped_early": False}
        if len(s) == 0:
            log.warning("SCM: no samples (no episode has two crucial steps); the graph has no edges")
            return info
        for t in range(T):
            before = torch.sigmoid(self.eta)
            for _ in range(F_s):
                info["functional_loss"] = self.functional_step(s)
            for _ in range(Q_s):
                self.structural_step(s)
            info["alternations"] = t + 1
            moved = float((torch.sigmoid(self.eta) - before).abs().max())
            if early_stop_tol > 0 and moved < early_stop_tol:
                info["stopped_early"] = True
                log.info("SCM: alternation %d moved sigma(eta) by at most %.2e < %.2e; stopping early",
                         t + 1, moved, early_stop_tol)
                break
        return info


def failure_samples(steps: torch.Tensor, node: torch.Tensor, fail_steps: torch.Tensor, fail_mask: torch.Tensor,
                    node_steps: torch.Tensor, mode: str, phi_sim: float, n_actions: int | None):
    """Successes and failures as one padded set for :func:`build_samples`: each failed episode
    gets, after its last step, a zero step vector mapped to the root, the only target a failure
    contributes (its other steps fill the slots); returns ``(steps, node, targets)``."""
    fs, fm = fail_steps, fail_mask
    F, Lf = fm.shape
    f_len = fm.sum(-1)
    f_node = torch.full((F, Lf + 1), -1, dtype=torch.long)
    f_node[:, :Lf][fm] = match(fs[fm], node_steps, mode, phi_sim, n_actions)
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


def failure_weight(n_success: int, n_failure: int) -> torch.Tensor:
    """Per-episode weights: the failures weigh as much in all as the successes."""
    w = torch.ones(n_success + n_failure)
    w[n_success:] = n_success / n_failure
    return w


def learn_structure(cfg: Phase2Config, steps: torch.Tensor, node: torch.Tensor, node_steps: torch.Tensor,
                    fail_steps: torch.Tensor, fail_mask: torch.Tensor, mode: str, phi_sim: float,
                    n_actions: int | None, generator: torch.Generator, allowed: torch.Tensor | None = None):
    """Phase 2 on the successes' nodes ``node [E, L]`` (and the failures with ``scm_failures``):
    returns ``(eta, adjacency, info)``, ``adjacency`` by Eq. 4."""
    K, Dm = node_steps.shape[0], steps.shape[-1]
    if cfg.scm_failures and fail_steps.shape[0] > 0:
        all_steps, all_node, targets = failure_samples(steps, node, fail_steps, fail_mask, node_steps, mode, phi_sim,
                                                       n_actions)
        samples = build_samples(all_steps, all_node, K, weight=failure_weight(steps.shape[0], fail_steps.shape[0]),
                                targets=targets)
    else:
        samples = build_samples(steps, node, K)
    learner = SCMLearner(K, Dm, cfg.lr_delta, cfg.lr_eta, cfg.H, cfg.sparsity, cfg.scm_hidden, cfg.scm_batch,
                         cfg.scm_struct_batch, generator=generator, allowed=allowed, empty_parents=cfg.empty_parents,
                         stratify=cfg.scm_stratify)
    fit = learner.fit(samples, cfg.T, cfg.F_s, cfg.Q_s, cfg.early_stop_tol)
    info = {"scm_samples": len(samples), "scm_raw_samples": int(samples.count.sum()), **fit}
    return learner.eta.clone(), edges_from_eta(learner.eta, cfg.phi_causal), info
